# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The control loop's own thread: it waits on the loop's raw subscriptions and nothing else.

rclpy's executor rebuilds its wait set over every entity of a node on each iteration (the
parameter services alone are six) and converts each message to Python objects; at 1 kHz on
this 2-vCPU machine that put the state-to-command round trip at p50 1.05 ms, p99 3.7 ms.
A loop node of its own (hidden name, no parameter, type-description or rosout entities),
whose subscriptions no executor sees, waited on with rcl's wait set directly, as
``rclpy.wait_for_message`` does, and fed raw CDR, took the same round trip to p50 0.36 ms,
p99 0.57 ms (bench/bench_loop.py has the figures with the real nodes). Parameters, services
and the slow timers stay on the node proper, in its executor on the main thread.
"""

from contextlib import ExitStack
import threading
import time
from typing import Callable

from hyperarm_sim.ros.node_support import lean_publisher
from rclpy.guard_condition import GuardCondition
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.subscription import Subscription
from rclpy.type_description_service import START_TYPE_DESCRIPTION_SERVICE_PARAM

RawHandler = Callable[[bytes, dict], None]
"""
Called with a message's serialised bytes and rmw's message info.

The info holds 'source_timestamp' and 'received_timestamp' (system clock [ns]) and
'publication_sequence_number'.
"""

JOIN_TIMEOUT_S = 5.0


def loop_node_name(owner: str) -> str:
    """Name of the loop node of node ``owner``: hidden (leading '_') from ``ros2 node list``."""
    return f'_{owner}_loop'


def _taken_by_the_loop(_msg) -> None:
    raise AssertionError('a loop subscription is never spun by an executor')


class LoopThread:
    """A lean node for the loop's topics, and the thread that serves them."""

    def __init__(self, owner: Node) -> None:
        self.node = Node(
            loop_node_name(owner.get_name()), namespace=owner.get_namespace(),
            context=owner.context, start_parameter_services=False, enable_rosout=False,
            parameter_overrides=[Parameter(START_TYPE_DESCRIPTION_SERVICE_PARAM, value=False)])
        self._logger = owner.get_logger()
        self._handlers: list[tuple[Subscription, RawHandler]] = []
        self._wake = GuardCondition(None, None, owner.context)
        self._thread: threading.Thread | None = None
        self._running = False
        self.failure: BaseException | None = None
        """What ended the loop if it was not a stop: the node's process then exits non-zero."""

    def publisher(self, msg_type, topic: str, qos) -> Publisher:
        """Create a publisher the loop publishes on (raw bytes or messages)."""
        return lean_publisher(self.node, msg_type, topic, qos)

    def subscribe(self, msg_type, topic: str, qos, handler: RawHandler) -> Subscription:
        """
        Subscribe ``handler`` to ``topic``; it runs on the loop thread with raw CDR.

        May be called while the loop runs (from another thread): the loop serves the new
        subscription from its next wake-up.
        """
        subscription = self.node.create_subscription(msg_type, topic, _taken_by_the_loop, qos,
                                                     raw=True)
        self._handlers = self._handlers + [(subscription, handler)]  # the loop reads a copy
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
        """Stop the thread, then destroy the loop node."""
        self._running = False
        if self._thread is not None:
            self._wake.trigger()
            self._thread.join(JOIN_TIMEOUT_S)
        self._wake.destroy()
        self.node.destroy_node()

    def _run(self, next_deadline_ns, on_deadline) -> None:
        context = self.node.context
        handlers: list[tuple[Subscription, RawHandler]] = []
        wait_set = _rclpy.WaitSet(0, 1, 0, 0, 0, 0, context.handle)
        try:
            with ExitStack() as in_use:  # keeps the handles alive while the thread waits
                in_use.enter_context(self._wake.handle)
                while self._running:
                    if len(self._handlers) != len(handlers):
                        for subscription, _ in self._handlers[len(handlers):]:
                            in_use.enter_context(subscription.handle)
                        handlers = self._handlers
                        wait_set = _rclpy.WaitSet(len(handlers), 1, 0, 0, 0, 0,
                                                  context.handle)
                    due = next_deadline_ns()
                    timeout = -1 if due is None else max(0, due - time.monotonic_ns())
                    wait_set.clear_entities()
                    for subscription, _ in handlers:
                        wait_set.add_subscription(subscription.handle)
                    wait_set.add_guard_condition(self._wake.handle)
                    wait_set.wait(timeout)
                    ready = wait_set.get_ready_entities('subscription')
                    for subscription, handler in handlers:
                        if subscription.handle.pointer in ready:
                            self._drain(subscription, handler)
                    if due is not None and self._running and time.monotonic_ns() >= due:
                        on_deadline()
        except Exception as err:  # noqa: B902 - whatever it was, the process must not go on
            if not self._running or not context.ok():
                return  # stopping or shutting down: a wait or publish may fail on the way
            self.failure = err
            self._logger.fatal(f'the control loop stopped: {type(err).__name__}: {err}')
            context.try_shutdown()

    @staticmethod
    def _drain(subscription: Subscription, handler: RawHandler) -> None:
        while True:
            taken = subscription.handle.take_message(subscription.msg_type, True)
            if taken is None:
                return
            handler(*taken)
