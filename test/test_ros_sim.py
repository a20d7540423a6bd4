# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The simulator node over DDS: topics and types, and its safety behaviour."""

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from hyperarm_control.law.presets import Preset
from hyperarm_sim.interface import LOOP_QOS
from hyperarm_sim.ros.node_support import qos_profile
from hyperarm_sim.wire.cdr_columns import ENCAPSULATION
import numpy as np
import pytest
from ros_harness import diagnostic_values, new_domain, node_process, output, probe, ROOT
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker

pytestmark = pytest.mark.ros
STABLE = ROOT / 'params' / 'stable.yaml'
SIM = 'hyperarm_sim.ros.sim_node'
CONTROLLER = 'hyperarm_control.ros.controller_node'


def sim_diagnostics(messages: list) -> list[dict]:
    return [v for v in (diagnostic_values(m, 'hyperarm_sim: loop') for m in messages) if v]


def test_topics_types_and_contents():
    domain = new_domain()
    preset = Preset.load('stable')
    with node_process(domain, SIM, STABLE, diagnostics_period=0.2), probe(domain) as p:
        states = p.record(JointState, '/hyperarm/state', LOOP_QOS)
        moments = p.record(WrenchStamped, '/hyperarm/tendon_moment', LOOP_QOS)
        markers = p.record(Marker, '/hyperarm/backbone')
        diags = p.record(DiagnosticArray, '/diagnostics')
        p.spin_until(lambda: len(states) > 50 and moments and markers and sim_diagnostics(diags),
                     30, 'every simulator topic')
        state = states[-1]
        assert list(state.name) == [f's_{i:03d}' for i in range(101)]
        q, effort = np.array(state.position), np.array(state.effort)
        assert len(state.velocity) == 101 and np.isfinite(q).all()
        # effort = EI q_s: centred differences inside, EI q_s(l) = tau at the tip
        ei, ds = preset.arm.bending_stiffness, preset.grid.spacing
        np.testing.assert_allclose(effort[1:-1], ei * (q[2:] - q[:-2]) / (2 * ds), rtol=1e-12)
        assert effort[0] == 0.0
        # no controller: the initial state is offered under the safe moment, tau_d
        assert moments[-1].wrench.torque.z == pytest.approx(-3.8)
        assert effort[-1] == pytest.approx(-3.8)
        marker = markers[-1]
        assert marker.type == Marker.LINE_STRIP and len(marker.points) == 101
        assert marker.header.frame_id == 'hyperarm_base'
        assert (marker.points[0].x, marker.points[0].z) == (0.0, 0.0)
        diag = sim_diagnostics(diags)[-1]
        assert float(diag['cfl_number']) == pytest.approx(0.1225, abs=1e-3)
        assert diag['ticks'] == '0' and diag['start'] == 'on_first_command'  # time waits
        assert not q.any()  # the initial shape of the preset


def publish_commands(p, values, period=0.002, stamp_ns=0, pub=None):
    """Send ``values`` as commands, on ``pub`` or a new writer; return the writer."""
    if pub is None:
        pub = p.node.create_publisher(WrenchStamped, '/hyperarm/tendon_moment_cmd',
                                      qos_profile(LOOP_QOS))
        p.spin_until(lambda: pub.get_subscription_count() > 0, 30, 'the simulator to subscribe')
    for value in values:
        msg = WrenchStamped()
        msg.header.stamp.sec = stamp_ns
        msg.wrench.torque.z = value
        pub.publish(msg)
        p.spin_for(period)
    return pub


def test_clamp_nonfinite_and_watchdog():
    domain = new_domain()
    # command_timeout long against the gaps between this probe's commands on a busy machine:
    # the watchdog must act only in the silence at the end.
    with node_process(domain, SIM, STABLE, tau_limit=2.0, command_timeout=2.0,
                      diagnostics_period=0.1, start='immediately'), probe(domain) as p:
        moments = p.record(WrenchStamped, '/hyperarm/tendon_moment', LOOP_QOS)
        diags = p.record(DiagnosticArray, '/diagnostics')
        # a command above the limit is clamped to it (the first ones may go out before the
        # simulator's reader knows this writer, so send until one lands)
        pub = publish_commands(p, [50.0] * 40)
        p.spin_until(lambda: publish_commands(p, [50.0] * 5, pub=pub) and moments and
                     moments[-1].wrench.torque.z == 2.0, 30, 'the clamped command')
        # a non-finite command is dropped and the last good one stays
        p.spin_until(lambda: publish_commands(p, [1.5] * 5, pub=pub) and
                     moments[-1].wrench.torque.z == 1.5, 30, 'the command 1.5')
        publish_commands(p, [math.nan, math.inf] * 10, pub=pub)
        assert moments[-1].wrench.torque.z == 1.5
        # so is one that is not a WrenchStamped's CDR at all
        for _ in range(5):
            pub.publish(ENCAPSULATION + bytes(8) + b'\xff\xff\xff\x7f')
            p.spin_for(0.002)
        p.spin_for(0.1)
        assert moments[-1].wrench.torque.z == 1.5
        p.spin_until(lambda: (seen := sim_diagnostics(diags)) and
                     int(seen[-1]['dropped_commands']) >= 25, 10, 'the drops to be counted')
        assert int(sim_diagnostics(diags)[-1]['clamped_commands']) > 0
        # silence: after command_timeout the safe moment (tau_d = -3.8) is held, and said
        p.node.destroy_publisher(pub)
        p.spin_until(lambda: moments[-1].wrench.torque.z == -2.0, 20,
                     'the safe moment, clamped to the limit')
        p.spin_until(lambda: any(s.level == DiagnosticStatus.WARN and 'watchdog' in s.message
                                 for s in diags[-1].status), 10, 'a watchdog warning')


def test_divergence_guard_stops_before_non_finite_values_and_reset_restarts():
    """The paper's own loop, with its controller: it diverges; both nodes stay up."""
    domain = new_domain()
    section4 = ROOT / 'params' / 'paper_section4.yaml'
    with node_process(domain, SIM, section4, diagnostics_period=0.1,
                      **{'initial.amplitude': 1.0}) as sim, \
            node_process(domain, CONTROLLER, section4) as controller, probe(domain) as p:
        states = p.record(JointState, '/hyperarm/state', LOOP_QOS)
        diags = p.record(DiagnosticArray, '/diagnostics')
        p.spin_until(lambda: any(s.level == DiagnosticStatus.ERROR for m in diags
                                 for s in m.status), 60, 'the divergence guard')
        p.spin_for(1.0)  # states sent before the error status may still be on their way
        count = len(states)
        p.spin_for(0.5)
        assert len(states) == count  # stepping and publishing stopped
        assert all(np.isfinite(s.position).all() and np.isfinite(s.velocity).all()
                   for s in states)
        client = p.node.create_client(Trigger, '/hyperarm_sim/reset')
        assert client.wait_for_service(timeout_sec=10)
        future = client.call_async(Trigger.Request())
        p.spin_until(future.done, 10, 'the reset service')
        assert future.result().success
        p.spin_until(lambda: len(states) > count + 20, 10, 'states after the reset')
        assert max(abs(x) for x in states[-1].position) < 10.0
        assert sim.poll() is None and controller.poll() is None


def test_bad_parameter_is_one_line_and_exit_2():
    domain = new_domain()
    with node_process(domain, SIM, STABLE, dt=0.05) as proc:
        proc.wait(60)
        out = output(proc)
    assert proc.returncode == 2
    assert out.strip() == ('hyperarm_sim: error: dt: must be below the CFL limit '
                           'ds/sqrt(EI/I_rho) = 0.00816497 s for 101 nodes (got 0.05)')
