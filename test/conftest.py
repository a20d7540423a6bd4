# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""Shared fixtures: the presets, and helpers that build arms without a params file."""

from hyperarm_control.law.closed_loop import run_closed_loop
from hyperarm_control.law.presets import Preset
import pytest

LONGEST_FILES = ('test_ros_record.py', 'test_ros_demo.py', 'test_ros_faults.py',
                 'test_ros_play.py', 'test_ros_graph.py', 'test_ros_record_faults.py')
"""The test files that take about a minute each on the project's 2-core machine."""


def pytest_collection_modifyitems(config, items) -> None:
    """
    Run the longest files first, then the other integration tests, then the rest.

    pytest-xdist (``--dist loadfile --no-loadscope-reorder``) hands out whole files in this
    order; left to its default, by number of tests, the files of a few long tests came last,
    and one worker ran the last of them alone.
    """
    def rank(item) -> tuple[int, int]:
        name = item.path.name
        if name in LONGEST_FILES:
            return 0, LONGEST_FILES.index(name)
        return (1 if item.get_closest_marker('ros') else 2), 0
    items.sort(key=rank)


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
