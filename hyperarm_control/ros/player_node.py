# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The player node ``hyperarm_player``: a bag republished on its topics, without rosbag2.

``hyperarm play BAG`` and ``ros2 run hyperarm player_node --ros-args -p bag:=BAG`` run it.
Each topic gets one publisher with the QoS its recorded writers offered, and the recorded
bytes go out untouched, in log-time order and at the bag's timing, as
:class:`hyperarm_control.records.bag_player.Schedule` (ROS-free) says. A thread of the node
publishes and waits on a ``threading.Event`` until the next message is due, so the executor
stays free for ``~/pause`` (std_srvs/SetBool: true pauses, false resumes) and parameters.
At the end (without ``loop``) it waits for the reliable readers' acknowledgements, then
shuts its context down, so the process exits 0. docs/RECORDS.md says what it leaves out
compared with ``ros2 bag play``.
"""

import functools
import sys
import threading
import time

from hyperarm_control.records.bag_player import (check_hashes, check_types, CLOCK_TOPIC,
                                                 open_bag, Schedule)
from hyperarm_control.records.bag_reader import BagReadError
from hyperarm_sim.errors import ParameterError, require_positive
from hyperarm_sim.interface import EVENT_QOS
from hyperarm_sim.ros.node_support import (declare_read_only, lean_publisher, message_class,
                                           publish_waiting, run_node, stamp_of)
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from std_srvs.srv import SetBool

PLAYER_NODE = 'hyperarm_player'
ACK_TIMEOUT_S = 10.0
"""How long the end of a replay waits for reliable readers to acknowledge what they got."""


class BagRefused(ParameterError):
    """The ``bag`` parameter names a bag that cannot be replayed; one line, no name prefix."""

    def __init__(self, reason: str) -> None:
        ValueError.__init__(self, reason)
        self.name, self.rule, self.value = 'bag', reason, None


class PlayerNode(Node):
    """Republishes one bag; ends its context when the bag is done."""

    NODE_NAME = PLAYER_NODE

    def __init__(self, **kwargs) -> None:
        super().__init__(self.NODE_NAME, **kwargs)
        declare = functools.partial(declare_read_only, self)
        path = declare('bag', '', 'bag directory or .mcap file to replay')
        rate = declare('rate', 1.0, 'speed factor: 2.0 plays twice as fast')
        loop = declare('loop', False, 'start again from the first message at the end')
        paused = declare('start_paused', False, 'wait for ~/pause false before playing')
        topics = declare('topics', Parameter.Type.STRING_ARRAY,
                         'topics to replay (unset: every topic of the bag)')
        if not path:
            raise ParameterError('bag', 'is required (a bag directory or .mcap file)')
        rate = require_positive('rate', rate)
        try:
            self.bag = open_bag(path, topics)
            classes = check_types(self.bag, message_class)
            self._writers = {name: lean_publisher(self, cls, name, self.bag.topics[name].qos)
                             for name, cls in classes.items()}
            check_hashes(self.bag, {name: self._own_hash(name) for name in classes})
        except BagReadError as err:  # PlayError too
            raise BagRefused(str(err)) from None
        if not self.bag.own_clock:
            self._writers[CLOCK_TOPIC] = lean_publisher(self, Clock, CLOCK_TOPIC, EVENT_QOS)
        self.reliable = [self._writers[t.name] for t in self.bag.topics.values()
                         if t.qos.reliable]
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stopping = False
        self.sent = 0
        self.loop = self  # run_node reads ``loop.failure``: a failed replay exits 1
        self.failure: BaseException | None = None
        self.create_service(SetBool, '~/pause', self._on_pause)
        self.schedule = Schedule(self.bag, time.monotonic_ns(), rate, loop, paused)
        clock = 'its own clock' if self.bag.own_clock else f'{CLOCK_TOPIC} from log time'
        self.get_logger().info(
            f'playing {len(classes)} topics of {self.bag.path} at rate {rate:g}'
            f'{", looped" if loop else ""}, with {clock}'
            + (f'; paused: hyperarm call {self.get_fully_qualified_name()}/pause false'
               if paused else ''))
        self._thread = threading.Thread(target=self._play, name='hyperarm_player')
        self._thread.start()

    def _own_hash(self, topic: str) -> str | None:
        """Return this install's type hash of ``topic``, from this node's own publisher."""
        for info in self.get_publishers_info_by_topic(topic):
            if (info.node_name, info.node_namespace) == (self.get_name(), self.get_namespace()):
                digest = str(info.topic_type_hash)
                return None if digest == 'INVALID' else digest  # an rmw without type hashes
        return None

    def _on_pause(self, request: SetBool.Request, response: SetBool.Response
                  ) -> SetBool.Response:
        with self._lock:
            now = time.monotonic_ns()
            self.schedule.set_paused(request.data, now)
            at = self.schedule.bag_time_ns(now) - self.bag.start_ns
        self._wake.set()
        response.success = True
        response.message = f'{"paused" if request.data else "playing"} at {at * 1e-9:.6f} s ' \
            'into the bag'
        self.get_logger().info(response.message)
        return response

    def _play(self) -> None:
        try:
            while not self._stopping:
                self._wake.clear()  # before looking: a pause or resume from now on wakes us
                with self._lock:
                    now = time.monotonic_ns()
                    due = self.schedule.pop(now)
                    wait = None if due else self.schedule.wait_ns(now)
                    finished = self.schedule.finished
                if due is not None:
                    data = due.data if due.data is not None else Clock(clock=stamp_of(due.bag_ns))
                    publish_waiting(self._writers[due.topic], data, self.context,
                                    lambda: self._stopping)
                    self.sent += due.data is not None
                elif finished:
                    self._finish()
                    return
                else:
                    self._wake.wait(None if wait is None else wait * 1e-9)
        except Exception as err:  # noqa: B902 - logged, and the process exits 1
            if self.context.ok() and not self._stopping:
                self.failure = err
                self.get_logger().fatal(f'replay failed: {err}')
                self.context.try_shutdown()

    def _finish(self) -> None:
        """Wait for the reliable readers, say what was sent, and end the node's context."""
        unacked = sum(not p.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S))
                      for p in self.reliable)
        note = f' ({unacked} topics not acknowledged by every reader)' if unacked else ''
        print(f'{PLAYER_NODE}: replayed {self.sent} messages of {self.bag.path}{note}',
              file=sys.stderr)
        self.context.try_shutdown()

    def destroy_node(self) -> None:
        """Stop the replay thread first: it publishes on this node's behalf."""
        thread = getattr(self, '_thread', None)
        if thread is not None:
            self._stopping = True
            self._wake.set()
            if thread is not threading.current_thread():
                thread.join()
        super().destroy_node()


def play(bag: str, rate: float = 1.0, loop: bool = False, start_paused: bool = False,
         topics: list[str] | None = None, name: str = 'hyperarm play') -> int:
    """Replay ``bag`` in this process (``hyperarm play``); return the exit code."""
    try:  # a bag that cannot be read is refused before this process joins the graph
        open_bag(bag, topics)
    except BagReadError as err:
        print(f'{name}: error: {err}', file=sys.stderr)
        return 2
    overrides = [Parameter('bag', value=str(bag)), Parameter('rate', value=float(rate)),
                 Parameter('loop', value=loop), Parameter('start_paused', value=start_paused)]
    if topics:
        overrides.append(Parameter('topics', value=list(topics)))

    def player() -> PlayerNode:
        return PlayerNode(parameter_overrides=overrides)
    player.NODE_NAME = name  # the prefix of run_node's one-line error
    return run_node(player, args=[])


def main(args=None) -> None:
    """Entry point of ``ros2 run hyperarm player_node``."""
    sys.exit(run_node(PlayerNode, args))


if __name__ == '__main__':
    main()
