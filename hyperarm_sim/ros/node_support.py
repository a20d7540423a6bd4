# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""What the nodes need from ROS: schema parameters, stamps, lean publishers, and a main loop."""

import sys
from typing import Any, Callable

from builtin_interfaces.msg import Time
from hyperarm_sim.errors import ParameterError
from hyperarm_sim.params import coerce, Field, SCHEMA, SHARED
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
import rclpy
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                              ParameterException)
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter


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
        values[field.name] = coerce(field.name, param.value)
    return values


def parameter_value(param: Parameter) -> Any:
    """Return a parameter's value checked against the schema (ParameterError if bad)."""
    return coerce(param.name, param.value)


def stamp_of(ns: int) -> Time:
    """Build a builtin_interfaces/Time from integer nanoseconds."""
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def run_node(node_factory: Callable[[], Node], args=None) -> int:
    """
    Spin one node until shutdown; a bad parameter is one line on stderr and exit code 2.

    A node whose control loop (its ``loop`` attribute) failed exits with code 1.
    """
    rclpy.init(args=args)
    node = None
    try:
        node = node_factory()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except ParameterError as err:
        name = getattr(node_factory, 'NODE_NAME', node_factory.__name__)
        print(f'{name}: error: {err}', file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:  # noqa: B902 - SIGINT/SIGTERM can shut the context mid-wait
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    loop = getattr(node, 'loop', None)
    return 1 if loop is not None and loop.failure is not None else 0


def lean_publisher(node: Node, msg_type, topic: str, qos):
    """
    Create a publisher without rclpy's default QoS-event handlers.

    Each handler is one more entity in every executor wait: on this machine the simulator's
    executor iteration drops from about 165 us to about 120 us without them. Subscriptions
    keep theirs, so a QoS mismatch is still reported on the receiving side.
    """
    return node.create_publisher(msg_type, topic, qos,
                                 event_callbacks=PublisherEventCallbacks(
                                     use_default_callbacks=False))
