# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The simulator's writers: what :class:`~hyperarm_sim.loop.sim_loop.SimLoop` publishes and asks.

This is the node's side of the loop's ``SimOutputs``: state, moment, backbone and, in
lockstep, /clock, sent as bytes rewritten in place (:mod:`hyperarm_sim.ros.sim_messages`);
the readers and writers the start gating counts; and the log. In lockstep the state, moment
and clock writers keep every sample, so a reliable reader that lags (a recorder) makes them
wait instead of losing states: a publish that a full history refuses goes again
(:func:`~hyperarm_sim.ros.node_support.publish_waiting`), and is counted.
"""

import time

from geometry_msgs.msg import WrenchStamped
from hyperarm_sim.interface import (BACKBONE, CLOCK, EVENT_QOS, LOCKSTEP_CLOCK_QOS, LOCKSTEP_QOS,
                                    LOOP_QOS, STATE, TENDON_MOMENT)
from hyperarm_sim.physics.model import ArmModel
from hyperarm_sim.physics.stepper import ArmState
from hyperarm_sim.ros.loop_thread import LoopThread
from hyperarm_sim.ros.node_support import publish_waiting, stamp_of
from hyperarm_sim.ros.sim_messages import SimMessages
from rclpy.node import Node
from rclpy.subscription import Subscription
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker


class SimWriters:
    """The simulator's publishers, its command subscription's writer count, and its log."""

    def __init__(self, node: Node, loop: LoopThread, model: ArmModel, lockstep: bool,
                 command: Subscription) -> None:
        self._node = node
        self._command = command
        self.lockstep = lockstep
        writer_qos = LOCKSTEP_QOS if lockstep else LOOP_QOS
        self._state = loop.publisher(JointState, STATE, writer_qos)
        self._moment = loop.publisher(WrenchStamped, TENDON_MOMENT, writer_qos)
        self._backbone = loop.publisher(Marker, BACKBONE, EVENT_QOS)
        self._clock = loop.publisher(Clock, CLOCK, LOCKSTEP_CLOCK_QOS) if lockstep else None
        self._messages = SimMessages(model)
        self.publish_waits = 0
        """Lockstep publishes refused by a full history, and sent again."""

    def publish_state(self, stamp_ns: int, state: ArmState, applied: float) -> int:
        """Send /clock in lockstep, the state, then the moment applied to it."""
        if self._clock is not None:
            self._send(self._clock, Clock(clock=stamp_of(stamp_ns)))
        data = self._messages.state(stamp_ns, state.q, state.v, applied)
        sent_ns = time.monotonic_ns()
        self._send(self._state, data)
        self._send(self._moment, self._messages.moment(stamp_ns, applied))
        return sent_ns

    def _send(self, publisher, message) -> None:
        if self.lockstep:  # keep-all writers: a reader that lags makes them wait, never drop
            self.publish_waits += publish_waiting(publisher, message, self._node.context)
        else:
            publisher.publish(message)

    def publish_backbone(self, stamp_ns: int, state: ArmState) -> None:
        """Send the backbone marker."""
        self._backbone.publish(self._messages.backbone(stamp_ns, state.q))

    def state_readers(self) -> int:
        """Count the readers of the state."""
        return self._state.get_subscription_count()

    def command_writers(self) -> int:
        """Count the writers of the command."""
        return self._command.get_publisher_count()

    def every_output_read(self) -> bool:
        """Whether state, moment, backbone and /clock each have a reader."""
        writers = [self._state, self._moment, self._backbone, self._clock]
        return all(w.get_subscription_count() for w in writers if w is not None)

    def log(self, level: str, text: str) -> None:
        """Log through the node's logger."""
        logger = self._node.get_logger()  # rclpy keys severity by call site: one line each
        if level == 'error':
            logger.error(text)
        elif level == 'warn':
            logger.warning(text)
        else:
            logger.info(text)
