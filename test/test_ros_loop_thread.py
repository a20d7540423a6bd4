# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The control loop's thread on a real rclpy context: messages, deadlines, failure."""

import time

from hyperarm_sim.ros.loop_thread import loop_node_name, LoopThread
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from ros_harness import new_domain, probe
from std_msgs.msg import String

pytestmark = pytest.mark.ros
QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


def test_raw_messages_deadlines_and_a_subscription_added_while_running():
    with probe(new_domain()) as p:
        loop = LoopThread(p.node)
        first, second, deadlines = [], [], []
        loop.subscribe(String, '/loop_test/a', QOS, lambda data, info: first.append((data, info)))
        start = time.monotonic_ns()
        period = 5_000_000
        loop.start(lambda: start + (len(deadlines) + 1) * period,
                   lambda: deadlines.append(time.monotonic_ns()))
        try:
            assert loop.node.get_name() == loop_node_name(p.node.get_name())
            pub_a = p.node.create_publisher(String, '/loop_test/a', QOS)
            p.spin_until(lambda: pub_a.get_subscription_count() == 1, 30, 'the loop reader')
            pub_a.publish(String(data='one'))
            p.spin_until(lambda: first, 10, 'the first message')
            data, info = first[0]
            assert data[8:12] == b'one\x00'  # CDR: encapsulation, length 4, the string
            assert info['source_timestamp'] > 0 and info['publication_sequence_number'] == 1
            loop.subscribe(String, '/loop_test/b', QOS, lambda data, info: second.append(data))
            pub_b = p.node.create_publisher(String, '/loop_test/b', QOS)
            p.spin_until(lambda: pub_b.get_subscription_count() == 1, 30, 'the late reader')
            pub_b.publish(String(data='two'))
            p.spin_until(lambda: second, 10, 'a message on the subscription added late')
            p.spin_for(0.2)
        finally:
            loop.stop()
        assert loop.failure is None
        late = [(t - start) - (k + 1) * period for k, t in enumerate(deadlines)]
        assert len(deadlines) >= 20 and min(late) >= 0  # never early


def test_a_failing_handler_ends_the_loop_and_shuts_the_context_down():
    with probe(new_domain()) as p:
        loop = LoopThread(p.node)

        def broken(data, info):
            raise RuntimeError('a bug in a handler')
        loop.subscribe(String, '/loop_test/c', QOS, broken)
        loop.start()
        pub = p.node.create_publisher(String, '/loop_test/c', QOS)
        deadline = time.monotonic() + 30
        while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
            time.sleep(0.01)
        pub.publish(String(data='boom'))
        while p.context.ok() and time.monotonic() < deadline:
            time.sleep(0.01)
        assert isinstance(loop.failure, RuntimeError)
        assert not p.context.ok()  # so the node's executor ends and run_node exits with 1
        loop.stop()
