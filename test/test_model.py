# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The semi-discrete arm and its stepper against exact solutions of (2.1)-(2.3)."""

import math
from types import SimpleNamespace

from hyperarm_sim.physics.arm import ArmParams
from hyperarm_sim.physics.feedback import LinearFeedback
from hyperarm_sim.physics.model import ArmModel
from hyperarm_sim.physics.stepper import ArmState, Trajectory, VerletStepper
import numpy as np
import pytest

WAVE = ArmParams(length=2.0, inertia_density=0.8, bending_stiffness=1.3, damping=0.0,
                 elastic=0.0, rho_g=0.0, gravity_model='none')
"""Undamped, no elastic term, no gravity: q_tt = (EI / I_rho) q_ss, a pure wave equation."""


def observed_order(errors: list[float]) -> np.ndarray:
    """log2 of successive error ratios, for a sequence of halved steps."""
    errors = np.asarray(errors)
    return np.log2(errors[:-1] / errors[1:])


def neumann_frequency(arm: ArmParams, mode: int) -> float:
    """Exact omega_n of the n-th Neumann standing wave cos(n pi s / l) cos(omega_n t)."""
    return mode * math.pi / arm.length * arm.wave_speed


def test_standing_wave_frequencies_converge_at_second_order_in_space():
    for mode in (1, 2, 3):
        errors = []
        for nodes in (21, 41, 81, 161):
            model = ArmModel.build(WAVE, nodes)
            omegas = np.sort(np.sqrt(np.maximum(-np.linalg.eigvals(model.stiffness()).real,
                                                0.0)))
            errors.append(abs(omegas[mode] - neumann_frequency(WAVE, mode)))
        np.testing.assert_allclose(observed_order(errors), 2.0, atol=0.05)


def discrete_mode(model: ArmModel, mode: int) -> tuple[np.ndarray, float]:
    """Return an exact semi-discrete solution, cos(k s_i) cos(omega_h t): shape, omega_h."""
    k = mode * math.pi / model.arm.length
    ds = model.grid.spacing
    omega_h = 2.0 * math.sin(0.5 * k * ds) / ds * model.arm.wave_speed
    return np.cos(k * model.grid.s), omega_h


def run_open_loop(model: ArmModel, dt: float, q0: np.ndarray, duration: float,
                  tau: float = 0.0) -> ArmState:
    state = ArmState(q0, np.zeros_like(q0))
    stepper = VerletStepper(model, dt)
    stepper.advance(state, round(duration / dt), 1, LinearFeedback.constant(tau, model.nodes))
    return state


def test_stepper_converges_at_second_order_in_time_to_the_discrete_mode():
    model = ArmModel.build(WAVE, 41)
    shape, omega_h = discrete_mode(model, 2)
    duration = 3.0
    errors = []
    for dt in (4e-3, 2e-3, 1e-3, 5e-4):
        final = run_open_loop(model, dt, shape, duration)
        errors.append(np.max(np.abs(final.q - shape * math.cos(omega_h * duration))))
    np.testing.assert_allclose(observed_order(errors), 2.0, atol=0.1)


def test_space_time_error_against_the_pde_is_second_order_at_fixed_cfl():
    duration, errors = 2.0, []
    for nodes in (21, 41, 81):
        model = ArmModel.build(WAVE, nodes)
        dt = 0.25 * model.cfl_limit
        steps = round(duration / dt)
        final = run_open_loop(model, duration / steps, np.cos(math.pi * model.grid.s
                                                              / WAVE.length), duration)
        exact = np.cos(math.pi * model.grid.s / WAVE.length) \
            * math.cos(neumann_frequency(WAVE, 1) * duration)
        errors.append(np.max(np.abs(final.q - exact)))
    np.testing.assert_allclose(observed_order(errors), 2.0, atol=0.1)


RESTORING = ArmParams(length=1.0, inertia_density=1.0, bending_stiffness=1.5, damping=2.0,
                      elastic=-3.0, rho_g=0.0, gravity_model='none')
"""c < 0 restores, so a constant tip moment has one stable stationary shape."""


def exact_stationary(arm: ArmParams, tau: float, s: np.ndarray) -> np.ndarray:
    """EI q'' + c q = 0, q'(0) = 0, EI q'(l) = tau, for c < 0: q = A cosh(kappa s)."""
    kappa = math.sqrt(-arm.elastic / arm.bending_stiffness)
    amplitude = tau / (arm.bending_stiffness * kappa * math.sinh(kappa * arm.length))
    return amplitude * np.cosh(kappa * s)


def test_stationary_profile_under_constant_moment_converges_at_second_order():
    tau, errors = 0.7, []
    for nodes in (11, 21, 41, 81):
        model = ArmModel.build(RESTORING, nodes)
        q_star = model.equilibrium(LinearFeedback.constant(tau, nodes))
        errors.append(np.max(np.abs(q_star - exact_stationary(RESTORING, tau, model.grid.s))))
    np.testing.assert_allclose(observed_order(errors), 2.0, atol=0.1)


def test_stepper_settles_onto_the_stationary_profile():
    model = ArmModel.build(RESTORING, 41)
    tau = 0.7
    final = run_open_loop(model, 1e-3, np.zeros(41), 30.0, tau)
    np.testing.assert_allclose(final.q, model.equilibrium(LinearFeedback.constant(tau, 41)),
                               atol=1e-9)
    assert np.max(np.abs(final.q - exact_stationary(RESTORING, tau, model.grid.s))) < 1e-3


def modified_energy(model: ArmModel, dt: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Velocity Verlet's invariant for a linear system: E - dt^2/8 a^T M a, a = M^-1 K q."""
    acc = np.array([model.free_acceleration(qi) for qi in np.atleast_2d(q)])
    mass = model.arm.inertia_density * model.grid.weights
    return model.energy(q, v) - dt**2 / 8.0 * np.sum(mass * acc * acc, axis=-1)


@pytest.mark.parametrize('damping', [0.0, 0.3, 5.0])
def test_discrete_energy_never_increases(damping):
    arm = ArmParams(length=1.0, inertia_density=1.0, bending_stiffness=1.5, damping=damping,
                    elastic=0.0, rho_g=0.0, gravity_model='none')
    model = ArmModel.build(arm, 51)
    dt = 0.9 * model.cfl_limit
    rng = np.random.default_rng(7)
    state = ArmState(rng.normal(size=51), rng.normal(size=51))
    record = Trajectory(2001, 51)
    VerletStepper(model, dt).advance(state, 2000, 1, None, record)
    energy = modified_energy(model, dt, record.q[:record.count], record.v[:record.count])
    steps = np.diff(energy)
    assert np.all(steps <= 1e-12 * energy[0])
    if damping == 0.0:  # symplectic: the modified energy is kept to round-off
        assert np.ptp(energy) < 1e-11 * energy[0]
    else:
        assert energy[-1] < 0.5 * energy[0]


def test_energy_grows_without_the_modified_term_check_being_vacuous():
    """Above the CFL limit the same energy does grow: the test above can fail."""
    model = ArmModel.build(ArmParams(damping=0.0, elastic=0.0, rho_g=0.0, gravity_model='none'),
                           21)
    stepper = VerletStepper(model, 0.5 * model.cfl_limit)
    stepper.dt = 1.05 * model.cfl_limit  # bypass the guard on purpose
    state = ArmState(np.random.default_rng(1).normal(size=21), np.zeros(21))
    start = model.energy(state.q, state.v)
    stepper.advance(state, 500, 1)
    assert model.energy(state.q, state.v) > 1e3 * start


def test_time_reversible_without_damping():
    model = ArmModel.build(WAVE, 31)
    stepper = VerletStepper(model, 0.5 * model.cfl_limit)
    rng = np.random.default_rng(3)
    start = ArmState(rng.normal(size=31), rng.normal(size=31))
    state = start.copy()
    stepper.advance(state, 1000)
    state.v *= -1.0
    stepper.advance(state, 1000)
    np.testing.assert_allclose(state.q, start.q, atol=1e-9)
    np.testing.assert_allclose(-state.v, start.v, atol=1e-9)


def test_compiled_acceleration_matches_the_dense_operator():
    arm = ArmParams(damping=0.3, elastic=2.0, rho_g=1.1, gravity_model='sine')
    model = ArmModel.build(arm, 31)
    rng = np.random.default_rng(5)
    q, v, tau = rng.normal(size=31), rng.normal(size=31), 0.4
    h = arm.rho_g * (arm.length - model.grid.s) * np.sin(q)
    dense = (arm.bending_stiffness * model.laplacian() @ q + arm.elastic * q - h) \
        / arm.inertia_density - arm.damping / arm.inertia_density * v \
        + model.tendon_input() * tau
    np.testing.assert_allclose(model.acceleration(q, v, tau), dense, rtol=1e-12, atol=1e-9)


def test_gravity_jacobian_and_bound():
    arm = ArmParams(rho_g=2.5, gravity_model='sine')
    model = ArmModel.build(arm, 41)
    rng = np.random.default_rng(11)
    q = rng.normal(size=41)
    jac = model.stiffness(q)
    eps = 1e-6
    numeric = np.column_stack([(model.free_acceleration(q + eps * e)
                                - model.free_acceleration(q - eps * e)) / (2 * eps)
                               for e in np.eye(41)])
    np.testing.assert_allclose(jac, numeric, rtol=1e-6, atol=1e-4)
    h = model.gravity.load(q)
    assert model.grid.norm(h) <= model.gravity.eta * model.grid.norm(q)  # (2.4)


def test_blow_up_stops_before_non_finite_values():
    model = ArmModel.build(ArmParams(damping=-50.0, elastic=40.0, rho_g=0.0,
                                     gravity_model='none'), 21)
    state = ArmState(np.full(21, 0.1), np.zeros(21))
    step = VerletStepper(model, 1e-3).advance(state, 1_000_000)
    assert step.diverged and step.ticks < 1_000_000
    assert np.isfinite(state.q).all() and np.isfinite(state.v).all()


def test_a_step_does_not_depend_on_where_the_state_arrays_lie():
    """The stepper works on copies of its own, so placement changes neither bits nor objects."""
    model = ArmModel.build(ArmParams(damping=0.3, elastic=2.0, rho_g=1.1, gravity_model='sine'),
                           33)
    stepper = VerletStepper(model, 0.5 * model.cfl_limit)
    feedback = LinearFeedback(-1.0, np.linspace(0.0, 2.0, 33), np.linspace(0.0, 0.5, 33))
    q0 = 0.4 * np.cos(np.linspace(0.0, 3.0, 33))
    finals = []
    for offset in range(8):  # every position within a 64-byte cache line
        buffers = np.zeros((2, 33 + 8))
        state = ArmState(q0, np.zeros(33))
        state.q, state.v = buffers[0, offset:offset + 33], buffers[1, offset:offset + 33]
        state.q[:] = q0
        arrays = (state.q, state.v)
        stepper.advance(state, 300, 2, feedback)
        assert state.q is arrays[0] and state.v is arrays[1]
        finals.append(np.concatenate([state.q, state.v]))
    assert all(np.array_equal(final, finals[0]) for final in finals)


@pytest.mark.parametrize('wrong', ['state.q', 'state.v', 'feedback.gain_q', 'feedback.gain_v',
                                   'record.q', 'record.v'])
def test_an_argument_of_the_wrong_size_is_refused_before_any_step(wrong):
    """A length-1 gain would broadcast to every node; a short state would run, then fail."""
    model = ArmModel.build(RESTORING, 33)
    state = ArmState(np.full(33, 0.1), np.zeros(33))
    # a stand-in, as LinearFeedback itself refuses gains of two lengths
    feedback = SimpleNamespace(offset=0.5, gain_q=np.full(33, -1.0), gain_v=np.zeros(33),
                               limit=math.inf)
    record = Trajectory(10, 33)
    owner, field = {'state': state, 'feedback': feedback, 'record': record}[wrong.split('.')[0]], \
        wrong.split('.')[1]
    if owner is record:
        setattr(owner, field, np.zeros((10, 32)))
    else:  # a length-1 gain broadcasts; so would a length-1 state
        setattr(owner, field, getattr(owner, field)[:1].copy())
    with pytest.raises(ValueError, match=rf'{wrong} must have shape \(33,\)'):
        VerletStepper(model, 1e-3).advance(state, 10, 1, feedback, record)
    assert state.t == 0.0 and record.count == 0


def test_hold_refuses_a_state_of_the_wrong_size():
    stepper = VerletStepper(ArmModel.build(RESTORING, 33), 1e-3)
    with pytest.raises(ValueError, match=r'^state.q must have shape \(33,\)'):
        stepper.hold(ArmState(np.zeros(34), np.zeros(34)), 10, 1, 0.5)
