# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""Faults over real DDS: a stalled or killed node, and a second controller on the command topic."""

import signal
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from hyperarm_control.law.presets import Preset
from hyperarm_control.law.stability import certify
from hyperarm_sim.interface import LOOP_QOS
import numpy as np
import pytest
from ros_harness import diagnostic_values, new_domain, node_process, output, probe, ROOT
from std_msgs.msg import Float64MultiArray

pytestmark = pytest.mark.ros
STABLE = ROOT / 'params' / 'stable.yaml'
GRAVITY = ROOT / 'params' / 'gravity.yaml'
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


@pytest.fixture(scope='module')
def gravity() -> Preset:
    """Load the default preset, whose arm is unstable in open loop."""
    return Preset.load('gravity')


def at_rest(tracking: list, preset: Preset, diags: list) -> bool:
    """Whether the latest e is within 0.005 of the certified rest e (e(0) is -0.617)."""
    rest = certify(preset.model, preset.law).equilibrium.closed_loop_final_e
    return bool(tracking) and abs(tracking[-1].data[2] - rest) < 0.005 \
        and latest(diags, SIM_LOOP) is not None


def test_with_hold_a_short_stall_recovers_and_a_long_one_is_reported_as_a_lost_arm(gravity):
    """SIGSTOP for 0.5 s, within the recovery window; then a kill, and a restart 3 s later."""
    domain = new_domain()
    window = gravity.values['recovery_window']
    assert 0.5 < window < 3.0
    safe = float(np.clip(gravity.values['safe_moment'], -gravity.values['tau_limit'],
                         gravity.values['tau_limit']))
    with node_process(domain, SIM, GRAVITY, diagnostics_period=0.1) as sim, \
            probe(domain) as p:
        moments = p.record(WrenchStamped, '/hyperarm/tendon_moment', LOOP_QOS)
        tracking = p.record(Float64MultiArray, '/hyperarm/tracking')
        diags = p.record(DiagnosticArray, '/diagnostics')
        with node_process(domain, CONTROLLER, GRAVITY) as controller:
            p.spin_until(lambda: at_rest(tracking, gravity, diags), 90, 'the loop at rest')
            events = int(latest(diags, SIM_LOOP)[2]['watchdog_events'])
            controller.send_signal(signal.SIGSTOP)  # a stall: GC, a busy CPU, a debugger
            p.spin_for(0.5)
            controller.send_signal(signal.SIGCONT)
            p.spin_until(lambda: int(latest(diags, SIM_LOOP)[2]['watchdog_events']) > events,
                         10, lambda: f'the stall seen by the watchdog ({latest(diags, SIM_LOOP)})')
            tracked = len(tracking)
            p.spin_until(lambda: len(tracking) > tracked + 50
                         and at_rest(tracking, gravity, diags),
                         60, 'the loop at rest again')
            level, _, values = latest(diags, SIM_LOOP)
            assert level == DiagnosticStatus.OK and values['recovery_window_exceeded'] == '0'
            assert values['diverged'] == 'false'

            kill(controller)
            killed_at = time.monotonic()
            p.spin_until(lambda: moments and moments[-1].wrench.torque.z == safe, 10,
                         'the safe moment')  # its timing is test_sim_loop's, on a fake clock
            p.spin_until(lambda: latest(diags, SIM_LOOP)[0] == DiagnosticStatus.ERROR, 10,
                         'the lost arm reported')
            level, message, values = latest(diags, SIM_LOOP)
            assert f'past the {window:g} s recovery window' in message
            assert values['recovery_window_exceeded'] == '1'
            p.spin_for(max(0.0, 3.0 - (time.monotonic() - killed_at)))
        with node_process(domain, CONTROLLER, GRAVITY):  # too late: the arm runs away
            p.spin_until(lambda: latest(diags, SIM_LOOP)[2]['diverged'] == 'true', 60,
                         'the divergence')
        assert sim.poll() is None
        assert "past the arm's recovery window" in output(sim)


def test_with_pause_a_controller_restarted_after_3_s_takes_the_arm_back(gravity):
    domain = new_domain()
    with node_process(domain, SIM, GRAVITY, diagnostics_period=0.1,
                      stale_commands='pause') as sim, probe(domain) as p:
        tracking = p.record(Float64MultiArray, '/hyperarm/tracking')
        diags = p.record(DiagnosticArray, '/diagnostics')
        with node_process(domain, CONTROLLER, GRAVITY) as controller:
            p.spin_until(lambda: at_rest(tracking, gravity, diags), 90, 'the loop at rest')
            kill(controller)
        p.spin_until(lambda: latest(diags, SIM_LOOP)[2]['paused'] == 'true', 10, 'the pause')
        paused_at = latest(diags, SIM_LOOP)[2]['sim_time_s']
        p.spin_for(3.0)
        level, message, values = latest(diags, SIM_LOOP)
        assert level == DiagnosticStatus.WARN and message.startswith('paused at')
        assert values['sim_time_s'] == paused_at  # time stood still
        tracked = len(tracking)
        with node_process(domain, CONTROLLER, GRAVITY):  # a new controller, same simulator
            p.spin_until(lambda: len(tracking) > tracked + 50
                         and at_rest(tracking, gravity, diags),
                         60, 'the loop at rest again')
            values = latest(diags, SIM_LOOP)[2]  # WARN: the killed one's writer lingers
            assert values['paused'] == 'false' and values['diverged'] == 'false'
            assert values['recovery_window_exceeded'] == '0'
            assert float(values['sim_time_s']) > float(paused_at)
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
