# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The stepper's vectorised sine against libm's, pointwise and over a real run of the arm."""

import math

from hyperarm_control.law.presets import Preset
from hyperarm_sim.physics.fast_sine import (CORE_RANGE, ERROR_ULP, REDUCED_RANGE, scaled_sine,
                                            scaled_sine_checked)
from hyperarm_sim.physics.gravity import FAST_SINE, gravity_load
from hyperarm_sim.physics.stepper import ArmState, Trajectory, VerletStepper
import numpy as np
import pytest

RUN_S = 100.0
"""Simulated span of the real-run comparison, as `hyperarm simulate gravity --duration 100`."""
STATE_BOUND = {'q': 1e-13, 'v': 2e-11, 'tau': 1e-12}
"""
The stated bound on |fast run - libm run| over RUN_S of the gravity preset: q [rad], q_t
[rad/s], tau [N m], every 10th tick. Each step the two loads differ by at most
eta ERROR_ULP 2^-53 (eta = max profile = 2 N m/m), the same size as the rounding of one step;
the closed loop is stable, so the difference stays at the level that a last-bit change of the
initial state produces, which the test measures alongside."""


def fast_sine(x: np.ndarray) -> np.ndarray:
    """Return the stepper's sine of every element of ``x``."""
    x = np.ascontiguousarray(x, dtype=float)
    out = np.empty_like(x)
    scaled_sine(x, np.ones_like(x), out)
    return out


def ulps_from_libm(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Distance of y from np.sin(x) in units in the last place of np.sin(x)."""
    ref = np.sin(x)
    return np.abs(y - ref) / np.spacing(np.abs(ref))


RANGES = {
    'core, no reduction': (-CORE_RANGE, CORE_RANGE),
    'the run beyond the core': (-4.0, 4.0),
    'far from rest': (-100.0, 100.0),
    'all of the reduced range': (-REDUCED_RANGE, REDUCED_RANGE),
}


@pytest.mark.parametrize('span', RANGES.values(), ids=RANGES.keys())
def test_sine_stays_within_its_stated_ulps_of_libm(span):
    x = np.random.default_rng(16).uniform(*span, 1_000_000)
    ulps = ulps_from_libm(x, fast_sine(x))
    assert ulps.max() <= ERROR_ULP
    # |sin x| <= 1, so the ulp bound is also an absolute one
    assert np.max(np.abs(fast_sine(x) - np.sin(x))) <= ERROR_ULP * 2.0 ** -53


def test_sine_near_multiples_of_half_pi_where_reduction_cancels():
    k = np.arange(-400_000, 400_001, dtype=float)
    x = np.concatenate([np.nextafter(k * (math.pi / 2), -np.inf), k * (math.pi / 2),
                        np.nextafter(k * (math.pi / 2), np.inf)])
    assert ulps_from_libm(x, fast_sine(x)).max() <= ERROR_ULP


def test_sine_is_libms_beyond_the_range_and_for_non_finite_values():
    x = np.array([REDUCED_RANGE * 1.5, -1e12, 1e300, 3.0])
    assert np.array_equal(fast_sine(x)[:3], [math.sin(v) for v in x[:3]])
    assert ulps_from_libm(x[3:], fast_sine(x)[3:]).max() <= ERROR_ULP
    assert np.isnan(fast_sine(np.array([np.inf, -np.inf, np.nan, 1.0]))[:3]).all()
    assert fast_sine(np.zeros(5)).tolist() == [0.0] * 5


def test_which_loop_runs_never_changes_a_bit():
    """Inside the core range the reduced loop computes exactly the core's operations."""
    x = np.random.default_rng(5).uniform(-CORE_RANGE, CORE_RANGE, 100_001)
    scale = np.random.default_rng(6).uniform(0.0, 2.0, x.size)
    core, reduced = np.empty_like(x), np.empty_like(x)
    scaled_sine_checked(x, scale, core, 0.0)
    scaled_sine_checked(x, scale, reduced, 1.0)  # as if some node were beyond the core
    assert np.array_equal(core, reduced)
    mixed = np.append(x, 2.5)
    out = np.empty_like(mixed)
    scaled_sine(mixed, np.append(scale, 1.0), out)
    assert np.array_equal(out[:-1], core)


def test_a_nan_node_leaves_the_other_nodes_alone():
    x = np.linspace(-1.0, 1.0, 11)
    clean = fast_sine(x)
    x[4] = np.nan
    dirty = fast_sine(x)
    assert np.isnan(dirty[4])
    assert np.array_equal(np.delete(dirty, 4), np.delete(clean, 4))


def test_the_fast_load_is_the_model_load_within_the_bound():
    preset = Preset.load('gravity')
    gravity = preset.plant_model.gravity
    q = np.random.default_rng(3).uniform(-3.0, 3.0, gravity.profile.size)
    fast = np.empty_like(q)
    gravity_load(FAST_SINE, q, gravity.profile, fast)
    exact = gravity.load(q)
    assert np.all(np.abs(fast - exact) <= gravity.profile * ERROR_ULP * 2.0 ** -53
                  + np.spacing(np.abs(exact)))


def run(preset: Preset, exact: bool, initial: ArmState) -> Trajectory:
    """Step RUN_S of ``preset``'s closed loop in 1 s calls, recording every 10th tick."""
    stepper = VerletStepper(preset.plant_model, preset.sim.dt, exact_load=exact)
    ticks = round(1.0 / preset.sim.control_period)
    calls = round(RUN_S)
    record = Trajectory(calls * ticks // 10, preset.grid.nodes, 10)
    state = initial.copy()
    for _ in range(calls):
        assert not stepper.advance(state, ticks, preset.sim.steps_per_tick,
                                   preset.law.feedback, record).diverged
    return record


def largest_differences(a: Trajectory, b: Trajectory) -> dict[str, float]:
    """Return max |a - b| of q, q_t and tau over the records."""
    return {'q': float(np.max(np.abs(a.q - b.q))), 'v': float(np.max(np.abs(a.v - b.v))),
            'tau': float(np.max(np.abs(a.tau - b.tau)))}


def test_a_real_run_stays_within_round_off_of_the_libm_run():
    preset = Preset.load('gravity')
    initial = preset.initial_state()
    reference = run(preset, True, initial)
    fast = run(preset, False, initial)
    assert np.abs(reference.q).max() > CORE_RANGE  # the run takes both loops of the sine
    assert not np.array_equal(fast.q, reference.q)  # the default stepper takes the fast sine
    difference = largest_differences(fast, reference)
    assert all(difference[k] <= STATE_BOUND[k] for k in STATE_BOUND), difference
    # The same run, libm's sine, with one node's initial slope moved by 2^-52 rad: what a
    # last-bit change does to this run. The fast sine does no more than a few times that.
    nudged = initial.copy()
    nudged.q[len(nudged.q) // 2] += 2.0 ** -52
    floor = largest_differences(run(preset, True, nudged), reference)
    assert all(difference[k] <= 8.0 * floor[k] for k in ('q', 'v')), (difference, floor)
