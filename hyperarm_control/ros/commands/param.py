# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
``hyperarm param``: list, get, describe and set a running node's parameters, without ros2cli.

It talks to the node's own parameter services through rclpy's public
:class:`rclpy.parameter_client.AsyncParameterClient`, from a node of its own
(``hyperarm_param_<pid>``, visible in the graph while it runs). A relative NODE resolves
against that node's namespace, ``--namespace``, as every relative ROS name does.

VALUE is read as YAML, as ``ros2 param set`` reads it, and then typed against the type the
node describes for the parameter. ``ros2 param set`` sends the YAML's own type: ``18`` goes
as an integer, which a double parameter without dynamic typing refuses ("Wrong parameter
type"), and which hyperarm's double parameters (dynamically typed, so that a params file
may write 20 for 20.0) accept, turning the parameter into an integer one. Here a double
parameter given ``18`` gets the double 18.0: the type is the value's as the node reports it
(``get_parameter_types``), or double for a hyperarm double parameter that such a set made
an integer. A string parameter gets the text as written (``123`` stays the string '123').
Any other mismatch is sent as YAML reads it, and the node's refusal is printed.
"""

import math

from hyperarm_control.ros.commands.session import (command_context, command_node,
                                                   CommandError, run_command)
from hyperarm_sim.config.params import FIELDS, YAML_ERRORS
from hyperarm_sim.interface import CONTROLLER_NODE, SIM_NODE
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterDescriptor, ParameterType, ParameterValue
from rclpy.context import Context
from rclpy.exceptions import NameValidationException
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
import yaml

TYPE_NAMES = {
    ParameterType.PARAMETER_NOT_SET: 'not set', ParameterType.PARAMETER_BOOL: 'bool',
    ParameterType.PARAMETER_INTEGER: 'integer', ParameterType.PARAMETER_DOUBLE: 'double',
    ParameterType.PARAMETER_STRING: 'string', ParameterType.PARAMETER_BYTE_ARRAY: 'byte array',
    ParameterType.PARAMETER_BOOL_ARRAY: 'bool array',
    ParameterType.PARAMETER_INTEGER_ARRAY: 'integer array',
    ParameterType.PARAMETER_DOUBLE_ARRAY: 'double array',
    ParameterType.PARAMETER_STRING_ARRAY: 'string array'}
"""A parameter type as ``ros2 param describe`` names it."""
ARRAY_TYPES = (ParameterType.PARAMETER_BYTE_ARRAY, ParameterType.PARAMETER_BOOL_ARRAY,
               ParameterType.PARAMETER_INTEGER_ARRAY, ParameterType.PARAMETER_DOUBLE_ARRAY,
               ParameterType.PARAMETER_STRING_ARRAY)


def _integer(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def typed_value(text: str, declared: int) -> ParameterValue:
    """Return VALUE ``text`` read as YAML and typed against the ``declared`` ParameterType."""
    try:
        value = yaml.safe_load(text)
    except YAML_ERRORS:
        value = text  # as ros2 param set: what is not YAML is a string
    if declared == ParameterType.PARAMETER_DOUBLE and (_integer(value) or isinstance(value, str)):
        try:
            value = float(value)  # YAML 1.1 reads 1e3 as a string, Python as 1000.0
        except (OverflowError, ValueError):
            pass  # sent as it is; the node says why it refuses
    elif declared == ParameterType.PARAMETER_DOUBLE_ARRAY and isinstance(value, list) \
            and value and all(_integer(v) or isinstance(v, float) for v in value):
        value = [float(v) for v in value]
    elif (declared == ParameterType.PARAMETER_STRING and not isinstance(value, str)) \
            or value is None:
        value = text  # None would be NOT_SET, which undeclares the parameter
    if value == [] and declared in ARRAY_TYPES:
        return ParameterValue(type=declared)  # an empty list has no type of its own
    items = value if isinstance(value, list) else [value]
    try:
        if any(_integer(v) and not -2**63 <= v < 2**63 for v in items):
            raise OverflowError  # the message takes it, and its serialisation fails later
        return Parameter('value', value=value).get_parameter_value()
    except (AssertionError, OverflowError, TypeError, ValueError):
        brief = text if len(text) <= 40 else f'{text[:37]}...'
        raise CommandError(f'VALUE {brief!r} is no ROS parameter value (a bool, a '
                           '64-bit integer, a double, a string, or a list of one of '
                           'them)', 2) from None


def shown(value: ParameterValue) -> str:
    """Return a parameter value as YAML on one line, which VALUE reads back to the same."""
    python = parameter_value_to_python(value)
    if isinstance(python, float) and not math.isfinite(python):
        return '.nan' if math.isnan(python) else ('.inf' if python > 0 else '-.inf')
    return yaml.safe_dump(python, default_flow_style=True, width=math.inf).removesuffix(
        '\n...\n').strip()


def describe_lines(descriptor: ParameterDescriptor) -> list[str]:
    """Describe a parameter in the layout of ``ros2 param describe``."""
    lines = [f'Parameter name: {descriptor.name}',
             f'  Type: {TYPE_NAMES.get(descriptor.type, descriptor.type)}']
    if descriptor.description:
        lines.append(f'  Description: {descriptor.description}')
    lines += [f'  Read only: {str(descriptor.read_only).lower()}',
              f'  Dynamic typing: {str(descriptor.dynamic_typing).lower()}']
    constraints = [f'    Min value: {r.from_value}' for r in descriptor.floating_point_range
                   + descriptor.integer_range]
    constraints += [f'    Max value: {r.to_value}' for r in descriptor.floating_point_range
                    + descriptor.integer_range]
    constraints += [f'    Step: {r.step}' for r in descriptor.floating_point_range
                    + descriptor.integer_range if r.step]
    if descriptor.additional_constraints:
        constraints.append(f'    {descriptor.additional_constraints}')
    if constraints:
        lines += ['  Constraints:', *constraints]
    return lines


class _Session:
    """A node of this process, a client of the remote node's parameters, and a timeout."""

    def __init__(self, context: Context, target: str, namespace: str, timeout: float) -> None:
        self.timeout = timeout
        self.node = command_node(context, 'hyperarm_param', namespace)
        if target.startswith('~'):
            self.node.destroy_node()
            raise CommandError(f'NODE {target!r} is a private name, which would name '
                               "this command's own node: give the node by its name", 2)
        try:
            self.client = AsyncParameterClient(self.node, target)
        except NameValidationException as err:
            self.node.destroy_node()
            raise CommandError(f'NODE {target!r} is not a valid node name '
                               f'({str(err).splitlines()[0]})', 2) from None
        base = self.node.get_namespace().rstrip('/')
        self.name = target if target.startswith('/') else f'{base}/{target}'
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)

    def connect(self) -> None:
        """Wait for the node's parameter services, or say what the graph holds instead."""
        if self.client.wait_for_services(self.timeout):
            return
        seen = sorted(f'{ns.rstrip("/")}/{n}' for n, ns in
                      self.node.get_node_names_and_namespaces()
                      if n != self.node.get_name())
        domain = self.node.context.get_domain_id()
        if self.name in seen:
            raise CommandError(f'{self.name} is running but offered no parameter '
                               f'services within {self.timeout:g} s')
        others = ', '.join(seen[:8]) + (', ...' if len(seen) > 8 else '') if seen else 'none'
        raise CommandError(f'no node {self.name} answered within {self.timeout:g} s on '
                           f'ROS_DOMAIN_ID {domain} (nodes seen: {others})')

    def answer(self, future, what: str):
        """Return the result of a service call, or an error if it did not come in time."""
        self.executor.spin_until_future_complete(future, timeout_sec=self.timeout)
        if not future.done():
            raise CommandError(f'{self.name} did not answer {what} within '
                               f'{self.timeout:g} s')
        return future.result()

    def descriptor(self, name: str) -> ParameterDescriptor:
        """Return the node's descriptor of ``name``, or an error if it has no such parameter."""
        found = self.answer(self.client.describe_parameters([name]), 'describe').descriptors
        if not found:
            raise CommandError(f'{self.name} has no parameter {name!r} '
                               f'(hyperarm param list {self.name} names them)')
        return found[0]

    def close(self) -> None:
        """Destroy the node and its clients."""
        self.executor.shutdown(timeout_sec=0.0)
        self.node.destroy_node()


def _run(session: _Session, args) -> list[str]:
    session.connect()
    if args.verb == 'list':
        result = session.answer(session.client.list_parameters(), 'list').result
        return sorted(result.names)
    if args.verb == 'describe':
        return describe_lines(session.descriptor(args.name))
    if args.verb == 'get':
        values = session.answer(session.client.get_parameters([args.name]), 'get').values
        if not values:
            session.descriptor(args.name)  # names the missing parameter
            raise CommandError(f'{session.name} gave no value of {args.name}')
        return [shown(values[0])]
    # The value's type, not the descriptor's: rclpy writes a refused set's type into the
    # descriptor of a dynamically typed parameter (describe then says string beside 25.0).
    types = session.answer(session.client.get_parameter_types([args.name]), 'types').types
    if not types:
        session.descriptor(args.name)  # names the missing parameter
        raise CommandError(f'{session.name} gave no type of {args.name}')
    declared = types[0]
    field = FIELDS.get(args.name) if session.name.rpartition('/')[2] in (
        CONTROLLER_NODE, SIM_NODE) else None  # another node's parameter keeps its own type
    if field is not None and field.kind is float:
        declared = ParameterType.PARAMETER_DOUBLE  # made an integer by `ros2 param set k1 25`
    value = typed_value(args.value, declared)
    result = session.answer(session.client.set_parameters(
        [ParameterMsg(name=args.name, value=value)]), 'set').results[0]
    if not result.successful:
        raise CommandError(f'{session.name} refused {args.name} = {shown(value)}: '
                           f'{result.reason or "no reason given"}')
    return [f'{session.name}: {args.name} = {shown(value)} ({TYPE_NAMES[value.type]})']


def run(args) -> int:
    """Run ``hyperarm param VERB NODE [NAME [VALUE]]``; return the exit status."""
    def body() -> list[str]:
        with command_context() as context:
            session = _Session(context, args.node, args.namespace, args.timeout)
            try:
                return _run(session, args)
            finally:
                session.close()
    return run_command('hyperarm param', body)
