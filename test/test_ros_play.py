# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
``hyperarm play`` over DDS: a replay recorded again is the bag it came from.

A bag without a clock of its own gets one from its log time, and ``--loop`` plays it again.
One lockstep demo of 1 s is the bag for the module. (The analysis node fed by the player is
``test_playback_into_the_analysis_node_gives_the_numbers_of_analyze`` in test_ros_record.py.)
"""

import json
from pathlib import Path
import shutil
import subprocess
import sys

from hyperarm_control.records.bag_writer import BagWriter
from hyperarm_sim.interface import RECORDER_NODE
from mcap.reader import make_reader
import pytest
from rcl_interfaces.msg import ParameterEvent
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from ros_harness import new_domain, node_process, probe, ROOT, ros_env, stop
from ros_player import follows, PLAY, PLAYER, player_process, replayed, resume
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

pytestmark = pytest.mark.ros
EXE = shutil.which('hyperarm', path=str(Path(sys.executable).parent))
DEMO = ROOT / 'params' / 'gravity.yaml'
RECORDER = 'hyperarm_control.ros.recorder_node'
OWN_NODES = {'/' + PLAYER, '/probe', '/' + RECORDER_NODE}
"""Nodes of this test, whose parameter events a recorder of the replay also gets."""
CALL_NODE_PREFIX = '/hyperarm_call_'
"""``hyperarm call``'s node, which resumes the player: rclpy announces its use_sim_time on
/parameter_events as it starts, and a recorder already matched to it records that."""


@pytest.fixture(scope='module')
def demo_bag(tmp_path_factory) -> Path:
    """Record 1 s of the lockstep demo (simulator, controller, recorder)."""
    run = tmp_path_factory.mktemp('demo')
    proc = subprocess.run([EXE, 'demo', '--lockstep', '--duration', '1', '--no-animation',
                           '--json', '--out', str(run)], env=ros_env(new_domain()),
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)['states'] == 1001
    return run


def bag_messages(bag: Path) -> tuple[dict[str, str], list]:
    """Return {topic: type} and every (publish time, log time, topic, data) in file order."""
    with next(bag.glob('*.mcap')).open('rb') as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        types = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        messages = [(m.publish_time, m.log_time, c.topic, m.data)
                    for _, c, m in reader.iter_messages(log_time_order=False)]
    return types, messages


def not_ours(message) -> bool:
    """Whether a message is the bag's, not a parameter event of a node of this test."""
    *_, topic, data = message
    if topic != '/parameter_events':
        return True
    node = deserialize_message(data, ParameterEvent).node
    return node not in OWN_NODES and not node.startswith(CALL_NODE_PREFIX)


def best_effort_topics(bag: Path) -> set[str]:
    """Return the topics whose recorded writers were best effort."""
    with next(bag.glob('*.mcap')).open('rb') as stream:
        return {c.topic for c in make_reader(stream).get_summary().channels.values()
                if 'reliability: best_effort' in c.metadata['offered_qos_profiles']}


def is_subsequence(part: list, whole: list) -> bool:
    """Whether ``part`` is ``whole`` with some items left out, in order."""
    rest = iter(whole)
    return all(any(item == other for other in rest) for item in part)


def written_by(p, node: str, topic: str) -> list:
    """Return the graph's publishers of ``topic`` that belong to ``node``."""
    return [i for i in p.node.get_publishers_info_by_topic(topic) if i.node_name == node]


def test_a_replay_recorded_again_is_the_same_bag(demo_bag, tmp_path):
    types, original = bag_messages(demo_bag)
    domain = new_domain()
    again = tmp_path / 'again'
    with node_process(domain, RECORDER, DEMO, output=str(again)) as recorder, \
            probe(domain) as p:
        p.spin_until(lambda: RECORDER_NODE in p.node.get_node_names(), 120, 'the recorder')
        with player_process(domain, demo_bag) as player:
            p.spin_until(lambda: all(follows(p, RECORDER_NODE, t) for t in types), 120,
                         'the recorder to follow every topic of the bag')
            # paused, a real node: its publishers are in the graph under its name
            p.spin_until(lambda: all(written_by(p, PLAYER, t) for t in types), 120,
                         "the player's publishers in the graph")
            state, = written_by(p, PLAYER, '/hyperarm/state')
            assert state.qos_profile.reliability == ReliabilityPolicy.RELIABLE  # as recorded
            assert state.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
            clocks = p.node.get_publishers_info_by_topic('/clock')
            assert [i.node_name for i in clocks] == [PLAYER]  # the bag's own, and no other
            assert 'playing at 0.000000 s into the bag' in resume(p, player, lambda: True)
            sent = replayed(player)
        stop(recorder)
    assert sent == len(original)
    again_types, copy = bag_messages(again)
    assert again_types == types
    copy = sorted(filter(not_ours, copy))  # in the order the player sent them
    best_effort = best_effort_topics(demo_bag)
    assert best_effort == {'/hyperarm/tendon_moment_cmd'}  # the lockstep demo's
    exact = [m[2:] for m in copy if m[2] not in best_effort]
    assert exact == [m[2:] for m in original if m[2] not in best_effort]  # bytes and order
    for topic in best_effort:  # a best-effort sample may be lost on the way, never changed
        sent_there = [m[3] for m in original if m[2] == topic]
        got = [m[3] for m in copy if m[2] == topic]
        assert got and is_subsequence(got, sent_there), topic
    assert sum(m[2] == '/hyperarm/state' for m in copy) == 1001
    with next(again.glob('*.mcap')).open('rb') as stream:
        qos = {c.topic: c.metadata['offered_qos_profiles'] for c in
               make_reader(stream).get_summary().channels.values()}
    assert 'reliability: reliable' in qos['/hyperarm/state']
    assert 'durability: transient_local' in qos['/hyperarm/state']
    assert 'reliability: best_effort' in qos['/hyperarm/tendon_moment_cmd']  # as recorded


def test_a_bag_without_a_clock_gets_one_from_log_time_and_loop_plays_it_again(tmp_path):
    bag, start = tmp_path / 'chatter', 1_700_000_000 * 10**9
    writer = BagWriter(bag)
    writer.add_topic('/chatter', 'std_msgs/msg/String', [
        {'history': 'unknown', 'depth': 0, 'reliability': 'reliable', 'durability': 'volatile'}])
    for k in range(5):
        writer.write('/chatter', serialize_message(String(data=f'm{k}')), start + k * 50_000_000)
    writer.close()
    domain = new_domain()
    with probe(domain) as p, player_process(domain, bag, '--loop', '--rate', '4') as player:
        chatter = p.record(String, '/chatter', 100)
        clock = p.record(Clock, '/clock', 100)
        resume(p, player, lambda: p.node.count_publishers('/chatter') > 0)
        # a message sent before the player's writer matched this reader is not delivered
        p.spin_until(lambda: len(chatter) >= 12, 60, 'a second pass')
        stop(player)
        assert player.returncode == 0
    data = [m.data for m in chatter]
    first = data.index('m0')
    assert data[first:first + 7] == ['m0', 'm1', 'm2', 'm3', 'm4', 'm0', 'm1']
    times = [m.clock.sec * 10**9 + m.clock.nanosec for m in clock]
    assert times and all(start <= t <= start + 200_000_000 for t in times)
    assert any(b < a for a, b in zip(times, times[1:]))  # back to the start for each pass


@pytest.mark.parametrize('msg_type, digest, reason', [
    ('statistics_msgs/msg/MetricsMessage', None, 'type statistics_msgs/msg/MetricsMessage '
     'cannot be imported here (its message package is not installed)'),
    ('std_msgs/msg/String', 'RIHS01_' + '0' * 64, 'another version of the type'),
])
def test_a_type_missing_here_or_of_another_version_refuses_the_bag(tmp_path, msg_type, digest,
                                                                   reason):
    """Checked in the node, with this install's classes and the hash its publisher reports."""
    bag = tmp_path / 'foreign'
    writer = BagWriter(bag)
    writer.add_topic('/t', msg_type, [], topic_type_hash=digest)
    writer.write('/t', b'\0\1\0\0\0\0\0\0', 1_700_000_000 * 10**9)
    writer.close()
    proc = subprocess.run(PLAY + [str(bag)], env=ros_env(new_domain()), capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.startswith(f'hyperarm play: error: {bag}: topic /t: ')
    assert reason in proc.stderr and proc.stderr.count('\n') == 1
