# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The one place hyperarm uses rclpy internals: rcl's wait set over the loop's subscriptions.

rclpy's public executor builds its wait set anew on every iteration, in Python, and wraps
each message in a task, which adds to every state-to-command round trip
(``bench/bench_loop.py`` measures both paths in one run, docs/PERFORMANCE.md has the
figures). This waiter does what ``rclpy.wait_for_message`` does: one rcl wait set, reused,
and ``take_message`` straight into the subscription's callback. It touches exactly
``rclpy_implementation.WaitSet`` and a subscription handle's ``take_message`` and
``pointer``; test/test_ros_loop_thread.py fails loudly if an rclpy release changes them,
and :func:`available` lets the loop fall back to the public executor at run time.
"""

from contextlib import ExitStack

from rclpy.context import Context
from rclpy.guard_condition import GuardCondition
from rclpy.subscription import Subscription

try:
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
except ImportError:  # pragma: no cover - an rclpy without it: the executor path serves
    _rclpy = None


def available() -> bool:
    """Whether this rclpy has the internals the waiter uses."""
    return _rclpy is not None and hasattr(_rclpy, 'WaitSet')


class RclWaiter:
    """Waits on a set of raw subscriptions and a wake-up guard; hands messages over."""

    def __init__(self, context: Context, wake: GuardCondition) -> None:
        self._context = context
        self._wake = wake
        self._subscriptions: list[Subscription] = []
        self._wait_set = _rclpy.WaitSet(0, 1, 0, 0, 0, 0, context.handle)
        self._in_use = ExitStack()  # keeps the handles alive while the thread waits
        self._in_use.enter_context(wake.handle)

    def serve(self, subscriptions: list[Subscription], timeout_ns: int) -> None:
        """
        Wait up to ``timeout_ns`` (-1: no limit) for a message or a wake-up.

        Then hand every message that is ready to its subscription's callback as
        (bytes, message info).
        """
        if len(subscriptions) != len(self._subscriptions):
            for subscription in subscriptions[len(self._subscriptions):]:
                self._in_use.enter_context(subscription.handle)
            self._subscriptions = list(subscriptions)
            self._wait_set = _rclpy.WaitSet(len(subscriptions), 1, 0, 0, 0, 0,
                                            self._context.handle)
        wait_set = self._wait_set
        wait_set.clear_entities()
        for subscription in self._subscriptions:
            wait_set.add_subscription(subscription.handle)
        wait_set.add_guard_condition(self._wake.handle)
        wait_set.wait(timeout_ns)
        ready = wait_set.get_ready_entities('subscription')
        for subscription in self._subscriptions:
            if subscription.handle.pointer in ready:
                while (taken := subscription.handle.take_message(subscription.msg_type,
                                                                 True)) is not None:
                    subscription.callback(*taken)

    def close(self) -> None:
        """Release the handles."""
        self._in_use.close()
