# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The certificates against time simulation, and the paper's conditions as printed."""

from dataclasses import replace

from hyperarm_control.law.closed_loop import run_closed_loop
from hyperarm_control.law.lyapunov import lyapunov
from hyperarm_control.law.presets import Preset
from hyperarm_control.law.proof_check import exponential_bound, lyapunov_check
from hyperarm_control.law.sampled_data import sampled_spectrum
from hyperarm_control.law.stability import certify, closed_loop_spectrum, desired_equilibrium
from hyperarm_sim.physics.simulate import simulate
from hyperarm_sim.physics.stepper import ArmState
import numpy as np
import pytest
from scipy.linalg import expm


def deviation_growth_rate(preset: Preset, duration: float) -> float:
    """Fitted exponential rate of ||x - x*|| from a perturbed start, by least squares."""
    spectrum = closed_loop_spectrum(preset.model, preset.law)
    q_star = spectrum.equilibrium
    # A smooth perturbation: it reaches the slow, smooth modes that decide stability.
    s = preset.grid.s / preset.arm.length
    kick = sum(np.cos(n * np.pi * s) for n in range(5))
    state = ArmState(q_star + 1e-3 * kick, np.zeros(q_star.size))
    weights = preset.grid.weights
    times, sizes = [], []
    ticks = round(0.05 / preset.sim.control_period)
    while state.t < duration:
        step = preset.stepper.advance(state, ticks, preset.sim.steps_per_tick,
                                      preset.law.feedback)
        if step.diverged:
            break
        dev = np.sqrt(np.sum(weights * ((state.q - q_star) ** 2 + state.v ** 2)))
        times.append(state.t)
        sizes.append(dev)
    t, log_size = np.array(times), np.log(sizes)
    late = t > 0.5 * t[-1]  # past the transient of the faster modes
    return float(np.polyfit(t[late], log_size[late], 1)[0])


@pytest.mark.parametrize('changes, duration', [
    ({}, 7.0),                                               # Section 4: abscissa +2.72
    ({'arm.damping': 0.5}, 8.0),                             # +2.22
    ({'arm.damping': 0.5, 'arm.elastic': 9.0}, 60.0),        # +0.080, just unstable
    ({'arm.damping': 0.5, 'arm.elastic': 8.9}, 60.0),        # -0.156, just stable
    ({'arm.damping': 0.5, 'arm.elastic': 3.375}, 40.0),      # the stable preset, -0.25
])
def test_growth_in_simulation_iff_spectral_abscissa_positive(section4, changes, duration):
    # The spectrum is the linear loop's: no actuator limit, so lift it far out of the way.
    preset = Preset.load(section4.source, [f'{k}={v}' for k, v in changes.items()]
                         + ['tau_limit=1e12'])
    abscissa = closed_loop_spectrum(preset.model, preset.law).abscissa
    rate = deviation_growth_rate(preset, duration)
    assert (rate > 0) == (abscissa > 0)
    assert rate == pytest.approx(abscissa, rel=0.05)


def test_section4_passes_the_papers_conditions_but_is_unstable(section4):
    cert = certify(section4.model, section4.law)
    paper = {c.name: c.holds for c in cert.conditions}
    assert paper['theorem1_k1'] and paper['theorem1_k2'] and paper['theorem1_cross']
    assert paper['remark2_k1'] and paper['remark2_k2'] and paper['theorem1_proof']
    assert cert.error.stable
    assert not cert.stable and cert.spectrum.unstable_modes > 100


def test_stable_preset_is_certified(stable):
    cert = certify(stable.model, stable.law)
    assert cert.stable and cert.spectrum.abscissa < -0.2
    assert cert.to_dict()['stable'] is True


def test_gain_below_the_exact_bound_destabilises_e(stable):
    # k1 - c + lambda_h EI < 0 makes e itself unstable, and the full loop with it
    lam_ei = stable.output.lam * stable.arm.bending_stiffness
    weak = stable.replace(k1=stable.arm.elastic - lam_ei - 0.5)
    cert = certify(weak.model, weak.law)
    assert not cert.error.stable and not cert.stable
    failed = {c.name for c in cert.conditions if not c.holds}
    assert {'error_stiffness', 'theorem1_k1'} <= failed


def test_exact_equilibrium_has_zero_residual(stable):
    # q_d = 1.8 cos(1.5 s) is stationary for c = 2.25 EI and tau_d = EI q_d'(l)
    tau_exact = stable.desired.tip_moment(stable.arm.bending_stiffness, stable.arm.length)
    preset = stable.replace(tau_d=tau_exact)
    check = desired_equilibrium(preset.model, preset.law)
    assert check.interior_l2 < 1e-12 and abs(check.tip_moment) < 1e-12
    # on the grid, q_d's ghost-node tip slope differs from EI q_d'(l) at O(ds^2)
    assert abs(check.closed_loop_final_e) < 1e-4


def test_predicted_offset_matches_the_closed_loop_equilibrium(stable):
    check = desired_equilibrium(stable.model, stable.law)
    assert check.predicted_final_e == pytest.approx(check.closed_loop_final_e, rel=1e-9)
    assert check.predicted_final_e == pytest.approx(0.01308, rel=1e-3)


def test_gravity_enters_the_bounds(stable):
    heavy = stable.replace(**{'arm.gravity_model': 'sine', 'arm.rho_g': 2.0})
    cert = certify(heavy.model, heavy.law)
    light = certify(stable.model, stable.law)
    margin = {c.name: c.margin for c in cert.conditions}
    base = {c.name: c.margin for c in light.conditions}
    assert margin['theorem1_k1'] == pytest.approx(base['theorem1_k1'] - 2.0)
    assert margin['error_stiffness'] == pytest.approx(base['error_stiffness'] - 2.0)


def test_remark1_rate_is_far_below_the_true_one_and_the_run_from_rest_stays_under_it(stable):
    run = run_closed_loop(stable, 10.0)
    bound = exponential_bound(stable.model, stable.law, run.certificate.weights)
    assert bound.m_star > 0.0 and bound.rate > 0.0
    v, t = run.lyapunov, run.result.t
    assert np.all(v <= v[0] * np.exp(-bound.rate * t) * (1 + 1e-9))
    # A sound bound cannot beat the decay it bounds: V ~ e^2 decays at twice e's rate.
    assert bound.rate < 2.0 * run.certificate.error.rate


@pytest.mark.parametrize('name', ['stable', 'gravity'])
def test_remark1_bound_fails_on_a_trajectory_of_the_exact_error_dynamics(name):
    """Start e where dV/dt > 0: V then outgrows V(0) exp(-2 m*/M* t), so (3.21) is unproved."""
    preset = Preset.load(name)
    cert = certify(preset.model, preset.law)
    check = lyapunov_check(preset.model, preset.law, cert.weights)
    rate = exponential_bound(preset.model, preset.law, cert.weights).rate
    x0 = np.linalg.eigh(check.v_dot_form)[1][:, -1]
    a = np.array([[0.0, 1.0], [-cert.error.stiffness, -cert.error.damping]]) \
        / np.array([[1.0], [preset.arm.inertia_density]])
    t = np.linspace(0.0, 0.5, 501)
    x = np.array([expm(a * ti) @ x0 for ti in t])
    v = np.einsum('ti,ij,tj->t', x, check.v_form, x)
    assert np.max(v / (v[0] * np.exp(-rate * t))) > 1.01


def test_lyapunov_forms_match_v_and_its_derivative_along_a_simulated_error(stable):
    run = run_closed_loop(stable, 4.0)
    check = lyapunov_check(stable.model, stable.law, run.certificate.weights)
    # V along the run (from the simulated e, e', e'') against the form: e settles at e*, so
    # compare in the deviations x - x*, where the exact error dynamics are homogeneous.
    e_star = run.certificate.equilibrium.closed_loop_final_e
    x = np.stack([run.result.e - e_star, run.e_dot], axis=1)
    v_form = np.einsum('ti,ij,tj->t', x, check.v_form, x)
    v_run = lyapunov(run.certificate.weights, stable.arm.inertia_density, x[:, 0], x[:, 1],
                     np.gradient(run.e_dot, run.result.t))
    assert np.max(np.abs(v_form - v_run)[5:-5]) < 2e-3 * np.max(np.abs(v_run))


def test_the_papers_conditions_hold_while_v_is_no_lyapunov_function_of_e(stable):
    """Theorem 1's proof: (3.5)-(3.7) and (3.17) hold, yet dV/dt is indefinite along e."""
    for preset in (stable, Preset.load('describing_function')):
        cert = certify(preset.model, preset.law)
        assert all(c.holds for c in cert.conditions) and cert.error.stable
        check = lyapunov_check(preset.model, preset.law, cert.weights)
        assert check.v_dot_max_eigenvalue > 0.0
        # The direction where V grows, followed for a moment along the exact dynamics.
        direction = np.linalg.eigh(check.v_dot_form)[1][:, -1]
        a = np.array([[0.0, 1.0], [-cert.error.stiffness, -cert.error.damping]]) \
            / np.array([[1.0], [preset.arm.inertia_density]])
        later = direction + 1e-6 * a @ direction
        assert later @ check.v_form @ later > direction @ check.v_form @ direction


def test_the_sampled_loop_agrees_with_the_continuous_one_when_the_period_is_short(stable):
    sampled = sampled_spectrum(stable)
    continuous = closed_loop_spectrum(stable.model, stable.law).abscissa
    assert sampled.stable and abs(sampled.abscissa - continuous) < 0.01 * abs(continuous)


def test_the_sampled_loop_predicts_growth_the_continuous_certificate_misses():
    """
    Check the simulator's loop on Remark 3's arm, EI 10 % up and b 0.08, at 101 nodes.

    It grows as the arm does (test_sampled_arm.py: +12.5 1/s converged), at its own grid's
    rate, which a simulation of that grid confirms.
    """
    preset = Preset.load('describing_function', ['plant.bending_stiffness=1.32',
                                                 'plant.damping=0.08'])
    sampled = sampled_spectrum(preset)
    assert closed_loop_spectrum(preset.plant_model, preset.law).abscissa < -10.0
    assert not sampled.stable and sampled.abscissa > 1.0
    # The simulated loop, nudged off its rest point, grows at the predicted rate.
    rest = closed_loop_spectrum(preset.plant_model, preset.law).equilibrium
    start = ArmState(rest + 1e-9 * np.sin(np.arange(rest.size)), np.zeros(rest.size))
    feedback = replace(preset.law.feedback, limit=np.inf)
    run = simulate(preset.stepper, start, 1.0, preset.sim.steps_per_tick, feedback)
    deviation = np.linalg.norm(np.hstack([run.q - rest, run.q_t]), axis=1)
    late = run.t > 0.5
    growth = np.polyfit(run.t[late], np.log(deviation[late]), 1)[0]
    assert growth == pytest.approx(sampled.abscissa, rel=0.02)
