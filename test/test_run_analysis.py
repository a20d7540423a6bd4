# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""A run's metrics from its record: re-sent states, lost commands and the gravity ratio."""

from hyperarm_control.law.controller_step import gravity_ratio
from hyperarm_control.law.presets import Preset
from hyperarm_control.records.run_analysis import analyse, RunRecord
import numpy as np
import pytest

PERIOD = 1_000_000


def lockstep_record(preset, stamps: list[int], answered: list[int]) -> RunRecord:
    """States with these stamps (q from the preset's initial shape), answered as listed."""
    q0 = preset.initial_state().q
    count = len(stamps)
    q = np.tile(q0, (count, 1)) + 1e-3 * np.arange(count)[:, None]
    stamps_ns = np.array(stamps, dtype=np.int64)
    record = RunRecord(dict(preset.values), stamps_ns, stamps_ns.copy(), stamps_ns.copy(),
                       q, np.zeros_like(q))
    record.command_stamp_ns = np.array(answered, dtype=np.int64)
    record.command_publish_ns = record.command_stamp_ns + 100_000
    return record


def test_a_re_sent_lockstep_state_is_one_state_answered_once(stable):
    stamps = [0, PERIOD, 2 * PERIOD, 2 * PERIOD, 3 * PERIOD]  # the third went out twice
    metrics = analyse(lockstep_record(stable, stamps, [0, PERIOD, 2 * PERIOD, 3 * PERIOD]))
    assert metrics['states'] == 4 and metrics['lost_commands'] == 0
    assert metrics['answered_states'] == 4


def test_lost_commands_are_the_unanswered_states_between_answered_ones(stable):
    stamps = [k * PERIOD for k in range(10)]
    answered = [2 * PERIOD, 3 * PERIOD, 6 * PERIOD, 7 * PERIOD]  # 0, 1 before; 8, 9 after
    metrics = analyse(lockstep_record(stable, stamps, answered))
    assert metrics['lost_commands'] == 2 and metrics['answered_states'] == 4


def test_the_recorded_gravity_ratio_is_the_largest_of_the_states():
    heavy = Preset.load('stable', ['arm.gravity_model=sine', 'arm.rho_g=2.0'])
    record = lockstep_record(heavy, [k * PERIOD for k in range(5)], [])
    metrics = analyse(record)
    expected = max(gravity_ratio(heavy.model, row) for row in record.q)
    assert 0.0 < metrics['gravity_ratio'] == pytest.approx(expected, rel=1e-12)
    assert metrics['gravity_ratio'] <= metrics['eta'] == 2.0
