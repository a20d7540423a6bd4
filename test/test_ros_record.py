# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Recording over DDS, end to end.

A live run into a bag, read back by our reader and by rosbags; analysis against the offline
run; playback into the analysis node; kill -9 and SIGTERM of the recorder.
"""

from contextlib import contextmanager
import json
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time
from typing import Iterator

from hyperarm_control.law.closed_loop import run_closed_loop
from hyperarm_control.law.metrics import settling_time
from hyperarm_control.law.presets import Preset
from hyperarm_control.records.bag_reader import read_bag
from hyperarm_control.records.run_analysis import fitted_decay_rate
from hyperarm_sim.interface import RECORDER_NODE
from hyperarm_sim.ros.loop_thread import loop_node_name
from mcap.reader import make_reader
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from ros_harness import new_domain, node_process, output, probe, ROOT, ros_env, stop
from rosbags.highlevel import AnyReader
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

pytestmark = pytest.mark.ros
EXE = shutil.which('hyperarm', path=str(Path(sys.executable).parent))
STABLE = ROOT / 'params' / 'stable.yaml'
DEMO = ROOT / 'params' / 'gravity.yaml'
"""The demo's default preset, gravity on: the bag's gravity ratio is then not trivially 0."""
SIM, RECORDER = 'hyperarm_sim.ros.sim_node', 'hyperarm_control.ros.recorder_node'
CONTROLLER = 'hyperarm_control.ros.controller_node'
ANALYSIS = 'hyperarm_control.ros.analysis_node'
DURATION = 3.0
PLAYBACK_SAME = ('states', 'final_e', 'settling_time_s', 'overshoot_percent', 'iae', 'ise',
                 'max_abs_tau', 'control_effort', 'decay_rate', 'lost_commands',
                 'answered_states', 'watchdog_events', 'gravity_ratio')


@pytest.fixture(scope='module')
def lockstep_bag(tmp_path_factory) -> Path:
    """Record a lockstep run of the demo's default preset (gravity on) with ``hyperarm demo``."""
    run = tmp_path_factory.mktemp('lockstep')
    proc = subprocess.run([EXE, 'demo', '--lockstep', '--duration', str(DURATION), '--json',
                           '--out', str(run)], env=ros_env(new_domain()), capture_output=True,
                          text=True, timeout=400)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)['bag'] == str(run)
    return run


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
    ticks = round(DURATION * 1000) + 1
    assert counts['/hyperarm/state'] == ticks == counts['/hyperarm/tendon_moment']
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
    assert len(log_times) > 4 * 3000 and len(chunks) > 1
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
    assert 0 < analysed['latency_p50_ms'] < analysed['latency_p99_ms']
    assert 0.1 * analysed['eta'] < analysed['gravity_ratio'] < analysed['eta']


def play(bag: Path, domain: int) -> int:
    """Publish a bag's messages with their recorded timing, as ``ros2 bag play`` does."""
    with probe(domain) as p, next(bag.glob('*.mcap')).open('rb') as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        publishers = {}
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id].name
            package, _, name = schema.split('/')
            cls = getattr(__import__(f'{package}.msg', fromlist=[name]), name)
            reliable = 'reliability: reliable' in channel.metadata['offered_qos_profiles']
            qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                             reliability=ReliabilityPolicy.RELIABLE if reliable
                             else ReliabilityPolicy.BEST_EFFORT)
            publishers[channel.id] = p.node.create_publisher(cls, channel.topic, qos)
        p.spin_until(lambda: p.node.count_subscribers('/hyperarm/state') > 0, 60,
                     'the analysis node')
        p.spin_for(1.0)
        sent, start, first = 0, time.monotonic_ns(), None
        for _, channel, message in reader.iter_messages(log_time_order=True):
            first = message.log_time if first is None else first
            delay = (message.log_time - first) - (time.monotonic_ns() - start)
            if delay > 0:
                time.sleep(delay * 1e-9)
            publishers[channel.id].publish(message.data)
            sent += 1
        p.spin_for(1.0)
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


def wait_for_messages(bag: Path, at_least: int, timeout: float = 120) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        meta = bag / 'metadata.yaml'
        if meta.is_file() and 'message_count: ' in meta.read_text():
            count = int(meta.read_text().split('message_count: ')[1].split()[0])
            if count >= at_least:
                return
        time.sleep(0.2)
    raise AssertionError(f'the recorder did not reach {at_least} messages')


@contextmanager
def recording_free_run(bag: Path, at_least: int) -> Iterator[subprocess.Popen]:
    """Run the simulator in free run and the recorder; yield it once it holds ``at_least``."""
    domain = new_domain()
    with node_process(domain, SIM, STABLE, wait_for_subscribers=1), \
            node_process(domain, RECORDER, STABLE, output=str(bag)) as recorder:
        wait_for_messages(bag, at_least)
        yield recorder


def test_kill_9_of_the_recorder_loses_at_most_a_second_and_recovers(tmp_path):
    bag = tmp_path / 'bag'
    with recording_free_run(bag, 4000) as recorder:
        time.sleep(1.5)
        killed_ns = time.time_ns()  # the recorder stamps with this same system clock
        os.kill(recorder.pid, signal.SIGKILL)
        recorder.wait(10)
    prefix = read_bag(bag)
    states = prefix.series['/hyperarm/state']
    assert prefix.truncated and len(states) > 3000
    lost_s = (killed_ns - states.log_ns[-1]) * 1e-9
    assert 0.0 < lost_s < 1.5, lost_s  # flush_period 1 s, and some slack for a loaded host
    assert np.all(np.diff(states.stamp_ns) > 0)  # a clean, ordered prefix
    proc = subprocess.run([EXE, 'recover', str(bag)], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert 'recovered' in proc.stdout and (bag / next(bag.glob('*.mcap')).name).is_file()
    with AnyReader([bag]) as reader:
        recovered = {c.topic: c.msgcount for c in reader.connections}
    assert recovered['/hyperarm/state'] == len(states)
    assert not read_bag(bag).truncated


def test_sigterm_finalises_the_bag(tmp_path):
    bag = tmp_path / 'bag'
    with recording_free_run(bag, 1000) as recorder:
        recorder.send_signal(signal.SIGTERM)
        assert recorder.wait(30) == 0, output(recorder)
    assert not read_bag(bag).truncated
    with next(bag.glob('*.mcap')).open('rb') as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None and summary.statistics.message_count > 1000
    with AnyReader([bag]) as reader:
        assert sum(c.msgcount for c in reader.connections) == \
            summary.statistics.message_count


def test_a_live_k1_change_is_found_marked_and_compared(lockstep_bag, tmp_path):
    """``ros2 param set /hyperarm_controller k1 30`` mid-run, then analyze --compare."""
    domain = new_domain()
    bag = tmp_path / 'tuned'
    with node_process(domain, RECORDER, STABLE, output=str(bag)) as recorder, \
            probe(domain) as p:
        p.spin_until(lambda: 'hyperarm_recorder' in p.node.get_node_names(), 120, 'recorder')
        with node_process(domain, CONTROLLER, STABLE):
            p.spin_until(lambda: any(i.node_name == loop_node_name(RECORDER_NODE) for i in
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
    # On the run's own time axis: set once t = 1 s was seen, and a lockstep run outruns
    # the parameter service by up to a few hundred periods on a loaded machine.
    assert 1.0 <= change['t'] < DURATION
    assert report['compare']['parameter_changes'] == []
    assert report['final_e'] != pytest.approx(report['compare']['final_e'], rel=1e-6)
    for name in ('compare_error.png', 'error_changes.png', 'state_surface.png', 'error.png',
                 'moment.png', 'lyapunov.png', 'backbone.png'):
        assert (plots / name).stat().st_size > 10_000, name
