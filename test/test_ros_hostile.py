# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Hostile input to the real nodes over DDS: they stay up, and what they send stays bounded.

A second publisher on the command topic (a rogue controller) sends huge, non-finite,
subnormal and undecodable commands with random stamps and frame ids, while a second
publisher on the state topic sends states of random length and values to the controller.
The loop keeps running beside them.
"""

import math

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from hyperarm_control.law.presets import Preset
from hyperarm_sim.interface import LOOP_QOS, QosSpec, TIP_FRAME
from hyperarm_sim.ros.node_support import qos_profile
from hyperarm_sim.wire.cdr_columns import ENCAPSULATION
import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from ros_harness import diagnostic_values, new_domain, node_process, probe, ROOT
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

pytestmark = pytest.mark.ros
STABLE = ROOT / 'params' / 'stable.yaml'
SIM, CONTROLLER = 'hyperarm_sim.ros.sim_node', 'hyperarm_control.ros.controller_node'
DEEP = QosSpec(depth=1000, reliable=False)
"""The probe's readers: best effort matches the 1 kHz writers, deep so a busy probe drops less."""
HOSTILE_VALUES = (math.nan, math.inf, -math.inf, 1e308, -1.7e308, 5e-324, -5e-324, 0.0,
                  1e5, -1e5)


def hostile_commands(rng: np.random.Generator, count: int) -> list:
    out = []
    for k in range(count):
        if k % 7 == 6:  # not a WrenchStamped's CDR at all
            out.append(ENCAPSULATION + rng.bytes(int(rng.integers(0, 64))))
            continue
        msg = WrenchStamped()
        msg.header.stamp.sec = int(rng.integers(0, 2**31 - 1))
        msg.header.stamp.nanosec = int(rng.integers(0, 10**9))
        msg.header.frame_id = 'x' * int(rng.integers(0, 40))  # moves the CDR offsets
        msg.wrench.torque.z = float(HOSTILE_VALUES[k % len(HOSTILE_VALUES)])
        out.append(msg)
    return out


def hostile_states(rng: np.random.Generator, count: int) -> list:
    out = []
    for k in range(count):
        if k % 5 == 4:
            out.append(ENCAPSULATION + rng.bytes(int(rng.integers(0, 200))))
            continue
        n = int(rng.choice([0, 1, 50, 101, 101, 300]))
        values = rng.choice(HOSTILE_VALUES + (1.0, -2.0), size=(2, n))
        msg = JointState(position=values[0].tolist(), velocity=values[1].tolist())
        msg.name = [f's_{i:03d}' for i in range(n)]
        msg.header.stamp.sec = int(rng.integers(0, 100))
        out.append(msg)
    return out


def decoded(data: bytes) -> WrenchStamped | None:
    try:
        return deserialize_message(data, WrenchStamped)
    except Exception:  # noqa: B902 - the rogue's garbage: rclpy raises its own error types
        return None


def test_hostile_commands_and_states_leave_both_nodes_up_and_every_output_bounded():
    domain = new_domain()
    limit = Preset.load('stable').values['tau_limit']
    rng = np.random.default_rng(10)
    with node_process(domain, SIM, STABLE, diagnostics_period=0.2) as sim, \
            node_process(domain, CONTROLLER, STABLE, diagnostics_period=0.2) as controller, \
            probe(domain) as p:
        applied = p.record(WrenchStamped, '/hyperarm/tendon_moment', DEEP)
        raw_commands: list[bytes] = []  # the rogue's too, and undecodable ones: taken raw
        p.node.create_subscription(WrenchStamped, '/hyperarm/tendon_moment_cmd',
                                   raw_commands.append, qos_profile(DEEP), raw=True)
        tracking = p.record(Float64MultiArray, '/hyperarm/tracking')
        diags = p.record(DiagnosticArray, '/diagnostics')
        rogue = p.node.create_publisher(WrenchStamped, '/hyperarm/tendon_moment_cmd',
                                        qos_profile(LOOP_QOS))
        fake = p.node.create_publisher(JointState, '/hyperarm/state', qos_profile(LOOP_QOS))
        p.spin_until(lambda: tracking and rogue.get_subscription_count() > 0
                     and fake.get_subscription_count() > 0, 60, 'the loop and both readers')
        # A writer sees its reader before the reader knows the writer: wait until the
        # simulator counts the rogue among its command writers, and give the controller
        # as long to learn of the fake state writer.
        p.spin_until(lambda: any(diagnostic_values(m, 'hyperarm_sim: loop').get(
            'command_publishers') == '2' for m in diags
            if diagnostic_values(m, 'hyperarm_sim: loop')), 30, 'the simulator to see the rogue')
        p.spin_for(0.5)
        for command, state in zip(hostile_commands(rng, 300), hostile_states(rng, 300)):
            rogue.publish(command)
            fake.publish(state)
            p.executor.spin_once(timeout_sec=0.002)
        answered_before = len(tracking)
        p.spin_for(2.0)  # the loop goes on after the attack
        assert sim.poll() is None and controller.poll() is None
        assert len(tracking) > answered_before  # the controller still tracks the real arm

        def values(status: str) -> dict | None:
            return next((v for m in reversed(diags) if (v := diagnostic_values(m, status))),
                        None)
        seen = len(diags)
        p.spin_until(lambda: len(diags) > seen + 2 and values('hyperarm_sim: loop')
                     and values('hyperarm_controller: control loop'), 10,
                     "both nodes' diagnostics after the attack")
        sim_books, controller_books = values('hyperarm_sim: loop'), \
            values('hyperarm_controller: control loop')
    moments = np.array([m.wrench.torque.z for m in applied])
    sent = np.array([m.wrench.torque.z for m in map(decoded, raw_commands)
                     if m is not None and m.header.frame_id == TIP_FRAME])  # the controller's
    # The probe samples what it can keep up with; the simulator counts every tick itself.
    assert moments.size > 100 and np.isfinite(moments).all()
    assert int(sim_books['ticks']) > 2000
    assert np.abs(moments).max() <= limit
    assert sent.size > 100 and np.isfinite(sent).all() and np.abs(sent).max() <= limit
    assert int(sim_books['dropped_commands']) > 0 and int(sim_books['clamped_commands']) > 0
    assert sim_books['diverged'] == 'false'
    assert int(controller_books['rejected_states']) > 0
