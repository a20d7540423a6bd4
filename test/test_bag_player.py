# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The player's schedule on a fake clock, its QoS, and the bags it refuses, without ROS.

Bags are written with the project's BagWriter (or mcap's Writer, for foreign ones); the
payloads are opaque bytes, since the schedule never decodes them.
"""

from pathlib import Path
import subprocess
import sys

from hyperarm_control.records.bag_player import (check_hashes, check_types, CLOCK_TOPIC,
                                                 offered_qos, open_bag, PlayError, Schedule)
from hyperarm_control.records.bag_reader import BagReadError
from hyperarm_control.records.bag_writer import BagWriter, qos_yaml
from hyperarm_sim.interface import QosSpec
from mcap.writer import Writer
import pytest

MS = 1_000_000
T0 = 1_700_000_000 * 10**9
"""Log times count from the epoch, as a recorder's do."""
RECORDED = {'history': 'unknown', 'depth': 0, 'reliability': 'reliable',
            'durability': 'transient_local'}
"""What a recorder writes for a lockstep writer: discovery does not report its history."""
BEST_EFFORT = {'history': 'unknown', 'depth': 0, 'reliability': 'best_effort',
               'durability': 'volatile'}


def write_bag(directory: Path, messages: list[tuple[int, str, bytes]],
              types: dict[str, str] | None = None) -> Path:
    """Write ``(ms after T0, topic, data)`` into a bag; topics are std_msgs/String unless typed."""
    writer = BagWriter(directory)
    for ms, topic, data in messages:
        writer.add_topic(topic, (types or {}).get(topic, 'std_msgs/msg/String'), [RECORDED])
        writer.write(topic, data, T0 + ms * MS)
    writer.close()
    return directory


@pytest.fixture
def bag(tmp_path) -> Path:
    """Two topics interleaved over 100 ms, no clock of their own; b's last two share an instant."""
    return write_bag(tmp_path / 'bag', [(0, '/a', b'a0'), (10, '/b', b'b0'), (30, '/a', b'a1'),
                                        (100, '/b', b'b1'), (100, '/a', b'a2')])


def drain(schedule: Schedule, now_ns: int) -> list:
    """Pop everything due at ``now_ns``."""
    out = []
    while (due := schedule.pop(now_ns)) is not None:
        out.append(due)
    return out


def messages_only(events: list) -> list[tuple[int, str, bytes]]:
    return [((d.bag_ns - T0) // MS, d.topic, d.data) for d in events if d.data is not None]


def test_messages_come_in_log_time_order_at_their_recorded_offsets(bag):
    schedule = Schedule(open_bag(bag), now_ns=5 * MS)  # any origin of the player's clock
    assert messages_only(drain(schedule, 5 * MS)) == [(0, '/a', b'a0')]
    assert schedule.wait_ns(5 * MS) == 10 * MS
    assert drain(schedule, 14 * MS) == []
    assert messages_only(drain(schedule, 15 * MS)) == [(10, '/b', b'b0')]
    assert messages_only(drain(schedule, 200 * MS)) == [(30, '/a', b'a1'), (100, '/b', b'b1'),
                                                        (100, '/a', b'a2')]  # ties: file order
    assert schedule.finished and schedule.wait_ns(200 * MS) is None


def test_rate_scales_the_waits_and_not_the_order(bag):
    schedule = Schedule(open_bag(bag), now_ns=0, rate=4.0)
    drain(schedule, 0)
    assert schedule.wait_ns(0) == 10 * MS // 4  # b0; the clock ticks every 100 ms of the bag
    assert messages_only(drain(schedule, 3 * MS)) == [(10, '/b', b'b0')]  # 10 ms / 4 = 2.5
    assert messages_only(drain(schedule, 25 * MS)) == [(30, '/a', b'a1'), (100, '/b', b'b1'),
                                                       (100, '/a', b'a2')]
    with pytest.raises(ValueError, match='rate'):
        Schedule(open_bag(bag), now_ns=0, rate=0.0)


def test_a_loop_starts_again_one_span_later_and_never_finishes(bag):
    schedule = Schedule(open_bag(bag), now_ns=0, loop=True)
    first = messages_only(drain(schedule, 99 * MS))
    assert [m[2] for m in first] == [b'a0', b'b0', b'a1']
    again = messages_only(drain(schedule, 230 * MS))  # the second pass begins at 100 ms
    assert [m[2] for m in again] == [b'b1', b'a2', b'a0', b'b0', b'a1', b'b1', b'a2', b'a0',
                                     b'b0', b'a1']
    assert not schedule.finished
    assert (schedule.bag_time_ns(230 * MS) - T0) // MS == 30  # 30 ms into the third pass


def test_paused_time_stands_still_and_resumes_where_it_stood(bag):
    schedule = Schedule(open_bag(bag), now_ns=0, paused=True)
    assert drain(schedule, 10**12) == [] and schedule.wait_ns(10**12) is None
    schedule.set_paused(False, 500 * MS)  # resumed half a second later: the bag starts now
    assert messages_only(drain(schedule, 510 * MS)) == [(0, '/a', b'a0'), (10, '/b', b'b0')]
    schedule.set_paused(True, 520 * MS)  # 20 ms into the bag
    assert drain(schedule, 900 * MS) == [] and schedule.bag_time_ns(900 * MS) == T0 + 20 * MS
    schedule.set_paused(False, 1000 * MS)
    assert schedule.wait_ns(1000 * MS) == 5 * MS  # the tick at 25 ms, then a1 at 30 ms
    assert messages_only(drain(schedule, 1010 * MS)) == [(30, '/a', b'a1')]


def test_a_bag_without_a_clock_gets_ticks_of_its_log_time_at_40_hz_before_their_messages(bag):
    played = open_bag(bag)
    assert not played.own_clock
    events = drain(Schedule(played, now_ns=0), 10**12)
    ticks = [d for d in events if d.data is None]
    assert [d.topic for d in ticks] == [CLOCK_TOPIC] * 5
    assert [(d.bag_ns - T0) // MS for d in ticks] == [0, 25, 50, 75, 100]
    assert events[0].data is None and events[-1].data is not None  # tick first at an instant
    fast = drain(Schedule(played, now_ns=0, rate=2.0), 10**12)
    assert sum(d.data is None for d in fast) == 3  # 40 Hz of player time: 0, 50, 100 ms


def test_a_bag_with_its_own_clock_replays_it_and_no_other(tmp_path):
    clocked = write_bag(tmp_path / 'clocked', [(0, '/clock', b'c0'), (0, '/s', b's0'),
                                               (1, '/clock', b'c1'), (1, '/s', b's1')],
                        types={'/clock': 'rosgraph_msgs/msg/Clock'})
    played = open_bag(clocked)
    assert played.own_clock
    events = drain(Schedule(played, now_ns=0), 10**12)
    assert [(d.topic, d.data) for d in events] == [('/clock', b'c0'), ('/s', b's0'),
                                                   ('/clock', b'c1'), ('/s', b's1')]
    assert open_bag(clocked, ['/s']).own_clock  # left out, not replaced by a clock of log time


def test_the_offered_qos_matches_every_reader_the_recorded_writers_matched():
    assert offered_qos(qos_yaml([RECORDED]), 'x') == QosSpec(
        depth=1000, reliable=True, transient_local=True, keep_all=True)
    assert offered_qos(qos_yaml([BEST_EFFORT]), 'x') == QosSpec(depth=1000, reliable=False)
    assert offered_qos(qos_yaml([BEST_EFFORT, RECORDED]), 'x').reliable
    known = dict(BEST_EFFORT, history='keep_last', depth=7)
    assert offered_qos(qos_yaml([known]), 'x') == QosSpec(depth=7, reliable=False)
    # rosbag2 before Jazzy wrote the rmw enums' integers
    old = '- history: 1\n  depth: 5\n  reliability: 1\n  durability: 2\n'
    assert offered_qos(old, 'x') == QosSpec(depth=5, reliable=True)
    assert offered_qos('', 'x') == QosSpec(depth=10, reliable=True)
    with pytest.raises(PlayError, match='^x: offered_qos_profiles is not rosbag2 QoS YAML'):
        offered_qos('history: [', 'x')


def foreign(path: Path, profile: str = 'ros2', encoding: str = 'cdr',
            schema_encoding: str = 'ros2msg', name: str = 'std_msgs/msg/String') -> Path:
    """Write one message into a bare MCAP file, as another recorder might."""
    with path.open('wb') as stream:
        writer = Writer(stream)
        writer.start(profile=profile, library='elsewhere 2.0')
        schema = writer.register_schema(name, schema_encoding, b'string data')
        channel = writer.register_channel('/t', encoding, schema, {})
        writer.add_message(channel, log_time=T0, data=b'\0\1\0\0', publish_time=T0)
        writer.finish()
    return path


@pytest.mark.parametrize('make, reason', [
    (lambda d: d / 'missing', 'no such file or directory'),
    (lambda d: (d / 'x.mcap').write_text('{"not": "a bag"}') and d / 'x.mcap',
     'not an MCAP file'),
    (lambda d: foreign(d / 'f.mcap', profile='ros1'), "MCAP profile 'ros1', not ros2: not a "
     'ROS 2 bag (written by elsewhere 2.0)'),
    (lambda d: foreign(d / 'f.mcap', encoding='json'), "message encoding 'json', not cdr"),
    (lambda d: foreign(d / 'f.mcap', schema_encoding='jsonschema'),
     "schema 'std_msgs/msg/String' in 'jsonschema', not a ROS 2 type"),
    (lambda d: foreign(d / 'f.mcap', name='String'), "schema 'String' in 'ros2msg'"),
    (lambda d: foreign(d / 'f.mcap', name='std_srvs/srv/Trigger_Event'),
     'type std_srvs/srv/Trigger_Event is not a message type (pkg/msg/Type): service and '
     'action events are not replayed'),
])
def test_a_bag_of_another_recorder_is_refused_in_one_line(tmp_path, make, reason):
    with pytest.raises(BagReadError) as caught:  # PlayError, but for a path that is not there
        open_bag(make(tmp_path))
    assert reason in str(caught.value) and '\n' not in str(caught.value)


def test_a_bag_cut_short_is_sent_to_recover(bag):
    mcap = next(bag.glob('*.mcap'))
    mcap.write_bytes(mcap.read_bytes()[:-200])  # the summary and footer gone, as after kill -9
    with pytest.raises(PlayError, match='no summary, so cut short .* `hyperarm recover`'):
        open_bag(bag)


def test_a_type_not_installed_or_of_another_version_refuses_the_bag(bag):
    played = open_bag(bag)

    def missing(msg_type: str):
        raise ImportError(msg_type)
    with pytest.raises(PlayError, match=r'topic /a: type std_msgs/msg/String cannot be imported '
                       r'here \(its message package is not installed\)$'):
        check_types(played, missing)
    assert set(check_types(played, lambda t: t)) == {'/a', '/b'}
    ours = played.topics['/a'].type_hash
    assert ours.startswith('RIHS01_')
    check_hashes(played, {'/a': ours, '/b': None})  # an unknown local hash is no refusal
    with pytest.raises(PlayError, match='topic /a: std_msgs/msg/String has hash RIHS01_.* in '
                       'the bag, RIHS01_0 here: another version of the type'):
        check_hashes(played, {'/a': 'RIHS01_0'})


def test_only_the_named_topics_are_played_and_a_missing_one_is_refused(bag):
    played = open_bag(bag, ['/b'])
    assert set(played.topics) == {'/b'}
    assert [d.data for d in drain(Schedule(played, 0), 10**12) if d.data] == [b'b0', b'b1']
    with pytest.raises(PlayError, match='no topic /c in this bag'):
        open_bag(bag, ['/b', '/c'])


def test_the_command_refuses_a_bad_bag_in_one_line_before_it_joins_the_graph(tmp_path):
    proc = subprocess.run([sys.executable, '-m', 'hyperarm_control.ros.commands.play',
                           str(foreign(tmp_path / 'f.mcap', profile='ros1'))],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.startswith('hyperarm play: error: ') and proc.stderr.count('\n') == 1
    assert "profile 'ros1'" in proc.stderr
    usage = subprocess.run([sys.executable, '-m', 'hyperarm_control.ros.commands.play', 'b',
                            '--rate', '0'], capture_output=True, text=True, timeout=120)
    assert usage.returncode == 2 and usage.stderr.count('\n') == 1 and '--rate' in usage.stderr
