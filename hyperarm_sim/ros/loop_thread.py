# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The control loop's own thread: a companion node, served on a thread of its own, for hot topics.

A node's executor waits on every entity of the node on each iteration (the parameter
services alone are six) and converts each message to Python objects. The loop's
subscriptions therefore live on a lean companion node (no parameter services, rosout or
type-description service), taken raw (``raw=True``) on this thread, which also runs the
loop's deadlines. The owner keeps parameters, services and slow timers, and owns the
loop's publishers, so ``ros2 node info`` lists what it offers.

The companion ignores the process's global arguments (``use_global_arguments=False``): the
``-r __node:=NAME`` that launch passes would otherwise give it the owner's name. Its topic
names are resolved by the owner, so the owner's namespace and remaps still apply.

Two ways serve the companion's subscriptions, chosen by ``HYPERARM_LOOP_WAIT``:
``rcl`` (the default) waits on rcl's wait set directly (:mod:`hyperarm_sim.ros.rcl_wait`,
the package's one use of rclpy internals); ``executor`` spins a SingleThreadedExecutor of
its own, public API only. The default falls back to ``executor`` where the internals are
missing.
"""

import os
import threading
import time
from typing import Callable

from hyperarm_sim.interface import QosSpec
from hyperarm_sim.ros import rcl_wait
from hyperarm_sim.ros.node_support import lean_publisher, qos_profile
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile
from rclpy.subscription import Subscription
from rclpy.type_description_service import START_TYPE_DESCRIPTION_SERVICE_PARAM

RawHandler = Callable[[bytes, dict], None]
"""
Called with a message's serialised bytes and rmw's message info.

The info holds 'source_timestamp' and 'received_timestamp' (system clock [ns]) and
'publication_sequence_number'.
"""

JOIN_TIMEOUT_S = 5.0
WAIT_ENV = 'HYPERARM_LOOP_WAIT'
WAYS = ('rcl', 'executor')


def loop_node_name(owner: str) -> str:
    """Name of the loop node of node ``owner``: hidden (leading '_') from ``ros2 node list``."""
    return f'_{owner}_loop'


def chosen_way() -> str:
    """Pick the way to serve the loop: ``HYPERARM_LOOP_WAIT``, else rcl's wait set."""
    way = os.environ.get(WAIT_ENV, '') or 'rcl'
    if way not in WAYS:
        raise ValueError(f'{WAIT_ENV} must be one of {", ".join(WAYS)} (got {way!r})')
    return way if way == 'executor' or rcl_wait.available() else 'executor'


class _ExecutorWaiter:
    """The public way: a SingleThreadedExecutor of the companion node alone."""

    def __init__(self, node: Node) -> None:
        self._executor = SingleThreadedExecutor(context=node.context)
        self._executor.add_node(node)
        self.handled = 0

    def serve(self, _subscriptions: list[Subscription], timeout_ns: int) -> None:
        handled = self.handled
        self._executor.spin_once(timeout_sec=None if timeout_ns < 0 else timeout_ns * 1e-9)
        while self.handled != handled:  # hand over whatever else is ready, then return
            handled = self.handled
            self._executor.spin_once(timeout_sec=0.0)

    def close(self) -> None:
        self._executor.shutdown(timeout_sec=0.0)


class LoopThread:
    """A lean companion node for the loop's subscriptions, and the thread that serves them."""

    def __init__(self, owner: Node, way: str | None = None) -> None:
        self.owner = owner
        self.way = way or chosen_way()
        self.node = Node(
            loop_node_name(owner.get_name()), namespace=owner.get_namespace(),
            context=owner.context, use_global_arguments=False,
            start_parameter_services=False, enable_rosout=False,
            parameter_overrides=[Parameter(START_TYPE_DESCRIPTION_SERVICE_PARAM, value=False)])
        self._wake = self.node.create_guard_condition(lambda: None)
        self._waiter = rcl_wait.RclWaiter(owner.context, self._wake) if self.way == 'rcl' \
            else _ExecutorWaiter(self.node)
        self._subscriptions: list[Subscription] = []
        self._thread: threading.Thread | None = None
        self._running = False
        self.failure: BaseException | None = None
        """What ended the loop if it was not a stop: the node's process then exits non-zero."""

    def publisher(self, msg_type, topic: str, qos: QosSpec | QoSProfile | int) -> Publisher:
        """Create a publisher of the owner that the loop publishes on (bytes or messages)."""
        return lean_publisher(self.owner, msg_type, topic, qos)

    def subscribe(self, msg_type, topic: str, qos: QosSpec | QoSProfile | int,
                  handler: RawHandler) -> Subscription:
        """
        Subscribe ``handler`` to ``topic``, resolved by the owner; it gets raw CDR.

        May be called while the loop runs, from another thread: the loop serves the new
        subscription from its next wake-up.
        """
        waiter = self._waiter

        def counted(data: bytes, info: dict) -> None:
            handler(data, info)
            if isinstance(waiter, _ExecutorWaiter):
                waiter.handled += 1
        subscription = self.node.create_subscription(
            msg_type, self.owner.resolve_topic_name(topic), counted, qos_profile(qos),
            raw=True)
        self._subscriptions = self._subscriptions + [subscription]  # the loop reads a copy
        self._wake.trigger()
        return subscription

    def start(self, next_deadline_ns: Callable[[], int | None] = lambda: None,
              on_deadline: Callable[[], None] | None = None) -> None:
        """
        Serve the subscriptions on a new thread, and call ``on_deadline`` when one passes.

        ``next_deadline_ns`` gives the next monotonic time [ns] at which ``on_deadline`` is
        due, or None for none (the default: a loop driven by messages only); it is asked
        again after every wake-up. Messages that arrived before a deadline are handed over
        before ``on_deadline`` runs.
        """
        self._running = True
        self._thread = threading.Thread(target=self._run, args=(next_deadline_ns, on_deadline),
                                        name=self.node.get_name(), daemon=True)
        self._thread.start()

    def wake(self) -> None:
        """Make the thread ask for its next deadline now (after a reset, say)."""
        self._wake.trigger()

    def stop(self) -> None:
        """Stop the thread, then destroy the companion node."""
        self._running = False
        if self._thread is not None:
            self._wake.trigger()
            self._thread.join(JOIN_TIMEOUT_S)
        self._waiter.close()
        self.node.destroy_node()

    def _run(self, next_deadline_ns, on_deadline) -> None:
        context = self.node.context
        try:
            while self._running:
                due = next_deadline_ns()
                timeout = -1 if due is None else max(0, due - time.monotonic_ns())
                self._waiter.serve(self._subscriptions, timeout)
                if due is not None and self._running and time.monotonic_ns() >= due:
                    on_deadline()
        except ExternalShutdownException:
            return  # the context was shut down: SIGINT, SIGTERM or a failure elsewhere
        except Exception as err:  # noqa: B902 - whatever it was, the process must not go on
            if not self._running or not context.ok():
                return  # stopping or shutting down: a wait or publish may fail on the way
            self.failure = err
            self.owner.get_logger().fatal(
                f'the control loop stopped: {type(err).__name__}: {err}')
            context.try_shutdown()
