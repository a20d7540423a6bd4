# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The view node ``hyperarm_view``: a Foxglove WebSocket server on one arm's topics and gains.

Wiring only; what it serves is :mod:`hyperarm_control.view.channels`. Channels carry the
CDR bytes as received on the loop thread, stamped with their receive time (a bag's log
time). Live parameters go through the nodes' own parameter services (AsyncParameterClient),
so their checks decide; a refusal comes back as an error status with the node's reason.
"""

import functools
import sys
import threading
from typing import Any

import foxglove
from foxglove.websocket import Capability, ServerListener, StatusLevel
from hyperarm_control.records.bag_writer import MESSAGE_ENCODING, SCHEMA_ENCODING
from hyperarm_control.view import channels, DEFAULT_HOST, DEFAULT_PORT
from hyperarm_control.view.process import ros_arguments
from hyperarm_sim.errors import ParameterError
from hyperarm_sim.interface import PARAMETER_EVENTS, VIEW_NODE
from hyperarm_sim.ros.loop_thread import LoopThread
from hyperarm_sim.ros.node_support import declare_read_only, message_class, run_node
from rcl_interfaces.msg import ParameterEvent
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import qos_profile_parameter_events

SERVICE_TIMEOUT_S = 2.0
"""How long a get or set from Foxglove waits for the node's answer."""


class ViewNode(Node):
    """Relays the arm's topics to Foxglove clients and serves its live parameters."""

    NODE_NAME = VIEW_NODE

    def __init__(self, **kwargs) -> None:
        super().__init__(self.NODE_NAME, **kwargs)
        declare = functools.partial(declare_read_only, self)
        host = declare('host', DEFAULT_HOST, 'address the WebSocket server binds; anything but '
                       'loopback lets the network read every topic')
        port = declare('port', DEFAULT_PORT, 'WebSocket port; 0: any free one')
        self.allow_set = declare('allow_set', False, 'let Foxglove clients set the live '
                                 'parameters (any web page on this machine can reach the '
                                 'server)')
        if not isinstance(port, int) or not 0 <= port <= 65535:
            raise ParameterError('port', 'must be an integer in [0, 65535]', port)
        self.exposed = channels.ParameterMap(self.get_namespace())
        self._parameter_clients = {path: AsyncParameterClient(self, path)
                                   for path in self.exposed.nodes}
        self._sinks = foxglove.Context()
        self.loop = LoopThread(self)
        for spec in channels.channel_table(self.get_namespace()):
            channel = foxglove.Channel(spec.topic, schema=foxglove.Schema(
                name=spec.msg_type, encoding=SCHEMA_ENCODING, data=spec.schema.encode()),
                message_encoding=MESSAGE_ENCODING, context=self._sinks)
            self.loop.subscribe(message_class(spec.msg_type), spec.topic, spec.qos,
                                _relay(channel))
        self.create_subscription(ParameterEvent, PARAMETER_EVENTS, self._on_parameter_event,
                                 qos_profile_parameter_events)
        try:
            self.server = foxglove.start_server(
                name=f'hyperarm {self.get_namespace()}', host=host, port=port,
                capabilities=[Capability.Parameters], server_listener=_Listener(self),
                context=self._sinks)
        except Exception as err:  # noqa: B902 - the SDK raises its own error types
            raise ParameterError('port', f'cannot listen on {host}:{port}: {err}') from None
        self.loop.start()
        mode = 'its parameters can be set' if self.allow_set is True else 'read-only'
        self.get_logger().info(f'Foxglove WebSocket server on ws://{host}:{self.server.port} '
                               f'for {self.get_namespace()}, {mode}')
        if not channels.is_loopback(host):
            self.get_logger().warning(f'listening on {host}: anyone who reaches port '
                                      f'{self.server.port} can read every topic and set the '
                                      'gains (docs/FOXGLOVE.md)')

    # --- parameters: called on the server's threads ---------------------------------------
    def values(self, names: list[str]) -> list[foxglove.Parameter]:
        """Return the current values of ``names`` (all exposed ones if empty), as answered."""
        wanted = [n for n in names if n in self.exposed.targets] if names \
            else list(self.exposed.targets)
        found = []
        for path, client in self._parameter_clients.items():
            asked = [(n, self.exposed.targets[n][1]) for n in wanted
                     if self.exposed.targets[n][0] == path]
            if not asked or not client.wait_for_services(SERVICE_TIMEOUT_S):
                continue
            future = client.get_parameters([p for _, p in asked])
            if _answered(future):
                found += [channels.foxglove_parameter(n, parameter_value_to_python(v))
                          for (n, _), v in zip(asked, future.result().values)]
        return found

    def set_values(self, requested: list[foxglove.Parameter]) -> list[foxglove.Parameter]:
        """Set through each node's own service; report each refusal with its reason."""
        refused: dict[str, tuple[Any, str]] = {}
        by_node: dict[str, list[tuple[str, Parameter]]] = {}
        for param in requested:
            try:
                path, name, value = self.exposed.request(param)
            except ParameterError as err:
                refused[param.name] = (param.get_value(), str(err))
                continue
            reason = channels.set_refusal(param.name, name, self.allow_set is True)
            if reason is not None:
                refused[param.name] = (value, reason)
                continue
            by_node.setdefault(path, []).append((param.name, Parameter(name, value=value)))
        for path, items in by_node.items():
            client = self._parameter_clients[path]
            ready = client.wait_for_services(SERVICE_TIMEOUT_S)
            future = client.set_parameters([p for _, p in items]) if ready else None
            answer = future.result() if future is not None and _answered(future) else None
            for index, (name, param) in enumerate(items):
                if answer is None:
                    refused[name] = (param.value, f'{path} did not answer within '
                                     f'{SERVICE_TIMEOUT_S:g} s')
                elif not answer.results[index].successful:
                    refused[name] = (param.value, answer.results[index].reason)
        current = self.values([p.name for p in requested])
        kept = {p.name: p.get_value() for p in current}
        for name, (value, reason) in refused.items():
            self.server.publish_status(channels.refusal_text(name, value, reason, kept.get(name)),
                                       StatusLevel.Error, channels.status_id(name))
            self.get_logger().warning(f'Foxglove set refused: {name} = {value!r}: {reason}')
        accepted = [channels.status_id(p.name) for p in requested if p.name not in refused]
        if accepted:
            self.server.remove_status(accepted)
        return current

    def _on_parameter_event(self, event: ParameterEvent) -> None:
        updates = [channels.foxglove_parameter(name, parameter_value_to_python(p.value))
                   for p in list(event.new_parameters) + list(event.changed_parameters)
                   if (name := self.exposed.name(event.node, p.name))]
        if updates:
            self.server.publish_parameter_values(updates)

    def destroy_node(self) -> None:
        """Stop the loop thread, then the server."""
        self.loop.stop()
        self.server.stop()
        super().destroy_node()


def _answered(future) -> bool:
    """Wait up to SERVICE_TIMEOUT_S for a service's answer; the executor's thread takes it."""
    done = threading.Event()
    future.add_done_callback(lambda _: done.set())
    return done.wait(SERVICE_TIMEOUT_S)


def _relay(channel: foxglove.Channel):
    def relay(data: bytes, info: dict) -> None:
        if channel.has_sinks():
            channel.log(data, log_time=info['received_timestamp'])
    return relay


class _Listener(ServerListener):
    """The server's parameter callbacks, handed to the node; a failure is logged, not lost."""

    def __init__(self, node: ViewNode) -> None:
        self.node = node

    def on_get_parameters(self, client, param_names: list[str], request_id=None):
        return self._guarded(self.node.values, list(param_names))

    def on_set_parameters(self, client, parameters: list, request_id=None):
        return self._guarded(self.node.set_values, list(parameters))

    def _guarded(self, call, argument: list) -> list:
        try:
            return call(argument)
        except Exception as err:  # noqa: B902 - the SDK would only log "Callback failed"
            self.node.get_logger().error(f'Foxglove parameter request failed: '
                                         f'{type(err).__name__}: {err}')
            return []


def run_view(namespace: str, host: str, port: int, allow_set: bool = False) -> int:
    """Run the view in this process until SIGINT or SIGTERM (``hyperarm view``)."""
    return run_node(ViewNode, ros_arguments(namespace, host, port, allow_set))


def main(args=None) -> None:
    """Entry point of ``ros2 run hyperarm view_node``."""
    sys.exit(run_node(ViewNode, args))


if __name__ == '__main__':
    main()
