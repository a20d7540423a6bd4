# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Recording over DDS, end to end.

A live run into a bag, with both cores busy, read back by our reader, by rosbags and by mcap;
analysis against the offline run; ``hyperarm play`` into the analysis node; a live gain
change found in the bag. The recorder's faults are in test_ros_record_faults.py.
"""

from contextlib import contextmanager
import json
from pathlib import Path
import shutil
import subprocess
import sys
import time
from typing import Iterator

from bag_checks import assert_every_state_once
from hyperarm_control.law.closed_loop import run_closed_loop
from hyperarm_control.law.metrics import settling_time
from hyperarm_control.law.presets import Preset
from hyperarm_control.records.bag_reader import read_bag
from hyperarm_control.records.run_analysis import fitted_decay_rate
from hyperarm_sim.interface import ANALYSIS_NODE, RECORDER_NODE
from mcap.reader import make_reader
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from ros_harness import new_domain, node_process, output, probe, ROOT, ros_env, stop
from ros_player import follows, player_process, replayed, resume
from rosbags.highlevel import AnyReader
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger
import yaml

pytestmark = pytest.mark.ros
EXE = shutil.which('hyperarm', path=str(Path(sys.executable).parent))
STABLE = ROOT / 'params' / 'stable.yaml'
DEMO = ROOT / 'params' / 'gravity.yaml'
"""The demo's default preset, gravity on: the bag's gravity ratio is then not trivially 0."""
SIM, RECORDER = 'hyperarm_sim.ros.sim_node', 'hyperarm_control.ros.recorder_node'
CONTROLLER = 'hyperarm_control.ros.controller_node'
ANALYSIS = 'hyperarm_control.ros.analysis_node'
DURATION = 2.0
TICKS = round(DURATION * 1000) + 1
"""The states of a lockstep run of DURATION at the presets' 1 ms control period."""
PLAYBACK_SAME = ('states', 'final_e', 'settling_time_s', 'overshoot_percent', 'iae', 'ise',
                 'max_abs_tau', 'control_effort', 'decay_rate', 'lost_commands',
                 'answered_states', 'watchdog_events', 'simulator_diverged',
                 'at_limit_fraction', 'limit_switch_fraction', 'gravity_ratio')


@contextmanager
def both_cores_busy() -> Iterator[None]:
    """Two CPU-bound processes for the two cores of the test host, ended on the way out."""
    busy = [subprocess.Popen([sys.executable, '-c', 'while True: pass']) for _ in range(2)]
    try:
        yield
    finally:
        for proc in busy:
            proc.kill()
            proc.wait()


@pytest.fixture(scope='module')
def lockstep_bag(tmp_path_factory) -> Path:
    """
    Record a lockstep run of the demo's default preset (gravity on) with ``hyperarm demo``.

    Once the loop runs, both cores are kept busy, so the recorder lags the loop and the
    simulator re-sends states answered late: the bag must still hold every state once. (Busy
    from the start, the three processes took three times as long to start.)
    """
    run = tmp_path_factory.mktemp('lockstep')
    with subprocess.Popen([EXE, 'demo', '--lockstep', '--duration', str(DURATION), '--json',
                           '--no-animation', '--out', str(run)], env=ros_env(new_domain()),
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) as proc:
        try:
            deadline = time.monotonic() + 120
            while proc.poll() is None and time.monotonic() < deadline and not started(run):
                time.sleep(0.1)
            with both_cores_busy():  # until the bag holds the run, not through its analysis
                deadline = time.monotonic() + 600
                while proc.poll() is None and time.monotonic() < deadline and \
                        read_bag_counts(run).get('/hyperarm/state', 0) < TICKS:
                    time.sleep(0.1)
            out, err = proc.communicate(timeout=600)
        finally:
            if proc.poll() is None:
                proc.terminate()  # the demo stops its nodes on SIGTERM
                proc.wait(60)
    assert proc.returncode == 0, err
    assert json.loads(out)['bag'] == str(run)
    return run


def started(run: Path) -> bool:
    """Whether the demo's simulator has started: it logged its settings, or states are in."""
    sim_log = run / 'sim.log'
    return (sim_log.is_file() and 'lockstep' in sim_log.read_text()) or \
        read_bag_counts(run).get('/hyperarm/state', 0) > 0


def read_bag_counts(bag: Path) -> dict[str, int]:
    """Return the message count per topic in a bag's metadata.yaml (rewritten at flushes)."""
    try:
        info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        return {}
    return {t['topic_metadata']['name']: t['message_count']
            for t in info['topics_with_message_count']}


@pytest.fixture(scope='module')
def analysed(lockstep_bag) -> dict:
    proc = subprocess.run([EXE, 'analyze', str(lockstep_bag), '--json'], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_a_recorded_run_reads_back_the_same_with_rosbags(lockstep_bag):
    ours = read_bag(lockstep_bag)
    with AnyReader([lockstep_bag]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        types = {c.topic: c.msgtype for c in reader.connections}
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
        state = [c for c in reader.connections if c.topic == '/hyperarm/state']
        theirs = [reader.deserialize(raw, con.msgtype) for con, _, raw in
                  reader.messages(state)]
    assert counts['/hyperarm/state'] == TICKS == counts['/hyperarm/tendon_moment']
    assert_every_state_once(lockstep_bag, TICKS)  # with both cores busy
    assert counts == {t: info.count for t, info in ours.topics.items()}
    assert types == {t: info.msg_type for t, info in ours.topics.items()}
    assert {'/hyperarm/state', '/hyperarm/tendon_moment', '/hyperarm/tendon_moment_cmd',
            '/hyperarm/tracking', '/hyperarm/backbone', '/diagnostics', '/clock'} <= set(counts)
    assert all(qos[t] for t in counts if counts[t])
    assert qos['/hyperarm/state'][0].reliability.name == 'RELIABLE'  # lockstep writers
    series = ours.series['/hyperarm/state']
    np.testing.assert_array_equal(series.fields['position'],
                                  np.array([m.position for m in theirs]))
    np.testing.assert_array_equal(series.fields['effort'], np.array([m.effort for m in theirs]))
    assert set(ours.parameters) == {'/hyperarm_sim', '/hyperarm_controller'}
    assert ours.parameters['/hyperarm_controller']['k1'] == 18.0
    with next(lockstep_bag.glob('*.mcap')).open('rb') as stream:
        summary = make_reader(stream).get_summary()
    assert all(c.metadata['topic_type_hash'].startswith('RIHS01_')
               for c in summary.channels.values())


def test_a_recorded_bag_is_in_log_time_order_with_chunks_that_do_not_overlap(lockstep_bag):
    """What ``mcap doctor --strict-message-order`` checks, with mcap's own reader."""
    with next(lockstep_bag.glob('*.mcap')).open('rb') as stream:
        reader = make_reader(stream)
        log_times = [m.log_time for _, _, m in reader.iter_messages(log_time_order=False)]
        chunks = sorted(reader.get_summary().chunk_indexes, key=lambda c: c.message_start_time)
    assert len(log_times) > 4 * round(DURATION * 1000) and len(chunks) > 1
    assert all(a <= b for a, b in zip(log_times, log_times[1:]))
    assert all(a.message_end_time <= b.message_start_time for a, b in zip(chunks, chunks[1:]))


def test_analyze_of_a_lockstep_bag_equals_the_offline_run(analysed):
    offline = run_closed_loop(Preset.load(str(DEMO)), DURATION).result
    assert offline.t.size == analysed['states']  # every tick, on both sides
    assert analysed['final_e'] == pytest.approx(offline.e[-1], abs=1e-12)
    assert analysed['settling_time_s'] == pytest.approx(settling_time(offline.t, offline.e),
                                                        abs=1e-9)
    assert analysed['decay_rate'] == pytest.approx(fitted_decay_rate(offline.t, offline.e),
                                                   rel=1e-9)
    assert analysed['iae'] == pytest.approx(np.trapezoid(np.abs(offline.e), offline.t),
                                            rel=1e-9)
    assert analysed['lost_commands'] == 0 and analysed['watchdog_events'] == 0
    assert analysed['answered_states'] == analysed['states']
    assert 0 < analysed['answer_latency_p50_ms'] < analysed['answer_latency_p99_ms']
    assert 0.1 * analysed['eta'] < analysed['gravity_ratio'] < analysed['eta']


def play(bag: Path, domain: int) -> int:
    """Replay a bag with ``hyperarm play`` once the analysis node follows its 1 kHz topics."""
    # At half speed: the commands are best effort, and a reader starved of CPU loses some.
    with probe(domain) as p, player_process(domain, bag, '--rate', '0.5') as player:
        resume(p, player, lambda: all(follows(p, ANALYSIS_NODE, t) for t in (
            '/hyperarm/state', '/hyperarm/tendon_moment_cmd', '/hyperarm/tendon_moment')))
        sent = replayed(player)
        p.spin_for(1.0)  # the analysis node's loop thread takes the last ones
    return sent


def test_playback_into_the_analysis_node_gives_the_numbers_of_analyze(lockstep_bag, analysed,
                                                                      tmp_path):
    domain = new_domain()
    report = tmp_path / 'report.json'
    with node_process(domain, ANALYSIS, DEMO, params_file=str(DEMO),
                      report=str(report)) as node:
        assert play(lockstep_bag, domain) > 0
        with probe(domain) as p:
            client = p.node.create_client(Trigger, '/hyperarm_analysis/report')
            assert client.wait_for_service(timeout_sec=30)
            future = client.call_async(Trigger.Request())
            p.spin_until(future.done, 60, 'the report')
        answer = future.result()
        assert answer.success, answer.message + output(node)
        online = json.loads(answer.message)
    for key in PLAYBACK_SAME:
        assert online[key] == pytest.approx(analysed[key], rel=1e-9, abs=1e-12), key
    assert json.loads(report.read_text())['states'] == analysed['states']  # at shutdown


def test_a_live_k1_change_is_found_marked_and_compared(lockstep_bag, tmp_path):
    """``ros2 param set /hyperarm_controller k1 30`` mid-run, then analyze --compare."""
    domain = new_domain()
    bag = tmp_path / 'tuned'
    with node_process(domain, RECORDER, STABLE, output=str(bag)) as recorder, \
            probe(domain) as p:
        p.spin_until(lambda: 'hyperarm_recorder' in p.node.get_node_names(), 120, 'recorder')
        with node_process(domain, CONTROLLER, STABLE):
            p.spin_until(lambda: any(i.node_name == RECORDER_NODE for i in
                                     p.node.get_subscriptions_info_by_topic(
                                         '/hyperarm/tendon_moment_cmd')), 120,
                         'the recorder to follow the controller')
            with node_process(domain, SIM, STABLE, lockstep=True, stop_after=DURATION,
                              wait_for_subscribers=2):
                clock = p.record(Clock, '/clock')
                p.spin_until(lambda: clock and clock[-1].clock.sec >= 1, 120, 't = 1 s')
                setter = p.node.create_client(SetParameters,
                                              '/hyperarm_controller/set_parameters')
                assert setter.wait_for_service(timeout_sec=30)
                future = setter.call_async(SetParameters.Request(parameters=[Parameter(
                    name='k1', value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                    double_value=30.0))]))
                p.spin_until(future.done, 30, 'the parameter service')
                assert future.result().results[0].successful
                p.spin_until(lambda: clock[-1].clock.sec >= DURATION, 120, 'the end')
                p.spin_for(0.5)
        stop(recorder)
    plots = tmp_path / 'plots'
    proc = subprocess.run([EXE, 'analyze', str(bag), '--json', '--compare', str(lockstep_bag),
                           '--plots', str(plots)], capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    change, = report['parameter_changes']
    assert (change['node'], change['name'], change['value']) == \
        ('/hyperarm_controller', 'k1', 30.0)
    # On the run's own time axis, mid-run: set once the probe saw t = 1 s, and a lockstep run
    # outruns the parameter service by up to a few hundred periods on a loaded machine. t
    # maps the recorder's receive time of the event onto its receive times of the states, on
    # other readers: a recorder that lags puts it just before 1 s (0.9999994 in one run).
    assert 0.5 < change['t'] < DURATION
    assert report['compare']['parameter_changes'] == []
    assert report['final_e'] != pytest.approx(report['compare']['final_e'], rel=1e-6)
    for name in ('compare_error.png', 'error_changes.png', 'state_surface.png', 'error.png',
                 'moment.png', 'lyapunov.png', 'backbone.png'):
        assert (plots / name).stat().st_size > 10_000, name
