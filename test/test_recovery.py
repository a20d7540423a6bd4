# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The recovery window: bisection against direct runs, an exact escape bound and the presets."""

from functools import lru_cache
import json
import math

from hyperarm_control.cli import main
from hyperarm_control.law.presets import Preset
from hyperarm_control.law.recovery import (actuator, EXCEEDS_RANGE, NOT_APPLICABLE, RECOVERS,
                                           recovery_window, RecoveryTrials, RecoveryWindow)
from hyperarm_control.law.stability import rest_point
from hyperarm_sim.config.params import read_params_file, resolve_preset
from hyperarm_sim.physics.feedback import LinearFeedback
from hyperarm_sim.physics.simulate import simulate
from hyperarm_sim.physics.stepper import ArmState
import numpy as np
import pytest

PRESETS = ('gravity', 'stable', 'describing_function', 'paper_section4')


@lru_cache(maxsize=None)
def preset(name: str) -> Preset:
    """Load a preset once for the whole module."""
    return Preset.load(name)


@lru_cache(maxsize=None)
def window(name: str) -> RecoveryWindow:
    """Compute a preset's recovery window once for the whole module."""
    return recovery_window(preset(name))


def open_then_law(p: Preset, open_s: float, law_s: float, start: ArmState | None = None):
    """Run the loop directly: ``simulate`` under the constant safe moment, then the law."""
    limit, safe = actuator(p)
    n, spt = p.grid.nodes, p.sim.steps_per_tick
    q_star = rest_point(p.plant_model, p.law)
    state = ArmState(q_star, np.zeros(n)) if start is None else start
    opened = simulate(p.stepper, state, open_s, spt, LinearFeedback.constant(safe, n))
    assert opened.steps == round(open_s / p.sim.control_period) * spt  # whole periods only
    if opened.diverged:
        return opened, opened, q_star
    closed = simulate(p.stepper, opened.final, law_s, spt, p.law.feedback,
                      p.output, p.law.y_desired, max_samples=20_000)
    assert p.law.feedback.limit == limit  # the law is clipped where the simulator clips
    return opened, closed, q_star


def escape_bound(p: Preset) -> tuple[float, float]:
    """
    Return (lambda_minus, bound) of the uniform mode's escape condition.

    The mean slope m = sum_i w_i q_i / l of the semi-discrete arm obeys, exactly (the weighted
    sum of the Neumann Laplacian vanishes and the tip node carries 1 / I_rho of the moment),

        I m'' + b m' - c m = (tau - sum_i w_i h_i) / l.

    With xi = m' - lambda_- m, where lambda_-+ are the roots of I s^2 + b s - c, this is
    xi' = lambda_+ xi + u / I, |u| <= (tau_limit + sum_i w_i |profile_i|) / l. Once
    |xi| > bound = max |u| / (I lambda_+), |xi| only grows: no moment within the limit brings
    the arm back.
    """
    arm, grid = p.plant, p.grid
    assert arm.elastic > 0.0
    lam_minus, lam_plus = sorted(np.roots([arm.inertia_density, arm.damping, -arm.elastic]).real)
    load = float(grid.weights @ np.abs(p.plant_model.gravity.profile))
    bound = (actuator(p)[0] + load) / arm.length / (arm.inertia_density * lam_plus)
    return float(lam_minus), float(bound)


def uniform_mode(p: Preset, q: np.ndarray, v: np.ndarray, lam_minus: float) -> np.ndarray:
    """Return xi = m' - lambda_- m of the mean slope m, for a state or rows of states."""
    w, length = p.grid.weights, p.arm.length
    return (v @ w) / length - lam_minus * (q @ w) / length


def both(opened, closed) -> tuple[np.ndarray, np.ndarray]:
    """Return q and q_t of the whole run; the open loop's last sample is the law's first."""
    return (np.vstack([opened.q[:-1], closed.q]), np.vstack([opened.q_t[:-1], closed.q_t]))


def test_the_window_is_the_bracket_of_a_bisection_to_its_resolution():
    result = window('gravity')
    low, high = result.bracket
    assert result.verdict == RECOVERS and result.window_s == low < high
    assert high - low <= result.resolution_s + 1e-12
    assert result.tolerance == 0.01 and result.horizon_s == 60.0 and result.safe_moment == -3.8
    # every trial is one step of the bisection over [0, 10 s], the top first: no extra runs
    steps = math.ceil(math.log2(result.search_range_s / result.resolution_s))
    assert result.trials <= 1 + steps


@pytest.mark.parametrize('name', ['gravity', 'stable'])
def test_direct_runs_recover_below_the_window_and_are_lost_above_it(name):
    p, result = preset(name), window(name)
    lam_minus, bound = escape_bound(p)
    # 0.95 x the window: back at q*, and the uniform mode never came near its escape bound
    opened, closed, q_star = open_then_law(p, 0.95 * result.window_s, 2 * result.horizon_s)
    assert not closed.diverged
    distance = np.maximum(np.max(np.abs(closed.q - q_star), axis=1),
                          np.max(np.abs(closed.q_t), axis=1))
    late = closed.t - closed.t[0] >= result.horizon_s - result.dwell_s
    assert np.all(distance[late] <= result.tolerance) and distance[-1] < 1e-6
    assert closed.e[-1] == pytest.approx(float(p.law.error(q_star)), abs=1e-6)
    xi = uniform_mode(p, *both(opened, closed), lam_minus)
    assert np.max(np.abs(xi)) < bound
    # 1.05 x the window: the uniform mode passes the exact escape bound and the arm diverges
    for factor in (1.05, result.bracket[1] / result.window_s):
        opened, closed, _ = open_then_law(p, factor * result.window_s, result.horizon_s)
        assert closed.diverged
        xi = np.abs(uniform_mode(p, *both(opened, closed), lam_minus))
        beyond = np.nonzero(xi > 1.02 * bound)[0]
        assert beyond.size and np.all(np.diff(xi[beyond[0]:]) > 0.0)  # and it only grows


def test_without_gravity_the_window_ends_at_the_exact_escape_time_of_the_uniform_mode():
    # stable has no gravity: under the constant safe moment tau_s from rest at q*, xi solves
    # xi' = lambda_+ xi + tau_s / (I l) in closed form, and the open loop is lost for good
    # once |xi| reaches the bound. So the window cannot exceed that time, and it comes close
    # to it: the resumed law saturates against the escape at once.
    p, result = preset('stable'), window('stable')
    arm = p.plant
    assert arm.rho_g == 0.0
    lam_minus, bound = escape_bound(p)
    lam_plus = arm.elastic / (arm.inertia_density * -lam_minus)
    q_star = rest_point(p.plant_model, p.law)
    xi0 = uniform_mode(p, q_star, np.zeros_like(q_star), lam_minus)
    drive = actuator(p)[1] / (arm.length * arm.inertia_density)
    amplitude = xi0 + drive / lam_plus
    escape_s = math.log((math.copysign(bound, amplitude) + drive / lam_plus) / amplitude) \
        / lam_plus
    assert escape_s == pytest.approx(2.3902, abs=1e-4)
    assert result.window_s <= escape_s < result.window_s + 2 * result.resolution_s


def test_shorter_open_loops_recover_too_one_crossing():
    p, result = preset('gravity'), window('gravity')
    trials = RecoveryTrials(p, rest_point(p.plant_model, p.law))
    period = p.sim.control_period
    outcomes = [trials(round(f * result.window_s / period)).recovered
                for f in (0.25, 0.5, 0.75, 1.0)]
    assert outcomes == [True] * 4
    assert trials(round(result.bracket[1] / period)).why == 'diverged'


def test_from_the_initial_state_the_window_lies_in_the_bracket_measured_by_hand():
    # Measured offline: from q = 0 at rest (the preset's initial state, where a simulator
    # with `start: immediately` holds the safe moment before the first command), 1.0 s of
    # open loop is recovered (e -0.00919 after 20 s of the law) and 1.25 s is not.
    p = preset('gravity')
    _, closed, _ = open_then_law(p, 1.0, 20.0, p.initial_state())
    assert not closed.diverged and closed.e[-1] == pytest.approx(-0.00919, abs=5e-6)
    assert open_then_law(p, 1.25, 20.0, p.initial_state())[1].diverged
    result = recovery_window(p, start=p.initial_state())
    assert result.verdict == RECOVERS and 1.0 <= result.bracket[0] < result.bracket[1] <= 1.25
    # from q*, the definition's start, the arm has further to run before it is lost
    assert result.window_s < window('gravity').window_s


@pytest.mark.parametrize('name', PRESETS)
def test_every_preset_carries_its_certified_window(name):
    stored = read_params_file(resolve_preset(name))['recovery_window']
    result = window(name)
    if result.verdict == NOT_APPLICABLE:
        assert stored == 0.0
    elif result.verdict == EXCEEDS_RANGE:
        assert stored == math.inf
    else:
        assert result.window_s - result.resolution_s <= stored <= result.window_s


def test_the_unstable_loop_has_no_window_and_says_why():
    result = window('paper_section4')
    assert result.verdict == NOT_APPLICABLE and result.window_s is None
    assert result.bracket is None and result.trials == 0
    assert 'not certified stable' in result.reason


def test_a_rest_point_beyond_the_limit_is_not_applicable():
    result = recovery_window(preset('gravity').replace(tau_limit=0.5))
    assert result.verdict == NOT_APPLICABLE and 'beyond tau_limit' in result.reason


def test_a_window_beyond_the_range_is_reported_as_inf_not_as_the_range():
    result = recovery_window(preset('stable'), search_range_s=1.0)
    assert result.verdict == EXCEEDS_RANGE and result.window_s == math.inf
    assert result.bracket == (1.0, math.inf) and result.trials == 1
    # c = 0, no gravity: the open arm drifts instead of running away, and 10 s is recovered
    result = window('describing_function')
    assert result.verdict == EXCEEDS_RANGE and result.bracket == (10.0, math.inf)


def test_certify_prints_the_window_and_carries_it_in_its_json(capsys):
    assert main(['certify', 'gravity', '--json']) == 0
    data = json.loads(capsys.readouterr().out)['recovery_window']
    expected = window('gravity')
    assert data['verdict'] == RECOVERS and data['window_s'] == expected.window_s
    assert data['bracket'] == list(expected.bracket)
    assert (data['tolerance'], data['horizon_s']) == (expected.tolerance, expected.horizon_s)
    assert main(['certify', 'paper_section4']) == 0
    line, = (x for x in capsys.readouterr().out.splitlines() if x.startswith('recovery window'))
    assert 'not applicable: the closed loop is not certified stable' in line
