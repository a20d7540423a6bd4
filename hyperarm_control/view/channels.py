# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
What ``hyperarm view`` serves to Foxglove, without ROS: channels, schemas, parameters, layout.

Each channel is one of the package's topics, resolved in the view's namespace, relayed as
the CDR bytes its writer sent, with the ``ros2msg`` definition rosbag2's MCAP storage
stores (:func:`~hyperarm_control.records.bag_writer.message_definition`): Foxglove decodes
the live stream and a recorded bag alike, with one layout. The parameters are the live ones
(settable while the node runs) of the controller and the simulator, named as
foxglove_bridge names them, ``<node>.<parameter>`` (``/arm1/hyperarm_controller.k1``);
their values are the schema's types (:data:`hyperarm_sim.config.params.FIELDS`).
docs/FOXGLOVE.md says how to run it and what it exposes.
"""

import copy
from dataclasses import dataclass
import ipaddress
import json
import math
from pathlib import Path
import sys
from typing import Any, Iterator

import foxglove
from hyperarm_control.records.bag_writer import message_definition
from hyperarm_sim.config.params import FIELDS, SCHEMA, SHARED
from hyperarm_sim.errors import ParameterError
from hyperarm_sim.interface import (BACKBONE, CLOCK, COMMAND, CONTROLLER_NODE, DIAGNOSTICS,
                                    EVENT_QOS, join_namespace, LOOP_QOS, PARAMETER_EVENTS,
                                    QosSpec, SIM_NODE, STATE, TENDON_MOMENT, TRACKING)

SUBPROTOCOL = 'foxglove.sdk.v1'
"""The WebSocket subprotocol foxglove-sdk's server accepts (it refuses a client that offers
only ``foxglove.websocket.v1``); the messages are those of the ws-protocol v1 spec."""


@dataclass(frozen=True)
class ViewedTopic:
    """One relayed topic: its contract name, its type, and the QoS the view reads it with."""

    relative: str
    msg_type: str
    qos: QosSpec


VIEWED_TOPICS = (
    ViewedTopic(STATE, 'sensor_msgs/msg/JointState', LOOP_QOS),
    ViewedTopic(TENDON_MOMENT, 'geometry_msgs/msg/WrenchStamped', LOOP_QOS),
    ViewedTopic(COMMAND, 'geometry_msgs/msg/WrenchStamped', LOOP_QOS),
    ViewedTopic(TRACKING, 'std_msgs/msg/Float64MultiArray', EVENT_QOS),
    ViewedTopic(BACKBONE, 'visualization_msgs/msg/Marker', EVENT_QOS),
    ViewedTopic(DIAGNOSTICS, 'diagnostic_msgs/msg/DiagnosticArray', EVENT_QOS),
)
"""
The loop topics are read best effort, whatever the simulator offers: a best-effort reader
matches a reliable writer too, and never makes lockstep's keep-all writers wait for it. The
others are read as their writers offer them, reliable and keep-last, which never waits.
"""

LEFT_OUT = {CLOCK: 'lockstep writes it keep-all: a reliable reader could hold up the loop, '
                   'and Foxglove orders messages by their receive time anyway',
            PARAMETER_EVENTS: 'served as parameters instead (the Parameters panel)'}
"""The recorded topics the view does not relay, and why."""


@dataclass(frozen=True)
class ChannelSpec:
    """One Foxglove channel: the resolved topic, its type, reader QoS and schema text."""

    topic: str
    msg_type: str
    qos: QosSpec
    schema: str


def channel_table(namespace: str) -> list[ChannelSpec]:
    """Return the channels of an arm in ``namespace`` ('/' for the root)."""
    return [ChannelSpec(join_namespace(namespace, t.relative), t.msg_type, t.qos,
                        message_definition(t.msg_type)) for t in VIEWED_TOPICS]


# --- parameters -------------------------------------------------------------------------
PARAMETER_NODES = (CONTROLLER_NODE, SIM_NODE)
KIND_WORDS = {float: 'a number', int: 'an integer', bool: 'true or false', str: 'a string'}


NEVER_SET = ('enforce_gain_conditions',)
"""Live parameters the view shows but never sets: a page could switch off the gain checks."""


def set_refusal(name: str, parameter: str, allow_set: bool) -> str | None:
    """
    Say why the view refuses to set ``parameter`` (exposed as ``name``), or None.

    Browsers let any web page open a WebSocket to 127.0.0.1, and the server checks neither
    the page's origin nor who it is: sets are off unless the view was started to allow them.
    """
    if parameter in NEVER_SET:
        return f'{name} is shown, never set, by the view: it guards the gain conditions'
    if not allow_set:
        return ('the view is read-only: start it with --allow-set (allow_set:=true) to set '
                'parameters from Foxglove (docs/FOXGLOVE.md says who can reach it)')
    return None


def live_parameters(node: str) -> list[str]:
    """Name the parameters ``node`` declares that can be set while it runs."""
    return [f.name for f in SCHEMA if f.live and (f.section == SHARED or node in f.sections)]


class ParameterMap:
    """The exposed parameters of one arm: Foxglove name <-> (node path, parameter name)."""

    def __init__(self, namespace: str) -> None:
        self.nodes = [join_namespace(namespace, node) for node in PARAMETER_NODES]
        self.targets = {f'{path}.{name}': (path, name)
                        for path, node in zip(self.nodes, PARAMETER_NODES)
                        for name in live_parameters(node)}

    def name(self, node_path: str, parameter: str) -> str | None:
        """Return the Foxglove name of a node's parameter, or None if it is not exposed."""
        name = f'{node_path}.{parameter}'
        return name if name in self.targets else None

    def target(self, name: str) -> tuple[str, str]:
        """Return (node path, parameter) of an exposed name; ParameterError otherwise."""
        if name not in self.targets:
            raise ParameterError(name, 'is not a live parameter of the controller or the '
                                 f'simulator (live: {", ".join(self.targets)})')
        return self.targets[name]

    def request(self, parameter: foxglove.Parameter) -> tuple[str, str, Any]:
        """Return (node path, name, typed value) of a set from Foxglove; ParameterError."""
        path, name = self.target(parameter.name)
        return path, name, typed_value(parameter.name, FIELDS[name].kind,
                                       parameter.get_value())


def typed_value(label: str, kind: type, value: Any) -> Any:
    """
    Return a value from Foxglove as the schema's type ``kind``; ParameterError if it is none.

    Only the type is settled here: a number for a float (Foxglove sends 30 for 30.0), a
    whole number for an integer. Every rule, range and gain condition is the node's to check.
    """
    if value is None:
        raise ParameterError(label, 'cannot be unset')
    if kind is float and isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)  # the protocol's numbers are 64-bit: no overflow
    if kind is int and isinstance(value, float) and value.is_integer():
        return int(value)
    if isinstance(value, kind) and not (kind is int and isinstance(value, bool)):
        return value
    raise ParameterError(label, f'must be {KIND_WORDS[kind]}', value)


def foxglove_parameter(name: str, value: Any) -> foxglove.Parameter:
    """Return a node's parameter value for Foxglove: a float stays a float (30.0, not 30)."""
    if isinstance(value, float):
        if not math.isfinite(value):  # JSON has no nan or inf: shown as text
            return foxglove.Parameter(name, value=str(value))
        return foxglove.Parameter(name, value=value, type=foxglove.ParameterType.Float64)
    return foxglove.Parameter(name, value=value)


def refusal_text(name: str, requested: Any, reason: str, kept: Any = None) -> str:
    """One line for Foxglove on a set that was refused, and the value that stays."""
    stays = '' if kept is None else f'; it stays {kept!r}'
    return f'{name} = {requested!r} refused: {reason}{stays}'


def status_id(name: str) -> str:
    """Name the status of a refused set of ``name``; a later accepted set removes it."""
    return f'hyperarm set {name}'


def is_loopback(host: str) -> bool:
    """Whether binding ``host`` keeps the server to this machine."""
    if host == 'localhost':
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


# --- the layout -------------------------------------------------------------------------
LAYOUT_NAME = 'hyperarm_layout.json'


def layout_path() -> Path:
    """Find the shipped layout: the source tree's foxglove/, else the install's share/."""
    candidates = [Path(__file__).resolve().parents[2] / 'foxglove' / LAYOUT_NAME,
                  Path(sys.prefix) / 'share' / 'hyperarm' / 'foxglove' / LAYOUT_NAME]
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.append(Path(get_package_share_directory('hyperarm')) / 'foxglove'
                          / LAYOUT_NAME)
    except Exception:  # noqa: B902 - not in an ament environment, or hyperarm not in it
        pass
    for path in candidates:
        if path.is_file():
            return path
    raise FileNotFoundError(f'{LAYOUT_NAME} is in none of {", ".join(map(str, candidates))}')


def load_layout() -> dict:
    """Return the shipped layout (its topics are the root namespace's)."""
    return json.loads(layout_path().read_text())


def root_topics() -> list[str]:
    """List the viewed topics in the root namespace, as the shipped layout names them."""
    return ['/' + t.relative for t in VIEWED_TOPICS]


def _walk(node: Any) -> Iterator[str]:
    if isinstance(node, dict):
        for key, value in node.items():
            yield key
            yield from _walk(value)
    elif isinstance(node, list):
        for item in node:
            yield from _walk(item)
    elif isinstance(node, str):
        yield node


def topic_of(path: str) -> str | None:
    """Return the topic of a Foxglove message path ('/a/b.c[0]' -> '/a/b'), None if none."""
    if not path.startswith('/'):
        return None
    end = min((i for i in (path.find(c) for c in '.{[') if i > 0), default=len(path))
    return path[:end]


def layout_topics(layout: dict) -> set[str]:
    """Every topic ``layout`` names, in any message path, setting or key."""
    return {t for text in _walk(layout['configById']) if (t := topic_of(text))}


def namespaced_layout(layout: dict, namespace: str) -> dict:
    """Return ``layout`` with its root-namespace topics moved into ``namespace``."""
    moves = {root: join_namespace(namespace, root[1:]) for root in root_topics()}

    def rename(node: Any) -> Any:
        if isinstance(node, dict):
            return {rename(k): rename(v) for k, v in node.items()}
        if isinstance(node, list):
            return [rename(item) for item in node]
        if isinstance(node, str) and (topic := topic_of(node)) in moves:
            return moves[topic] + node[len(topic):]
        return node
    return rename(copy.deepcopy(layout))
