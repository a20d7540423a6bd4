# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The view's live parameters: what Foxglove's Parameters panel gets and sets.

Every get and set goes through the nodes' own parameter services (AsyncParameterClient),
so their checks decide; a refusal comes back as an error status with the node's reason.
The server calls these on its own threads, and the node's executor takes the answers. A
get waits ``SERVICE_TIMEOUT_S`` at most, however many nodes it asks: a node whose services
are not there by then is left out. A set waits as long for the nodes it sets (one that is
not there is refused), then reads the values back with a get.
"""

import threading
import time
from typing import Any, Mapping

import foxglove
from foxglove.websocket import ServerListener, StatusLevel, WebSocketServer
from hyperarm_control.view import channels
from hyperarm_sim.errors import ParameterError
from hyperarm_sim.interface import PARAMETER_EVENTS
from rcl_interfaces.msg import ParameterEvent
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import qos_profile_parameter_events

SERVICE_TIMEOUT_S = 2.0
"""How long a get or set from Foxglove waits for the nodes' services and answers."""
RESEND_S = 0.5
"""A get not answered in this long is sent again (within SERVICE_TIMEOUT_S)."""
POLL_S = 0.05
"""How often a request looks for the nodes' services (an answer wakes it at once)."""


class ViewParameters(ServerListener):
    """The server's parameter callbacks, answered by the arm's nodes over their services."""

    def __init__(self, node: Node, allow_set: bool) -> None:
        self.node = node
        self.allow_set = allow_set
        self.exposed = channels.ParameterMap(node.get_namespace())
        self._clients = {path: AsyncParameterClient(node, path) for path in self.exposed.nodes}
        self.server: WebSocketServer | None = None

    def serve(self, server: WebSocketServer) -> None:
        """Answer on ``server`` from now on, and pass the nodes' parameter events to it."""
        self.server = server
        self.node.create_subscription(ParameterEvent, PARAMETER_EVENTS, self._on_event,
                                      qos_profile_parameter_events)

    # --- the server's callbacks ------------------------------------------------------------
    def on_get_parameters(self, client, param_names: list[str], request_id=None):
        return self._guarded(self.values, list(param_names))

    def on_set_parameters(self, client, parameters: list, request_id=None):
        return self._guarded(self.set_values, list(parameters))

    def _guarded(self, call, argument: list) -> list:
        try:
            return call(argument)
        except Exception as err:  # noqa: B902 - the SDK would only log "Callback failed"
            self.node.get_logger().error(f'Foxglove parameter request failed: '
                                         f'{type(err).__name__}: {err}')
            return []

    # --- get and set -------------------------------------------------------------------------
    def values(self, names: list[str], paths: set[str] | None = None
               ) -> list[foxglove.Parameter]:
        """
        Return the current values of ``names`` (all exposed ones if empty), as answered.

        Only the nodes in ``paths`` are asked, if given.
        """
        wanted = [n for n in names if n in self.exposed.targets] if names \
            else list(self.exposed.targets)
        asked: dict[str, list[tuple[str, str]]] = {}
        for name in wanted:
            path, parameter = self.exposed.targets[name]
            if paths is None or path in paths:
                asked.setdefault(path, []).append((name, parameter))

        def get(client: AsyncParameterClient, path: str):
            return client.get_parameters([p for _, p in asked[path]])
        # A get changes nothing: one whose answer is late is sent again.
        futures = ask_nodes(self._clients, set(asked), get, again=True)
        return [channels.foxglove_parameter(n, parameter_value_to_python(v))
                for path, future in futures.items() if future.done()
                for (n, _), v in zip(asked[path], future.result().values)]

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

        def set_them(client: AsyncParameterClient, path: str):
            return client.set_parameters([p for _, p in by_node[path]])
        futures = ask_nodes(self._clients, set(by_node), set_them, again=False)
        unanswered: dict[str, Any] = {}
        for path, items in by_node.items():
            future = futures.get(path)
            for index, (name, param) in enumerate(items):
                if future is None or not future.done():
                    unanswered[name] = param.value
                    refused[name] = (param.value, f'{path} did not answer within '
                                     f'{SERVICE_TIMEOUT_S:g} s')
                elif not future.result().results[index].successful:
                    refused[name] = (param.value, future.result().results[index].reason)
        # Read back from every node but those whose services did not come: a set whose
        # answer was lost on its way (a service that had just appeared) is in force if the
        # node says so.
        missing = set(by_node) - set(futures)
        current = self.values([p.name for p in requested],
                              paths=set(self.exposed.nodes) - missing)
        kept = {p.name: p.get_value() for p in current}
        for name, value in unanswered.items():
            if name in kept and kept[name] == value:
                del refused[name]
        for name, (value, reason) in refused.items():
            self.node.get_logger().warning(f'Foxglove set refused: {name} = {value!r}: {reason}')
        server = self.server  # None only before serve(): no client has the statuses yet
        if server is not None:
            for name, (value, reason) in refused.items():
                server.publish_status(channels.refusal_text(name, value, reason,
                                                            kept.get(name)),
                                      StatusLevel.Error, channels.status_id(name))
            accepted = [channels.status_id(p.name) for p in requested if p.name not in refused]
            if accepted:
                server.remove_status(accepted)
        return current

    def _on_event(self, event: ParameterEvent) -> None:
        updates = [channels.foxglove_parameter(name, parameter_value_to_python(p.value))
                   for p in list(event.new_parameters) + list(event.changed_parameters)
                   if (name := self.exposed.name(event.node, p.name))]
        if updates:
            self.server.publish_parameter_values(updates)


def ask_nodes(clients: Mapping[str, AsyncParameterClient], paths: set[str], request,
              again: bool, timeout: float = SERVICE_TIMEOUT_S, resend: float = RESEND_S
              ) -> dict[str, Any]:
    """
    Send ``request(client, path)`` to each of ``paths`` once its services are there.

    Return, per node asked, its answered future if one is done, else its last one: once
    every node has answered or ``timeout`` has passed. A service that has just appeared
    can lose its first answer (Fast DDS sends it only to a reader it has matched), so with
    ``again`` a request unanswered for ``resend`` s is sent again; an answer to any of the
    copies counts, and the others are cancelled.
    """
    deadline = time.monotonic() + timeout
    sent: dict[str, list[tuple[float, Any]]] = {}
    answer = threading.Event()  # set by the executor's thread as an answer comes
    while True:
        now = time.monotonic()
        for path in paths:
            copies = sent.get(path, [])
            answered = any(f.done() for _, f in copies)
            late = again and copies and not answered and now - copies[-1][0] >= resend
            if (not copies or late) and clients[path].services_are_ready():
                future = request(clients[path], path)
                future.add_done_callback(lambda _: answer.set())
                sent.setdefault(path, []).append((now, future))
        done = {path: next((f for _, f in copies if f.done()), copies[-1][1])
                for path, copies in sent.items()}
        if now >= deadline or (len(done) == len(paths)
                               and all(f.done() for f in done.values())):
            for path, copies in sent.items():
                for _, future in copies:
                    if future is not done[path]:
                        future.cancel()  # the client forgets it, answered or not
            return done
        # Services that are not there yet have no event to wait on: look again in POLL_S.
        answer.wait(min(POLL_S, max(deadline - now, 0.0)))
        answer.clear()
