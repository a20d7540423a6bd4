# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The analysis node over DDS, with real nodes: a lockstep reset starts a new run."""

from contextlib import contextmanager
import json
import time
from typing import Iterator

from diagnostic_msgs.msg import DiagnosticArray
from hyperarm_control.law.closed_loop import run_closed_loop
from hyperarm_control.law.metrics import settling_time
from hyperarm_control.law.presets import Preset
from hyperarm_control.records.bag_reader import COMMAND_TOPIC
from hyperarm_control.records.run_analysis import fitted_decay_rate
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from ros_harness import diagnostic_values, new_domain, node_process, output, probe, ROOT
from std_srvs.srv import Trigger

pytestmark = pytest.mark.ros
STABLE = ROOT / 'params' / 'stable.yaml'
SIM, CONTROLLER = 'hyperarm_sim.ros.sim_node', 'hyperarm_control.ros.controller_node'
ANALYSIS = 'hyperarm_control.ros.analysis_node'
DURATION = 1.0
TUNED_K1 = 30.0


def call(p, client, request, what: str):
    assert client.wait_for_service(timeout_sec=30), what
    future = client.call_async(request)
    p.spin_until(future.done, 60, what)
    return future.result()


def assert_offline(report: dict, preset: Preset) -> None:
    """Check that ``report`` is that of one lockstep run of ``preset``: the offline run's."""
    offline = run_closed_loop(preset, DURATION).result
    assert report['states'] == offline.t.size == round(DURATION * 1000) + 1
    assert report['duration_s'] == pytest.approx(DURATION, abs=1e-12)
    assert report['final_e'] == pytest.approx(offline.e[-1], abs=1e-12)
    assert report['settling_time_s'] == pytest.approx(settling_time(offline.t, offline.e),
                                                      abs=1e-9)
    assert report['iae'] == pytest.approx(np.trapezoid(np.abs(offline.e), offline.t), rel=1e-9)
    decay = fitted_decay_rate(offline.t, offline.e)
    assert report['decay_rate'] == pytest.approx(decay, rel=1e-9, nan_ok=True)
    assert report['k1'] == preset.law.gains.k1
    assert report['answered_states'] == report['states'] and report['lost_commands'] == 0


@contextmanager
def analysis_and_controller(domain: int) -> Iterator[tuple]:
    """
    Start the analysis node and the controller; yield the analysis process and a probe.

    The analysis node subscribes to the commands once it sees the controller's writer. The
    commands are best effort and volatile: those sent before its reader is matched never
    reach it, so the simulator starts only after that (as the demo starts it after the
    recorder follows the controller). Its state reader is transient-local and misses nothing.
    """
    with node_process(domain, ANALYSIS, STABLE, params_file=str(STABLE)) as analysis, \
            node_process(domain, CONTROLLER, STABLE), probe(domain) as p:
        def following() -> bool:
            return any(info.node_name == 'hyperarm_analysis'
                       for info in p.node.get_subscriptions_info_by_topic(COMMAND_TOPIC))
        p.spin_until(following, 120, 'the analysis node to follow the controller')
        yield analysis, p


def test_a_lockstep_reset_starts_a_new_run_in_the_analysis():
    """
    A run, k1 changed, ``~/reset``, a second run: the report is the second run's alone.

    Without the new run, the second run's states (stamps 0 to 1 s again) would be merged
    with the first's, and the report would be the first run's.
    """
    domain = new_domain()
    with analysis_and_controller(domain) as (analysis, p):
        diagnostics = p.record(DiagnosticArray, '/diagnostics')

        def finished() -> bool:
            for msg in diagnostics:
                values = diagnostic_values(msg, 'hyperarm_sim: loop')
                if values is not None and values['ticks'] == str(round(DURATION * 1000)) \
                        and any(s.message.startswith('finished') for s in msg.status):
                    return True
            return False
        with node_process(domain, SIM, STABLE, lockstep=True, stop_after=DURATION,
                          wait_for_subscribers=2, diagnostics_period=0.1):
            p.spin_until(finished, 120, 'the first run to finish')
            setter = p.node.create_client(SetParameters, '/hyperarm_controller/set_parameters')
            result = call(p, setter, SetParameters.Request(parameters=[Parameter(
                name='k1', value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                double_value=TUNED_K1))]), 'k1')
            assert result.results[0].successful
            reset = p.node.create_client(Trigger, '/hyperarm_sim/reset')
            assert call(p, reset, Trigger.Request(), 'the reset').success
            diagnostics.clear()
            p.spin_until(finished, 120, 'the second run to finish')
            p.spin_for(0.5)  # the last states on their way to the analysis node
            report = p.node.create_client(Trigger, '/hyperarm_analysis/report')
            answer = call(p, report, Trigger.Request(), 'the report')
        assert answer.success, answer.message + output(analysis)
    got = json.loads(answer.message)
    assert got['runs'] == 2
    assert_offline(got, Preset.load(str(STABLE), [f'k1={TUNED_K1}']))
    assert got['parameter_changes'] == []  # in force from the start of the second run
    first = got['previous_run']
    assert_offline(first, Preset.load(str(STABLE)))
    assert first['final_e'] != pytest.approx(got['final_e'], rel=1e-6)


def test_a_free_run_reset_starts_a_new_run_from_the_initial_state_offered_again():
    """In free run the stamp is the clock: the reset shows as the initial state coming back."""
    domain = new_domain()
    with analysis_and_controller(domain) as (analysis, p):
        diagnostics = p.record(DiagnosticArray, '/diagnostics')

        def answered() -> int:
            values = [diagnostic_values(m, 'hyperarm_sim: loop') for m in diagnostics]
            return max((int(v['answered_commands']) for v in values if v), default=0)
        with node_process(domain, SIM, STABLE, wait_for_subscribers=2, diagnostics_period=0.2):
            p.spin_until(lambda: answered() > 1500, 120, 'the first run to get going')
            reset = p.node.create_client(Trigger, '/hyperarm_sim/reset')
            assert reset.wait_for_service(timeout_sec=30)
            before_reset = answered()
            reset_at = time.monotonic()
            assert call(p, reset, Trigger.Request(), 'the reset').success
            diagnostics.clear()
            p.spin_until(lambda: answered() > 1000, 120, 'the second run to get going')
            since_reset = answered()
            report = p.node.create_client(Trigger, '/hyperarm_analysis/report')
            answer = call(p, report, Trigger.Request(), 'the report')
            wall_s = time.monotonic() - reset_at
        assert answer.success, answer.message + output(analysis)
    got = json.loads(answer.message)
    seen = {k: got[k] for k in ('runs', 'states', 'answered_states', 'duration_s')}
    assert got['runs'] == 2, seen
    first = got['previous_run']
    # Each run alone: most of what the simulator had answered in it (best effort, on a
    # loaded machine: not every state and command reaches the analysis node), and the second
    # at most a state a period since the reset.
    assert 0.5 * before_reset <= first['answered_states'] <= first['states'], (seen, first)
    assert 0.5 * since_reset <= got['answered_states'] <= got['states'], (seen, since_reset)
    assert got['states'] <= 1000 * wall_s + 20 and got['duration_s'] <= wall_s, (seen, wall_s)
