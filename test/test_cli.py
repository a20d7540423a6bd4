# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The ``hyperarm`` command: its JSON, its files, and one clear line for every bad input."""

import json
from pathlib import Path
import shutil
import subprocess
import sys

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from hyperarm_control import cli_doc
from hyperarm_control.cli import build_parser, main
from hyperarm_control.law.closed_loop import run_closed_loop
from hyperarm_control.law.presets import Preset
from hyperarm_control.records.analyze import offline_overlay_figure, recorded_run_figures
from hyperarm_control.records.bag_writer import BagWriter
from hyperarm_control.records.run_analysis import analyse, RunRecord
from hyperarm_sim.errors import ParameterError
from hyperarm_sim.physics.kinematics import backbone
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from test_bag import QOS, run_values, state, T0, write_run

CERTIFY_KEYS = {'spectral_abscissa', 'unstable_modes', 'error_dynamics', 'conditions',
                'desired_equilibrium_residual', 'stable'}
CLI_DOC = Path(__file__).resolve().parents[1] / 'docs' / 'CLI.md'
SIMULATE_KEYS = {'duration', 'nodes', 'dt', 'steps', 'final_e', 'max_abs_q', 'diverged',
                 'wall_s', 'real_time_factor'}


def run_cli(capsys, *argv: str) -> tuple[int, str, str]:
    try:
        code = main(list(argv))
    except SystemExit as exit_:  # argparse's own exits
        code = exit_.code
    out, err = capsys.readouterr()
    return code, out, err


def test_certify_json(capsys):
    code, out, _ = run_cli(capsys, 'certify', 'paper_section4', '--json')
    data = json.loads(out)
    assert code == 0 and CERTIFY_KEYS <= data.keys()
    assert data['stable'] is False and data['unstable_modes'] > 0
    assert set(data['error_dynamics']) >= {'rate', 'stable'}
    for condition in data['conditions']:
        assert set(condition) == {'name', 'equation', 'holds', 'margin'}
        assert condition['holds'] == (condition['margin'] > 0)


def test_certify_set_overrides_reach_the_model(capsys):
    _, out, _ = run_cli(capsys, 'certify', 'stable', '--json', '--set', 'k1=30')
    margins = {c['name']: c['margin'] for c in json.loads(out)['conditions']}
    assert margins['remark2_k1'] == pytest.approx(30.0 - 3.375)


def test_a_plant_override_moves_the_simulated_arm_and_not_the_law(capsys):
    plant = ('--set', 'plant.elastic=4.5', '--set', 'plant.bending_stiffness=1.35')
    _, out, _ = run_cli(capsys, 'certify', 'gravity', '--json', *plant)
    data = json.loads(out)
    _, out, _ = run_cli(capsys, 'certify', 'gravity', '--json')
    nominal = json.loads(out)
    # The certificate is the law's, on the arm it assumes; the plant's loop is beside it.
    assert data['spectral_abscissa'] == nominal['spectral_abscissa']
    assert nominal['plant_overrides'] == {} and nominal['plant_spectral_abscissa'] is None
    assert data['plant_overrides'] == {'arm.bending_stiffness': 1.35, 'arm.elastic': 4.5}
    assert data['plant_spectral_abscissa'] != data['spectral_abscissa']
    # The simulation runs the plant: it settles where the plant's rest point says, not the law's.
    _, out, _ = run_cli(capsys, 'simulate', 'gravity', '--duration', '25', '--json',
                        '--set', 'grid.nodes=51', *plant)
    run = json.loads(out)
    _, out, _ = run_cli(capsys, 'simulate', 'gravity', '--duration', '25', '--json',
                        '--set', 'grid.nodes=51')
    assert run['final_e'] == pytest.approx(run['predicted_final_e'], abs=2e-3)
    assert abs(run['final_e'] - json.loads(out)['final_e']) > 1e-2


def test_certify_with_an_uncertain_arm_adds_the_worst_case(capsys):
    code, out, _ = run_cli(capsys, 'certify', 'stable', '--json', '--set', 'grid.nodes=31',
                           '--uncertainty', 'EI=10%', '--samples', '2')
    data = json.loads(out)
    assert code == 0 and CERTIFY_KEYS <= data.keys()
    worst = data['uncertainty']
    assert worst['worst_spectral_abscissa'] >= data['spectral_abscissa']
    assert set(worst['worst_point']) == {'EI'}


def test_tune_checks_its_gains_as_simulated_where_the_paper_gains_fail(capsys):
    """Remark 3's arm, 1 ms hold: the paper's k2 = 2 is past (b + k2) T / I_rho = 2."""
    code, out, _ = run_cli(capsys, 'tune', 'describing_function', '--json', '--uncertainty',
                           'EI=10%', 'b=0.04:0.08', '--samples', '0')
    data = json.loads(out)
    assert code == 0 and data['worst_spectral_abscissa'] < data['preset_worst_spectral_abscissa']
    assert data['preset_worst_spectral_abscissa'] < 0.0  # continuous: stable everywhere
    assert data['preset_sampled']['unstable_points'] == 3  # as simulated: 3 of the 4 corners
    assert data['sampled']['unstable_points'] == 0 and data['sampled']['points'] == 4
    assert data['sampled']['worst_abscissa'] < 0.0
    # The first moment it reports is the one the simulated run applies at t = 0.
    preset = Preset.load('describing_function')
    applied = run_closed_loop(preset, 0.01).result.tau[0]
    assert data['preset_first_moment'] == pytest.approx(applied, rel=1e-12)
    assert data['tau_limit'] == preset.gains.tau_limit


def test_tune_as_simulated_optimises_the_loop_as_it_runs(capsys):
    args = ('tune', 'describing_function', '--json', '--set', 'grid.nodes=31',
            '--uncertainty', 'EI=10%', 'b=0.04:0.08', '--samples', '0')
    _, out, _ = run_cli(capsys, *args)
    continuous = json.loads(out)
    code, out, _ = run_cli(capsys, *args, '--as-simulated')
    simulated = json.loads(out)
    assert code == 0
    # Its objective is the sampled loop's worst abscissa, which the final check recomputes.
    assert simulated['worst_spectral_abscissa'] == pytest.approx(
        simulated['sampled']['worst_abscissa'], rel=1e-9)
    assert simulated['sampled']['worst_abscissa'] <= continuous['sampled']['worst_abscissa']
    assert simulated['sampled']['unstable_points'] == 0


def test_certify_says_when_the_rest_point_lies_beyond_the_actuator_limit(capsys):
    _, out, _ = run_cli(capsys, 'certify', 'gravity', '--json', '--set', 'tau_limit=0.5')
    data = json.loads(out)
    assert data['rest_beyond_limit'] and abs(data['equilibrium_tau']) > 0.5
    _, out, _ = run_cli(capsys, 'certify', 'gravity', '--json')
    assert json.loads(out)['rest_beyond_limit'] is False


def test_nyquist_writes_its_three_figures(capsys, tmp_path):
    code, out, _ = run_cli(capsys, 'nyquist', 'describing_function', '--json', '--plot',
                           str(tmp_path / 'nyq.png'), '--plot-df', str(tmp_path / 'df.png'))
    data = json.loads(out)
    assert code == 0 and sorted(Path(f).name for f in data['figures']) == [
        'df.png', 'nyq.png', 'nyq_k2.png']
    for name in data['figures']:
        assert Path(name).read_bytes().startswith(b'\x89PNG')


def test_simulate_json_and_figures(capsys, tmp_path):
    code, out, _ = run_cli(capsys, 'simulate', 'stable', '--duration', '8', '--json',
                           '--set', 'grid.nodes=51', '--out', str(tmp_path))
    data = json.loads(out)
    assert code == 0 and SIMULATE_KEYS <= data.keys()
    assert data['nodes'] == 51 and data['steps'] == 8000 and not data['diverged']
    assert data['final_e'] == pytest.approx(data['predicted_final_e'], abs=2e-3)
    for name in ('state_surface.png', 'error.png', 'moment.png', 'lyapunov.png',
                 'shape_error.png', 'backbone.png'):
        assert (tmp_path / name).read_bytes().startswith(b'\x89PNG')
    series = np.load(tmp_path / 'series.npz')
    assert series['q'].shape == (series['t'].size, 51)
    np.testing.assert_allclose(series['e'][-1], data['final_e'])


def labelled(ax, text: str) -> list:
    """Return the artists of ``ax`` whose label contains ``text``."""
    return [a for a in ax.get_children() if text in str(a.get_label())]


def test_the_demo_s_overlay_is_simulate_s_e_beside_the_dds_e(capsys, tmp_path):
    small = ('--set', 'grid.nodes=21')
    code, _, _ = run_cli(capsys, 'simulate', 'gravity', '--duration', '1', '--out',
                         str(tmp_path), *small)
    simulated = np.load(tmp_path / 'series.npz')
    # Every 10th state, as /hyperarm/tracking carries it, and off by a known amount.
    t, e = simulated['t'][::10], simulated['e'][::10] + 1e-4
    fig = offline_overlay_figure(Preset.load('gravity', ['grid.nodes=21']), (t, e), True,
                                 '/hyperarm/tracking')
    whole, apart = fig.axes
    offline, = labelled(whole, 'offline: hyperarm simulate')
    assert code == 0 and np.array_equal(offline.get_xdata(), simulated['t'])
    assert np.array_equal(offline.get_ydata(), simulated['e'])
    dds, = labelled(whole, 'DDS, lockstep: /hyperarm/tracking')
    assert np.array_equal(dds.get_ydata(), e)
    difference, = labelled(apart, 'e_DDS − e_offline')
    np.testing.assert_allclose(difference.get_ydata(), 1e-4, rtol=1e-9)


@pytest.fixture(scope='module')
def recorded_gravity():
    """One second of the gravity preset on 21 nodes, offline, as a recorded run's arrays."""
    preset = Preset.load('gravity', ['grid.nodes=21'])
    r = run_closed_loop(preset, 1.0, progress=False).result
    return preset, r, np.round(r.t * 1e9).astype(np.int64)


def test_a_recorded_run_s_figures_count_every_answer_and_draw_where_it_rests(recorded_gravity):
    preset, r, stamps = recorded_gravity
    answered = np.arange(stamps.size) % 7 != 3
    latency_ns = 200_000 + (np.arange(stamps.size) % 13) * 37_000
    record = RunRecord(dict(preset.values), stamps, stamps.copy(), stamps.copy(), r.q, r.q_t,
                       command_stamp_ns=stamps[answered],
                       command_publish_ns=(stamps + latency_ns)[answered])
    metrics = analyse(record)
    drawn = recorded_run_figures(metrics, 'run')
    assert set(drawn) == {'shape_error.png', 'answer_latency.png', 'backbone.png'}
    histogram = drawn['answer_latency.png'].axes[0]
    counts = np.array([bar.get_height() for bar in histogram.patches])
    assert counts.sum() == metrics['answered_states'] == answered.sum()
    np.testing.assert_allclose(np.sort(metrics['_series']['latency_ms']),
                               np.sort(latency_ns[answered] * 1e-6), rtol=1e-12)
    p50, = labelled(histogram, 'p50')
    assert p50.get_xdata()[0] == pytest.approx(metrics['answer_latency_p50_ms'])
    rested, = labelled(drawn['backbone.png'].axes[0], 'q*, where the loop rests')
    from hyperarm_control.law.stability import certify
    x, z = backbone(preset.model, certify(preset.model, preset.law).spectrum.equilibrium)
    assert np.array_equal(rested.get_xdata(), x) and np.array_equal(rested.get_ydata(), z)
    shapes = drawn['shape_error.png'].axes[0]
    assert labelled(shapes, 'to where the loop rests')


def test_after_a_live_change_of_q_d_the_shape_error_is_to_the_q_d_then_in_force(
        recorded_gravity):
    preset, r, stamps = recorded_gravity
    change = (int(stamps[500]), '/hyperarm_controller', 'desired.amplitude', 1.0)
    record = RunRecord(dict(preset.values), stamps, stamps.copy(), stamps.copy(), r.q, r.q_t,
                       changes=[change])
    drawn = recorded_run_figures(analyse(record), 'run')
    assert 'answer_latency.png' not in drawn  # no command, no latency
    shapes = drawn['shape_error.png'].axes[0]
    to_desired, = labelled(shapes, 'to the desired shape')
    after = Preset.load('gravity', ['grid.nodes=21', 'desired.amplitude=1.0']).law.q_desired
    in_force = np.where((r.t >= r.t[500])[:, None], after, preset.law.q_desired)
    expected = np.sqrt(np.trapezoid((r.q - in_force) ** 2, preset.grid.s, axis=1))
    np.testing.assert_allclose(to_desired.get_ydata(), expected, rtol=1e-12)
    # The law changed: where the arm rests is no longer known.
    assert not labelled(shapes, 'q*') and not labelled(drawn['backbone.png'].axes[0], 'q*')


def test_analyze_plots_add_the_shape_errors_the_latency_and_q_star(capsys, tmp_path):
    write_run(tmp_path / 'run', 200)
    plots = tmp_path / 'plots'
    code, out, err = run_cli(capsys, 'analyze', str(tmp_path / 'run'), '--plots', str(plots))
    assert code == 0 and err == ''
    names = [Path(line.split()[-1]).name for line in out.splitlines()
             if line.startswith('wrote ')]
    assert sorted(names) == sorted({'state_surface.png', 'error.png', 'moment.png',
                                    'lyapunov.png', 'backbone.png', 'shape_error.png',
                                    'answer_latency.png'})
    for name in names:
        assert (plots / name).read_bytes().startswith(b'\x89PNG')
    states_only = BagWriter(tmp_path / 'states_only')
    states_only.add_topic('/hyperarm/state', 'sensor_msgs/msg/JointState', QOS)
    states_only.add_parameters('/hyperarm_sim', run_values())
    for k in range(50):
        states_only.write('/hyperarm/state', state(k), k * 1_000_000, k * 1_000_000, k + 1)
    states_only.close()
    code, _, err = run_cli(capsys, 'analyze', str(tmp_path / 'states_only'), '--plots',
                           str(tmp_path / 'quiet'))
    assert code == 0 and len(err.strip().splitlines()) == 1
    assert 'no command' in err and 'no answer_latency.png' in err
    assert not (tmp_path / 'quiet' / 'answer_latency.png').exists()


def test_analyze_says_a_run_grew_diverged_and_chattered_at_the_limit(capsys, tmp_path):
    """A lost run gets no settling time, and a warning for each thing that went wrong."""
    limit = run_values()['tau_limit']
    bag = BagWriter(tmp_path / 'lost')
    bag.add_topic('/hyperarm/state', 'sensor_msgs/msg/JointState', QOS)
    bag.add_topic('/hyperarm/tendon_moment', 'geometry_msgs/msg/WrenchStamped', QOS)
    bag.add_topic('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', QOS)
    bag.add_parameters('/hyperarm_sim', run_values())
    for k in range(1000):
        msg = JointState(name=[f's_{i:03d}' for i in range(11)])
        msg.header.stamp.sec, msg.header.stamp.nanosec = k // 1000, (k % 1000) * 1_000_000
        msg.position = [0.1 * np.exp(0.006 * k) * (1 + i) for i in range(11)]  # grows
        msg.velocity = [0.0] * 11
        moment = WrenchStamped()
        moment.header.stamp = msg.header.stamp
        # at the limit, switching sign every period, from the 200th on
        moment.wrench.torque.z = (limit if k % 2 else -limit) if k >= 200 else 0.5
        now = T0 + k * 1_000_000
        bag.write('/hyperarm/state', serialize_message(msg), now, now, k + 1)
        bag.write('/hyperarm/tendon_moment', serialize_message(moment), now + 1, now + 1, k + 1)
    status = DiagnosticStatus(name='hyperarm_sim: loop', values=[
        KeyValue(key='mode', value='free_run'), KeyValue(key='diverged', value='true')])
    bag.write('/diagnostics', serialize_message(DiagnosticArray(status=[status])),
              T0 + 10**9, T0 + 10**9)
    bag.close()
    code, out, _ = run_cli(capsys, 'analyze', str(tmp_path / 'lost'))
    assert code == 0
    assert 'settling time (2 %) n/a: not settled, e grows' in out
    assert 'WARNING: the simulator reported that the arm diverged' in out
    assert 'WARNING: no command in the bag answers a state' in out
    assert 'at the actuator limit in 80.0% of its periods, and swung from near one limit to ' \
        'the other in 80.0%: the loop chatters' in out
    code, out, _ = run_cli(capsys, 'analyze', str(tmp_path / 'lost'), '--json')
    data = json.loads(out)
    assert data['simulator_diverged'] is True and data['unsettled'].startswith('e grows')
    assert data['at_limit_fraction'] == 0.8
    assert data['limit_switch_fraction'] == pytest.approx(799 / 999, rel=1e-12)


def test_simulate_says_when_the_moment_chatters_at_the_limit(capsys):
    """Remark 3's arm with EI +10 % and b = 0.08: unstable as simulated, held by the limit."""
    plant = ('--set', 'plant.bending_stiffness=1.32', '--set', 'plant.damping=0.08')
    code, out, _ = run_cli(capsys, 'simulate', 'describing_function', *plant, '--duration', '2')
    assert code == 0 and 'bounded' in out and 'the loop chatters' in out
    code, out, _ = run_cli(capsys, 'simulate', 'describing_function', '--duration', '2',
                           '--json')
    data = json.loads(out)
    assert data['at_limit_fraction'] < 0.05 and data['limit_switch_fraction'] == 0.0


def test_simulate_reports_divergence(capsys):
    code, out, _ = run_cli(capsys, 'simulate', 'paper_section4', '--duration', '30', '--json')
    data = json.loads(out)
    assert code == 0 and data['diverged'] and data['duration'] < 30


BAD_INPUTS = [
    (['certify', 'stable', '--set', 'arm.length=-1'], 'arm.length'),
    (['certify', 'stable', '--set', 'arm.length=0'], 'arm.length'),
    (['certify', 'stable', '--set', 'arm.bending_stiffness=0'], 'arm.bending_stiffness'),
    (['certify', 'stable', '--set', 'arm.inertia_density=-2'], 'arm.inertia_density'),
    (['certify', 'stable', '--set', 'grid.nodes=3'], 'grid.nodes'),
    (['certify', 'stable', '--set', 'grid.nodes=20.5'], 'grid.nodes'),
    (['certify', 'stable', '--set', 'dt=0.01'], 'CFL'),
    (['certify', 'stable', '--set', 'grid.nodes=1001'], 'CFL'),
    (['certify', 'stable', '--set', 'arm.gravity_model=lunar'], 'arm.gravity_model'),
    (['certify', 'stable', '--set', 'arm.damping=nan'], 'arm.damping'),
    (['certify', 'stable', '--set', 'arm.elastic=inf'], 'arm.elastic'),
    (['certify', 'stable', '--set', 'k1=abc'], 'k1'),
    (['certify', 'stable', '--set', 'tau_limit=-1'], 'tau_limit'),
    (['certify', 'stable', '--set', 'no_such=1'], 'no_such'),
    (['certify', 'stable', '--set', 'k1'], '--set'),
    (['certify', 'stable', '--set', 'plant.inertia_density=-1'], 'plant.inertia_density'),
    (['certify', 'stable', '--set', 'plant.gravity_model=lunar'], 'plant.gravity_model'),
    (['certify', 'stable', '--set', 'plant.bending_stiffness=150'], 'CFL'),
    (['certify', 'no/such/preset.yaml'], 'no/such/preset.yaml'),
    (['certify', 'no_such_preset'], 'no_such_preset'),
    (['simulate', 'stable', '--duration', '-3'], '--duration'),
    (['simulate', 'stable', '--duration', 'nan'], '--duration'),
    (['simulate', 'stable'], '--duration'),
    (['certify', 'stable', '--set', 'plant.rho_g=3'], 'plant.rho_g'),
    (['certify', 'stable', '--uncertainty', 'b=-1e300:1e300'], '--uncertainty'),
    (['certify', 'stable', '--uncertainty', 'length=10%'], 'length'),
    (['sweep', 'gravity', '--k1', '0:1e200:3', '--k2', '0:1:3'], '--k1'),
    (['sweep', 'stable', '--k1', '0:60:100000000000', '--k2', '0:10:2'], '--k1'),
    (['sweep', 'stable', '--k1', '0:1:2', '--k2', '0:1:2', '--plot', 'x.txt'], '--plot'),
    (['tune', 'stable', '--uncertainty', 'b=0.2:0.8', '--k1', '1e-300:1e300'], '--k1'),
    (['tune', 'stable', '--uncertainty', 'b=0.2:0.8', '--samples', '100000000000'],
     '--samples'),
    (['nyquist', 'describing_function', '--plot', 'a.png', '--plot-k2', 'b.svgx'],
     '--plot-k2'),
    (['nyquist', 'describing_function', '--k2', '1e300'], '--k2'),
    (['nyquist', 'describing_function', '--amplitude', '1e-320'], '--amplitude'),
    (['tune', 'stable', '--as-simulated', '--search-nodes', '21', '--uncertainty', 'EI=100:200',
      '--samples', '0'], '--as-simulated'),
    (['certify', 'stable', '--set', 'k1=-1'], 'k1: must be in [0, 1e+06] (got -1.0)'),
    (['sweep', 'stable', '--k1', '0:1:2', '--k2', '0:1:2', '--set', 'k2=-0.5'], 'k2'),
    (['simulate', 'stable', '--duration', '1', '--set', 'tracking_every=0'],
     'tracking_every: must be >= 1 (got 0)'),
    (['param', 'set', '/hyperarm_controller', 'k1'], 'set takes NODE NAME VALUE'),
    (['param', 'list', '/hyperarm_controller', 'k1'], 'list takes NODE'),
    (['param', 'frobnicate', '/hyperarm_controller'], 'frobnicate'),
    (['param', 'get', '/hyperarm_controller', 'k1', '--timeout', '0'], '--timeout'),
    (['demo', '--allow-set'], '--allow-set: needs --view'),
    (['call', '/hyperarm_sim/reset', '--timeout', '0'], '--timeout'),
]


@pytest.mark.parametrize('argv', [['param', 'list', '/hyperarm_sim', '--timeout', '1'],
                                  ['call', '/hyperarm_sim/reset', '--timeout', '1']])
def test_a_middleware_that_cannot_start_is_one_line_and_exit_2(
        capsys, monkeypatch, tmp_path, argv):
    # Enforced security with an empty keystore: rcl starts, the node's DDS participant not.
    (tmp_path / 'enclaves').mkdir()
    for name, value in (('ROS_SECURITY_ENABLE', 'true'), ('ROS_SECURITY_STRATEGY', 'Enforce'),
                        ('ROS_SECURITY_KEYSTORE', str(tmp_path))):
        monkeypatch.setenv(name, value)
    code, out, err = run_cli(capsys, *argv)
    assert (code, out) == (2, '') and len(err.strip().splitlines()) == 1
    assert 'cannot start ROS here' in err and 'Traceback' not in err


@pytest.mark.parametrize('argv, named', BAD_INPUTS)
def test_bad_input_is_one_line_and_exit_2(capsys, argv, named):
    code, out, err = run_cli(capsys, *argv)
    assert code == 2
    assert out == ''
    assert len(err.strip().splitlines()) == 1 and named in err and 'Traceback' not in err


@pytest.mark.parametrize('content, named', [
    ('not: [valid', 'not valid YAML'),
    ('- a\n- list\n', 'ROS params file'),
    ('/**:\n  ros__parameters:\n    arm:\n      lenght: 1.0\n', 'arm.lenght'),
    ('hyperarm_controller:\n  ros__parameters:\n    arm:\n      length: 1.0\n', "'/**'"),
    ('/**:\n  ros__parameters:\n    grid:\n      nodes: many\n', 'grid.nodes'),
    ('/**/hyperarm_controller:\n  ros__parameters:\n    k1: -1.0\n',
     'k1: must be in [0, 1e+06] (got -1.0)'),
])
def test_bad_params_file(capsys, tmp_path, content, named):
    path = tmp_path / 'bad.yaml'
    path.write_text(content)
    code, _, err = run_cli(capsys, 'certify', str(path))
    assert code == 2 and len(err.strip().splitlines()) == 1 and named in err


def test_directory_as_params_file(capsys, tmp_path):
    code, _, err = run_cli(capsys, 'certify', str(tmp_path))
    assert code == 2 and 'is not a file' in err


def test_console_script_exit_code_and_no_traceback():
    exe = shutil.which('hyperarm', path=str(Path(sys.executable).parent))
    assert exe, 'the hyperarm console script is not installed next to this python'
    proc = subprocess.run([exe, 'certify', 'stable', '--set', 'arm.length=-1'],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stdout == ''
    assert proc.stderr.strip() == ('hyperarm certify: error: arm.length: must be > 0 '
                                   '(got -1.0)')


def test_help_explains_the_commands():
    exe = shutil.which('hyperarm', path=str(Path(sys.executable).parent))
    proc = subprocess.run([exe, '--help'], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0
    for word in ('certify', 'simulate', 'demo', 'param', 'PARAMS', 'paper_section4'):
        assert word in proc.stdout


def test_the_cli_refuses_a_gain_the_controller_refuses_with_the_nodes_reason(capsys):
    from hyperarm_sim.ros.node_support import within_limits
    with pytest.raises(ParameterError) as node:
        within_limits('k1', -1.0)  # the controller's check of a set k1 (an integer -1 too)
    code, out, err = run_cli(capsys, 'certify', 'stable', '--set', 'k1=-1')
    assert code == 2 and out == ''
    assert err == f'hyperarm certify: error: {node.value}\n'


@pytest.mark.parametrize('spelling', [['--k1', '-5:40:8'], ['--k1=-5:40:8']])
def test_a_negative_range_parses_in_both_spellings(spelling):
    args = build_parser().parse_args(['sweep', 'stable', *spelling, '--k2', '-1.5:6:3'])
    assert args.k1 == (-5.0, 40.0, 8) and args.k2 == (-1.5, 6.0, 3)


def test_a_negative_value_reaches_the_options_own_check(capsys):
    """Not "expected one argument": the option's type sees the value and names its rule."""
    code, _, err = run_cli(capsys, 'tune', 'stable', '--uncertainty', 'b=0.4:0.6',
                           '--k1', '-5:40')
    assert code == 2 and 'argument --k1: takes LO:HI with 0 < LO' in err
    args = build_parser().parse_args(['nyquist', 'stable', '--k2', '-1e-3', '-2'])
    assert args.k2 == [-1e-3, -2.0]


def test_certify_strict_exits_1_only_when_the_loop_is_not_certified(capsys):
    small = ('--set', 'grid.nodes=21')
    code, out, _ = run_cli(capsys, 'certify', 'paper_section4', '--strict', '--json', *small)
    assert code == 1 and json.loads(out)['stable'] is False
    code, out, _ = run_cli(capsys, 'certify', 'paper_section4', *small)
    assert code == 0 and 'UNSTABLE' in out
    code, out, _ = run_cli(capsys, 'certify', 'stable', '--strict', *small)
    assert code == 0 and 'STABLE' in out


def test_certify_strict_fails_on_an_unstable_sampled_arm_and_names_each_reason(capsys):
    """Remark 3's arm with EI +10 % and b = 0.08, held 1 ms: stable in continuous time only."""
    plant = ('--set', 'plant.bending_stiffness=1.32', '--set', 'plant.damping=0.08')
    code, out, err = run_cli(capsys, 'certify', 'describing_function', *plant, '--strict',
                             '--json')
    data = json.loads(out)
    assert code == 1 and data['stable'] is True and data['plant_stable'] is True
    assert data['sampled_data']['arm']['verdict'] == 'unstable'
    assert data['strict_failures'] == [
        "the arm's sampled-data loop is unstable (abscissa "
        f"{data['sampled_data']['arm']['abscissa']:+.4g} 1/s, law held for 0.001 s)"]
    assert err.strip() == f"hyperarm certify: --strict: {data['strict_failures'][0]}"
    code, out, _ = run_cli(capsys, 'certify', 'describing_function', '--json')
    assert code == 0 and json.loads(out)['strict_failures'] == []  # without --strict: 0


def test_cli_md_is_what_the_generator_writes():
    assert CLI_DOC.is_file(), f'docs/CLI.md is missing: generate it with `{cli_doc.COMMAND}`'
    assert CLI_DOC.read_text() == cli_doc.render(), \
        f'docs/CLI.md is stale: regenerate it with `{cli_doc.COMMAND}`'


def test_cli_md_has_every_command_and_every_option():
    text = cli_doc.render()
    parser = build_parser()
    for name, sub in cli_doc.commands(parser).items():
        assert f'## `hyperarm {name}`' in text
        section = text.split(f'## `hyperarm {name}`')[1].split('\n## ')[0]
        for action in sub._actions:
            for option in action.option_strings:
                assert option in section, f'{name} {option}'
