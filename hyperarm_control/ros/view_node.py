# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The view node ``hyperarm_view``: a Foxglove WebSocket server on one arm's topics and gains.

Wiring only; what it serves is :mod:`hyperarm_control.view.channels`. Channels carry the
CDR bytes as received on the loop thread, stamped with their receive time (a bag's log
time). The live parameters are :mod:`hyperarm_control.ros.view_parameters`'s.
"""

import functools
import sys

import foxglove
from foxglove.websocket import Capability
from hyperarm_control.records.bag_writer import MESSAGE_ENCODING, SCHEMA_ENCODING
from hyperarm_control.ros.view_parameters import ViewParameters
from hyperarm_control.view import channels, DEFAULT_HOST, DEFAULT_PORT
from hyperarm_control.view.process import ros_arguments
from hyperarm_sim.errors import ParameterError
from hyperarm_sim.interface import VIEW_NODE
from hyperarm_sim.ros.loop_thread import LoopThread
from hyperarm_sim.ros.node_support import declare_read_only, message_class, run_node
from rclpy.node import Node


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
        self.parameters = ViewParameters(self, self.allow_set)
        self._sinks = foxglove.Context()
        self.loop = LoopThread(self)
        for spec in channels.channel_table(self.get_namespace()):
            channel = foxglove.Channel(spec.topic, schema=foxglove.Schema(
                name=spec.msg_type, encoding=SCHEMA_ENCODING, data=spec.schema.encode()),
                message_encoding=MESSAGE_ENCODING, context=self._sinks)
            self.loop.subscribe(message_class(spec.msg_type), spec.topic, spec.qos,
                                _relay(channel))
        try:
            self.server = foxglove.start_server(
                name=f'hyperarm {self.get_namespace()}', host=host, port=port,
                capabilities=[Capability.Parameters], server_listener=self.parameters,
                context=self._sinks)
        except Exception as err:  # noqa: B902 - the SDK raises its own error types
            raise ParameterError('port', f'cannot listen on {host}:{port}: {err}') from None
        self.parameters.serve(self.server)
        self.loop.start()
        mode = 'its parameters can be set' if self.allow_set is True else 'read-only'
        self.get_logger().info(f'Foxglove WebSocket server on ws://{host}:{self.server.port} '
                               f'for {self.get_namespace()}, {mode}')
        if not channels.is_loopback(host):
            self.get_logger().warning(f'listening on {host}: anyone who reaches port '
                                      f'{self.server.port} can read every topic and set the '
                                      'gains (docs/FOXGLOVE.md)')

    def destroy_node(self) -> None:
        """Stop the loop thread, then the server."""
        self.loop.stop()
        self.server.stop()
        super().destroy_node()


def _relay(channel: foxglove.Channel):
    def relay(data: bytes, info: dict) -> None:
        if channel.has_sinks():
            channel.log(data, log_time=info['received_timestamp'])
    return relay


def run_view(namespace: str, host: str, port: int, allow_set: bool = False) -> int:
    """Run the view in this process until SIGINT or SIGTERM (``hyperarm view``)."""
    return run_node(ViewNode, ros_arguments(namespace, host, port, allow_set))


def main(args=None) -> None:
    """Entry point of ``ros2 run hyperarm view_node``."""
    sys.exit(run_node(ViewNode, args))


if __name__ == '__main__':
    main()
