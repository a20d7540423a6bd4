# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""Bags without DDS: writer against the independent rosbags reader, layouts, cuts, bad input."""

import json
from pathlib import Path
import shutil
import subprocess
import sys

from geometry_msgs.msg import WrenchStamped
from hyperarm_control.records.bag_reader import read_bag
from hyperarm_control.records.bag_writer import BagWriter, recover_bag
from hyperarm_sim.params import read_params_file, resolve_preset
from mcap.reader import make_reader
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import JointState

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


def analyze(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([EXE, 'analyze', *args], capture_output=True, text=True, timeout=120)


def one_line_error(proc: subprocess.CompletedProcess, *words: str) -> None:
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and 'Traceback' not in proc.stderr, proc.stderr
    assert lines[0].startswith('hyperarm analyze: error: ')
    assert all(w in lines[0] for w in words), lines[0]


def test_bad_bags_get_one_line_and_exit_code_2(tmp_path):
    one_line_error(analyze(str(tmp_path / 'missing')), 'no such file')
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
    assert report['latency_p50_ms'] == pytest.approx(0.3)
