# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""Messages written and read in place, checked against rclpy's own (de)serialisation."""

from geometry_msgs.msg import Point, WrenchStamped
from hyperarm_sim.wire.cdr_columns import (joint_state_layout, LayoutError, marker_points_layout,
                                           wrench_stamped_layout)
from hyperarm_sim.wire.raw_message import RawMessage, RawReader, read_stamp_ns
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from visualization_msgs.msg import Marker

NODES = 7
STAMP_NS = 1_797_000_000_123_456_789


def state_bytes(nodes: int = NODES, frame: str = 'hyperarm_base', values=None) -> bytes:
    values = np.zeros(nodes) if values is None else values
    return serialize_message(JointState(
        header=Header(frame_id=frame), name=[f's_{i:03d}' for i in range(nodes)],
        position=values, velocity=2 * values, effort=3 * values))


def test_a_rewritten_state_is_what_rclpy_decodes():
    msg = RawMessage(state_bytes(), joint_state_layout)
    q = np.linspace(-1.0, 1.0, NODES)
    msg.set_stamp_ns(STAMP_NS)
    msg.fields['position'][:] = q
    msg.fields['velocity'][:] = -q
    msg.fields['effort'][:] = q ** 2
    back = deserialize_message(msg.serialized(), JointState)
    assert (back.header.stamp.sec, back.header.stamp.nanosec) == divmod(STAMP_NS, 10 ** 9)
    assert back.header.frame_id == 'hyperarm_base' and back.name[-1] == f's_{NODES - 1:03d}'
    np.testing.assert_array_equal(back.position, q)
    np.testing.assert_array_equal(back.velocity, -q)
    np.testing.assert_array_equal(back.effort, q ** 2)
    assert read_stamp_ns(msg.serialized()) == STAMP_NS


def test_a_command_copies_the_stamp_it_answers():
    state = RawMessage(state_bytes(), joint_state_layout)
    state.set_stamp_ns(STAMP_NS)
    command = RawMessage(serialize_message(WrenchStamped(header=Header(frame_id='tip'))),
                         wrench_stamped_layout)
    command.copy_stamp(state.serialized())
    command.fields['torque_z'][0] = -3.8
    back = deserialize_message(command.serialized(), WrenchStamped)
    assert back.wrench.torque.z == -3.8 and back.wrench.force.z == 0.0
    assert back.header.frame_id == 'tip'
    assert back.header.stamp.sec * 10 ** 9 + back.header.stamp.nanosec == STAMP_NS


def test_negative_stamps_round_trip():
    command = RawMessage(serialize_message(WrenchStamped()), wrench_stamped_layout)
    command.set_stamp_ns(-1_500_000_000)
    back = deserialize_message(command.serialized(), WrenchStamped)
    assert (back.header.stamp.sec, back.header.stamp.nanosec) == (-2, 500_000_000)
    assert read_stamp_ns(command.serialized()) == -1_500_000_000


def test_marker_points_are_written_where_rclpy_reads_them():
    template = Marker(ns='hyperarm', type=Marker.LINE_STRIP, text='after the points',
                      points=[Point() for _ in range(NODES)])
    marker = RawMessage(serialize_message(template), marker_points_layout)
    xyz = np.random.default_rng(1).normal(size=(NODES, 3))
    marker.fields['points'][:] = xyz.ravel()
    back = deserialize_message(marker.serialized(), Marker)
    np.testing.assert_array_equal([[p.x, p.y, p.z] for p in back.points], xyz)
    assert back.text == 'after the points' and back.ns == 'hyperarm'


def test_the_reader_follows_a_change_of_layout():
    reader = RawReader(joint_state_layout)
    q = np.arange(NODES, dtype=float)
    np.testing.assert_array_equal(reader.fields(state_bytes(values=q))['position'], q)
    first = reader.layout
    np.testing.assert_array_equal(reader.fields(state_bytes(values=q + 1))['velocity'],
                                  2 * (q + 1))
    assert reader.layout is first  # same layout: nothing relearnt
    other = state_bytes(frame='a frame with a much longer name', values=-q)
    np.testing.assert_array_equal(reader.fields(other)['effort'], -3 * q)
    assert reader.layout is not first
    assert reader.fields(state_bytes(nodes=3, values=np.ones(3)))['position'].size == 3


@pytest.mark.parametrize('data', [b'', b'\x00\x01\x00\x00', b'\x01\x00\x00\x00' + bytes(60),
                                  state_bytes()[:-8]])
def test_bytes_that_are_no_state_raise_a_layout_error(data):
    with pytest.raises(LayoutError):
        RawReader(joint_state_layout).fields(data)
