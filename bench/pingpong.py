# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The floor under the loop's latency: the same messages over the same DDS, with no work done.

Two processes, run by bench/bench_loop.py on a private domain. ``ping`` sends a 101-node
JointState every millisecond from a :class:`~hyperarm_sim.ros.loop_thread.LoopThread`, as the
simulator does; ``echo`` answers each with a WrenchStamped carrying its stamp, as the
controller does, but computes nothing. ``ping`` keeps the same books as the simulator
(:class:`~hyperarm_sim.loop.loop_stats.LoopStats`) and prints them as one JSON line. What the
nodes add over this is what the physics, the law and their executors cost.

    .venv/bin/python bench/pingpong.py echo
    .venv/bin/python bench/pingpong.py ping --duration 60
"""

import argparse
import json
import signal
import threading
import time

from geometry_msgs.msg import WrenchStamped
from hyperarm_sim.interface import LOOP_QOS
from hyperarm_sim.loop.loop_stats import LoopStats
from hyperarm_sim.ros.loop_thread import LoopThread
from hyperarm_sim.wire.cdr_columns import joint_state_layout, wrench_stamped_layout
from hyperarm_sim.wire.raw_message import RawMessage, read_stamp_ns
import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import serialize_message
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState

NODES = 101
PERIOD_NS = 1_000_000
STATE, COMMAND = '/hyperarm_bench/state', '/hyperarm_bench/command'


def spin_until(owner: Node, event: threading.Event) -> None:
    """
    Spin the owner's executor until ``event``, as run_node spins a node's.

    With the loop's ``executor`` way this is where the messages are taken; with ``rcl`` it
    only waits, as a node's executor does beside its loop thread.
    """
    executor = SingleThreadedExecutor()
    executor.add_node(owner)
    while not event.is_set():
        executor.spin_once(timeout_sec=0.05)
    executor.remove_node(owner)


def echo() -> None:
    """Answer every state with a command that carries its stamp, until SIGINT/SIGTERM."""
    owner = Node('hyperarm_bench_echo')
    loop = LoopThread(owner)
    command = RawMessage(serialize_message(WrenchStamped()), wrench_stamped_layout)
    publisher = loop.publisher(WrenchStamped, COMMAND, LOOP_QOS)

    def answer(data: bytes, _info: dict) -> None:
        command.copy_stamp(data)
        publisher.publish(command.serialized())
    loop.subscribe(JointState, STATE, LOOP_QOS, answer)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    loop.start()
    spin_until(owner, stop)
    loop.stop()
    owner.destroy_node()


def ping(duration_s: float) -> dict:
    """Send a state every period for ``duration_s`` once the echo is there; return the books."""
    owner = Node('hyperarm_bench_ping')
    loop = LoopThread(owner)
    zeros = np.zeros(NODES)
    state = RawMessage(serialize_message(JointState(
        name=[f's_{i:03d}' for i in range(NODES)], position=zeros, velocity=zeros,
        effort=zeros)), joint_state_layout)
    publisher = loop.publisher(JointState, STATE, LOOP_QOS)
    stats = LoopStats()
    ticks = [0]
    start_ns = [0]
    done = threading.Event()
    loop.subscribe(WrenchStamped, COMMAND, LOOP_QOS,
                   lambda data, _info: stats.answered(read_stamp_ns(data),
                                                      time.monotonic_ns()))

    def next_deadline() -> int | None:
        return None if done.is_set() else start_ns[0] + (ticks[0] + 1) * PERIOD_NS

    def send() -> None:
        ticks[0] = max(ticks[0] + 1, (time.monotonic_ns() - start_ns[0]) // PERIOD_NS)
        if ticks[0] * PERIOD_NS >= duration_s * 1e9:
            done.set()
            return
        stamp = ticks[0] * PERIOD_NS
        state.set_stamp_ns(stamp)
        state.fields['position'][:] = np.sin(1e-9 * stamp)
        stats.published(stamp, time.monotonic_ns())
        publisher.publish(state.serialized())

    deadline = time.monotonic() + 30
    while publisher.get_subscription_count() < 1 or \
            owner.count_publishers(COMMAND) < 1:
        if time.monotonic() > deadline:
            raise SystemExit('pingpong: no echo on the domain after 30 s')
        time.sleep(0.01)
    time.sleep(1.0)  # let discovery settle in both directions
    start_ns[0] = time.monotonic_ns()
    loop.start(next_deadline, send)
    spin_until(owner, done)
    time.sleep(0.1)  # the last answers
    loop.stop()
    owner.destroy_node()
    p50, p99 = stats.percentiles_ms(50, 99)
    return {'latency_p50_ms': p50, 'latency_p99_ms': p99, 'latency_max_ms': stats.max_ms(),
            'answered': stats.answered_count, 'lost_commands': stats.lost}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('role', choices=('ping', 'echo'))
    parser.add_argument('--duration', type=float, default=60.0, help='[s, wall] (ping)')
    args = parser.parse_args()
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    try:
        if args.role == 'echo':
            echo()
        else:
            print(json.dumps(ping(args.duration)))
    finally:
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
