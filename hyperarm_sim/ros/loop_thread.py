# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The control loop's own thread, serving its owner node's hot subscriptions and deadlines.

A node's executor waits on every entity of the node on each iteration (the parameter
services alone are six) and converts each message to Python objects. The loop's
subscriptions therefore belong to a callback group that executors never run
(:class:`LoopCallbackGroup`): the owner's executor leaves them alone, and this thread takes
them raw (``raw=True``) and runs the loop's deadlines. They stay the owner's own
subscriptions, created by the owner with its namespace and remaps, so ``ros2 node info``
and rqt_graph show them under the node whose logic uses them. The owner keeps parameters,
services and slow timers.

Two ways serve the loop's subscriptions, chosen by ``HYPERARM_LOOP_WAIT``: ``rcl`` (the
default) waits on rcl's wait set directly (:mod:`hyperarm_sim.ros.rcl_wait`, the package's
one use of rclpy internals); ``executor`` uses the public API only: the subscriptions join
the owner's own executor, and this thread runs the deadlines alone. The default falls back
to ``executor`` where the internals are missing.
"""

import os
import threading
import time
from typing import Callable

from hyperarm_sim.interface import QosSpec
from hyperarm_sim.ros import rcl_wait
from hyperarm_sim.ros.node_support import lean_publisher, qos_profile
from rclpy.callback_groups import CallbackGroup, MutuallyExclusiveCallbackGroup
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile
from rclpy.subscription import Subscription

RawHandler = Callable[[bytes, dict], None]
"""
Called with a message's serialised bytes and rmw's message info.

The info holds 'source_timestamp' and 'received_timestamp' (system clock [ns]) and
'publication_sequence_number'.
"""

JOIN_TIMEOUT_S = 5.0
WAIT_ENV = 'HYPERARM_LOOP_WAIT'
WAYS = ('rcl', 'executor')


def chosen_way() -> str:
    """Pick the way to serve the loop: ``HYPERARM_LOOP_WAIT``, else rcl's wait set."""
    way = os.environ.get(WAIT_ENV, '') or 'rcl'
    if way not in WAYS:
        raise ValueError(f'{WAIT_ENV} must be one of {", ".join(WAYS)} (got {way!r})')
    return way if way == 'executor' or rcl_wait.available() else 'executor'


class LoopCallbackGroup(CallbackGroup):
    """The subscriptions and wake-up guard of a loop thread: no executor waits on them."""

    def can_execute(self, entity) -> bool:
        """Refuse everything: the loop thread serves these entities itself."""
        return False

    def beginning_execution(self, entity) -> bool:
        """Never begin: see :meth:`can_execute`."""
        return False

    def ending_execution(self, entity) -> None:
        """Nothing to release."""


class _DeadlineWaiter:
    """The public way: the owner's executor takes the messages; this waits for deadlines."""

    def __init__(self) -> None:
        self._woken = threading.Event()

    def wake(self) -> None:
        self._woken.set()

    def serve(self, _subscriptions: list[Subscription], timeout_ns: int) -> None:
        self._woken.wait(None if timeout_ns < 0 else timeout_ns * 1e-9)
        self._woken.clear()

    def close(self) -> None:
        self._woken.set()


class LoopThread:
    """The owner's hot subscriptions and deadlines, served on a thread of their own."""

    def __init__(self, owner: Node, way: str | None = None) -> None:
        self.owner = owner
        self.way = way or chosen_way()
        self.name = f'{owner.get_name()}_loop'
        """The thread's name, as debuggers and ``py-spy`` show it."""
        if self.way == 'rcl':
            self._group: CallbackGroup = LoopCallbackGroup()
            self._wake = owner.create_guard_condition(lambda: None, self._group)
            self._waiter = rcl_wait.RclWaiter(owner.context, self._wake)
        else:
            self._group = MutuallyExclusiveCallbackGroup()  # the owner's executor serves it
            self._waiter = _DeadlineWaiter()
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
        Subscribe the owner to ``topic`` for ``handler``, which gets raw CDR on this loop.

        May be called while the loop runs, from another thread: the loop serves the new
        subscription from its next wake-up.
        """
        callback = handler if self.way == 'rcl' else self._on_executor(handler)
        # No QoS-event handlers: the owner's executor, waiting on them beside the loop, woke
        # so often that it starved the loop thread of the interpreter.
        subscription = self.owner.create_subscription(
            msg_type, topic, callback, qos_profile(qos), callback_group=self._group,
            event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False), raw=True)
        self._subscriptions = self._subscriptions + [subscription]  # the loop reads a copy
        self.wake()
        return subscription

    def _on_executor(self, handler: RawHandler) -> RawHandler:
        """Wrap a handler for the owner's executor: a failure ends the loop, as on the thread."""
        def served(data: bytes, info: dict) -> None:
            try:
                handler(data, info)
            except Exception as err:  # noqa: B902 - whatever it was, the process must not go on
                self._fail(err)
            self._waiter.wake()  # the message may have moved the next deadline
        return served

    def _fail(self, err: BaseException) -> None:
        context = self.owner.context
        if not self._running or not context.ok():
            return  # stopping or shutting down: a wait or publish may fail on the way
        self.failure = err
        self.owner.get_logger().fatal(f'the control loop stopped: {type(err).__name__}: {err}')
        context.try_shutdown()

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
                                        name=self.name, daemon=True)
        self._thread.start()

    def wake(self) -> None:
        """Make the thread ask for its next deadline now (after a reset, say)."""
        if self.way == 'rcl':
            self._wake.trigger()
        else:
            self._waiter.wake()

    def stop(self) -> None:
        """Stop the thread and release the subscriptions; the owner destroys them."""
        self._running = False
        if self._thread is not None:
            self.wake()
            self._thread.join(JOIN_TIMEOUT_S)
        self._waiter.close()

    def _run(self, next_deadline_ns, on_deadline) -> None:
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
            self._fail(err)
