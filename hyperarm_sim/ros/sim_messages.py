# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The simulator's outgoing messages, serialised once and rewritten in place at 1 kHz.

Each message is built with its real type once, serialised, and from then on only its stamp
and numbers change, at their CDR offsets (:mod:`hyperarm_sim.wire.raw_message`): building
and serialising a 101-node JointState in Python each period would cost more than stepping.
"""

from geometry_msgs.msg import Point, WrenchStamped
from hyperarm_sim.interface import BASE_FRAME, JOINT_NAME_FORMAT, TIP_FRAME
from hyperarm_sim.physics.kinematics import backbone, bending_moment
from hyperarm_sim.physics.model import ArmModel
from hyperarm_sim.wire.cdr_columns import (joint_state_layout, marker_points_layout,
                                           wrench_stamped_layout)
from hyperarm_sim.wire.raw_message import RawMessage
import numpy as np
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from visualization_msgs.msg import Marker


def state_template(nodes: int) -> JointState:
    """Build a JointState with one named entry per grid node, all zero."""
    zeros = np.zeros(nodes)
    return JointState(name=[JOINT_NAME_FORMAT.format(i) for i in range(nodes)],
                      position=zeros, velocity=zeros, effort=zeros)


def marker_template(model: ArmModel) -> Marker:
    """Build the backbone's LINE_STRIP in the base frame, one point per grid node."""
    marker = Marker(ns='hyperarm', id=0, type=Marker.LINE_STRIP, action=Marker.ADD,
                    points=[Point() for _ in range(model.nodes)])
    marker.header.frame_id = BASE_FRAME
    marker.pose.orientation.w = 1.0
    marker.scale.x = 0.01 * model.arm.length
    marker.color.r, marker.color.g, marker.color.b, marker.color.a = 0.1, 0.6, 0.9, 1.0
    return marker


class SimMessages:
    """State, applied moment and backbone of one arm, as CDR bytes ready to publish."""

    def __init__(self, model: ArmModel) -> None:
        self.model = model
        self._state = RawMessage(serialize_message(state_template(model.nodes)),
                                 joint_state_layout)
        self._moment = RawMessage(serialize_message(
            WrenchStamped(header=Header(frame_id=TIP_FRAME))), wrench_stamped_layout)
        self._marker = RawMessage(serialize_message(marker_template(model)),
                                  marker_points_layout)
        self._points = self._marker.fields['points'].reshape(-1, 3)

    def state(self, stamp_ns: int, q: np.ndarray, v: np.ndarray, applied: float) -> bytes:
        """JointState: q, q_t and EI q_s (the tip's is the applied moment)."""
        msg = self._state
        msg.set_stamp_ns(stamp_ns)
        msg.fields['position'][:] = q
        msg.fields['velocity'][:] = v
        msg.fields['effort'][:] = bending_moment(self.model, q, applied)
        return msg.serialized()

    def moment(self, stamp_ns: int, applied: float) -> bytes:
        """WrenchStamped: torque.z is the moment applied at the tip [N m]."""
        msg = self._moment
        msg.set_stamp_ns(stamp_ns)
        msg.fields['torque_z'][0] = applied
        return msg.serialized()

    def backbone(self, stamp_ns: int, q: np.ndarray) -> bytes:
        """Marker: the backbone r(s) in the x-z plane of the base frame."""
        self._points[:, 0], self._points[:, 2] = backbone(self.model, q)
        self._marker.set_stamp_ns(stamp_ns)
        return self._marker.serialized()
