# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The arm's sampled-data loop, converged: the modal model against exact and independent facts."""

import json
import math

from hyperarm_control import cli
from hyperarm_control.law import sampled_arm
from hyperarm_control.law.presets import Preset
from hyperarm_control.law.sampled_arm import (arm_modes, arm_sampled_spectrum,
                                              ArmSampledSpectrum, continuous_matrix,
                                              ContinuousLaw, derivative_edge, gravity_slope,
                                              held_derivative_edge, held_response,
                                              hold_attribution, Level, one_period_map,
                                              partial_hold_abscissa, preset_arm_spectrum)
from hyperarm_control.law.stability import closed_loop_spectrum, linearisation_point
from hyperarm_sim.physics.model import ArmModel
import numpy as np
import pytest
from scipy import integrate, linalg

COARSE = (64, 128)
"""Levels for the checks that need no convergence, only the model."""

REMARK3_CORNER = ['plant.bending_stiffness=1.32', 'plant.damping=0.08']


def test_without_gravity_the_modes_are_the_pdes_own():
    """kappa_n = c - EI (n pi / l)^2, and the law reads the cosines exactly at s = 0, s = l."""
    arm = Preset.load('paper_section4').arm
    modes = arm_modes(arm, 40)
    n = np.arange(40)
    assert np.allclose(modes.stiffness, arm.elastic - arm.bending_stiffness * (n * np.pi) ** 2)
    roots = modes.open_loop_eigenvalues().reshape(2, -1)
    for k, pair in zip(modes.stiffness, roots.T):
        expected = np.roots([arm.inertia_density, arm.damping, -k])
        assert np.allclose(np.sort_complex(pair), np.sort_complex(expected), rtol=1e-12)
    s = np.linspace(0.0, arm.length, 20001)
    phi = modes.base[:, None] * np.cos(np.outer(n, np.pi * s / arm.length))
    w = np.sin(np.pi * s / (2.0 * arm.length))
    assert np.allclose(np.trapezoid(phi * phi, s, axis=1), 1.0, atol=1e-6)
    assert np.allclose(np.trapezoid(phi * w, s, axis=1), modes.output, atol=1e-7)
    assert np.allclose(phi[:, -1], modes.tip) and np.allclose(phi[:, 0], modes.base)


def test_a_uniform_gravity_slope_shifts_every_mode_by_it():
    """g(s) = g0 is exact in closed form: kappa_n = c - g0 - EI (n pi / l)^2, same shapes."""
    arm = Preset.load('gravity').arm
    g0 = 1.7
    modes = arm_modes(arm, 300, lambda s: np.full_like(s, g0))
    n = np.arange(300)
    expected = arm.elastic - g0 - arm.bending_stiffness * (n * np.pi / arm.length) ** 2
    assert np.allclose(np.sort(modes.stiffness), np.sort(expected), rtol=1e-12, atol=1e-9)


def test_with_gravity_the_modes_match_an_independent_fine_grid():
    """The lowest kappa_n at the rest point against finite differences, extrapolated."""
    # 401 and 801 nodes, Richardson on the grid's O(ds^2)
    preset = Preset.load('gravity')
    q_star = linearisation_point(preset.model, preset.law)
    modes = arm_modes(preset.arm, 256, gravity_slope(preset.model, q_star))
    ours = np.sort(modes.stiffness)[::-1][:6]
    fine = []
    for nodes in (401, 801):
        model = ArmModel.build(preset.arm, nodes)
        # The same g(s) on the finer grid: the grid's q* interpolated, as the modal model does.
        q = np.interp(model.grid.s, preset.grid.s, q_star)
        stiffness = preset.arm.inertia_density * model.stiffness(q)
        fine.append(np.sort(np.linalg.eigvals(stiffness).real)[::-1][:6])
    extrapolated = (4.0 * fine[1] - fine[0]) / 3.0
    assert np.allclose(ours, extrapolated, rtol=2e-5, atol=2e-5)


def test_the_held_response_is_the_exponential_of_the_augmented_system():
    """The closed-form E_n, Gamma_n against scipy's expm: modes that oscillate, creep, grow."""
    arm = Preset.load('describing_function').arm
    modes = arm_modes(arm, 200)
    for period in (1e-3, 0.05):
        blocks, response = held_response(modes, period)
        for n in (0, 1, 7, 29, 199):
            a = np.array([[0.0, 1.0, 0.0],
                          [modes.stiffness[n] / modes.inertia, -modes.damping / modes.inertia,
                           modes.tip[n] / modes.inertia], [0.0, 0.0, 0.0]])
            exact = linalg.expm(a * period)
            assert np.allclose(blocks[n], exact[:2, :2], rtol=1e-9, atol=1e-12)
            assert np.allclose(response[n], exact[:2, 2], rtol=1e-9, atol=1e-14)
    grows = arm_modes(Preset.load('paper_section4').arm, 3)
    blocks, response = held_response(grows, 0.01)
    a = np.array([[0.0, 1.0, 0.0], [grows.stiffness[0], -grows.damping, grows.tip[0]],
                  [0.0, 0.0, 0.0]]) / np.array([1.0, grows.inertia, 1.0])[:, None]
    exact = linalg.expm(a * 0.01)
    assert np.allclose(blocks[0], exact[:2, :2]) and np.allclose(response[0], exact[:2, 2])


def test_the_continuous_modal_loop_has_the_exact_error_poles_and_zero_dynamics():
    """
    Check the split of the continuous loop on the modal model.

    No gravity, the law's EI: I s^2 + (b + k2) s + (k1 - c + lambda EI) = 0 with the paper's
    lambda = (pi / 2l)^2, and every other pair on Re s = -b / (2 I_rho).
    """
    preset = Preset.load('stable')
    arm, gains = preset.arm, preset.gains
    eigenvalues = np.linalg.eigvals(continuous_matrix(arm_modes(arm, 256),
                                                      ContinuousLaw.of(preset.law)))
    lam = (math.pi / (2.0 * arm.length)) ** 2
    poles = np.roots([arm.inertia_density, arm.damping + gains.k2,
                      gains.k1 - arm.elastic + lam * arm.bending_stiffness])
    for pole in poles:
        assert np.min(np.abs(eigenvalues - pole)) < 1e-3 * abs(pole)
    line = -arm.damping / (2.0 * arm.inertia_density)
    others = [z for z in eigenvalues if np.min(np.abs(poles - z)) > 1e-3 * abs(z)]
    assert len(others) == eigenvalues.size - 2
    oscillating = np.array([z for z in others if abs(z.imag) > 1.0])
    assert oscillating.size >= eigenvalues.size - 4
    assert np.allclose(oscillating.real, line, atol=1e-6)


@pytest.mark.parametrize('name, overrides', [
    ('stable', []), ('describing_function', REMARK3_CORNER), ('gravity', [])])
def test_as_the_hold_shrinks_the_sampled_abscissa_tends_to_the_certificates(name, overrides):
    preset = Preset.load(name, overrides)
    continuous = closed_loop_spectrum(preset.plant_model, preset.law).abscissa
    sampled = arm_sampled_spectrum(preset.plant_model, preset.law, 1e-6, COARSE)
    assert sampled.abscissa == pytest.approx(continuous, rel=1e-3, abs=1e-3)


def test_a_run_with_the_law_held_grows_at_the_maps_rate():
    """Integrate the modal ODE period by period (DOP853), the moment from each sample, held."""
    preset = Preset.load('describing_function', REMARK3_CORNER)
    modes, law, period = arm_modes(preset.plant, 48), ContinuousLaw.of(preset.law), 1e-3
    open_loop = continuous_matrix(modes, ContinuousLaw(0.0, 0.0, 0.0))
    tip = np.zeros(2 * modes.count)
    tip[1::2] = modes.tip / modes.inertia
    gain = np.empty(2 * modes.count)
    gain[0::2], gain[1::2] = law.rows(modes)
    x = np.random.default_rng(0).standard_normal(2 * modes.count) * 1e-6
    norms = []
    for _ in range(300):
        tau = gain @ x
        x = integrate.solve_ivp(lambda t, y: open_loop @ y + tip * tau, (0.0, period), x,
                                method='DOP853', rtol=1e-10, atol=1e-16).y[:, -1]
        norms.append(np.linalg.norm(x))
    growth = np.polyfit(np.arange(150, 300) * period, np.log(norms[150:]), 1)[0]
    phi = one_period_map(modes, law, period)
    mu = np.max(np.abs(linalg.eigvals(phi.matrix())))
    assert growth == pytest.approx(math.log(mu) / period, rel=0.01)


def test_the_followed_multiplier_is_the_dense_solves():
    """Newton on the secular equation (from 64 modes) finds what a dense solve at 256 does."""
    preset = Preset.load('describing_function', REMARK3_CORNER)
    followed = arm_sampled_spectrum(preset.plant_model, preset.law, 1e-3, (128, 256))
    phi = one_period_map(arm_modes(preset.plant, 256), ContinuousLaw.of(preset.law), 1e-3)
    dense = np.max(np.abs(linalg.eigvals(phi.matrix())))
    assert followed.levels[-1].abscissa == pytest.approx(math.log(dense) / 1e-3, rel=1e-9)


def test_remark3_corner_converges_unstable_and_refinement_agrees_with_itself():
    """EI +10 %, b = 0.08 at 1 kHz: unstable on the arm, converged."""
    found = preset_arm_spectrum(Preset.load('describing_function', REMARK3_CORNER))
    assert found.converged and found.verdict == 'unstable' and found.stable is False
    assert found.abscissa == pytest.approx(12.545, abs=found.tolerance)
    values = [level.abscissa for level in found.levels]
    assert all(abs(v - found.abscissa) < 0.1 * abs(found.abscissa) for v in values)
    assert abs(values[-1] - values[-2]) <= found.tolerance
    data = found.to_dict()
    assert [level['modes'] for level in data['refinement']] == list(sampled_arm.MODE_LEVELS)


def test_a_sign_that_changes_under_refinement_is_no_verdict():
    levels = tuple(Level(n, complex(math.exp(a * 1e-3)), 1e-3)
                   for n, a in ((128, -0.4), (256, 0.3), (512, -0.2)))
    found = ArmSampledSpectrum(levels, 1e-3)
    assert not found.converged and found.verdict == 'unconverged' and found.stable is None
    close = ArmSampledSpectrum(tuple(Level(n, complex(math.exp(a * 1e-3)), 1e-3)
                                     for n, a in ((128, 0.004), (256, -0.003))), 1e-3)
    assert close.converged and close.verdict == 'marginal' and close.stable is None
    assert json.dumps(found.to_dict())


def test_it_is_the_held_derivative_term_that_destabilises_remark3s_arm():
    """Holding k2 e' is needed for the growth; the base term q(t, 0) is not."""
    preset = Preset.load('describing_function', REMARK3_CORNER)
    found = hold_attribution(preset, modes=128)
    assert found['held'] > 10.0 and found['without_base'] > 10.0
    assert found['derivative_continuous'] < -10.0
    assert found['continuous'] == pytest.approx(
        closed_loop_spectrum(preset.plant_model, preset.law).abscissa, rel=1e-3)
    # The same machinery, by hand: holding nothing is the continuous loop.
    modes = arm_modes(preset.plant, 64)
    law = ContinuousLaw.of(preset.law)
    assert partial_hold_abscissa(modes, ContinuousLaw(0.0, 0.0, 0.0), law, 1e-3) == \
        pytest.approx(np.max(np.linalg.eigvals(continuous_matrix(modes, law)).real), rel=1e-6)


def test_the_arms_hold_edge_is_the_held_derivatives_and_the_papers_k2_sits_on_it():
    """k2 = b coth(b T / 2 I_rho) ~ 2 I_rho / T: the EI mismatch moves the edge across 2."""
    nominal = Preset.load('describing_function')
    corner = Preset.load('describing_function', REMARK3_CORNER)
    edges = [derivative_edge(p, 1.5, 2.5, 1e-3, COARSE) for p in (nominal, corner)]
    for preset, edge in zip((nominal, corner), edges):
        rigid = held_derivative_edge(preset.plant.damping, preset.plant.inertia_density, 1e-3)
        assert edge == pytest.approx(rigid, rel=0.015)
    assert edges[1] < preset.gains.k2 < edges[0]


def test_certify_reports_the_arm_and_the_simulator_under_their_names(capsys):
    argv = ['certify', 'describing_function', '--set', 'grid.nodes=51',
            *[arg for o in REMARK3_CORNER for arg in ('--set', o)]]
    assert cli.main(argv) == 0
    out = capsys.readouterr().out
    assert 'sampled-data loop of the arm (plant.*' in out and 'refinement [modes' in out
    assert 'as simulated (the simulator: Störmer-Verlet on 51 nodes, dt 0.00025 s' in out
    code = cli.main([*argv, '--json'])
    data = json.loads(capsys.readouterr().out)
    arm, simulator = data['sampled_data']['arm'], data['sampled_data']['simulator']
    assert code == 0 and arm['loop'] == 'arm' and simulator['loop'] == 'simulator'
    assert arm['verdict'] == 'unstable' and arm['converged'] and arm['abscissa'] > 12.0
    assert simulator['nodes'] == 51 and simulator['dt'] == 0.00025
    assert {'abscissa', 'spectral_radius', 'stable', 'control_period'} <= simulator.keys()
    assert arm['refinement'][-1]['abscissa'] == arm['abscissa']


def test_sweep_maps_the_arm_and_names_the_simulators_map(capsys):
    """k2 = 2 past the hold's edge on Remark 3's corner, k2 = 1.5 inside it."""
    argv = ['sweep', 'describing_function', '--set', 'grid.nodes=21', '--k1', '18:19:2',
            '--k2', '1.5:2:2', '--no-settling', '--sampled-arm', '2',
            *[arg for o in REMARK3_CORNER for arg in ('--set', o)]]
    assert cli.main([*argv, '--json']) == 0
    data = json.loads(capsys.readouterr().out)
    arm = data['sampled_arm']
    assert arm['loop'] == 'arm' and arm['stride'] == [1, 1] and data.get('sampled') is None
    assert arm['verdict'] == [['stable', 'unstable'], ['stable', 'unstable']]
    assert cli.main(argv) == 0
    out = capsys.readouterr().out
    assert 'sampled arm (modal model, exact hold' in out and 'unstable at 2' in out
