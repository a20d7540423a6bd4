# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
``hyperarm view`` against a real WebSocket client, on a free run of the real nodes over DDS.

The client speaks the Foxglove WebSocket protocol (ws-protocol v1 messages, under the
subprotocol foxglove-sdk's server accepts, ``foxglove.sdk.v1``) with the ``websockets``
package: it decodes what it receives with the schema the server advertised, as Foxglove
does, and gets and sets k1 as the Parameters panel does; the node's own value is then read
over DDS. One simulator, controller and view serve the whole module.
"""

from contextlib import ExitStack
from dataclasses import dataclass, field
import json
import re
import struct
import subprocess
import time

from hyperarm_control.view import channels
from hyperarm_control.view.process import start_view, stop_view
from hyperarm_sim.interface import (BACKBONE, BASE_FRAME, CONTROLLER_NODE, DIAGNOSTICS,
                                    GAIN_STATUS, JOINT_NAME_FORMAT, SIM_NODE, STATE,
                                    status_name, TENDON_MOMENT, TRACKING, TRACKING_FIELDS,
                                    VIEW_NODE)
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.serialization import deserialize_message
from ros_harness import new_domain, node_process, probe, ROOT, ros_env
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker
from websockets.sync.client import ClientConnection, connect

pytestmark = pytest.mark.ros
PRESET = ROOT / 'params' / 'gravity.yaml'
NODES = 101  # grid.nodes of the preset
SIM, CONTROLLER = 'hyperarm_sim.ros.sim_node', 'hyperarm_control.ros.controller_node'
K1 = '/hyperarm_controller.k1'
REFUSED_K1 = 1.0
"""Breaks (3.4) for the gravity preset, k1 > c - lambda EI + eta = 1.67: refused."""
SUBPROTOCOLS = ['foxglove.websocket.v1', channels.SUBPROTOCOL]
STARTUP_S = 120.0  # cold numba caches on a busy machine


@dataclass
class FoxgloveClient:
    """A minimal Foxglove WebSocket client: what it was sent, by kind."""

    ws: ClientConnection
    channels: dict[str, dict] = field(default_factory=dict)
    messages: dict[int, list[tuple[int, bytes]]] = field(default_factory=dict)
    statuses: list[dict] = field(default_factory=list)
    parameter_values: list[dict] = field(default_factory=list)
    removed_statuses: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.info = json.loads(self.ws.recv(timeout=10))
        assert self.info['op'] == 'serverInfo'

    def pump(self, timeout: float) -> None:
        """Take what arrives within ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while (left := deadline - time.monotonic()) > 0:
            try:
                frame = self.ws.recv(timeout=left)
            except TimeoutError:
                return
            if isinstance(frame, bytes):
                assert frame[0] == 0x01, 'message data'
                subscription, stamp = struct.unpack_from('<IQ', frame, 1)
                self.messages.setdefault(subscription, []).append((stamp, frame[13:]))
                continue
            message = json.loads(frame)
            if message['op'] == 'advertise':
                self.channels.update({c['topic']: c for c in message['channels']})
            elif message['op'] == 'status':
                self.statuses.append(message)
            elif message['op'] == 'parameterValues':
                self.parameter_values.append(message)
            elif message['op'] == 'removeStatus':
                self.removed_statuses += message['statusIds']

    def until(self, done, timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not done():
            assert time.monotonic() < deadline, f'timed out waiting for {what}'
            self.pump(0.05)

    def send(self, op: str, **fields) -> None:
        self.ws.send(json.dumps({'op': op, **fields}))

    def answer(self, request_id: str, timeout: float = 10.0) -> dict:
        """Return the parameterValues that answer ``request_id``."""
        def answered():
            return [m for m in self.parameter_values if m.get('id') == request_id]
        self.until(answered, timeout, f'the answer to {request_id}')
        return {p['name']: p for p in answered()[0]['parameters']}


@dataclass
class Arm:
    probe: object
    client: FoxgloveClient
    view: subprocess.Popen
    subscriptions: dict[str, int]


def view_port(log, proc: subprocess.Popen) -> int:
    deadline = time.monotonic() + STARTUP_S
    while time.monotonic() < deadline:
        found = re.search(r'server on ws://127\.0\.0\.1:(\d+)', log.read_text())
        if found:
            return int(found.group(1))
        assert proc.poll() is None, f'the view exited:\n{log.read_text()[-3000:]}'
        time.sleep(0.1)
    raise AssertionError(f'the view did not start:\n{log.read_text()[-3000:]}')


def connected(stack: ExitStack, log, view: subprocess.Popen) -> FoxgloveClient:
    """Connect a client to the view, closed when ``stack`` closes."""
    url = f'ws://127.0.0.1:{view_port(log, view)}'
    # the SDK's server takes the second, and refuses a client that offers only the first
    ws = stack.enter_context(connect(url, subprotocols=SUBPROTOCOLS, compression=None,
                                     proxy=None, open_timeout=10, close_timeout=2))
    return FoxgloveClient(ws)


@pytest.fixture(scope='module')
def arm(tmp_path_factory):
    domain = new_domain()
    log = tmp_path_factory.mktemp('view') / 'view.log'
    view = start_view(ros_env(domain), log, port=0, allow_set=True)
    try:
        with node_process(domain, CONTROLLER, PRESET, diagnostics_period=0.2), \
                node_process(domain, SIM, PRESET, diagnostics_period=0.2), probe(domain) as p, \
                ExitStack() as stack:
            client = connected(stack, log, view)
            topics = {'/' + t for t in (STATE, TENDON_MOMENT, TRACKING, BACKBONE, DIAGNOSTICS)}
            client.until(lambda: topics <= set(client.channels), 30, 'the advertisements')
            # the advertisements need no node: wait until both answer parameter requests
            services = {f'/{node}/get_parameters' for node in (CONTROLLER_NODE, SIM_NODE)}
            p.spin_until(lambda: services <= {name for name, _ in
                                              p.node.get_service_names_and_types()}, 60,
                         "both nodes' parameter services")
            subscriptions = {topic: number for number, topic in enumerate(sorted(topics))}
            client.send('subscribe', subscriptions=[
                {'id': number, 'channelId': client.channels[topic]['id']}
                for topic, number in subscriptions.items()])
            yield Arm(p, client, view, subscriptions)
    except BaseException:
        print(f'--- view log ---\n{log.read_text()[-4000:]}')
        raise
    finally:
        assert stop_view(view) == 0, log.read_text()[-3000:]


def decoded(arm: Arm, topic: str) -> list:
    """Decode every message of ``topic`` with the schema the server advertised for it."""
    channel = arm.client.channels[topic]
    schema = Schema(id=1, name=channel['schemaName'], encoding=channel['schemaEncoding'],
                    data=channel['schema'].encode())
    decode = DecoderFactory().decoder_for(channel['encoding'], schema)
    return [decode(data) for _, data in arm.client.messages.get(arm.subscriptions[topic], [])]


def test_every_channel_is_advertised_as_a_bag_stores_it(arm):
    for spec in channels.channel_table('/'):
        channel = arm.client.channels[spec.topic]
        assert (channel['encoding'], channel['schemaEncoding']) == ('cdr', 'ros2msg')
        assert (channel['schemaName'], channel['schema']) == (spec.msg_type, spec.schema)
    assert {'parameters', 'parametersSubscribe'} <= set(arm.client.info['capabilities'])

    def follows() -> bool:  # a node of its own, in the graph with its subscriptions
        if VIEW_NODE not in arm.probe.node.get_node_names():
            return False
        graph = arm.probe.node.get_subscriber_names_and_types_by_node(VIEW_NODE, '/')
        return {'/' + STATE, '/' + BACKBONE} <= {name for name, _ in graph}
    arm.probe.spin_until(follows, 30, "the view's subscriptions in the graph")


def test_the_subscribed_topics_arrive_and_decode_as_foxglove_decodes_them(arm):
    client = arm.client
    gains = status_name(CONTROLLER_NODE, GAIN_STATUS)
    client.until(lambda: all(len(client.messages.get(n, [])) >= 3
                             for n in arm.subscriptions.values()), 30, 'every topic')
    client.until(lambda: gains in {s.name for m in decoded(arm, '/' + DIAGNOSTICS)
                                   for s in m.status}, 30, "the controller's diagnostics")
    before = time.time_ns()
    states = decoded(arm, '/' + STATE)
    assert len(states[-1].position) == len(states[-1].velocity) == NODES
    assert states[-1].name == [JOINT_NAME_FORMAT.format(i) for i in range(NODES)]
    raw = deserialize_message(client.messages[arm.subscriptions['/' + STATE]][-1][1],
                              JointState)  # the bytes are the CDR the simulator sent
    assert list(raw.position) == list(states[-1].position)
    backbone = decoded(arm, '/' + BACKBONE)[-1]
    assert backbone.header.frame_id == BASE_FRAME and backbone.type == Marker.LINE_STRIP
    assert len(backbone.points) == NODES
    tracking = decoded(arm, '/' + TRACKING)[-1]
    assert len(tracking.data) == len(TRACKING_FIELDS)
    assert decoded(arm, '/' + TENDON_MOMENT)[-1].header.frame_id == 'hyperarm_tip'
    stamps = [s for number in arm.subscriptions.values() for s, _ in client.messages[number]]
    assert before - 120e9 < min(stamps) and max(stamps) <= before  # receive time, wall clock


def node_k1(arm: Arm) -> float:
    p = arm.probe
    getter = p.node.create_client(GetParameters, '/hyperarm_controller/get_parameters')
    assert getter.wait_for_service(timeout_sec=30)
    future = getter.call_async(GetParameters.Request(names=['k1']))
    p.spin_until(future.done, 30, 'the controller')
    return future.result().values[0].double_value


def test_k1_is_got_set_and_refused_with_its_reason_through_the_nodes_services(arm):
    client = arm.client
    client.send('getParameters', parameterNames=[], id='all')
    got = client.answer('all')
    assert set(got) == set(channels.ParameterMap('/').targets)
    assert got[K1] == {'name': K1, 'type': 'float64', 'value': 18.0}
    assert got['/hyperarm_sim.stale_commands']['value'] == 'hold'
    client.send('subscribeParameterUpdates', parameterNames=[K1])

    client.send('setParameters', parameters=[{'name': K1, 'value': 25}], id='accepted')
    assert client.answer('accepted')[K1]['value'] == 25.0
    assert node_k1(arm) == 25.0

    client.send('setParameters', parameters=[{'name': K1, 'value': REFUSED_K1}], id='refused')
    assert client.answer('refused')[K1]['value'] == 25.0  # the old value stays
    refusal = [s for s in client.statuses if s['id'] == channels.status_id(K1)][-1]
    assert refusal['level'] == 2 and 'theorem1_k1' in refusal['message'] \
        and 'break the gain conditions' in refusal['message'], refusal
    assert node_k1(arm) == 25.0
    client.send('setParameters', parameters=[{'name': K1, 'value': 26.0}], id='again')
    assert client.answer('again')[K1]['value'] == 26.0
    client.until(lambda: channels.status_id(K1) in client.removed_statuses, 10,
                 'the refusal to be withdrawn')

    client.send('setParameters', parameters=[{'name': K1, 'value': 'fast'},
                                             {'name': '/hyperarm_controller.arm.length',
                                              'value': 2.0}], id='wrong')
    assert client.answer('wrong')[K1]['value'] == 26.0  # refused here: read back all the same
    reasons = [s['message'] for s in client.statuses]
    assert any('must be a number' in r for r in reasons)
    assert any('is not a live parameter' in r for r in reasons)


def test_a_set_over_dds_reaches_the_subscribed_client(arm):
    p, client = arm.probe, arm.client
    client.send('subscribeParameterUpdates', parameterNames=[K1])
    setter = p.node.create_client(SetParameters, '/hyperarm_controller/set_parameters')
    assert setter.wait_for_service(timeout_sec=30)
    future = setter.call_async(SetParameters.Request(parameters=[Parameter(
        name='k1', value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=30.0))]))
    p.spin_until(future.done, 30, 'the controller')
    assert future.result().results[0].successful
    client.until(lambda: any(m.get('id') is None and any(
        q['name'] == K1 and q['value'] == 30.0 for q in m['parameters'])
        for m in client.parameter_values), 10, 'the update from /parameter_events')
