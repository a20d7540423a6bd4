# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""What the nodes need from ROS: schema parameters, QoS, lean publishers, and a main loop."""

import importlib
import signal
import sys
from typing import Any, Callable

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from hyperarm_sim.config.params import coerce, Field, FIELDS, SCHEMA, SHARED
from hyperarm_sim.errors import ParameterError
from hyperarm_sim.interface import QosSpec
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
import rclpy
from rclpy.duration import Duration
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                              ParameterException)
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                       ReliabilityPolicy)


def fields_for(section: str) -> list[Field]:
    """List the schema fields a node named ``section`` reads: the shared ones and its own."""
    return [f for f in SCHEMA if f.section == SHARED or section in f.sections]


def descriptor(field: Field) -> ParameterDescriptor:
    """Describe ``field`` for ``ros2 param describe``: doc, read-only, limits."""
    desc = ParameterDescriptor(description=field.doc, read_only=not field.live)
    if field.kind is float:
        desc.dynamic_typing = True  # a params file may write 20 for 20.0
        if field.low is not None:
            desc.floating_point_range = [FloatingPointRange(from_value=field.low,
                                                            to_value=field.high, step=0.0)]
    return desc


def declare_read_only(node: Node, name: str, default, doc: str):
    """
    Declare a read-only parameter of ``node`` and return its value.

    A value of another type than ``default``'s (``-p rate:=2`` for a double) is a
    ParameterError naming the parameter, for the one-line error at start.
    """
    try:
        return node.declare_parameter(
            name, default, ParameterDescriptor(description=doc, read_only=True)).value
    except ParameterException as err:
        raise ParameterError(name, str(err)) from None


def declare_schema(node: Node, section: str) -> dict[str, Any]:
    """
    Declare every parameter of ``section``; return their values, type-checked.

    Raises ParameterError with the parameter's name on a bad value from the params file.
    """
    values: dict[str, Any] = {}
    for field in fields_for(section):
        try:
            param = node.declare_parameter(field.name, field.default, descriptor(field))
        except InvalidParameterTypeException as err:
            raise ParameterError(field.name, f'must be of type {field.kind.__name__}',
                                 getattr(err, 'value', None)) from None
        except InvalidParameterValueException:
            raise ParameterError(field.name, f'must be in [{field.low:g}, {field.high:g}]'
                                 ) from None
        except ParameterException as err:
            raise ParameterError(field.name, str(err)) from None
        values[field.name] = within_limits(field.name, coerce(field.name, param.value))
    return values


def parameter_value(param: Parameter) -> Any:
    """
    Return a parameter's value checked against the schema (ParameterError if bad).

    The descriptor's hard limits are checked here too: rclpy checks a FloatingPointRange
    on a double only, so an integer (``ros2 param set ... command_timeout 61``) passes it.
    """
    return within_limits(param.name, coerce(param.name, param.value))


def within_limits(name: str, value: Any) -> Any:
    """Return ``value``, or a ParameterError if it lies outside the field's [low, high]."""
    field = FIELDS[name]
    if field.low is not None and isinstance(value, float) \
            and not field.low <= value <= field.high:
        raise ParameterError(name, f'must be in [{field.low:g}, {field.high:g}]', value)
    return value


def checked_parameters(params: list[Parameter]) -> SetParametersResult:
    """
    Check a set of parameters against the schema; the first bad one rejects them all.

    Names the schema does not know pass: they belong to whoever declared them (rclpy's
    own ``use_sim_time``, say). The descriptors' ranges are checked by rclpy before this.
    """
    for param in params:
        if param.name in FIELDS:
            try:
                parameter_value(param)
            except ParameterError as err:
                return SetParametersResult(successful=False, reason=str(err))
    return SetParametersResult(successful=True)


DIAGNOSTIC_LEVELS = {'OK': DiagnosticStatus.OK, 'WARN': DiagnosticStatus.WARN,
                     'ERROR': DiagnosticStatus.ERROR}


def diagnostic_status(level: str, name: str, message: str, values: dict) -> DiagnosticStatus:
    """Build a status from the core's plain report: level 'OK', 'WARN' or 'ERROR'."""
    return DiagnosticStatus(level=DIAGNOSTIC_LEVELS[level], name=name, message=message,
                            hardware_id='hyperarm',
                            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])


def stamp_of(ns: int) -> Time:
    """Build a builtin_interfaces/Time from integer nanoseconds."""
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _note_stop_request(_signum, _frame) -> None:
    """
    Python's half of SIGINT and SIGTERM: nothing to do, and above all no KeyboardInterrupt.

    rclpy's own handler, installed on top of this one by ``rclpy.init``, shuts the context
    down, which ends the executor's spin; it then calls this one. A terminal's Ctrl-C
    reaches the whole process group and launch sends each node its own SIGINT after it, so
    a second signal can land while the node is being destroyed: raising there printed a
    traceback and made the exit code -2.
    """


SPIN_POLL_S = 0.5
"""
How often the spin looks at its context between callbacks. A player stopped by SIGINT was seen
still waiting in rclpy's ``Executor.spin`` long after its context had shut down: waking up this
often ends the spin within this time, whatever woke it or failed to.
"""


def run_node(node_factory: Callable[[], Node], args=None) -> int:
    """
    Spin one node until SIGINT, SIGTERM or shutdown, and return the process's exit code.

    0 after a stop by signal; 2 with one line on stderr for a bad parameter; 1 if the
    node's control loop (its ``loop`` attribute) failed.
    """
    signal.signal(signal.SIGINT, _note_stop_request)
    signal.signal(signal.SIGTERM, _note_stop_request)
    rclpy.init(args=args)
    executor = SingleThreadedExecutor()  # first: a signal during the node's start ends its spin
    node = None
    try:
        node = node_factory()
        executor.add_node(node)
        while rclpy.ok():
            executor.spin_once(timeout_sec=SPIN_POLL_S)
    except ParameterError as err:
        name = getattr(node_factory, 'NODE_NAME', node_factory.__name__)
        print(f'{name}: error: {err}', file=sys.stderr)
        return 2
    except ExternalShutdownException:
        pass
    except Exception:  # noqa: B902 - a signal can shut the context mid-construction
        if rclpy.ok():
            raise
    finally:
        executor.shutdown(timeout_sec=0.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        # From here on the process only exits. Ignored, not handled: the interpreter puts
        # handled signals back to their default (terminate) while it finalises, and the DDS
        # participant can take a while to leave.
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
    loop = getattr(node, 'loop', None)
    return 1 if loop is not None and loop.failure is not None else 0


def publish_waiting(publisher, message, context,
                    give_up: Callable[[], bool] = lambda: False) -> int:
    """
    Publish ``message``, again while a full reliable history refuses it; return the refusals.

    A KEEP_ALL reliable writer waits for its slowest reliable reader: with Fast DDS a publish
    on a full history fails after 100 ms (interface.LOCKSTEP_QOS), and the same message goes
    again, so nothing is lost. A shutdown, or ``give_up()`` (a node that is stopping), ends
    the wait.
    """
    refused = 0
    while True:
        try:
            publisher.publish(message)
            return refused
        except RuntimeError:  # rclpy's RCLError: "Failed to publish"
            if not context.ok() or give_up():
                raise
            refused += 1


def qos_profile(qos: QosSpec | QoSProfile | int) -> QoSProfile | int:
    """Build the rclpy profile of a contract QoS (:mod:`hyperarm_sim.interface`)."""
    if not isinstance(qos, QosSpec):
        return qos
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if qos.keep_all else HistoryPolicy.KEEP_LAST,
        depth=qos.depth,
        reliability=ReliabilityPolicy.RELIABLE if qos.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if qos.transient_local
                    else DurabilityPolicy.VOLATILE))


def lean_publisher(node: Node, msg_type, topic: str, qos: QosSpec | QoSProfile | int):
    """
    Create a publisher without rclpy's default QoS-event handlers.

    Each handler is one more entity in every wait of the executor that also serves the
    node's parameters. Subscriptions keep theirs, so a QoS mismatch is still reported on
    the receiving side.
    """
    return node.create_publisher(msg_type, topic, qos_profile(qos),
                                 event_callbacks=PublisherEventCallbacks(
                                     use_default_callbacks=False))


def adapted_qos(offered: list[QoSProfile], depth: int = 1000, keep_all: bool = False
                ) -> QoSProfile:
    """
    Return a reader QoS that matches every offered profile and loses nothing it need not.

    Reliable only if every writer is, transient-local likewise, as ``ros2 bag record``
    adapts (history does not affect matching, and discovery does not report a remote
    writer's). The default depth holds about a second of the 1 kHz topics. With
    ``keep_all`` the reader keeps every sample until it is taken (KEEP_ALL; Fast DDS bounds
    it at 5000 untaken samples): a reader that falls behind then refuses new samples
    instead of overwriting untaken ones, so a reliable KEEP_ALL writer waits for it (the
    lockstep state and moment), and any other writer's own QoS decides what is lost.
    """
    reliable = all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
    latched = all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if keep_all else HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def qos_dict(qos: QoSProfile) -> dict[str, Any]:
    """Describe an offered QoS profile as rosbag2 9 does in its metadata."""
    def duration(d: Duration) -> dict[str, int]:
        ns = d.nanoseconds
        return {'sec': ns // 1_000_000_000, 'nsec': ns % 1_000_000_000}
    return {
        'history': HistoryPolicy(qos.history).name.lower(),
        'depth': qos.depth,
        'reliability': ReliabilityPolicy(qos.reliability).name.lower(),
        'durability': DurabilityPolicy(qos.durability).name.lower(),
        'deadline': duration(qos.deadline),
        'lifespan': duration(qos.lifespan),
        'liveliness': LivelinessPolicy(qos.liveliness).name.lower(),
        'liveliness_lease_duration': duration(qos.liveliness_lease_duration),
        'avoid_ros_namespace_conventions': qos.avoid_ros_namespace_conventions,
    }


def message_class(msg_type: str):
    """Import the Python class of ``pkg/msg/Type``."""
    package, _, name = msg_type.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)
