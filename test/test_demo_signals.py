# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The demo holds SIGINT and SIGTERM while it stops what it started, then delivers the first."""

import os
import signal

from hyperarm_control.ros.demo import signals_held


def test_a_signal_while_held_reaches_the_old_handler_once_afterwards():
    seen: list[int] = []
    previous = {each: signal.signal(each, lambda signum, _: seen.append(signum))
                for each in (signal.SIGINT, signal.SIGTERM)}
    try:
        with signals_held():
            os.kill(os.getpid(), signal.SIGTERM)
            os.kill(os.getpid(), signal.SIGINT)
            assert seen == []  # the stop goes on
        assert seen == [signal.SIGTERM]  # the first, once
        assert signal.getsignal(signal.SIGINT) is not signal.SIG_IGN
        with signals_held():
            pass
        assert seen == [signal.SIGTERM]  # nothing held, nothing delivered
    finally:
        for each, handler in previous.items():
            signal.signal(each, handler)


def test_an_ignored_signal_stays_ignored():
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with signals_held():
            os.kill(os.getpid(), signal.SIGINT)
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, previous)
