# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""Bags without DDS: writer against the independent rosbags reader, layouts, cuts, bad input."""

import contextlib
import io
import json
from pathlib import Path
import random
import shutil
import subprocess
import sys

from geometry_msgs.msg import WrenchStamped
from hyperarm_control.cli import main
from hyperarm_control.records.analyze import analyze_bag, report_lines
from hyperarm_control.records.bag_reader import BagReadError, file_records, MAGIC, read_bag
from hyperarm_control.records.bag_writer import (BagWriter, message_definition, qos_yaml,
                                                 recover_bag)
from hyperarm_sim.config.params import read_params_file, resolve_preset
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import (AttachmentIndex, ChunkIndex, Message, MessageIndex, MetadataIndex,
                          SummaryOffset)
from mcap.stream_reader import StreamReader
from mcap.writer import Writer
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import JointState
from std_msgs.msg import String
import yaml

EXE = shutil.which('hyperarm', path=str(Path(sys.executable).parent))
NODES = 11
QOS = [{'history': 'keep_last', 'depth': 10, 'reliability': 'best_effort',
        'durability': 'volatile', 'deadline': {'sec': 0, 'nsec': 0},
        'lifespan': {'sec': 0, 'nsec': 0}, 'liveliness': 'automatic',
        'liveliness_lease_duration': {'sec': 0, 'nsec': 0},
        'avoid_ros_namespace_conventions': False}]
T0 = 1_700_000_000_000_000_000


def state(k: int, nodes: int = NODES, frame: str = '') -> bytes:
    msg = JointState(name=[f's_{i:03d}' for i in range(nodes)])
    msg.header.frame_id = frame
    msg.header.stamp.sec, msg.header.stamp.nanosec = k // 1000, (k % 1000) * 1_000_000
    msg.position = [0.1 * np.cos(0.01 * k) * (1 + i) for i in range(nodes)]
    msg.velocity = [-0.001 * np.sin(0.01 * k) * (1 + i) for i in range(nodes)]
    msg.effort = [float(i) for i in range(nodes)]
    return serialize_message(msg)


def command(k: int) -> bytes:
    msg = WrenchStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = k // 1000, (k % 1000) * 1_000_000
    msg.wrench.torque.z = -3.8 + 0.001 * k
    return serialize_message(msg)


def run_values() -> dict:
    values = read_params_file(resolve_preset('stable'))
    values['grid.nodes'] = NODES
    return values


def write_run(directory: Path, ticks: int, close: bool = True, flush_at: int | None = None,
              extra=()) -> BagWriter:
    """Write a synthetic 1 kHz run: states, their answers 0.3 ms later, and parameters."""
    bag = BagWriter(directory)
    bag.add_topic('/hyperarm/state', 'sensor_msgs/msg/JointState', QOS)
    bag.add_topic('/hyperarm/tendon_moment_cmd', 'geometry_msgs/msg/WrenchStamped', QOS)
    bag.add_parameters('/hyperarm_sim', run_values())
    for k in range(ticks):
        now = T0 + k * 1_000_000
        bag.write('/hyperarm/state', state(k), now, now, k + 1)
        bag.write('/hyperarm/tendon_moment_cmd', command(k), now + 300_000, now + 300_000, k + 1)
        for at, data in extra:
            if at == k:
                bag.write('/hyperarm/state', data, now + 1, now + 1)
        if flush_at is not None and k + 1 == flush_at:
            bag.flush()
    if close:
        bag.close()
    return bag


def mcap_file(directory: Path) -> Path:
    return next(Path(directory).glob('*.mcap'))


def in_file_order(directory: Path) -> list:
    """Return the messages in file order, as ``mcap doctor --strict-message-order`` reads them."""
    with mcap_file(directory).open('rb') as stream:
        return [m for _, _, m in make_reader(stream).iter_messages(log_time_order=False)]


def assert_ordered(directory: Path) -> list:
    """Assert log times never go back in the file and chunks do not overlap; return chunks."""
    log_times = [m.log_time for m in in_file_order(directory)]
    assert all(np.diff(log_times) >= 0), 'a message written before an older one'
    with mcap_file(directory).open('rb') as stream:
        chunks = sorted(make_reader(stream).get_summary().chunk_indexes,
                        key=lambda c: c.message_start_time)
    for before, after in zip(chunks, chunks[1:]):
        assert after.message_start_time >= before.message_end_time, 'chunks overlap'
    return chunks


def rosbags_count(directory: Path) -> int:
    with AnyReader([Path(directory)]) as reader:
        return sum(1 for _ in reader.messages())


def prefix_messages(directory: Path) -> list[Message]:
    """Return the messages a streaming reader gets from a bag cut short, up to the cut."""
    messages = []
    with mcap_file(directory).open('rb') as stream:
        try:
            for record in StreamReader(stream).records:
                if isinstance(record, Message):
                    messages.append(record)
        except McapError:
            pass
    return messages


MIXED = (('/hyperarm/state', 'sensor_msgs/msg/JointState'),
         ('/hyperarm/tendon_moment_cmd', 'geometry_msgs/msg/WrenchStamped'),
         ('/hyperarm/tendon_moment', 'geometry_msgs/msg/WrenchStamped'),
         ('/notes', 'std_msgs/msg/String'))


def mixed_bag(directory: Path, **kwargs) -> BagWriter:
    bag = BagWriter(directory, **kwargs)
    for name, msg_type in MIXED:
        bag.add_topic(name, msg_type, QOS)
    return bag


def mixed_messages(ticks: int, jitter_ns: int, seed: int = 1) -> list[tuple[str, bytes, int]]:
    """
    Make a 1 kHz run on every MIXED topic, in the order a recorder draining them hands it over.

    Each message is handed over up to ``jitter_ns`` after its log time (when its subscription
    received it), in the order of those hand-over times.
    """
    rng = random.Random(seed)
    made = []
    for k in range(ticks):
        now = T0 + k * 1_000_000
        made += [('/hyperarm/state', state(k, nodes=3), now),
                 ('/hyperarm/tendon_moment_cmd', command(k), now + 300_000),
                 ('/hyperarm/tendon_moment', command(k), now + 400_000)]
        if k % 10 == 0:
            made.append(('/notes', serialize_message(String(data=f'tick {k}')), now + 1))
    return sorted(made, key=lambda m: m[2] + rng.randrange(jitter_ns))


def test_messages_handed_over_out_of_order_are_written_in_order(tmp_path):
    handed = mixed_messages(2000, jitter_ns=8_000_000)
    log_times = [m[2] for m in handed]
    assert any(np.diff(log_times) < 0), 'the run must come out of order'
    bag = mixed_bag(tmp_path / 'run', chunk_size=4096)
    for k, (topic, data, log_ns) in enumerate(handed):
        bag.write(topic, data, log_ns, log_ns + 7, k)
    bag.close()
    assert bag.late_messages == 0
    chunks = assert_ordered(tmp_path / 'run')
    assert len(chunks) > 20
    written = in_file_order(tmp_path / 'run')
    assert [m.log_time for m in written] == sorted(log_times)
    assert all(m.publish_time == m.log_time + 7 for m in written)
    assert rosbags_count(tmp_path / 'run') == len(handed)
    info = yaml.safe_load((tmp_path / 'run' / 'metadata.yaml').read_text())
    info = info['rosbag2_bagfile_information']
    assert info['message_count'] == len(handed)
    assert info['starting_time']['nanoseconds_since_epoch'] == min(log_times)
    assert info['duration']['nanoseconds'] == max(log_times) - min(log_times)
    assert {t['topic_metadata']['name']: t['message_count']
            for t in info['topics_with_message_count']} == \
        {'/hyperarm/state': 2000, '/hyperarm/tendon_moment_cmd': 2000,
         '/hyperarm/tendon_moment': 2000, '/notes': 200}


def test_a_message_later_than_the_window_is_written_at_the_last_time_and_counted(tmp_path):
    bag = mixed_bag(tmp_path / 'run', reorder_window_ns=10_000_000)
    late = [T0 + 5_000_000, T0 + 150_000_000]
    for k in range(100):
        bag.write('/hyperarm/state', state(k, nodes=3), T0 + k * 1_000_000)
    bag.write('/notes', serialize_message(String(data='late')), late[0], late[0], 1)
    for k in range(100, 200):
        bag.write('/hyperarm/state', state(k, nodes=3), T0 + k * 1_000_000)
    bag.flush()  # writes every state, so nothing older can be put in its place after it
    bag.write('/notes', serialize_message(String(data='after the flush')), late[1], late[1], 2)
    bag.close()
    assert bag.late_messages == 2
    assert_ordered(tmp_path / 'run')
    written = in_file_order(tmp_path / 'run')
    assert len(written) == 202 == rosbags_count(tmp_path / 'run')
    notes = [at for at, m in enumerate(written) if m.channel_id != written[0].channel_id]
    assert [written[at].publish_time for at in notes] == late  # the true times are kept
    for at in notes:
        assert written[at].log_time == written[at - 1].log_time > written[at].publish_time
    assert notes[-1] == len(written) - 1
    info = yaml.safe_load((tmp_path / 'run' / 'metadata.yaml').read_text())
    assert info['rosbag2_bagfile_information']['message_count'] == 202


def test_flush_writes_out_the_reorder_buffer(tmp_path):
    handed = mixed_messages(500, jitter_ns=3_000_000)
    bag = mixed_bag(tmp_path / 'run')
    for topic, data, log_ns in handed[:1000]:
        bag.write(topic, data, log_ns)
    bag.flush()
    cut = tmp_path / 'cut'
    shutil.copytree(tmp_path / 'run', cut)  # what a kill -9 leaves just after the flush
    for topic, data, log_ns in handed[1000:]:
        bag.write(topic, data, log_ns)
    bag.close()
    before = sorted(m[2] for m in handed[:1000])
    assert [m.log_time for m in prefix_messages(cut)] == before
    assert 'message_count: 1000' in (cut / 'metadata.yaml').read_text()
    result = recover_bag(cut)
    assert result.messages == 1000 and result.error
    assert [m.log_time for m in in_file_order(cut)] == before
    assert_ordered(cut)
    assert rosbags_count(tmp_path / 'run') == len(handed)
    assert_ordered(tmp_path / 'run')


def test_recovery_puts_a_bag_from_an_older_writer_in_order(tmp_path):
    """A cut bag another writer wrote out of order, by more than the window, comes out sorted."""
    (tmp_path / 'old').mkdir()
    with (tmp_path / 'old' / 'old_0.mcap').open('wb') as stream:
        writer = Writer(stream, chunk_size=512)
        writer.start(profile='ros2')
        schema = writer.register_schema('std_msgs/msg/String', 'ros2msg',
                                        message_definition('std_msgs/msg/String').encode())
        channel = writer.register_channel('/notes', 'cdr', schema,
                                          {'offered_qos_profiles': qos_yaml(QOS)})
        times = [T0 + 1_000_000 * k for k in random.Random(2).sample(range(300), 300)]
        for k, log_ns in enumerate(times):
            writer.add_message(channel, log_ns, serialize_message(String(data=str(k))),
                               log_ns, k)
        writer.flush()  # and no summary: the writer was killed
    result = recover_bag(tmp_path / 'old')
    assert result.messages == 300 and result.error
    assert [m.log_time for m in in_file_order(tmp_path / 'old')] == sorted(times)
    assert_ordered(tmp_path / 'old')
    assert rosbags_count(tmp_path / 'old') == 300


def test_a_bag_reads_back_the_same_with_rosbags(tmp_path):
    write_run(tmp_path / 'run', 1500)
    ours = read_bag(tmp_path / 'run')
    states = ours.series['/hyperarm/state']
    with AnyReader([tmp_path / 'run']) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        types = {c.topic: c.msgtype for c in reader.connections}
        assert all(c.ext.offered_qos_profiles for c in reader.connections)
        theirs = [reader.deserialize(raw, con.msgtype) for con, _, raw in
                  reader.messages([c for c in reader.connections if c.topic ==
                                   '/hyperarm/state'])]
    assert counts == {t: info.count for t, info in ours.topics.items()} == \
        {'/hyperarm/state': 1500, '/hyperarm/tendon_moment_cmd': 1500}
    assert types == {t: info.msg_type for t, info in ours.topics.items()}
    np.testing.assert_array_equal(states.fields['position'],
                                  np.array([m.position for m in theirs]))
    np.testing.assert_array_equal(states.fields['velocity'],
                                  np.array([m.velocity for m in theirs]))
    np.testing.assert_array_equal(states.stamp_ns, [m.header.stamp.sec * 10**9 +
                                                    m.header.stamp.nanosec for m in theirs])
    assert ours.parameters['/hyperarm_sim']['grid.nodes'] == NODES
    with (tmp_path / 'run' / 'run_0.mcap').open('rb') as stream:
        reader = make_reader(stream)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        assert summary.statistics.message_count == 3000
        assert all(s.encoding == 'ros2msg' and s.name.count('/msg/') == 1
                   for s in summary.schemas.values())
        assert all(c.message_encoding == 'cdr' and c.metadata['topic_type_hash']
                   .startswith('RIHS01_') for c in summary.channels.values())
        assert {c.compression for c in summary.chunk_indexes} == {'zstd'}


def test_messages_off_the_common_layout_are_decoded_one_by_one_or_rejected(tmp_path):
    odd_frame = state(5, frame='elsewhere')  # other offsets, still a state of the arm
    too_short = state(6, nodes=NODES - 4)  # a state of another arm: rejected
    write_run(tmp_path / 'run', 20, extra=[(5, odd_frame), (6, too_short)])
    states = read_bag(tmp_path / 'run').series['/hyperarm/state']
    assert len(states) == 21 and states.rejected == 1
    with_odd = np.sort(states.stamp_ns)
    assert (with_odd == 5_000_000).sum() == 2
    rows = np.nonzero(states.stamp_ns == 5_000_000)[0]
    np.testing.assert_array_equal(states.fields['position'][rows[0]],
                                  states.fields['position'][rows[1]])
    # only some fields decoded: the same rows, the same values, on both paths
    some = read_bag(tmp_path / 'run', fields={'/hyperarm/state': {'velocity'}})
    part = some.series['/hyperarm/state']
    assert list(part.fields) == ['velocity'] and part.rejected == 1
    np.testing.assert_array_equal(part.stamp_ns, states.stamp_ns)
    np.testing.assert_array_equal(part.fields['velocity'], states.fields['velocity'])
    assert some.series['/hyperarm/tendon_moment_cmd'].fields.keys() == {'torque_z'}


def test_a_cut_bag_reads_its_flushed_part_and_recovers(tmp_path):
    bag = write_run(tmp_path / 'run', 900, close=False, flush_at=600)
    cut = tmp_path / 'cut'
    shutil.copytree(tmp_path / 'run', cut)  # what a kill -9 leaves: no summary, no footer
    bag.close()
    meta = (cut / 'metadata.yaml').read_text()
    assert 'message_count: 1200' in meta  # rewritten at the flush
    prefix = read_bag(cut)
    assert prefix.truncated and len(prefix.series['/hyperarm/state']) == 600
    result = recover_bag(cut)
    assert result.messages == 1200 and result.error
    with AnyReader([cut]) as reader:
        assert sum(c.msgcount for c in reader.connections) == 1200
    assert not read_bag(cut).truncated
    assert recover_bag(cut).error == ''  # complete now: left alone


def test_the_reader_gets_every_record_but_the_indexes_as_mcap_reads_them(tmp_path):
    write_run(tmp_path / 'run', 1500, flush_at=700)
    with mcap_file(tmp_path / 'run').open('rb') as stream:
        everything = list(StreamReader(stream, emit_chunks=True).records)
    with mcap_file(tmp_path / 'run').open('rb') as stream:
        assert stream.read(len(MAGIC)) == MAGIC
        ours = list(file_records(stream, mcap_file(tmp_path / 'run').stat().st_size))
        assert stream.read() == b''
    indexes = (AttachmentIndex, ChunkIndex, MessageIndex, MetadataIndex, SummaryOffset)
    assert ours == [r for r in everything if not isinstance(r, indexes)]
    assert len(ours) > 10 and len(everything) > len(ours)


def test_a_bag_cut_anywhere_reads_a_prefix_or_says_why(tmp_path):
    write_run(tmp_path / 'run', 300, flush_at=150)
    data = mcap_file(tmp_path / 'run').read_bytes()
    cut = tmp_path / 'cut' / 'cut_0.mcap'
    cut.parent.mkdir()
    counts = []
    for at in sorted({*range(0, len(data), len(data) // 50), *range(len(data) - 300, len(data))}):
        cut.write_bytes(data[:at])
        try:
            bag = read_bag(cut)
        except BagReadError:
            counts.append(0)
            continue
        assert bag.truncated
        counts.append(bag.message_count)
    assert counts == sorted(counts) and counts[-1] == 600
    assert recover_bag(cut.parent).messages == 600  # cut inside the summary
    assert rosbags_count(cut.parent) == 600


def analyze(*args: str) -> subprocess.CompletedProcess:
    """
    Run ``hyperarm analyze ARGS`` in this process, as its entry point would; return the outcome.

    In-process: a process start costs more CPU than most of these analyses. The executable
    itself is run by test_bad_bags_get_one_line_and_exit_code_2.
    """
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(['analyze', *args])
        except SystemExit as exit_:  # argparse's own exits
            code = exit_.code
    return subprocess.CompletedProcess(['hyperarm', 'analyze', *args], code, out.getvalue(),
                                       err.getvalue())


def one_line_error(proc: subprocess.CompletedProcess, *words: str) -> None:
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and 'Traceback' not in proc.stderr, proc.stderr
    assert lines[0].startswith('hyperarm analyze: error: ')
    assert all(w in lines[0] for w in words), lines[0]


def test_bad_bags_get_one_line_and_exit_code_2(tmp_path):
    one_line_error(subprocess.run([EXE, 'analyze', str(tmp_path / 'missing')],
                                  capture_output=True, text=True, timeout=120), 'no such file')
    (tmp_path / 'empty.mcap').write_bytes(b'')
    one_line_error(analyze(str(tmp_path / 'empty.mcap')), 'empty file')
    (tmp_path / 'notes.mcap').write_text('not a bag\n')
    one_line_error(analyze(str(tmp_path / 'notes.mcap')), 'not an MCAP file')
    (tmp_path / 'dir').mkdir()
    one_line_error(analyze(str(tmp_path / 'dir')), 'no .mcap file')
    write_run(tmp_path / 'run', 50)
    head = (tmp_path / 'run' / 'run_0.mcap').read_bytes()[:40]
    (tmp_path / 'head.mcap').write_bytes(head)
    one_line_error(analyze(str(tmp_path / 'head.mcap')), 'unreadable MCAP')
    other = BagWriter(tmp_path / 'other')
    other.add_topic('/chatter', 'std_msgs/msg/String', QOS)
    other.close()
    one_line_error(analyze(str(tmp_path / 'other')), 'not a hyperarm run', '/chatter')


def test_a_cut_bag_is_analysed_with_a_warning(tmp_path):
    bag = write_run(tmp_path / 'run', 900, close=False, flush_at=600)
    shutil.copytree(tmp_path / 'run', tmp_path / 'cut')
    bag.close()
    proc = analyze(str(tmp_path / 'cut'), '--json')
    assert proc.returncode == 0, proc.stderr
    assert 'warning' in proc.stderr and 'hyperarm recover' in proc.stderr
    report = json.loads(proc.stdout)
    assert report['truncated'] and report['states'] == 600
    assert report['lost_commands'] == 0 and report['answered_states'] == 600
    assert report['answer_latency_p50_ms'] == pytest.approx(0.3)
    assert report['latency_p50_ms'] == report['answer_latency_p50_ms']  # the older key


def repeated_run(directory: Path, ticks: int = 100, flush_at: int | None = None,
                 close: bool = True) -> BagWriter:
    """
    Write a run whose state 50 is sent twice more, byte for byte, as a lockstep re-send is.

    State 10 comes again after state 11 too (not a repeat: another message came between),
    and a String note repeats itself (no stamp: a repeat of it is a message of its own).
    """
    bag = BagWriter(directory)
    bag.add_topic('/hyperarm/state', 'sensor_msgs/msg/JointState', QOS, drop_repeats=True)
    bag.add_topic('/hyperarm/tendon_moment_cmd', 'geometry_msgs/msg/WrenchStamped', QOS,
                  drop_repeats=True)
    bag.add_topic('/notes', 'std_msgs/msg/String', QOS)
    bag.add_parameters('/hyperarm_sim', run_values())
    note = serialize_message(String(data='same'))
    sequence = 0
    for k in range(ticks):
        now = T0 + k * 1_000_000
        copies = 3 if k == 50 else 1
        for copy in range(copies):  # a re-send 0.1 s later goes out before the answer
            sequence += 1
            assert bag.write('/hyperarm/state', state(k), now + copy, now + copy,
                             sequence) is (copy == 0)
        bag.write('/hyperarm/tendon_moment_cmd', command(k), now + 300_000, now + 300_000, k + 1)
        if k == 11:
            sequence += 1
            assert bag.write('/hyperarm/state', state(10), now + 1, now + 1, sequence)
        if k % 10 == 0:
            bag.write('/notes', note, now + 2, now + 2)
        if flush_at is not None and k + 1 == flush_at:
            bag.flush()
    if close:
        bag.close()
    return bag


def test_a_message_sent_again_is_kept_once_and_counted_where_every_reader_sees_it(tmp_path):
    bag = repeated_run(tmp_path / 'run')
    assert bag.repeats == {'/hyperarm/state': 2, '/hyperarm/tendon_moment_cmd': 0}
    custom = {'dropped_repeats': '2', 'dropped_repeats:/hyperarm/state': '2',
              'dropped_repeats:/hyperarm/tendon_moment_cmd': '0'}
    meta = yaml.safe_load((tmp_path / 'run' / 'metadata.yaml').read_text())
    assert meta['rosbag2_bagfile_information']['custom_data'] == custom
    with AnyReader([tmp_path / 'run']) as reader:  # rosbags: counts and custom_data
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert reader.readers[0].storage.metadata.custom == custom  # its metadata.yaml parse
        stamps = [m.header.stamp.nanosec for m in
                  (reader.deserialize(raw, con.msgtype) for con, _, raw in
                   reader.messages([c for c in reader.connections
                                    if c.topic == '/hyperarm/state']))]
    assert counts == {'/hyperarm/state': 101, '/hyperarm/tendon_moment_cmd': 100, '/notes': 10}
    assert stamps.count(50_000_000) == 1 and stamps.count(10_000_000) == 2
    with mcap_file(tmp_path / 'run').open('rb') as stream:  # mcap: the rosbag2 record too
        reader = make_reader(stream)
        summary = reader.get_summary()
        rosbag2 = next(m for m in reader.iter_metadata() if m.name == 'rosbag2')
    assert summary.statistics.message_count == 211
    assert yaml.safe_load(rosbag2.metadata['serialized_metadata'])['custom_data'] == custom
    ours = read_bag(tmp_path / 'run')
    assert ours.custom_data == custom and len(ours.series['/hyperarm/state']) == 101
    # Each state counts once: the two dropped copies, and the copy of state 10 in the bag.
    metrics, _ = analyze_bag(tmp_path / 'run')
    assert metrics['states'] == 100 and metrics['resent_states'] == 3
    assert metrics['answered_states'] == 100 and metrics['lost_commands'] == 0
    assert '100 states over 0.099 s (3 re-sent copies counted once)' in report_lines(metrics)[0]


def test_dropping_repeats_stops_for_a_topic_and_a_recovered_bag_keeps_the_counts(tmp_path):
    bag = BagWriter(tmp_path / 'two')
    bag.add_topic('/hyperarm/state', 'sensor_msgs/msg/JointState', QOS, drop_repeats=True)
    assert bag.write('/hyperarm/state', state(1), T0)
    assert not bag.write('/hyperarm/state', state(1), T0 + 1)
    bag.stop_dropping_repeats('/hyperarm/state')  # a second writer: equal bytes, two messages
    assert bag.write('/hyperarm/state', state(1), T0 + 2)
    bag.close()
    assert rosbags_count(tmp_path / 'two') == 2 and bag.repeats == {'/hyperarm/state': 1}
    live = repeated_run(tmp_path / 'run', flush_at=80, close=False)
    cut = tmp_path / 'cut'
    shutil.copytree(tmp_path / 'run', cut)  # killed after the flush at state 79
    live.close()
    assert recover_bag(cut).error
    meta = yaml.safe_load((cut / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['custom_data']['dropped_repeats:/hyperarm/state'] == '2'
    assert read_bag(cut).custom_data == meta['custom_data']
