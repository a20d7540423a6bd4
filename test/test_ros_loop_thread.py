# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The control loop's thread on a real rclpy context: messages, deadlines, failure."""

import time

from hyperarm_sim.ros import rcl_wait
from hyperarm_sim.ros.loop_thread import chosen_way, LoopThread, WAIT_ENV, WAYS
import pytest
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import QoSProfile, ReliabilityPolicy
from ros_harness import new_domain, probe
from std_msgs.msg import String

pytestmark = pytest.mark.ros
QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


@pytest.mark.parametrize('way', WAYS)
def test_raw_messages_deadlines_and_a_subscription_added_while_running(way):
    with probe(new_domain()) as p:
        loop = LoopThread(p.node, way)
        first, second, deadlines = [], [], []
        loop.subscribe(String, '/loop_test/a', QOS, lambda data, info: first.append((data, info)))
        start = time.monotonic_ns()
        period = 5_000_000
        loop.start(lambda: start + (len(deadlines) + 1) * period,
                   lambda: deadlines.append(time.monotonic_ns()))
        try:
            assert loop.way == way
            # the subscriptions are the owner's own: `ros2 node info` lists them under it
            subscribed = {topic for topic, _ in p.node.get_subscriber_names_and_types_by_node(
                p.node.get_name(), p.node.get_namespace())}
            assert '/loop_test/a' in subscribed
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


@pytest.mark.parametrize('way', WAYS)
def test_a_failing_handler_ends_the_loop_and_shuts_the_context_down(way):
    with probe(new_domain()) as p:
        loop = LoopThread(p.node, way)

        def broken(data, info):
            raise RuntimeError('a bug in a handler')
        loop.subscribe(String, '/loop_test/c', QOS, broken)
        loop.start()
        pub = p.node.create_publisher(String, '/loop_test/c', QOS)
        p.spin_until(lambda: pub.get_subscription_count() >= 1, 30, 'the loop reader')
        pub.publish(String(data='boom'))
        deadline = time.monotonic() + 30
        try:
            while p.context.ok() and time.monotonic() < deadline:
                p.executor.spin_once(timeout_sec=0.01)  # the executor way takes it here
        except ExternalShutdownException:
            pass  # the loop shut the context down under the spin, as run_node expects
        assert isinstance(loop.failure, RuntimeError)
        assert not p.context.ok()  # so the node's executor ends and run_node exits with 1
        loop.stop()


def test_the_rclpy_internals_of_the_rcl_way_are_still_there():
    """Fails loudly when an rclpy release moves what rcl_wait uses; the loop then falls back."""
    assert rcl_wait.available(), f'rclpy {rclpy.__file__}: no rclpy_implementation.WaitSet'
    for name in ('clear_entities', 'add_subscription', 'add_guard_condition', 'wait',
                 'get_ready_entities'):
        assert hasattr(rcl_wait._rclpy.WaitSet, name), name
    with probe(new_domain()) as p:
        sub = p.node.create_subscription(String, '/loop_test/d', lambda *_: None, QOS, raw=True)
        assert hasattr(sub.handle, 'take_message') and hasattr(sub.handle, 'pointer')
        assert sub.handle.take_message(String, True) is None  # nothing yet, and no error


def test_the_way_is_chosen_by_the_environment(monkeypatch):
    monkeypatch.setenv(WAIT_ENV, 'executor')
    assert chosen_way() == 'executor'
    monkeypatch.setenv(WAIT_ENV, 'rcl')
    assert chosen_way() == 'rcl'
    monkeypatch.delenv(WAIT_ENV)
    assert chosen_way() == 'rcl'
    monkeypatch.setenv(WAIT_ENV, 'fast')
    with pytest.raises(ValueError, match='HYPERARM_LOOP_WAIT must be one of rcl, executor'):
        chosen_way()
