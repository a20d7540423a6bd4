# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""Faults over real DDS: a node killed mid-run, and a second controller on the command topic."""

import signal
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from hyperarm_control.law.presets import Preset
from hyperarm_sim.interface import LOOP_QOS
import numpy as np
import pytest
from ros_harness import diagnostic_values, new_domain, node_process, probe, ROOT
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

pytestmark = pytest.mark.ros
STABLE = ROOT / 'params' / 'stable.yaml'
SIM, CONTROLLER = 'hyperarm_sim.ros.sim_node', 'hyperarm_control.ros.controller_node'
SIM_LOOP, CONTROL_LOOP = 'hyperarm_sim: loop', 'hyperarm_controller: control loop'


def latest(diags: list, name: str) -> tuple[int, str, dict] | None:
    """Level, message and values of the newest status called ``name``."""
    for msg in reversed(diags):
        for status in msg.status:
            if status.name == name:
                return status.level, status.message, diagnostic_values(msg, name)
    return None


def kill(proc) -> None:
    proc.send_signal(signal.SIGKILL)
    proc.wait(10)


def test_a_killed_controller_leaves_the_safe_moment_and_a_new_one_takes_over():
    domain = new_domain()
    preset = Preset.load('stable')
    safe = float(np.clip(preset.values['safe_moment'], -preset.values['tau_limit'],
                         preset.values['tau_limit']))
    with node_process(domain, SIM, STABLE, diagnostics_period=0.1) as sim, probe(domain) as p:
        moments = p.record(WrenchStamped, '/hyperarm/tendon_moment', LOOP_QOS)
        states = p.record(JointState, '/hyperarm/state', LOOP_QOS)
        tracking = p.record(Float64MultiArray, '/hyperarm/tracking')
        diags = p.record(DiagnosticArray, '/diagnostics')
        with node_process(domain, CONTROLLER, STABLE) as controller:
            p.spin_until(lambda: len(tracking) > 20, 60, 'the loop to close')
            p.spin_until(lambda: latest(diags, SIM_LOOP) and
                         latest(diags, SIM_LOOP)[2]['watchdog_active'] == 'false', 10,
                         'fresh commands')
            kill(controller)
            killed_at = time.monotonic()
            p.spin_until(lambda: moments and moments[-1].wrench.torque.z == safe, 10,
                         'the safe moment')
            held_after = time.monotonic() - killed_at
            p.spin_until(lambda: latest(diags, SIM_LOOP)[0] == DiagnosticStatus.WARN, 10,
                         'the watchdog warning')
            level, message, values = latest(diags, SIM_LOOP)
            assert 'watchdog' in message and values['watchdog_active'] == 'true'
        # the controller's own timeout is 0.1 s; the probe adds its spin and DDS latency
        assert held_after < 0.1 + 0.5
        count = len(states)
        p.spin_for(0.5)
        assert len(states) > count and all(np.isfinite(s.position).all() for s in states)
        tracked = len(tracking)
        with node_process(domain, CONTROLLER, STABLE):  # a new controller, same simulator
            p.spin_until(lambda: len(tracking) > tracked + 20, 60, 'tracking to resume')
            p.spin_until(lambda: latest(diags, SIM_LOOP)[2]['watchdog_active'] == 'false', 10,
                         'fresh commands again')
        assert sim.poll() is None


def test_a_killed_simulator_leaves_a_silent_controller_that_recovers_when_it_returns():
    domain = new_domain()
    with node_process(domain, CONTROLLER, STABLE, diagnostics_period=0.1) as controller, \
            probe(domain) as p:
        commands = p.record(WrenchStamped, '/hyperarm/tendon_moment_cmd', LOOP_QOS)
        diags = p.record(DiagnosticArray, '/diagnostics')
        with node_process(domain, SIM, STABLE) as sim:
            p.spin_until(lambda: len(commands) > 100, 60, 'commands')
            kill(sim)
        p.spin_until(lambda: latest(diags, CONTROL_LOOP) and
                     latest(diags, CONTROL_LOOP)[1].startswith('stale state'), 10,
                     'the stale-state warning')
        level, _, values = latest(diags, CONTROL_LOOP)
        assert level == DiagnosticStatus.WARN and float(values['state_age_s']) > 0.1
        count = len(commands)
        p.spin_for(1.0)
        assert len(commands) == count  # nothing is sent without a state
        with node_process(domain, SIM, STABLE):
            p.spin_until(lambda: len(commands) > count + 100, 60, 'commands again')
            p.spin_until(lambda: not latest(diags, CONTROL_LOOP)[1].startswith('stale'), 10,
                         'fresh states')
        assert controller.poll() is None


def test_a_second_command_publisher_is_reported_with_its_node():
    domain = new_domain()
    with node_process(domain, SIM, STABLE, diagnostics_period=0.1), \
            node_process(domain, CONTROLLER, STABLE), probe(domain) as p:
        diags = p.record(DiagnosticArray, '/diagnostics')
        # Discovery may tell of a writer before its node's name: wait for the name too.
        p.spin_until(lambda: latest(diags, SIM_LOOP) and
                     latest(diags, SIM_LOOP)[2]['command_publisher_nodes'] ==
                     '/hyperarm_controller', 60, 'the controller as the one command publisher')
        assert latest(diags, SIM_LOOP)[2]['command_publishers'] == '1'
        p.node.create_publisher(WrenchStamped, '/hyperarm/tendon_moment_cmd', 10)
        p.spin_until(lambda: latest(diags, SIM_LOOP)[2]['command_publisher_nodes'] ==
                     '/hyperarm_controller /probe', 10, 'the second publisher to be seen')
        level, message, values = latest(diags, SIM_LOOP)
        assert level == DiagnosticStatus.WARN and '2 publishers on the command topic' in message
        assert values['command_publishers'] == '2'
