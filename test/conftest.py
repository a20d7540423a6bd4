# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""Shared fixtures: the presets, and helpers that build arms without a params file."""

from hyperarm_control.law.closed_loop import run_closed_loop
from hyperarm_control.law.presets import Preset
import pytest


@pytest.fixture(scope='session', autouse=True)
def compiled_kernels() -> None:
    """
    Compile the stepper's and the law's kernels once, before any test starts a node.

    numba caches them on disk under a hash of the physics sources, so on a fresh clone (CI)
    every process would otherwise compile them at once on its first step: a storm that on
    two cores delays a node's first answers by tens of seconds.
    """
    for name in ('gravity', 'stable'):
        run_closed_loop(Preset.load(name), 0.01)


@pytest.fixture(scope='session')
def stable() -> Preset:
    """Load the certified-stable preset."""
    return Preset.load('stable')


@pytest.fixture(scope='session')
def section4() -> Preset:
    """Load Section 4 of the paper, verbatim."""
    return Preset.load('paper_section4')
