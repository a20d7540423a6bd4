# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The stepper's vectorised sine against the true sine, pointwise and over a real run."""

from decimal import Decimal, localcontext
import math
import os
from pathlib import Path
import subprocess
import sys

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
[rad/s], tau [N m], every 10th tick. Each step the two loads differ by at most eta 2^-53
times ERROR_ULP plus libm's own error (eta = max profile = 2 N m/m), the size of the rounding
of one step; the closed loop is stable, so the difference stays at the level that a last-bit
change of the initial state produces, which the test measures alongside."""
PI = Decimal('3.1415926535897932384626433832795028841971693993751058209749445923078164')
"""pi to 70 decimals, for a reference sine with no rounding of its own worth counting."""
LONG_DOUBLE = np.finfo(np.longdouble).nmant >= 63
needs_long_double = pytest.mark.skipif(
    not LONG_DOUBLE, reason='the reference sine is sinl, which needs a 64-bit mantissa')


def fast_sine(x: np.ndarray) -> np.ndarray:
    """Return the stepper's sine of every element of ``x``."""
    x = np.ascontiguousarray(x, dtype=float)
    out = np.empty_like(x)
    scaled_sine(x, np.ones_like(x), out)
    return out


def ulps_from_true_sine(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """
    Return |y - sin x| in ulp of the true sin x: 2^(e - 53) for 2^(e - 1) <= |sin x| < 2^e.

    The reference is sinl, within 2^-62 of sin x relative, so within 2^-9 ulp. |sin x| < 1
    for every double x, so its ulp is that of [0.5, 1) also where sinl rounds it to 1.
    """
    ref = np.sin(x.astype(np.longdouble))
    below_one = np.minimum(np.abs(ref), np.nextafter(np.longdouble(1.0), np.longdouble(0.0)))
    ulp = np.ldexp(np.longdouble(1.0), np.frexp(below_one)[1] - 53)
    return np.asarray(np.abs(y.astype(np.longdouble) - ref) / ulp, dtype=float)


def correctly_rounded_sine(x: float) -> float:
    """Return sin x rounded to the nearest double, from a 60-digit reduction and series."""
    with localcontext() as context:
        context.prec = 60
        k = (Decimal(x) / PI).to_integral_value()
        r = Decimal(x) - k * PI
        term = total = r
        n = 1
        while abs(term) > abs(total) * Decimal(10) ** -58:
            term *= -r * r / ((n + 1) * (n + 2))
            total += term
            n += 2
        return float(-total if k % 2 else total)


RANGES = {
    'core, no reduction': (-CORE_RANGE, CORE_RANGE),
    'the run beyond the core': (-4.0, 4.0),
    'far from rest': (-100.0, 100.0),
    'all of the reduced range': (-REDUCED_RANGE, REDUCED_RANGE),
}


@needs_long_double
@pytest.mark.parametrize('span', RANGES.values(), ids=RANGES.keys())
def test_sine_stays_within_its_stated_ulps_of_the_true_sine(span):
    x = np.random.default_rng(16).uniform(*span, 300_000)
    y = fast_sine(x)
    assert ulps_from_true_sine(x, y).max() <= ERROR_ULP
    # ulp(sin x) <= 2^-53, so the bound is also an absolute one
    error = np.abs(y.astype(np.longdouble) - np.sin(x.astype(np.longdouble)))
    assert float(error.max()) <= ERROR_ULP * 2.0 ** -53


def doubles_nearest_multiples(step: float) -> np.ndarray:
    """Return the doubles next to and at fl(k step), every k with |k step| <= REDUCED_RANGE."""
    top = math.floor(REDUCED_RANGE / step)
    multiples = np.arange(-top, top + 1, dtype=float) * step
    x = np.concatenate([np.nextafter(multiples, -np.inf), multiples,
                        np.nextafter(multiples, np.inf)])
    return x[np.abs(x) <= REDUCED_RANGE]


@needs_long_double
def test_sine_near_every_multiple_of_half_pi_in_the_reduced_range():
    """Here x - k pi cancels: |r| falls to 1.2e-18, where a bit lost in k pi is many ulp of r."""
    x = doubles_nearest_multiples(math.pi / 2)
    assert np.abs(x).max() > REDUCED_RANGE - 2.0
    ulps = ulps_from_true_sine(x, fast_sine(x))
    assert ulps.max() <= ERROR_ULP
    # where sin x is small the reduction's half ulp of r and the final rounding are all
    near_zero = np.abs(np.sin(x)) < 1e-6
    assert near_zero.sum() > 600_000 and ulps[near_zero].max() <= 1.0


# The review's worst case of the three-double split of pi (3 ulp from np.sin, 3.35 from the
# true sine), and the double nearest a multiple of pi with the smallest |x - k pi|.
@pytest.mark.parametrize('x', [642615.9188844458, -642615.9188844458, 91.106186954104])
def test_sine_where_the_reduction_cancels_most_is_within_an_ulp(x):
    reference = correctly_rounded_sine(x)
    assert 0.0 < abs(reference) < 1e-16
    assert abs(fast_sine(np.array([x]))[0] - reference) <= math.ulp(reference)


def test_the_reference_sine_is_right():
    """The test above can fail only if its reference is the sine: check it on known values."""
    assert correctly_rounded_sine(642615.9188844458) == float(np.sin(642615.9188844458))
    assert correctly_rounded_sine(1.0) == 0.8414709848078965
    assert correctly_rounded_sine(-3.0) == -0.1411200080598672


UNFUSED = """
import sys
from hyperarm_sim.physics.fast_sine import scaled_sine
import numpy as np
x = np.load(sys.argv[1])
out = np.empty_like(x)
scaled_sine(x, np.ones_like(x), out)
np.save(sys.argv[1], out)
"""


@needs_long_double
def test_sine_stays_within_the_bound_without_fused_multiply_adds(tmp_path):
    """On a CPU without FMA, which numba then compiles for, every product is rounded."""
    x = np.concatenate([doubles_nearest_multiples(math.pi),
                        np.random.default_rng(4).uniform(-4.0, 4.0, 300_000)])
    path = tmp_path / 'x.npy'
    np.save(path, x)
    env = {**os.environ, 'NUMBA_CPU_NAME': 'generic', 'NUMBA_CACHE_DIR': str(tmp_path)}
    subprocess.run([sys.executable, '-c', UNFUSED, str(path)], env=env, check=True,
                   timeout=120, cwd=Path(__file__).resolve().parents[1])
    unfused = np.load(path)
    assert not np.array_equal(unfused, fast_sine(x))  # another rounding of the same sine
    assert ulps_from_true_sine(x, unfused).max() <= ERROR_ULP


def test_sine_is_libms_beyond_the_range_and_for_non_finite_values():
    x = np.array([REDUCED_RANGE * 1.5, -1e12, 1e300, 3.0])
    assert np.array_equal(fast_sine(x)[:3], [math.sin(v) for v in x[:3]])
    assert abs(fast_sine(x)[3] - correctly_rounded_sine(3.0)) <= ERROR_ULP * math.ulp(0.14)
    assert np.isnan(fast_sine(np.array([np.inf, -np.inf, np.nan, 1.0]))[:3]).all()


@pytest.mark.parametrize('beyond', [0.0, 1.0], ids=['core loop', 'reduced loop'])
def test_sine_of_a_zero_is_that_zero(beyond):
    out = np.empty(4)
    scaled_sine_checked(np.array([-0.0, 0.0, -0.0, 0.0]), np.ones(4), out, beyond)
    assert out.tolist() == [0.0] * 4
    assert np.signbit(out).tolist() == [True, False, True, False]


def test_which_loop_runs_never_changes_a_bit():
    """Inside the core range the reduced loop computes exactly the core's operations."""
    x = np.random.default_rng(5).uniform(-CORE_RANGE, CORE_RANGE, 100_001)
    scale = np.random.default_rng(6).uniform(0.0, 2.0, x.size)
    core, reduced = np.empty_like(x), np.empty_like(x)
    scaled_sine_checked(x, scale, core, 0.0)
    scaled_sine_checked(x, scale, reduced, 1.0)  # as if some node were beyond the core
    assert np.array_equal(core.view(np.int64), reduced.view(np.int64))
    mixed = np.append(x, 2.5)
    out = np.empty_like(mixed)
    scaled_sine(mixed, np.append(scale, 1.0), out)
    assert np.array_equal(out[:-1].view(np.int64), core.view(np.int64))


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
