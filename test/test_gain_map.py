# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""``hyperarm sweep``: the gain map against single certificates, runs and its CLI contract."""

import json
import math

from hyperarm_control import cli
from hyperarm_control.law.closed_loop import run_closed_loop
from hyperarm_control.law.metrics import settling_time
from hyperarm_control.law.presets import Preset
from hyperarm_control.law.sampled_data import sampled_spectrum
from hyperarm_control.law.stability import certify, error_dynamics, live_gain_conditions
from hyperarm_control.study import gain_map as gain_map_module
from hyperarm_control.study import sweep_command
from hyperarm_control.study.gain_map import gain_axis, gain_conditions, gain_map
from hyperarm_sim.errors import ParameterError
import numpy as np
import pytest

GRAVITY = {'arm.gravity_model': 'sine', 'arm.rho_g': 2.0}
JSON_KEYS = {'k1', 'k2', 'spectral_abscissa', 'wall_s', 'paper_conditions_hold',
             'error_dynamics_stable', 'settling_time_s', 'method', 'fallbacks', 'nodes'}
STATED = ('k1_positive', 'k2_positive', 'theorem1_k1', 'theorem1_k2', 'theorem1_alpha',
          'theorem1_beta', 'theorem1_cross')
"""Theorem 1's hypotheses (3.4)-(3.7) as certify names them (not (3.17), not Remark 2)."""


def sweep(capsys, *argv: str) -> tuple[int, str, str]:
    parser = cli._Parser(prog='hyperarm')
    commands = parser.add_subparsers(dest='command', required=True, parser_class=cli._Parser)
    sweep_command.add_parser(commands, cli._add_params)
    try:
        code = sweep_command.run(parser.parse_args(['sweep', *argv]))
    except SystemExit as exit_:
        code = exit_.code
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize('changes', [{}, GRAVITY])
def test_sweep_points_agree_with_single_certificates(stable, changes):
    preset = stable.replace(**changes, **{'grid.nodes': 31})
    # gains on both sides of every boundary, none on one: (3.4) and e at k1 = -0.33 (+2
    # with gravity), (3.5) and e at k2 = -0.5, the signs at 0
    k1s, k2s = np.array([-3.0, -0.1, 1.0, 12.0]), np.array([-1.5, 0.25, 6.0])
    result = gain_map(preset, k1s, k2s, settling=False, progress=False)
    paper = np.array(result.to_dict()['paper_conditions_hold'])
    error = np.array(result.to_dict()['error_dynamics_stable'])
    for i, k1 in enumerate(k1s):
        for j, k2 in enumerate(k2s):
            point = preset.replace(k1=k1, k2=k2)
            certificate = certify(point.model, point.law)
            exact = certificate.spectrum.abscissa
            assert result.grid.abscissa[i, j] == pytest.approx(
                exact, abs=1e-9 * max(1.0, abs(exact)))
            assert error[i, j] == certificate.error.stable
            held = {c.name: c.holds for c in certificate.conditions}
            assert paper[i, j] == all(held[name] for name in STATED), (k1, k2)
    assert paper.any() and not paper.all() and error.any() and not error.all()


def test_the_closed_form_conditions_are_the_stability_modules(stable):
    rng = np.random.default_rng(7)
    for changes in ({}, GRAVITY):
        preset = stable.replace(**changes)
        k1s, k2s = np.sort(rng.uniform(-5, 30, 9)), np.sort(rng.uniform(-2, 6, 7))
        conditions = gain_conditions(preset, k1s, k2s)
        for i, k1 in enumerate(k1s):
            for j, k2 in enumerate(k2s):
                law = preset.replace(k1=k1, k2=k2).law
                live = {c.name: c for c in live_gain_conditions(preset.model, law)}
                theorem1 = min(live[n].margin for n in ('k1_positive', 'k2_positive',
                                                        'theorem1_k1', 'theorem1_k2'))
                exact = min(live['error_damping'].margin, live['error_stiffness'].margin)
                assert conditions.theorem1[i, j] == pytest.approx(theorem1, abs=1e-12)
                assert conditions.error[i, j] == pytest.approx(exact, abs=1e-12)
                assert (conditions.error[i, j] > 0) == error_dynamics(preset.model, law).stable
        assert conditions.remark2_k1 == pytest.approx(preset.arm.elastic
                                                      + preset.model.gravity.eta)


def test_settling_times_are_those_of_single_runs(stable):
    preset = stable.replace(**{'grid.nodes': 31})
    k1s, k2s = np.array([-2.0, 6.0, 25.0]), np.array([0.5, 4.0])
    result = gain_map(preset, k1s, k2s, settling_grid=2, progress=False)
    settling = result.settling
    assert settling.stride == (2, 1)
    # k1 = -2 is unstable: no run; k1 = 6 is off the sub-grid (every 2nd k1): no run
    assert not settling.simulated[0].any() and not settling.simulated[1].any()
    assert np.isnan(settling.times[:2]).all()
    for j, k2 in enumerate(k2s):
        assert settling.simulated[2, j]
        rate = -result.grid.abscissa[2, j]
        duration = max(gain_map_module.SETTLING_MIN_S,
                       gain_map_module.SETTLING_SPANS * math.log(50.0) / rate)
        run = run_closed_loop(preset.replace(k1=25.0, k2=k2), duration, progress=False)
        assert settling.times[2, j] == pytest.approx(settling_time(run.result.t, run.result.e))
        assert 0.0 < settling.times[2, j] < duration


def test_the_sweep_json(capsys, tmp_path):
    # a negative LO needs the --k1=LO:HI:N form, or argparse takes it for an option
    code, out, err = sweep(capsys, 'stable', '--k1=-2:30:4', '--k2', '0:6:3', '--json',
                           '--set', 'grid.nodes=31', '--settling-grid', '2',
                           '--plot', str(tmp_path / 'map.png'))
    data = json.loads(out)
    assert code == 0 and JSON_KEYS <= data.keys()
    assert data['nodes'] == 31 and data['method'] == 'split' and data['fallbacks'] == 0
    assert data['k1'] == pytest.approx(np.linspace(-2.0, 30.0, 4))
    assert data['k2'] == pytest.approx([0.0, 3.0, 6.0])
    assert np.array(data['spectral_abscissa']).shape == (4, 3)  # k1-major
    assert np.array(data['paper_conditions_hold']).shape == (4, 3)
    settling = data['settling_time_s']
    assert len(settling) == 4 and all(len(row) == 3 for row in settling)
    assert settling[0] == [None, None, None]  # k1 = -2: unstable
    assert isinstance(settling[2][0], float)
    assert (tmp_path / 'map.png').read_bytes().startswith(b'\x89PNG')


def test_the_sweep_text_and_no_settling(capsys):
    code, out, _ = sweep(capsys, 'stable', '--k1', '0:30:3', '--k2', '0:6:3', '--set',
                         'grid.nodes=31', '--set', 'arm.gravity_model=sine', '--set',
                         'arm.rho_g=2.0', '--no-settling', '--json')
    data = json.loads(out)
    assert code == 0 and data['method'] == 'secular' and data['settling_time_s'] is None
    code, out, _ = sweep(capsys, 'stable', '--k1', '0:30:3', '--k2', '0:6:3', '--set',
                         'grid.nodes=31', '--no-settling')
    assert code == 0 and 'full loop stable at 9 of 9' in out and 'settling' not in out


@pytest.mark.parametrize('bad', ['0:60', '0:60:64:2', '0:60:1', '5:5:10', '9:1:10', 'a:1:4',
                                 '0:1:x', '0:inf:4', 'nan:1:4', '0:1:2.5'])
def test_a_bad_k1_exits_2_with_one_line(capsys, bad):
    code, out, err = sweep(capsys, 'stable', '--k1', bad, '--k2', '0:10:4')
    assert code == 2 and out == ''
    assert len(err.strip().splitlines()) == 1 and '--k1' in err


def test_gain_axis_rejects_bad_ranges():
    np.testing.assert_array_equal(gain_axis('k1', 0, 1, 3), [0.0, 0.5, 1.0])
    for low, high, count in ((0, 1, 1), (1, 1, 3), (0, math.inf, 3), (0, 1, 2.0)):
        with pytest.raises(ParameterError):
            gain_axis('k1', low, high, count)


def test_the_map_as_simulated_finds_the_hold_edge_and_the_runs_that_chatter_beyond_it():
    """Remark 3's arm held for 1 ms: large k2 is stable in continuous time, not as simulated."""
    preset = Preset.load('describing_function', ['grid.nodes=31'])
    k1s, k2s = np.array([10.0, 18.0]), np.array([1.0, 1.4, 1.8, 2.4, 3.0])  # clear of the edge
    result = gain_map(preset, k1s, k2s, settling=True, settling_grid=5, sampled_grid=5)
    assert np.all(result.stable)  # the continuous loop, everywhere
    edges = result.sampled.edges
    assert [k1 for k1, _ in edges] == [10.0, 18.0]
    for k1, k2 in edges:
        inside = sampled_spectrum(preset.replace(k1=k1, k2=k2 * (1 - 1e-2)))
        outside = sampled_spectrum(preset.replace(k1=k1, k2=k2 * (1 + 1e-2)))
        assert inside.stable and not outside.stable
    unstable = ~(result.sampled.abscissa < 0.0)
    # Beyond the edge the simulated runs chatter at the actuator limit: no settling time.
    assert result.settling.saturated == int(unstable.sum()) > 0
    assert np.all(np.isnan(result.settling.times[unstable]))
    assert np.all(np.isfinite(result.settling.times[~unstable]))


def test_a_loop_resting_at_the_actuator_limit_is_not_counted_as_chattering():
    preset = Preset.load('gravity', ['grid.nodes=21', 'arm.elastic=0', 'tau_limit=0.5',
                                     'safe_moment=0.3'])
    result = gain_map(preset, np.array([10.0, 30.0]), np.array([1.0, 3.0]), settling=True,
                      settling_grid=2)
    run = run_closed_loop(preset, 30.0).result
    assert np.all(np.abs(run.tau[run.t > 20.0]) == 0.5)  # it rests at the limit
    assert result.settling.saturated == 0 and np.all(np.isfinite(result.settling.times))
