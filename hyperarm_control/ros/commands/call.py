# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
``hyperarm call SERVICE [true|false]``: call a node's reset or pause service, without ros2cli.

The package's nodes offer two kinds of service, both std_srvs: ``~/reset`` (Trigger) of the
simulator and the analysis node, and ``~/pause`` (SetBool) of the player. This is what
``ros2 service call`` does for those two types: the service's type is read from the graph,
a SetBool takes ``true`` or ``false``, a Trigger nothing, and the answer's ``message`` is
printed. A refusal (``success`` false) exits with status 1, as a node that does not answer.

Building the parser imports nothing of ROS; ``run`` does.
"""

import argparse
import time

from hyperarm_control.study import arguments

TYPES = ('std_srvs/srv/Trigger', 'std_srvs/srv/SetBool')
BOOLEANS = {'true': True, 'false': False}
GRAPH_POLL_S = 0.1


_timeout = arguments.positive('a number of seconds')


def add_parser(commands) -> argparse.ArgumentParser:
    """Add the ``call`` subcommand to the CLI's subparsers."""
    call = commands.add_parser(
        'call', help="call a node's ~/reset or ~/pause service",
        description='What `ros2 service call` does for the services of the package, without '
        'ros2cli: ~/reset of the simulator and of the analysis node (std_srvs/Trigger, no '
        'argument) and ~/pause of the player (std_srvs/SetBool: true pauses, false resumes), '
        'on the ROS_DOMAIN_ID of the environment. SERVICE is absolute '
        '(/hyperarm_player/pause) or relative to --namespace. A refusal, and a service that '
        'does not answer, exit with status 1.')
    call.add_argument('service', metavar='SERVICE', help='e.g. /hyperarm_sim/reset')
    call.add_argument('value', metavar='true|false', nargs='?',
                      help='the SetBool request (pause: true pauses, false resumes)')
    call.add_argument('--namespace', default='/', metavar='NS',
                      help='namespace a relative SERVICE is in (default: /)')
    call.add_argument('--timeout', type=_timeout, default=10.0, metavar='T',
                      help='seconds to wait for the service and its answer, in all '
                      '(default: 10)')
    return call


def _request(kind, value: str | None):
    """Return the request of service class ``kind`` for the command line's ``value``."""
    from hyperarm_control.ros.commands.session import CommandError
    from std_srvs.srv import SetBool, Trigger
    if kind is Trigger:
        if value is not None:
            raise CommandError(f'a std_srvs/srv/Trigger takes no value (got {value!r})', 2)
        return Trigger.Request()
    if value is None:
        raise CommandError('a std_srvs/srv/SetBool takes true or false: give one after the '
                           'service name', 2)
    if value.lower() not in BOOLEANS:
        raise CommandError(f'a std_srvs/srv/SetBool takes true or false (got {value!r})', 2)
    return SetBool.Request(data=BOOLEANS[value.lower()])


def _call(context, args) -> list[str]:
    from hyperarm_control.ros.commands.session import command_node, CommandError
    from rclpy.exceptions import NameValidationException
    from rclpy.executors import SingleThreadedExecutor
    if args.service.startswith('~'):
        raise CommandError(f'SERVICE {args.service!r} is a private name, which would name a '
                           "service of this command's own node: give the node's name", 2)
    deadline = time.monotonic() + args.timeout  # one for the whole command
    node = command_node(context, 'hyperarm_call', args.namespace)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        try:
            name = node.resolve_service_name(args.service)
        except NameValidationException as err:
            raise CommandError(f'SERVICE {args.service!r} is not a valid service name '
                               f'({str(err).splitlines()[0]})', 2) from None
        kind = _discovered_type(node, executor, name, deadline, args.timeout)
        request = _request(kind, args.value)
        client = node.create_client(kind, name)
        # Seen in the graph is not yet matched: a request sent before would be lost.
        if not client.wait_for_service(timeout_sec=max(0.0, deadline - time.monotonic())):
            raise CommandError(f'{name} is in the graph but did not accept this client '
                               f'within {args.timeout:g} s')
        future = client.call_async(request)
        executor.spin_until_future_complete(
            future, timeout_sec=max(0.0, deadline - time.monotonic()))
        if not future.done():
            raise CommandError(f'{name} did not answer within {args.timeout:g} s')
        answer = future.result()
    finally:
        executor.shutdown(timeout_sec=0.0)
        node.destroy_node()
    if not answer.success:
        raise CommandError(f'{name} refused: {answer.message or "no reason given"}')
    return [f'{name}: {answer.message}' if answer.message else f'{name}: done']


def _discovered_type(node, executor, name: str, deadline: float, timeout: float):
    """Wait until ``deadline`` for ``name`` in the graph; return its service class."""
    from hyperarm_control.ros.commands.session import CommandError
    from std_srvs.srv import SetBool, Trigger
    while True:
        offered = dict(node.get_service_names_and_types())
        if name in offered:
            break
        if time.monotonic() >= deadline:
            ours = sorted(s for s in offered if s.endswith(('/reset', '/pause')))
            raise CommandError(f'no service {name} within {timeout:g} s on ROS_DOMAIN_ID '
                               f'{node.context.get_domain_id()} (reset and pause services '
                               f'seen: {", ".join(ours) or "none"})')
        executor.spin_once(timeout_sec=GRAPH_POLL_S)
    types = offered[name]
    classes = dict(zip(TYPES, (Trigger, SetBool)))
    kind = next((classes[t] for t in types if t in classes), None)
    if kind is None:
        raise CommandError(f'{name} is a {", ".join(types)}; hyperarm call knows only '
                           f'{" and ".join(TYPES)}', 2)
    return kind


def run(args) -> int:
    """Run ``hyperarm call SERVICE [VALUE]``; return the exit status."""
    from hyperarm_control.ros.commands.session import command_context, run_command

    def body() -> list[str]:
        with command_context() as context:
            return _call(context, args)
    return run_command('hyperarm call', body)
