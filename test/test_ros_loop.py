# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The controller node and the closed loop over DDS, with live tuning through SetParameters."""

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from hyperarm_control.law.closed_loop import run_closed_loop
from hyperarm_control.law.presets import Preset
from hyperarm_sim.interface import LOCKSTEP_QOS, LOOP_QOS, TRACKING_FIELDS
from hyperarm_sim.ros.node_support import qos_profile
from hyperarm_sim.wire.cdr_columns import ENCAPSULATION
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from ros_harness import new_domain, node_process, probe, ROOT
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

pytestmark = pytest.mark.ros
STABLE = ROOT / 'params' / 'stable.yaml'
SECTION4 = ROOT / 'params' / 'paper_section4.yaml'
SIM, CONTROLLER = 'hyperarm_sim.ros.sim_node', 'hyperarm_control.ros.controller_node'


def test_closed_loop_converges_on_the_stable_preset():
    domain = new_domain()
    preset = Preset.load('stable')
    with node_process(domain, SIM, STABLE), node_process(domain, CONTROLLER, STABLE), \
            probe(domain) as p:
        tracking = p.record(Float64MultiArray, '/hyperarm/tracking')
        p.spin_until(lambda: len(tracking) > 0, 60, 'the controller')
        p.spin_for(10.0)  # e settles at 1.25 1/s, the shape at 0.25 1/s
        assert tracking[-1].layout.dim[0].label == ','.join(TRACKING_FIELDS)
        y, y_d, e, e_dot, lyap, tau, stamp = tracking[-1].data
        assert stamp > tracking[0].data[6]
        assert y_d == pytest.approx(preset.law.y_desired)
        assert e == pytest.approx(y - y_d)
        predicted = 0.0130821  # hyperarm certify stable: predicted_final_e
        # From -0.617 to within 0.02 of the prediction. Not closer: over DDS the command
        # lands a period or two late, so the q(t, 0) term of (3.3) no longer cancels
        # exactly and the slowly decaying shape modes (0.25 1/s) leak into e.
        assert e == pytest.approx(predicted, abs=0.02)
        assert abs(e_dot) < 0.05 and lyap >= 0.0


def test_lockstep_equals_the_offline_run():
    domain = new_domain()
    duration = 1.0
    offline = run_closed_loop(Preset.load('stable'), duration).result.final
    with node_process(domain, SIM, STABLE, lockstep=True, stop_after=duration,
                      diagnostics_period=0.1), \
            node_process(domain, CONTROLLER, STABLE), probe(domain) as p:
        diags = p.record(DiagnosticArray, '/diagnostics')

        def finished() -> bool:
            return any(s.name == 'hyperarm_sim: loop' and s.message.startswith('finished')
                       for m in diags for s in m.status)
        p.spin_until(finished, 120, f'the lockstep run to reach t = {duration} s')
        # Subscribe only now: the transient-local writer still hands over the last state.
        states = p.record(JointState, '/hyperarm/state', LOCKSTEP_QOS)
        end = round(duration * 1e9)
        p.spin_until(lambda: any(s.header.stamp.sec * 10**9 + s.header.stamp.nanosec == end
                                 for s in states), 30, 'the final state')
        last = states[-1]
    assert last.header.stamp.sec == 1 and last.header.stamp.nanosec == 0
    np.testing.assert_allclose(np.array(last.position), offline.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.array(last.velocity), offline.v, rtol=0, atol=1e-12)


def double(name: str, value: float) -> Parameter:
    return Parameter(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                     double_value=value))


def boolean(name: str, value: bool) -> Parameter:
    return Parameter(name=name, value=ParameterValue(type=ParameterType.PARAMETER_BOOL,
                                                     bool_value=value))


def call(p, client, request):
    assert client.wait_for_service(timeout_sec=30)
    future = client.call_async(request)
    p.spin_until(future.done, 30, 'a service answer')
    return future.result()


def state_message(preset: Preset, q: np.ndarray, v: np.ndarray, stamp: int) -> JointState:
    msg = JointState(name=[f's_{i:03d}' for i in range(q.size)])
    msg.header.stamp.sec = stamp
    msg.position, msg.velocity = q.tolist(), v.tolist()
    return msg


def test_live_gains_through_set_parameters_and_malformed_states():
    """Exactly what ``ros2 param set /hyperarm_controller k1 ...`` does, then a command."""
    domain = new_domain()
    preset = Preset.load('paper_section4')
    with node_process(domain, CONTROLLER, SECTION4, diagnostics_period=0.2), \
            probe(domain) as p:
        setter = p.node.create_client(SetParameters, '/hyperarm_controller/set_parameters')
        getter = p.node.create_client(GetParameters, '/hyperarm_controller/get_parameters')
        # (3.4) needs k1 > c - lambda EI + eta = 11.3 for Section 4: 5 is refused
        result = call(p, setter, SetParameters.Request(parameters=[double('k1', 5.0)]))
        assert not result.results[0].successful
        reason = result.results[0].reason
        assert 'theorem1_k1' in reason and 'margin -6.29' in reason
        assert call(p, getter, GetParameters.Request(names=['k1'])).values[0].double_value == 18
        # outside the descriptor's hard range
        result = call(p, setter, SetParameters.Request(parameters=[double('k2', -1.0)]))
        assert not result.results[0].successful
        # arm constants are read-only on a running node
        result = call(p, setter, SetParameters.Request(
            parameters=[double('arm.bending_stiffness', 3.0)]))
        assert not result.results[0].successful
        # a good value is accepted and applies from the next state
        result = call(p, setter, SetParameters.Request(parameters=[double('k1', 25.0)]))
        assert result.results[0].successful
        commands = p.record(WrenchStamped, '/hyperarm/tendon_moment_cmd', LOOP_QOS)
        state_pub = p.node.create_publisher(JointState, '/hyperarm/state',
                                            qos_profile(LOOP_QOS))
        p.spin_until(lambda: state_pub.get_subscription_count() > 0, 30, 'the controller')
        rng = np.random.default_rng(8)
        q, v = rng.normal(size=101), rng.normal(size=101)
        bad_length = state_message(preset, q[:50], v[:50], 1)
        bad_value = state_message(preset, np.where(np.arange(101) == 7, math.nan, q), v, 2)
        not_cdr = ENCAPSULATION + bytes(8) + b'\xff\xff\xff\x7f'  # a 2 GB frame_id
        good = state_message(preset, q, v, 3)
        other_layout = state_message(preset, 2 * q, v, 4)
        other_layout.header.frame_id = 'a frame the simulator never sends'
        for msg in (bad_length, bad_value, not_cdr, good, other_layout):
            state_pub.publish(msg)
            p.spin_for(0.2)
        p.spin_until(lambda: len(commands) == 2, 10, 'the commands for the good states')
        assert [c.header.stamp.sec for c in commands] == [3, 4]  # none for the malformed ones
        law = preset.replace(k1=25.0).law
        assert commands[0].wrench.torque.z == pytest.approx(law(q, v), rel=1e-12)
        assert commands[1].wrench.torque.z == pytest.approx(law(2 * q, v), rel=1e-12)
        # with the gate off, a breaking value is accepted and flagged in diagnostics
        diags = p.record(DiagnosticArray, '/diagnostics')
        assert call(p, setter, SetParameters.Request(
            parameters=[boolean('enforce_gain_conditions', False)])).results[0].successful
        assert call(p, setter, SetParameters.Request(
            parameters=[double('k1', 5.0)])).results[0].successful

        def warned() -> bool:
            return any(s.level == DiagnosticStatus.WARN and 'enforcement off' in s.message
                       for m in diags for s in m.status)
        p.spin_until(warned, 10, 'a WARN diagnostic for the broken gains')
