# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The ROS graph as ROS tools see it: names, namespaces, remaps and shutdown by signal.

The nodes are started with exactly what launch passes them: ``name=`` becomes the global
argument ``-r __node:=NAME``, ``namespace=`` becomes ``-r __ns:=/NS``, and a terminal's
Ctrl-C reaches the whole process group before launch sends each node a SIGINT of its own.
"""

import os
import signal
import time

from hyperarm_control.records.bag_reader import read_bag
from hyperarm_sim.interface import LOOP_QOS
import pytest
from ros_harness import new_domain, node_process, output, probe, ROOT
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

pytestmark = pytest.mark.ros
STABLE = ROOT / 'params' / 'stable.yaml'
SIM = 'hyperarm_sim.ros.sim_node'
CONTROLLER = 'hyperarm_control.ros.controller_node'
RECORDER = 'hyperarm_control.ros.recorder_node'
ROS_INTERNAL = {'/parameter_events', '/rosout'}


def graph_nodes(p) -> list[str]:
    """Fully qualified names of every node in the graph, hidden ones included."""
    return [f'{ns.rstrip("/")}/{name}' for name, ns in p.node.get_node_names_and_namespaces()]


def offered(p, name: str, namespace: str) -> set[str]:
    """List the topics a node publishes, as ``ros2 node info`` does."""
    return {topic for topic, _ in p.node.get_publisher_names_and_types_by_node(name, namespace)}


def subscribed(p, name: str, namespace: str) -> set[str]:
    """List the topics a node subscribes to."""
    return {topic for topic, _ in
            p.node.get_subscriber_names_and_types_by_node(name, namespace)}


def wait_for_nodes(p, names: set[str], timeout: float = 60.0) -> None:
    """Spin until every one of ``names`` (fully qualified) is in the graph."""
    p.spin_until(lambda: names <= set(graph_nodes(p)), timeout, f'the nodes {sorted(names)}')


def test_launch_names_are_unique_and_each_node_offers_its_topics():
    domain = new_domain()
    with node_process(domain, SIM, STABLE, ros_args=('-r', '__node:=arm_sim')), \
            node_process(domain, CONTROLLER, STABLE, ros_args=('-r', '__node:=arm_pd')), \
            probe(domain) as p:
        wait_for_nodes(p, {'/arm_sim', '/arm_pd'})
        p.spin_until(lambda: {'/hyperarm/state', '/hyperarm/tendon_moment',
                              '/hyperarm/backbone', '/diagnostics'} <= offered(p, 'arm_sim', '/')
                     and {'/hyperarm/tendon_moment_cmd', '/hyperarm/tracking'}
                     <= offered(p, 'arm_pd', '/'), 30, 'every topic on its owner')
        p.spin_for(1.0)
        names = graph_nodes(p)
        assert len(names) == len(set(names)), names  # `ros2 node list` warns on a repeat
        assert set(names) == {'/arm_sim', '/arm_pd', '/probe'}  # no hidden helper node
        # each node subscribes to what its logic reads, as `ros2 node info` and rqt_graph show
        assert subscribed(p, 'arm_sim', '/') - ROS_INTERNAL == {'/hyperarm/tendon_moment_cmd'}
        assert subscribed(p, 'arm_pd', '/') - ROS_INTERNAL == {'/hyperarm/state'}
        for topic, writer, reader in (('/hyperarm/state', 'arm_sim', 'arm_pd'),
                                      ('/hyperarm/tendon_moment_cmd', 'arm_pd', 'arm_sim')):
            assert [i.node_name for i in p.node.get_publishers_info_by_topic(topic)] == [writer]
            assert reader in [i.node_name for i in p.node.get_subscriptions_info_by_topic(topic)]


def test_a_namespace_moves_every_topic_and_service_and_a_remap_moves_one():
    domain = new_domain()
    with node_process(domain, SIM, STABLE, ros_args=('-r', '__ns:=/arm2')), \
            node_process(domain, CONTROLLER, STABLE,
                         ros_args=('-r', '__ns:=/arm2', '-r', 'hyperarm/tracking:=/seen/e')), \
            probe(domain) as p:
        wait_for_nodes(p, {'/arm2/hyperarm_sim', '/arm2/hyperarm_controller'})
        tracking = p.record(Float64MultiArray, '/seen/e')
        p.spin_until(lambda: tracking, 60, 'tracking on its remapped name')
        topics = {name for name, _ in p.node.get_topic_names_and_types()} - ROS_INTERNAL
        assert topics == {'/arm2/hyperarm/state', '/arm2/hyperarm/tendon_moment',
                          '/arm2/hyperarm/backbone', '/arm2/hyperarm/tendon_moment_cmd',
                          '/arm2/diagnostics', '/seen/e'}
        services = {name for name, _ in p.node.get_service_names_and_types()
                    if not name.startswith('/probe')}
        assert services and all(s.startswith('/arm2/') for s in services), services
        reset = p.node.create_client(Trigger, '/arm2/hyperarm_sim/reset')
        assert reset.wait_for_service(timeout_sec=10)
        future = reset.call_async(Trigger.Request())
        p.spin_until(future.done, 10, 'the namespaced ~/reset')
        assert future.result().success


def tracked_y_d(messages: list) -> set[float]:
    return {round(m.data[1], 9) for m in messages}


def test_two_arms_share_a_domain_without_crosstalk(tmp_path):
    domain = new_domain()
    arm1, arm2 = ('-r', '__ns:=/arm1'), ('-r', '__ns:=/arm2')
    with node_process(domain, SIM, STABLE, ros_args=arm1), \
            node_process(domain, CONTROLLER, STABLE, ros_args=arm1), \
            node_process(domain, RECORDER, STABLE, output=str(tmp_path / 'bag1'),
                         ros_args=arm1), \
            node_process(domain, SIM, STABLE, ros_args=arm2), \
            node_process(domain, CONTROLLER, STABLE, ros_args=arm2,
                         **{'desired.amplitude': 1.5}), \
            node_process(domain, RECORDER, STABLE, output=str(tmp_path / 'bag2'),
                         ros_args=arm2), \
            probe(domain) as p:
        one = p.record(Float64MultiArray, '/arm1/hyperarm/tracking')
        two = p.record(Float64MultiArray, '/arm2/hyperarm/tracking')
        p.spin_until(lambda: len(one) > 50 and len(two) > 50, 90, 'both arms tracking')
        # One writer per arm and topic. The probe's view of the graph can lag the data that
        # already flows between the arms' nodes: wait for it, then check there is no more.
        topics = [f'{ns}/hyperarm/{name}' for ns in ('/arm1', '/arm2')
                  for name in ('tendon_moment_cmd', 'state')]
        p.spin_until(lambda: all(p.node.count_publishers(t) >= 1 for t in topics), 30,
                     "every writer in the probe's graph")
        assert [p.node.count_publishers(t) for t in topics] == [1] * len(topics)
        assert len(tracked_y_d(one)) == 1 and len(tracked_y_d(two)) == 1
        assert tracked_y_d(one) != tracked_y_d(two)  # arm2's controller has its own q_d
        p.spin_for(1.5)  # a chunk flushed, parameters stored
    for ns, bag in (('/arm1', 'bag1'), ('/arm2', 'bag2')):
        topics = set(read_bag(tmp_path / bag).topics)
        assert topics and all(t.startswith(ns + '/') or t in ROS_INTERNAL for t in topics), \
            topics


@pytest.mark.parametrize('how', ['sigint', 'sigterm', 'group_sigint_then_launch_sigint'])
def test_every_node_ends_cleanly_on_the_signals_a_terminal_and_launch_send(tmp_path, how):
    domain = new_domain()
    with node_process(domain, SIM, STABLE, process_group=0) as sim, \
            node_process(domain, CONTROLLER, STABLE, process_group=sim.pid) as controller, \
            node_process(domain, RECORDER, STABLE, output=str(tmp_path / 'bag'),
                         process_group=sim.pid) as recorder, \
            probe(domain) as p:
        procs = (sim, controller, recorder)
        wait_for_nodes(p, {'/hyperarm_sim', '/hyperarm_controller', '/hyperarm_recorder'})
        tracking = p.record(Float64MultiArray, '/hyperarm/tracking', LOOP_QOS)
        p.spin_until(lambda: tracking, 60, 'the loop to run')
        if how == 'sigint':
            for proc in procs:
                proc.send_signal(signal.SIGINT)
        elif how == 'sigterm':
            for proc in procs:
                proc.send_signal(signal.SIGTERM)
        else:
            os.killpg(sim.pid, signal.SIGINT)  # Ctrl-C in the terminal
            time.sleep(0.1)
            for proc in procs:  # then launch's own SIGINT to each node
                if proc.poll() is None:
                    proc.send_signal(signal.SIGINT)
        codes = [proc.wait(20) for proc in procs]
        logs = [output(proc) for proc in procs]
    for code, log in zip(codes, logs):
        assert code == 0, log[-2000:]
        assert 'Traceback' not in log and 'KeyboardInterrupt' not in log, log[-2000:]
    assert 'wrote' in logs[2]  # the recorder finalised its bag
