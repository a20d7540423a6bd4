# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The controller's work on one state: the law (3.3), the checks, tracking and gravity ratio."""

from hyperarm_control.law.controller_step import (Command, ControllerStep, gravity_ratio,
                                                  Rejection)
from hyperarm_control.law.presets import Preset
from hyperarm_control.law.stability import certify, LyapunovWeights
from hyperarm_sim.interface import TRACKING_FIELDS
from hyperarm_sim.physics.stepper import Trajectory
import numpy as np
import pytest

COLUMN = {name: i for i, name in enumerate(TRACKING_FIELDS)}


@pytest.fixture(scope='module')
def weights(stable: Preset) -> LyapunovWeights:
    """alpha, beta, gamma of the stable preset's certificate."""
    return certify(stable.model, stable.law).weights


def random_states(preset: Preset, count: int, seed: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """Smooth-ish random states, a few radians at most."""
    rng = np.random.default_rng(seed)
    s = preset.grid.s
    modes = np.arange(1, 6)
    shapes = np.cos(np.outer(s, modes) * np.pi / preset.arm.length)
    q = rng.normal(0.0, 1.0, (count, modes.size)) @ shapes.T
    v = rng.normal(0.0, 3.0, (count, modes.size)) @ shapes.T
    return q, v


def test_the_command_is_the_pd_law_3_3(stable, weights):
    step = ControllerStep(stable.model, stable.law, weights)
    arm, out, gains = stable.arm, stable.output, stable.gains
    q_d = stable.law.q_desired
    saturated = 0
    for q, v in zip(*random_states(stable, 20)):
        answer = step.on_state(q, v, 0)
        assert isinstance(answer, Command)
        e = stable.grid.integrate(out.weight * (q - q_d))
        e_dot = stable.grid.integrate(out.weight * v)
        expected = gains.tau_d - arm.bending_stiffness * out.base_slope * (q[0] - q_d[0]) \
            - gains.k1 * e - gains.k2 * e_dot
        limit = gains.tau_limit
        assert answer.tau == pytest.approx(np.clip(expected, -limit, limit), rel=1e-12,
                                           abs=1e-12)
        assert answer.tau == stable.law(q, v)
        saturated += abs(expected) > limit
    assert (step.states, step.commands, step.rejected) == (20, 20, 0)
    assert step.saturated == saturated


def test_the_command_respects_the_controllers_actuator_limit(stable, weights):
    limited = stable.replace(tau_limit=1.0)
    step = ControllerStep(limited.model, limited.law, weights)
    taus = [step.on_state(q, v, 0).tau for q, v in zip(*random_states(limited, 20))]
    assert max(abs(t) for t in taus) == 1.0 and step.saturated > 0


@pytest.mark.parametrize('size', [1e300, 1e307, 1.7e308, -1.7e308])
def test_a_state_near_the_float_range_gets_a_bounded_command_or_a_reason(stable, weights, size):
    step = ControllerStep(stable.model, stable.law, weights)
    n = stable.model.nodes
    for q, v in ((np.full(n, size), np.zeros(n)), (np.zeros(n), np.full(n, size)),
                 (np.where(np.arange(n) % 2, size, -size), np.full(n, size))):
        assert np.isfinite(q).all() and np.isfinite(v).all()
        answer = step.on_state(q, v, 0)
        if isinstance(answer, Command):
            assert abs(answer.tau) <= stable.gains.tau_limit
            assert answer.tracking is None or np.isfinite(answer.tracking).all()
        else:
            assert 'cannot answer' in answer.reason


def test_bad_states_are_rejected_with_a_reason_and_get_no_command(stable, weights):
    step = ControllerStep(stable.model, stable.law, weights)
    n = stable.model.nodes
    good = np.zeros(n)
    nan, inf = good.copy(), good.copy()
    nan[3], inf[-1] = np.nan, np.inf
    cases = [(np.zeros(n - 1), np.zeros(n - 1), f'{n - 1} positions'),
             (good, np.zeros(n + 2), f'{n + 2} velocities'),
             (nan, good, 'non-finite'),
             (good, inf, 'non-finite')]
    for q, v, says in cases:
        answer = step.on_state(q, v, 0)
        assert isinstance(answer, Rejection) and says in answer.reason
        assert '\n' not in answer.reason
    undecodable = step.reject('state that is not a JointState')
    assert isinstance(undecodable, Rejection)
    assert (step.states, step.rejected, step.commands) == (5, 5, 0)
    assert step.last_q is None and step.gravity_ratio() == 0.0


def test_tracking_comes_with_every_nth_answered_state(stable, weights):
    step = ControllerStep(stable.model, stable.law, weights, tracking_every=3)
    q, v = random_states(stable, 10)
    sampled = []
    for k in range(10):
        if k == 4:
            step.on_state(q[k][:-1], v[k][:-1], 0)  # rejected: does not count
        sampled.append(step.on_state(q[k], v[k], k).tracking is not None)
    assert sampled == [k % 3 == 0 for k in range(10)]
    assert ControllerStep(stable.model, stable.law, weights, 0).tracking_every == 1


def test_tracking_follows_the_closed_loop_it_answers(stable, weights):
    """Along a closed-loop run, e_dot is de/dt (to O(dt^2)) and V holds de_dot/dt (O(dt))."""
    ticks, dt = 500, stable.sim.control_period
    record = Trajectory(ticks, stable.model.nodes)
    stable.stepper.advance(stable.initial_state(), ticks, stable.sim.steps_per_tick,
                           stable.law.feedback, record)
    step = ControllerStep(stable.model, stable.law, weights)
    rows = np.array([step.on_state(record.q[k], record.v[k], round(k * dt * 1e9)).tracking
                     for k in range(ticks)])
    y, y_d, e, e_dot, energy, tau, t = (rows[:, COLUMN[name]] for name in TRACKING_FIELDS)
    np.testing.assert_array_equal(tau, record.tau)  # the simulator's compiled law, bit for bit
    np.testing.assert_allclose(t, record.t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(y, stable.output(record.q), rtol=0, atol=1e-12)
    np.testing.assert_allclose(y - y_d, e, rtol=0, atol=1e-12)
    assert np.all(y_d == stable.law.y_desired)
    scale = np.abs(e_dot).max()
    np.testing.assert_allclose((e[2:] - e[:-2]) / (2 * dt), e_dot[1:-1], rtol=0,
                               atol=1e-5 * scale)
    # V = 1/2 (alpha e^2 + beta I e'^2 + gamma I e e''), (3.13), solved for e''
    inertia = stable.arm.inertia_density
    e_ddot = (2.0 * energy - weights.alpha * e**2 - weights.beta * inertia * e_dot**2) \
        / (weights.gamma * inertia * e)
    rate = (e_dot[2:] - e_dot[:-2]) / (2 * dt)
    away = np.abs(e[1:-1]) > 0.1 * np.abs(e).max()  # where dividing by e is well posed
    assert away.sum() > ticks // 2
    np.testing.assert_allclose(rate[away], e_ddot[1:-1][away], rtol=0,
                               atol=3e-3 * np.abs(rate).max())


def test_the_gravity_ratio_stays_within_eta_under_sine_and_is_zero_without(stable, weights):
    rho_g = 2.0
    sine = stable.replace(arm__gravity_model='sine', arm__rho_g=rho_g)
    eta = sine.model.gravity.eta
    assert eta == pytest.approx(rho_g * sine.arm.length)
    q, v = random_states(sine, 200)
    q *= np.random.default_rng(1).uniform(0.01, 3.0, (200, 1))
    ratios = np.array([gravity_ratio(sine.model, row) for row in q])
    assert np.all(ratios <= eta * (1 + 1e-12)) and np.all(ratios > 0.0)
    # (2.4) is sharp: a small slope at the base alone, where the whole weight hangs beyond
    base = np.zeros(sine.model.nodes)
    base[0] = 1e-3
    assert gravity_ratio(sine.model, base) == pytest.approx(eta * np.sin(1e-3) / 1e-3,
                                                            rel=1e-12)
    assert gravity_ratio(sine.model, np.zeros(sine.model.nodes)) == 0.0
    assert all(gravity_ratio(stable.model, row) == 0.0 for row in q)  # 'none'
    step = ControllerStep(sine.model, sine.law, weights)
    step.on_state(q[7], v[7], 0)
    assert step.gravity_ratio() == ratios[7]
