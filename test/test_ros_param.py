# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""``hyperarm param`` against the real controller and simulator nodes, over DDS."""

import math
from pathlib import Path
import shutil
import subprocess
import sys

from hyperarm_control.cli import main
from hyperarm_control.ros.commands.param import shown, typed_value
from hyperarm_control.ros.commands.session import CommandError
import pytest
from rcl_interfaces.msg import Parameter, ParameterType
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.parameter import get_parameter_value, parameter_value_to_python
from ros_harness import new_domain, node_process, probe, ROOT, ros_env

pytestmark = pytest.mark.ros
STABLE = ROOT / 'params' / 'stable.yaml'
SIM, CONTROLLER = 'hyperarm_sim.ros.sim_node', 'hyperarm_control.ros.controller_node'


class Graph:
    """The two nodes' domain, and a probe that calls their own services."""

    def __init__(self, domain: int, probe) -> None:
        self.domain, self.probe = domain, probe

    def call(self, node: str, service, request):
        """Call one of the node's own parameter services and return the response."""
        name = {GetParameters: 'get_parameters', SetParameters: 'set_parameters'}[service]
        client = self.probe.node.create_client(service, f'{node}/{name}')
        try:
            assert client.wait_for_service(timeout_sec=60)
            future = client.call_async(request)
            self.probe.spin_until(future.done, 30, f'{node} to answer {name}')
            return future.result()
        finally:
            self.probe.node.destroy_client(client)

    def own_get(self, node: str, name: str):
        """Read a parameter through the node's own get_parameters service."""
        return self.call(node, GetParameters, GetParameters.Request(names=[name])).values[0]

    def own_set(self, node: str, parameter: Parameter):
        """Set a parameter through the node's own set_parameters service."""
        return self.call(node, SetParameters,
                         SetParameters.Request(parameters=[parameter])).results[0]


@pytest.fixture(scope='module')
def graph():
    """Start the controller in the root namespace and the simulator under /arm1."""
    domain = new_domain()
    with node_process(domain, CONTROLLER, STABLE), \
            node_process(domain, SIM, STABLE, ros_args=('-r', '__ns:=/arm1')), \
            probe(domain) as p:
        g = Graph(domain, p)
        g.own_get('/hyperarm_controller', 'k1')  # both are up and serving parameters
        g.own_get('/arm1/hyperarm_sim', 'dt')
        yield g


def param_like(graph, capsys, monkeypatch, command: str, *argv: str) -> tuple[int, str, str]:
    """Run ``hyperarm COMMAND ARGV`` in this process, on the nodes' domain."""
    for key, value in ros_env(graph.domain).items():
        if key.startswith('ROS_'):
            monkeypatch.setenv(key, value)
    monkeypatch.delenv('ROS_STATIC_PEERS', raising=False)
    code = main([command, *argv])
    out, err = capsys.readouterr()
    return code, out, err


def param(graph, capsys, monkeypatch, *argv: str) -> tuple[int, str, str]:
    """Run ``hyperarm param ARGV`` in this process, on the nodes' domain."""
    return param_like(graph, capsys, monkeypatch, 'param', *argv)


def test_list_get_and_describe(graph, capsys, monkeypatch):
    code, out, _ = param(graph, capsys, monkeypatch, 'list', '/hyperarm_controller')
    names = out.split()
    assert code == 0 and {'k1', 'k2', 'tau_d', 'arm.length', 'tracking_every'} <= set(names)
    assert names == sorted(names) and 'dt' not in names  # the simulator's, not the controller's
    code, out, _ = param(graph, capsys, monkeypatch, 'get', '/hyperarm_controller', 'k2')
    assert (code, out) == (0, '2.0\n')
    code, out, _ = param(graph, capsys, monkeypatch, 'describe', '/hyperarm_controller', 'k1')
    assert code == 0
    assert out.splitlines()[:2] == ['Parameter name: k1', '  Type: double']
    assert '  Read only: false' in out and 'proportional gain k1' in out
    assert '    Min value: 0.0' in out and '    Max value: 1000000.0' in out


def test_set_types_the_value_and_the_node_reads_it_back(graph, capsys, monkeypatch):
    # What `ros2 param set /hyperarm_controller k1 24` sends: the YAML's integer, which the
    # dynamically typed double accepts, and becomes an integer parameter.
    ros2cli = Parameter(name='k1', value=get_parameter_value('24'))
    assert graph.own_set('/hyperarm_controller', ros2cli).successful
    assert graph.own_get('/hyperarm_controller', 'k1').type == ParameterType.PARAMETER_INTEGER
    code, out, err = param(graph, capsys, monkeypatch, 'set', '/hyperarm_controller', 'k1', '25')
    assert (code, err) == (0, '') and out == '/hyperarm_controller: k1 = 25.0 (double)\n'
    value = graph.own_get('/hyperarm_controller', 'k1')
    assert value.type == ParameterType.PARAMETER_DOUBLE and value.double_value == 25.0


def test_a_refused_set_prints_the_nodes_reason_and_exits_1(graph, capsys, monkeypatch):
    before = graph.own_get('/hyperarm_controller', 'k1').double_value
    code, out, err = param(graph, capsys, monkeypatch, 'set', '/hyperarm_controller', 'k1', '0')
    assert code == 1 and out == '' and len(err.splitlines()) == 1
    assert err.startswith('hyperarm param: error: /hyperarm_controller refused k1 = 0.0: ')
    assert 'k1_positive k1 > 0: margin +0 (must be > 0)' in err
    assert graph.own_get('/hyperarm_controller', 'k1').double_value == before
    code, _, err = param(graph, capsys, monkeypatch, 'set', '/hyperarm_controller',
                         'arm.length', '2')
    assert code == 1 and 'read-only' in err


def test_a_namespaced_node_by_its_full_name_or_through_namespace(graph, capsys, monkeypatch):
    code, out, _ = param(graph, capsys, monkeypatch, 'set', '/arm1/hyperarm_sim',
                         'stale_commands', 'pause')
    assert code == 0 and out == '/arm1/hyperarm_sim: stale_commands = pause (string)\n'
    assert graph.own_get('/arm1/hyperarm_sim', 'stale_commands').string_value == 'pause'
    code, out, _ = param(graph, capsys, monkeypatch, 'get', 'hyperarm_sim', 'stale_commands',
                         '--namespace', '/arm1')
    assert (code, out) == (0, 'pause\n')


def test_an_unknown_node_or_parameter_is_one_line_and_exit_1(graph, capsys, monkeypatch):
    code, out, err = param(graph, capsys, monkeypatch, 'get', '/hyperarm_controller', 'nope')
    assert code == 1 and out == '' and len(err.splitlines()) == 1
    assert "/hyperarm_controller has no parameter 'nope'" in err
    # The simulator is under /arm1: in the root namespace there is none.
    code, out, err = param(graph, capsys, monkeypatch, 'get', 'hyperarm_sim', 'dt',
                           '--timeout', '2')
    assert code == 1 and out == '' and len(err.splitlines()) == 1
    # (the nodes it saw follow, as far as discovery got in those 2 s: not asserted)
    assert f'no node /hyperarm_sim answered within 2 s on ROS_DOMAIN_ID {graph.domain}' in err


def call(graph, capsys, monkeypatch, *argv: str) -> tuple[int, str, str]:
    """Run ``hyperarm call ARGV`` in this process, on the nodes' domain."""
    return param_like(graph, capsys, monkeypatch, 'call', *argv)


def test_call_resets_the_simulator_and_says_why_it_cannot_call_others(
        graph, capsys, monkeypatch):
    code, out, err = call(graph, capsys, monkeypatch, 'hyperarm_sim/reset', '--namespace',
                          '/arm1')
    assert (code, err) == (0, '') and out.startswith('/arm1/hyperarm_sim/reset: reset to ')
    code, out, err = call(graph, capsys, monkeypatch, '/arm1/hyperarm_sim/reset', 'true')
    assert (code, out) == (2, '') and 'a std_srvs/srv/Trigger takes no value' in err
    code, _, err = call(graph, capsys, monkeypatch, '/arm1/hyperarm_sim/get_parameters')
    assert code == 2 and 'rcl_interfaces/srv/GetParameters; hyperarm call knows only' in err
    code, out, err = call(graph, capsys, monkeypatch, '/hyperarm_player/pause', 'false',
                          '--timeout', '1')
    assert (code, out) == (1, '') and len(err.splitlines()) == 1
    assert 'no service /hyperarm_player/pause within 1 s' in err
    # (the services it saw follow, as far as its discovery got in that second: not asserted)


def test_the_console_script_exits_non_zero_without_a_traceback(graph):
    exe = shutil.which('hyperarm', path=str(Path(sys.executable).parent))
    proc = subprocess.run([exe, 'param', 'set', '/hyperarm_controller', 'k2', '-1'],
                          capture_output=True, text=True, timeout=120,
                          env=ros_env(graph.domain))
    assert proc.returncode == 1 and proc.stdout == '' and 'Traceback' not in proc.stderr
    assert proc.stderr.startswith('hyperarm param: error: /hyperarm_controller refused k2 = '
                                  '-1.0: ') and len(proc.stderr.splitlines()) == 1


T = ParameterType


@pytest.mark.parametrize('text, declared, sent, value', [
    ('18', T.PARAMETER_DOUBLE, T.PARAMETER_DOUBLE, 18.0),  # ros2 param set sends integer 18
    ('2e1', T.PARAMETER_DOUBLE, T.PARAMETER_DOUBLE, 20.0),  # YAML 1.1 reads a string
    ('18', T.PARAMETER_INTEGER, T.PARAMETER_INTEGER, 18),
    ('18.0', T.PARAMETER_INTEGER, T.PARAMETER_DOUBLE, 18.0),  # the node refuses it
    ('true', T.PARAMETER_BOOL, T.PARAMETER_BOOL, True),
    ('123', T.PARAMETER_STRING, T.PARAMETER_STRING, '123'),
    ("'pause'", T.PARAMETER_STRING, T.PARAMETER_STRING, 'pause'),
    ('[1, 2]', T.PARAMETER_DOUBLE_ARRAY, T.PARAMETER_DOUBLE_ARRAY, [1.0, 2.0]),
    ('[1, 2]', T.PARAMETER_INTEGER_ARRAY, T.PARAMETER_INTEGER_ARRAY, [1, 2]),
    ('~', T.PARAMETER_DOUBLE, T.PARAMETER_STRING, '~'),  # never NOT_SET, which undeclares
    ('-.inf', T.PARAMETER_DOUBLE, T.PARAMETER_DOUBLE, -math.inf),
])
def test_value_is_yaml_typed_against_the_declared_type(text, declared, sent, value):
    typed = typed_value(text, declared)
    assert typed.type == sent and parameter_value_to_python(typed) == value
    assert typed_value(shown(typed), declared) == typed  # what get prints, set reads back


@pytest.mark.parametrize('text', ['9223372036854775808', f'[1, {2**70}]', '[1, a]'])
def test_a_value_no_parameter_can_hold_is_bad_input(text):
    with pytest.raises(CommandError) as err:
        typed_value(text, T.PARAMETER_INTEGER_ARRAY)
    assert err.value.status == 2 and 'is no ROS parameter value' in str(err.value)
