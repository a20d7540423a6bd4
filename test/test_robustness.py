# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The uncertain arm: the box, its worst case against full solves, and the gain search."""

import dataclasses
import itertools
import json
import math

from hyperarm_control import cli
from hyperarm_control.law.pd_law import PDLaw
from hyperarm_control.law.presets import Preset
from hyperarm_control.law.stability import closed_loop_spectrum
from hyperarm_control.study import robust_command
from hyperarm_control.study.tuning import GainBounds, tune
from hyperarm_control.study.uncertainty import (build_box, parse_uncertainty, plant_abscissa,
                                                worst_case)
from hyperarm_sim.errors import ParameterError
from hyperarm_sim.physics.model import ArmModel
import numpy as np
import pytest

SMALL = ['--set', 'grid.nodes=21']
TUNE_KEYS = {'k1', 'k2', 'worst_spectral_abscissa', 'worst_point', 'preset_k1', 'preset_k2',
             'preset_worst_spectral_abscissa', 'evaluations', 'wall_s',
             'limited_by_structural_damping', 'search_nodes', 'nodes', 'box', 'samples',
             'seed', 'bounds', 'tie_break', 'worst_e_rate', 'structural_damping_abscissa'}
REPORT_KEYS = {'worst_spectral_abscissa', 'worst_point', 'nominal_spectral_abscissa', 'points',
               'box', 'stable_over_box', 'samples', 'seed', 'no_equilibrium', 'corners',
               'worst_point_parameters', 'refined'}


def small(name: str, *overrides: str) -> Preset:
    return Preset.load(name, ['grid.nodes=21', *overrides])


def box_of(preset: Preset, *specs: str):
    return build_box(preset.arm, [parse_uncertainty(s) for s in specs])


def by_hand(preset: Preset, point: dict, k1: float | None = None,
            k2: float | None = None) -> float:
    """Build the plant and the nominal law from scratch; return the full solve's abscissa."""
    names = {'c': 'elastic', 'EI': 'bending_stiffness', 'b': 'damping', 'rho_g': 'rho_g',
             'I_rho': 'inertia_density'}
    plant = dataclasses.replace(preset.arm, **{names[k]: v for k, v in point.items()})
    gains = dataclasses.replace(preset.gains, k1=preset.gains.k1 if k1 is None else k1,
                                k2=preset.gains.k2 if k2 is None else k2)
    law = PDLaw(preset.arm, preset.output, preset.desired, gains)
    return closed_loop_spectrum(ArmModel(plant, preset.grid), law).abscissa


def parser() -> cli._Parser:
    top = cli._Parser(prog='hyperarm')
    commands = top.add_subparsers(dest='command', required=True, parser_class=cli._Parser)
    robust_command.add_parser(commands, cli._add_params)
    certify = commands.add_parser('certify')
    cli._add_params(certify)
    robust_command.add_uncertainty_arguments(certify)
    return top


def hyperarm(capsys, *argv: str) -> tuple[int, str, str]:
    """Run tune, or certify's uncertainty part, as cli.main does: ParameterError -> exit 2."""
    try:
        args = parser().parse_args(list(argv))
        if args.command == 'tune':
            code = robust_command.run(args)
        else:
            preset = Preset.load(args.params, args.overrides)
            report = robust_command.uncertainty_report(preset, args)
            print(json.dumps(report) if args.json
                  else '\n'.join(robust_command.uncertainty_lines(report)))
            code = 0
    except SystemExit as exit_:
        code = exit_.code
    except ParameterError as err:
        print(f'hyperarm {argv[0]}: error: {err}', file=__import__('sys').stderr)
        code = 2
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize('specs', [('EI=0%',), ('b=0.5:0.5', 'c=3.375:3.375'),
                                   ('arm.inertia_density=0%', 'EI=1.5:1.5')])
def test_a_box_of_no_width_is_the_nominal_loop(specs):
    preset = small('stable')
    found = worst_case(preset, box_of(preset, *specs), samples=5, seed=1)
    exact = closed_loop_spectrum(preset.model, preset.law).abscissa
    assert found.points.shape[0] == 1
    assert found.worst_spectral_abscissa == pytest.approx(exact, abs=1e-9)
    assert found.nominal_spectral_abscissa == pytest.approx(exact, abs=1e-9)


def test_a_box_around_the_nominal_is_no_better_than_it():
    preset = small('describing_function')
    found = worst_case(preset, box_of(preset, 'EI=10%', 'b=0.04:0.08', 'I_rho=5%'),
                       samples=6, seed=3)
    exact = closed_loop_spectrum(preset.model, preset.law).abscissa
    assert found.nominal_spectral_abscissa == pytest.approx(exact, abs=1e-9)
    assert found.worst_spectral_abscissa >= exact - 1e-9
    assert found.corners == 8 and found.points.shape[0] == 8 + 6


def test_worst_case_is_the_worst_full_solve_over_the_corners_and_samples():
    preset = small('stable')
    box = box_of(preset, 'c=2:4', 'EI=20%', 'b=0.3:0.7')
    found = worst_case(preset, box, samples=7, seed=11)
    corners = set(itertools.product((2.0, 4.0), (1.2, 1.8), (0.3, 0.7)))
    assert {tuple(np.round(p, 12)) for p in found.points[:8]} == {
        tuple(np.round(c, 12)) for c in corners}
    rng = np.random.default_rng(11)
    np.testing.assert_array_equal(found.points[8:], rng.uniform(box.low, box.high, (7, 3)))
    hand = [by_hand(preset, box.describe(p)) for p in found.points]
    np.testing.assert_allclose(found.abscissae, hand, rtol=1e-9, atol=1e-9)
    assert found.worst_spectral_abscissa == max(found.abscissae)
    assert found.worst_spectral_abscissa >= max(hand) - 1e-9
    assert found.worst_spectral_abscissa == pytest.approx(by_hand(preset, found.worst_point),
                                                          abs=1e-9)


def test_worst_case_with_gravity_uncertain_matches_a_plant_built_by_hand():
    preset = small('gravity')
    found = worst_case(preset, box_of(preset, 'rho_g=1:3', 'EI=10%'), samples=3, seed=0,
                       refine=True)
    assert found.no_equilibrium == 0
    assert found.worst_spectral_abscissa == pytest.approx(by_hand(preset, found.worst_point),
                                                          abs=1e-9)
    assert found.refined.spectral_abscissa >= found.worst_spectral_abscissa
    assert found.refined.spectral_abscissa == pytest.approx(
        by_hand(preset, found.refined.point), abs=1e-9)


def test_points_without_a_rest_point_are_counted(monkeypatch):
    preset = small('stable')
    box = box_of(preset, 'b=0.2:0.8')
    original = ArmModel.equilibrium

    def picky(model, feedback, guess=None):
        if model.arm.damping > 0.5:
            raise RuntimeError('no equilibrium found: test')
        return original(model, feedback, guess)

    monkeypatch.setattr(ArmModel, 'equilibrium', picky)
    found = worst_case(preset, box, samples=10, seed=2)
    assert found.no_equilibrium == sum(p[0] > 0.5 for p in found.points) > 0
    assert not found.stable_over_box


@pytest.mark.parametrize('seed', [0, 5])
def test_c_b_and_i_rho_keep_the_split_exact(seed):
    # kappa stays a left eigenvector of the plant's stiffness when only c, b, I_rho differ
    # from the law's arm: the e-poles are the quadratic's roots, the rest sits on
    # Re s = -b / (2 I_rho) or is real, whatever the gains.
    preset = small('stable')
    rng = np.random.default_rng(seed)
    c, b, inertia, k1, k2 = rng.uniform([0, 0.1, 0.5, 5, 0.5], [6, 1, 2, 50, 10])
    plant = dataclasses.replace(preset.arm, elastic=c, damping=b, inertia_density=inertia)
    law = PDLaw(preset.arm, preset.output, preset.desired,
                dataclasses.replace(preset.gains, k1=k1, k2=k2))
    eigenvalues = closed_loop_spectrum(ArmModel(plant, preset.grid), law).eigenvalues
    lam_ei = preset.output.lam * plant.bending_stiffness
    poles = np.roots([inertia, b + k2, k1 - c + lam_ei])
    for pole in poles:
        assert np.min(np.abs(eigenvalues - pole)) < 1e-8 * max(1.0, abs(pole))
    rest = [z for z in eigenvalues if np.min(np.abs(poles - z)) > 1e-8 * max(1.0, abs(z))]
    oscillating = [z for z in rest if abs(z.imag) > 1e-9]
    assert len(oscillating) > len(rest) // 2
    np.testing.assert_allclose([z.real for z in oscillating], -b / (2 * inertia), atol=1e-9)


def test_tuned_gains_beat_the_papers_on_the_worst_case():
    preset = small('describing_function')
    box = box_of(preset, 'c=20%', 'EI=10%', 'b=0.04:0.08')
    result = tune(preset, box, samples=4, seed=0)
    assert (result.preset.k1, result.preset.k2) == (18.0, 2.0)
    assert result.bounds.contains(result.k1, result.k2)
    # Independent: every point by hand, at the tuned gains and at the paper's.
    points = [box.describe(p) for p in result.tuned.points]
    tuned = max(by_hand(preset, p, result.k1, result.k2) for p in points)
    paper = max(by_hand(preset, p) for p in points)
    assert tuned == pytest.approx(result.tuned.worst_spectral_abscissa, abs=1e-9)
    assert paper == pytest.approx(result.preset.worst_spectral_abscissa, abs=1e-9)
    assert tuned < paper - 1.0
    data = result.to_dict()
    assert data['improvement'] == pytest.approx(paper - tuned, abs=1e-9)


def test_on_stable_with_b_uncertain_the_structural_damping_sets_the_rate():
    preset = small('stable')
    b_min, b_max = 0.2, 0.8
    result = tune(preset, box_of(preset, f'b={b_min}:{b_max}'), samples=3, seed=0)
    bound = -b_min / (2.0 * preset.arm.inertia_density)
    assert result.limited_by_structural_damping and result.limit == 'structural_damping'
    assert result.tuned.worst_spectral_abscissa >= bound - 1e-9
    assert result.preset.worst_spectral_abscissa >= bound - 1e-9
    assert result.tie_break is not None
    # The tie-break's own figure, the worst-case e decay rate, from the quadratic's roots.
    lam_ei = preset.output.lam * preset.arm.bending_stiffness
    rates = [-max(np.roots([1.0, b + k2, k1 - preset.arm.elastic + lam_ei]).real)
             for b in result.tuned.points[:, 0]
             for k1, k2 in [(result.k1, result.k2)]]
    assert result.worst_e_rate == pytest.approx(min(rates), rel=1e-9)
    assert result.worst_e_rate > result.preset_worst_e_rate
    # e's worst rate is (b_min + k2) / 2 once e is underdamped at every b: best at the largest
    # k2, and the smallest gains that reach it put b_max at critical damping.
    assert result.k2 == result.bounds.k2[1]
    critical = (b_max + result.k2) ** 2 / 4.0 + preset.arm.elastic - lam_ei
    assert result.k1 == pytest.approx(critical, rel=1e-2)
    assert result.worst_e_rate == pytest.approx((b_min + result.k2) / 2.0, rel=1e-6)


def test_a_fixed_gain_is_kept():
    preset = small('describing_function')
    bounds = GainBounds((18.0, 18.0), (0.1, 10.0))
    result = tune(preset, box_of(preset, 'b=0.04:0.08'), samples=0, bounds=bounds)
    assert result.k1 == 18.0 and 0.1 <= result.k2 <= 10.0
    assert result.at_bound()['k1'] is None


@pytest.mark.parametrize('argv', [
    ['--uncertainty', 'q=10%'],                     # unknown name
    ['--uncertainty', 'EI=2:1'],                    # LO > HI
    ['--uncertainty', 'b=nan:1'],                   # not finite
    ['--uncertainty', 'c=inf%'],
    ['--uncertainty', 'EI=-5%'],                    # negative percentage
    ['--uncertainty', 'EI=10%', 'arm.bending_stiffness=1:2'],   # twice
    ['--uncertainty', 'b=10%', '--uncertainty', 'b=0:1'],
    ['--uncertainty', 'EI=-1:2'],                   # EI <= 0
    ['--uncertainty', 'I_rho=0:1'],                 # I_rho <= 0
    ['--uncertainty', 'rho_g=-1:1'],                # rho_g < 0
    ['--uncertainty', 'arm.length=5%'],             # not an uncertain constant
    ['--uncertainty', 'b=0.3'],                     # neither form
    ['--uncertainty', 'b=0.3:x'],
    ['--uncertainty', 'EI=150%'],                   # EI <= 0 through the nominal
    ['--uncertainty', 'I_rho=100%'],
    ['--uncertainty', 'rho_g=0:1'],                 # gravity model 'none'
    ['--uncertainty', 'b=10%', '--samples', '-1'],
    ['--uncertainty', 'b=10%', '--seed', 'x'],
])
@pytest.mark.parametrize('command', ['certify', 'tune'])
def test_bad_uncertainty_is_one_line_and_exit_2(capsys, command, argv):
    code, out, err = hyperarm(capsys, command, 'stable', *SMALL, *argv)
    assert code == 2 and out == ''
    assert err.count('\n') == 1 and 'error' in err, err


@pytest.mark.parametrize('argv', [['--k1', '0:10'], ['--k1', '5:1'], ['--k2', '1'],
                                  ['--k2', '1:inf'], ['--search-nodes', '3']])
def test_bad_tune_bounds_are_one_line_and_exit_2(capsys, argv):
    code, out, err = hyperarm(capsys, 'tune', 'stable', *SMALL, '--uncertainty', 'b=10%', *argv)
    assert code == 2 and out == '' and err.count('\n') == 1, err


def test_tune_needs_an_uncertainty(capsys):
    code, _, err = hyperarm(capsys, 'tune', 'stable', *SMALL)
    assert code == 2 and '--uncertainty' in err and err.count('\n') == 1


def test_certify_uncertainty_json(capsys):
    code, out, _ = hyperarm(capsys, 'certify', 'describing_function', *SMALL, '--json',
                            '--uncertainty', 'EI=10%', 'arm.damping=0.04:0.08',
                            '--samples', '3', '--seed', '4')
    data = json.loads(out)
    assert code == 0 and REPORT_KEYS <= data.keys()
    assert data['box'] == {'EI': [pytest.approx(1.08), pytest.approx(1.32)], 'b': [0.04, 0.08]}
    assert set(data['worst_point']) == {'EI', 'b'}
    assert set(data['worst_point_parameters']) == {'arm.bending_stiffness', 'arm.damping'}
    assert (data['points'], data['samples'], data['seed']) == (4 + 3, 3, 4)
    assert data['stable_over_box'] == (data['worst_spectral_abscissa'] < 0)
    preset = small('describing_function')
    assert data['worst_spectral_abscissa'] == pytest.approx(by_hand(preset, data['worst_point']),
                                                            abs=1e-9)


def test_certify_without_uncertainty_reports_nothing():
    args = parser().parse_args(['certify', 'stable'])
    assert robust_command.uncertainty_report(small('stable'), args) is None


def test_certify_uncertainty_text(capsys):
    code, out, _ = hyperarm(capsys, 'certify', 'stable', *SMALL, '--uncertainty', 'b=0.2:0.8',
                            '--samples', '2', '--refine')
    assert code == 0 and 'worst spectral abscissa' in out and 'b=0.2' in out
    assert 'refined' in out and 'no proof' in out


def test_tune_json_and_text(capsys):
    argv = ['tune', 'stable', *SMALL, '--uncertainty', 'b=0.2:0.8', '--samples', '2',
            '--k1', '1:100', '--k2', '0.5:10']
    code, out, _ = hyperarm(capsys, *argv, '--json')
    data = json.loads(out)
    assert code == 0 and TUNE_KEYS <= data.keys()
    assert data['bounds'] == {'k1': [1.0, 100.0], 'k2': [0.5, 10.0]}
    assert data['limited_by_structural_damping'] is True
    assert data['search_nodes'] == data['nodes'] == 21
    code, out, _ = hyperarm(capsys, *argv)
    assert code == 0 and 'limited by the structural damping' in out
    assert f'{data["k1"]:.5g}' in out


def test_one_function_evaluates_every_loop(monkeypatch):
    # plant_abscissa picks the solver for the whole study: nothing may bypass it.
    from hyperarm_control.study import uncertainty
    calls = []

    def counted(model, law):
        calls.append(1)
        return plant_abscissa(model, law)

    monkeypatch.setattr(uncertainty, 'plant_abscissa', counted)
    preset = small('stable')
    result = tune(preset, box_of(preset, 'b=0.2:0.8'), samples=1, seed=0)
    assert len(calls) == result.evaluations > 0


REMARK3_BOX = ['EI=10%', 'b=0.04:0.08', '--samples', '0']
"""Remark 3's arm at 1 kHz: the four corners of the box the docs discuss."""


def test_the_box_says_which_sampled_loop_it_means():
    """At the four corners: 2 grow on the arm (converged), 3 in the 101-node simulator."""
    args = parser().parse_args(['certify', 'describing_function', '--uncertainty',
                                *REMARK3_BOX])
    preset = Preset.load('describing_function')
    report = robust_command.uncertainty_report(preset, args)
    arm, simulator = report['sampled_arm'], report['sampled']
    assert arm['loop'] == 'arm' and simulator['loop'] == 'simulator'
    assert (arm['unstable_points'], arm['stable_points'], arm['unconverged_points']) == (2, 2, 0)
    assert arm['verdict'] == 'unstable' and arm['worst_point'] == {
        'EI': pytest.approx(1.32), 'b': 0.04}
    assert simulator['unstable_points'] == 3 and simulator['nodes'] == 101
    # The arm's figure is the converged one of the point, computed on its own.
    from hyperarm_control.law.sampled_arm import preset_arm_spectrum
    corner = preset_arm_spectrum(preset.replace(plant__bending_stiffness=1.32,
                                                plant__damping=0.04))
    assert arm['worst_abscissa'] == pytest.approx(corner.abscissa, rel=1e-9)
    lines = '\n'.join(robust_command.uncertainty_lines(report))
    assert 'sampled arm (modal model' in lines and 'UNSTABLE at 2 of 4' in lines
    assert 'as simulated (the simulator: 101 nodes' in lines and 'UNSTABLE at 3 of 4' in lines


def test_a_point_that_does_not_converge_leaves_the_box_without_verdict(monkeypatch):
    from hyperarm_control.law import sampled_arm
    from hyperarm_control.study.uncertainty import arm_worst_case
    real = sampled_arm.SampledArm.spectrum

    def flipping(self, law):
        found = real(self, law)
        if self.plant_model.arm.bending_stiffness > 1.3:  # a sign change under refinement
            levels = found.levels[:-2] + tuple(
                sampled_arm.Level(level.modes, complex(math.exp(sign * 1e-3)), level.period)
                for level, sign in zip(found.levels[-2:], (1.0, -1.0)))
            found = sampled_arm.ArmSampledSpectrum(levels, found.period)
        return found

    monkeypatch.setattr(sampled_arm.SampledArm, 'spectrum', flipping)
    preset = small('describing_function')
    worst = worst_case(preset, box_of(preset, 'EI=10%', 'b=0.04:0.08'), samples=0)
    found = arm_worst_case(preset, worst)
    assert found['verdict'] == 'unconverged' and found['unconverged_points'] == 2
    assert found['stable_points'] == 2 and found['unstable_points'] == 0
    report = worst.to_dict() | {'sampled_arm': found,
                                'sampled': {'worst_abscissa': None, 'nodes': 21, 'dt': 1.0}}
    assert 'NO VERDICT: 2 of 4 points' in '\n'.join(robust_command.uncertainty_lines(report))


def test_tune_on_the_arms_sampled_loop_takes_the_arms_worst():
    preset = Preset.load('describing_function')
    box = box_of(preset, 'EI=10%', 'b=0.04:0.08')
    result = tune(preset, box, samples=0, bounds=GainBounds((18.0, 18.0), (2.0, 2.0)),
                  loop='arm')
    from hyperarm_control.law.sampled_arm import preset_arm_spectrum
    corner = preset_arm_spectrum(preset.replace(plant__bending_stiffness=1.32,
                                                plant__damping=0.04))
    assert result.tuned.worst_spectral_abscissa == pytest.approx(corner.abscissa, rel=1e-9)
    assert result.tuned.worst_point == {'EI': pytest.approx(1.32), 'b': 0.04}


def test_as_simulated_is_the_simulator_and_cannot_be_mixed_with_the_arm(capsys):
    old = parser().parse_args(['tune', 'stable', '--uncertainty', 'b=0.2:0.8',
                               '--as-simulated'])
    new = parser().parse_args(['tune', 'stable', '--uncertainty', 'b=0.2:0.8',
                               '--sampled', 'simulator'])
    assert old.sampled == new.sampled == 'simulator'
    code, _, err = hyperarm(capsys, 'tune', 'stable', '--uncertainty', 'b=0.2:0.8',
                            '--as-simulated', '--sampled', 'arm')
    assert code == 2 and err.count('\n') == 1 and '--sampled' in err
