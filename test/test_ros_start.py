# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The nodes started by hand, as a user starts them: either order, seconds apart, no gating.

The default preset's arm is unstable in open loop. Started from q = 0 under the safe moment,
it can no longer be brought back after 1.25 s of that (issue 15, measured offline). Before
the simulator waited for a controller, a controller that came two seconds after the
simulator found an arm it could not recover. Each process gets the arguments launch gives it
(``-r __node:=NAME`` and the params file).
"""

from diagnostic_msgs.msg import DiagnosticArray
from hyperarm_control.law.presets import Preset
from hyperarm_control.law.stability import certify
from hyperarm_sim.interface import LOOP_QOS
import numpy as np
import pytest
from ros_harness import diagnostic_values, new_domain, node_process, probe, ROOT
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

pytestmark = pytest.mark.ros
GRAVITY = ROOT / 'params' / 'gravity.yaml'
NODES = {'sim': ('hyperarm_sim.ros.sim_node', 'hyperarm_sim'),
         'controller': ('hyperarm_control.ros.controller_node', 'hyperarm_controller')}
SIM_LOOP = 'hyperarm_sim: loop'
GAP_S = 2.0
"""Between the two starts [s]: an arm stepped from the start would be lost by then."""
E_INDEX = 2
"""e in the tracking vector [y, y_d, e, e_dot, V, tau, t]."""


def sim_status(diags: list) -> tuple[str, dict] | None:
    """Message and values of the simulator's newest loop status."""
    for msg in reversed(diags):
        values = diagnostic_values(msg, SIM_LOOP)
        if values is not None:
            return next(s.message for s in msg.status if s.name == SIM_LOOP), values
    return None


@pytest.fixture(scope='module')
def rest_e() -> float:
    """Return e at the rest of the default preset's closed loop, as certified offline."""
    preset = Preset.load('gravity')
    return certify(preset.model, preset.law).equilibrium.closed_loop_final_e


@pytest.mark.parametrize('first', ['sim', 'controller'])
def test_started_by_hand_in_either_order_seconds_apart_the_loop_closes_from_rest(
        first, rest_e):
    second = 'controller' if first == 'sim' else 'sim'
    domain = new_domain()

    def start(which: str):
        module, name = NODES[which]
        return node_process(domain, module, GRAVITY, ros_args=('-r', f'__node:={name}'),
                            **({'diagnostics_period': 0.1} if which == 'sim' else {}))
    with probe(domain) as p:
        diags = p.record(DiagnosticArray, '/diagnostics')
        states = p.record(JointState, '/hyperarm/state', LOOP_QOS)
        tracking = p.record(Float64MultiArray, '/hyperarm/tracking')
        with start(first):
            p.spin_until(lambda: NODES[first][1] in p.node.get_node_names(), 60, first)
            p.spin_for(GAP_S)
            if first == 'sim':  # alone, it offers its initial state and lets no time pass
                p.spin_until(lambda: sim_status(diags) is not None, 10, 'its diagnostics')
                message, values = sim_status(diags)
                assert message.startswith('waiting for a controller')
                assert values['sim_time_s'] == '0' and values['ticks'] == '0'
                assert len(states) > 10  # offered again and again: tools and controllers see it
                assert not np.any([s.position for s in states[-100:]])  # q = 0, the start
            with start(second):
                # offline, |e - e*| stays below 0.0034 from t = 4 s on, with e(0) = -0.617; a
                # free run on a busy machine catches up late periods, so allow it time
                def at_rest() -> bool:
                    status = sim_status(diags)
                    return bool(tracking) and status is not None and abs(
                        tracking[-1].data[E_INDEX] - rest_e) < 0.005 and float(
                        status[1]['sim_time_s']) >= 4.0
                p.spin_until(at_rest, 90, lambda: f'the loop at rest (e against {rest_e:.5f}: '
                             f'{tracking[-1].data[E_INDEX] if tracking else None}; '
                             f'{sim_status(diags)})')
                message, values = sim_status(diags)
                assert message == 'running' and values['diverged'] == 'false'
                assert values['recovery_window_exceeded'] == '0'
