# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The fast closed-loop spectrum against full eigenvalue solves and closed forms."""

from dataclasses import replace

from hyperarm_control.law.output import OutputFunctional
from hyperarm_control.law.pd_law import PDLaw
from hyperarm_control.law.presets import Preset
from hyperarm_control.law.stability import closed_loop_spectrum
from hyperarm_control.study import loop_spectrum
from hyperarm_control.study.loop_spectrum import (abscissa_grid, closed_loop_abscissa, law_for,
                                                  ModalLoop, PDStructure, SplitLoop)
from hyperarm_sim.config.settings import DesiredShape, PDGains
from hyperarm_sim.errors import ParameterError
from hyperarm_sim.physics.arm import ArmParams
from hyperarm_sim.physics.grid import Grid
from hyperarm_sim.physics.model import ArmModel
import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

GRAVITY = {'arm.gravity_model': 'sine', 'arm.rho_g': 2.0}


def matched_error(found: np.ndarray, reference: np.ndarray) -> float:
    """Largest |found - reference| / max(1, |reference|) under the best one-to-one pairing."""
    assert found.shape == reference.shape
    cost = np.abs(found[:, None] - reference[None, :])
    rows, cols = linear_sum_assignment(cost)
    return float(np.max(cost[rows, cols] / np.maximum(1.0, np.abs(reference[cols]))))


def random_arm(rng, gravity: bool = False, nodes: int = 31) -> tuple[ArmModel, PDLaw]:
    """Return an arm with random constants (any sign of b and c) and a random PD law on it."""
    arm = ArmParams(length=rng.uniform(0.5, 2.0), inertia_density=rng.uniform(0.2, 3.0),
                    bending_stiffness=rng.uniform(0.3, 4.0), damping=rng.uniform(-0.5, 1.5),
                    elastic=rng.uniform(-2.0, 15.0),
                    rho_g=rng.uniform(0.5, 3.0) if gravity else 0.0,
                    gravity_model='sine' if gravity else 'none')
    model = ArmModel(arm, Grid(arm.length, nodes))
    law = PDLaw(arm, OutputFunctional(model.grid),
                DesiredShape(amplitude=rng.uniform(-1.0, 1.0), wavenumber=rng.uniform(0, 2)),
                PDGains(k1=rng.uniform(-5.0, 60.0), k2=rng.uniform(-2.0, 10.0), tau_d=-1.0,
                        tau_limit=20.0))
    return model, law


def reference_eigenvalues(model: ArmModel, law: PDLaw) -> np.ndarray:
    return closed_loop_spectrum(model, law).eigenvalues


@pytest.mark.parametrize('seed', range(6))
def test_the_split_spectrum_is_the_full_spectrum_without_gravity(seed):
    rng = np.random.default_rng(seed)
    model, law = random_arm(rng)
    split = SplitLoop.of(ModalLoop.build(model, PDStructure.of(law), law.q_desired))
    assert split is not None
    for k1, k2 in rng.uniform([-5.0, -2.0], [60.0, 10.0], size=(3, 2)):
        point = law_for(law, k1, k2)
        found = split.eigenvalues(k1, k2)
        assert matched_error(found, reference_eigenvalues(model, point)) < 1e-8
        # the two e-poles are those of I_rho s^2 + (b + k2) s + (k1 - c + lambda_h EI) = 0
        arm = model.arm
        expected = np.roots([arm.inertia_density, arm.damping + k2,
                             k1 - arm.net_elastic(law.output.lam)])
        assert matched_error(split.e_poles(k1, k2), expected.astype(complex)) < 1e-10
        assert split.abscissa(k1, k2) == pytest.approx(np.max(found.real), abs=1e-15)


def test_the_zero_dynamics_do_not_move_with_the_gains(stable):
    # the 2n - 2 eigenvalues that are not e-poles are the same at any two gain pairs
    a = closed_loop_spectrum(stable.model, law_for(stable.law, 3.0, 0.5)).eigenvalues
    b = closed_loop_spectrum(stable.model, law_for(stable.law, 40.0, 7.0)).eigenvalues
    split = SplitLoop.of(ModalLoop.build(stable.model, PDStructure.of(stable.law),
                                         stable.law.q_desired))
    for found in (a, b):
        cost = np.abs(split.zero_poles[:, None] - found[None, :])
        rows, cols = linear_sum_assignment(cost)
        assert np.max(cost[rows, cols]) < 1e-9 * np.max(np.abs(found))


def test_the_split_is_refused_where_its_hypothesis_fails(stable):
    plant = ArmModel(replace(stable.arm, bending_stiffness=1.1 * stable.arm.bending_stiffness),
                     stable.grid)
    gravity = stable.replace(**GRAVITY)
    for model, law in ((plant, stable.law), (gravity.model, gravity.law)):
        q_star = loop_spectrum.equilibrium(model, law)
        assert SplitLoop.of(ModalLoop.build(model, PDStructure.of(law), q_star)) is None
        with pytest.raises(ParameterError, match='split'):
            loop_spectrum.loop_spectrum(model, law, 'split')


@pytest.mark.parametrize('seed', range(6))
def test_the_secular_path_is_the_full_spectrum_with_gravity_and_a_foreign_plant(seed):
    rng = np.random.default_rng(100 + seed)
    model, law = random_arm(rng, gravity=seed % 2 == 0)
    # the law keeps its arm; the plant's EI, b and rho g are off by up to 10 %
    arm = model.arm
    plant = ArmModel(replace(arm, bending_stiffness=arm.bending_stiffness * rng.uniform(0.9, 1.1),
                             damping=arm.damping * rng.uniform(0.9, 1.1),
                             rho_g=arm.rho_g * rng.uniform(0.9, 1.1)), model.grid)
    for target in (model, plant):
        spectrum = loop_spectrum.loop_spectrum(target, law, 'secular')
        reference = closed_loop_spectrum(target, law)
        assert spectrum.method == 'secular'  # certified, not the fallback
        assert matched_error(spectrum.eigenvalues, reference.eigenvalues) < 1e-9
        assert closed_loop_abscissa(target, law) == pytest.approx(
            reference.abscissa, abs=1e-9 * max(1.0, abs(reference.abscissa)))
        assert abs(spectrum.abscissa - reference.abscissa) <= max(spectrum.error_bound, 1e-12)


def test_the_newton_correction_is_that_of_the_characteristic_polynomial(stable):
    # p'/p = sum_j 1 / (s - r_j) over the eigenvalues r_j: an independent evaluation
    preset = stable.replace(**GRAVITY, **{'grid.nodes': 11})
    model, law = preset.model, preset.law
    loop = ModalLoop.build(model, PDStructure.of(law), loop_spectrum.equilibrium(model, law))
    roots = reference_eigenvalues(model, law)
    k1, k2 = law.gains.k1, law.gains.k2
    for s in (0.3 + 1.0j, -2.0 + 15.0j, 4.0, -0.7 - 40.0j):
        found = loop_spectrum._newton_correction(s, loop.pole_big, loop.pole_small,
                                                 loop.gain_coupling, loop.base_coupling,
                                                 k1, k2)
        assert found == pytest.approx(1.0 / np.sum(1.0 / (s - roots)), rel=1e-10)


def test_a_failed_certificate_is_reported_not_trusted(stable):
    preset = stable.replace(**GRAVITY, **{'grid.nodes': 21})
    loop = ModalLoop.build(preset.model, PDStructure.of(preset.law),
                           loop_spectrum.equilibrium(preset.model, preset.law))
    # every start on one point: no distinct roots can come out; the bound says so
    _, bound = loop.roots(18.0, 2.0, np.zeros(2 * preset.grid.nodes))
    assert np.isnan(bound)
    good, bound = loop.roots(18.0, 2.0)
    assert bound < 1e-9
    # overlapping Newton disks are rejected
    assert not loop_spectrum._disks_disjoint(np.array([0j, 1e-3 + 0j]), np.array([6e-4, 6e-4]))
    assert loop_spectrum._disks_disjoint(np.array([0j, 1e-3 + 0j]), np.array([4e-4, 4e-4]))


def test_fallbacks_are_counted_and_solved_in_full(stable, monkeypatch):
    preset = stable.replace(**GRAVITY, **{'grid.nodes': 21})
    model, law = preset.model, preset.law
    k1s, k2s = np.array([5.0, 20.0]), np.array([0.5, 3.0, 8.0])
    original = ModalLoop.roots

    def failing_once(self, k1, k2, start=None):
        roots, bound = original(self, k1, k2, start)
        return (roots, float('nan')) if (k1, k2) == (20.0, 3.0) else (roots, bound)

    monkeypatch.setattr(ModalLoop, 'roots', failing_once)
    grid = abscissa_grid(model, law, k1s, k2s, progress=False)
    assert grid.fallbacks == 1 and grid.method == 'secular'
    reference = closed_loop_spectrum(model, law_for(law, 20.0, 3.0)).abscissa
    assert grid.abscissa[1, 1] == pytest.approx(reference, abs=1e-12)


@pytest.mark.parametrize('changes', [{}, GRAVITY])
def test_the_grid_is_the_pointwise_reference(stable, changes):
    preset = stable.replace(**changes, **{'grid.nodes': 31})
    k1s, k2s = np.array([-3.0, 0.5, 18.0, 45.0]), np.array([-1.0, 0.2, 2.0, 9.0])
    grid = abscissa_grid(preset.model, preset.law, k1s, k2s, progress=False)
    assert grid.method == ('secular' if changes else 'split') and grid.fallbacks == 0
    assert grid.abscissa.shape == (4, 4)
    for i, k1 in enumerate(k1s):
        for j, k2 in enumerate(k2s):
            reference = closed_loop_spectrum(preset.model, law_for(preset.law, k1, k2))
            assert grid.abscissa[i, j] == pytest.approx(
                reference.abscissa, abs=1e-9 * max(1.0, abs(reference.abscissa)))


def test_the_grid_on_a_foreign_plant(stable):
    preset = stable.replace(**{'grid.nodes': 31})
    plant = ArmModel(replace(preset.arm, bending_stiffness=1.1 * preset.arm.bending_stiffness),
                     preset.grid)
    grid = abscissa_grid(plant, preset.law, [2.0, 30.0], [0.1, 4.0], progress=False)
    assert grid.method == 'secular'
    for (i, k1), (j, k2) in ((a, b) for a in enumerate([2.0, 30.0])
                             for b in enumerate([0.1, 4.0])):
        reference = closed_loop_spectrum(plant, law_for(preset.law, k1, k2)).abscissa
        assert grid.abscissa[i, j] == pytest.approx(reference, abs=1e-9)


def test_full_size_spot_check_at_101_nodes(stable):
    gravity = stable.replace(**GRAVITY)
    assert gravity.grid.nodes == 101
    for preset in (stable, gravity):
        reference = closed_loop_spectrum(preset.model, preset.law)
        spectrum = loop_spectrum.loop_spectrum(preset.model, preset.law)
        assert spectrum.method == 'secular'
        assert matched_error(spectrum.eigenvalues, reference.eigenvalues) < 1e-9
        assert closed_loop_abscissa(preset.model, preset.law) == pytest.approx(
            reference.abscissa, abs=1e-9)


def test_law_for_is_the_preset_with_those_gains(stable):
    ours = law_for(stable.law, 7.5, 0.25).feedback
    theirs = stable.replace(k1=7.5, k2=0.25).law.feedback
    assert ours.offset == theirs.offset and ours.limit == theirs.limit
    np.testing.assert_array_equal(ours.gain_q, theirs.gain_q)
    np.testing.assert_array_equal(ours.gain_v, theirs.gain_v)


def test_bad_requests_are_one_line_errors(stable):
    coarse = Preset.load('stable', ['grid.nodes=31'])
    with pytest.raises(ParameterError, match='grid.nodes'):
        closed_loop_abscissa(coarse.model, stable.law)
    with pytest.raises(ParameterError, match='method'):
        loop_spectrum.loop_spectrum(stable.model, stable.law, 'fast')
    with pytest.raises(ParameterError, match='k2'):
        abscissa_grid(stable.model, stable.law, [1.0], [float('nan')])
