# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""Shared fixtures: the presets, and helpers that build arms without a params file."""

from hyperarm_control.law.presets import Preset
import pytest


@pytest.fixture(scope='session')
def stable() -> Preset:
    """Load the certified-stable preset."""
    return Preset.load('stable')


@pytest.fixture(scope='session')
def section4() -> Preset:
    """Load Section 4 of the paper, verbatim."""
    return Preset.load('paper_section4')
