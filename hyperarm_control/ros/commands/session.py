# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
What ``hyperarm param`` and ``hyperarm call`` share: a ROS context of their own, one-line errors.

Each command runs one short-lived node in a context of its own, without rclpy's signal
handlers, so that Ctrl-C is a KeyboardInterrupt as in the rest of the CLI.
"""

from contextlib import contextmanager
import os
import sys
from typing import Iterator

import rclpy
from rclpy.context import Context
from rclpy.signals import SignalHandlerOptions

MAX_DOMAIN_ID = 232
"""The largest ROS_DOMAIN_ID whose DDS ports fit in 16 bits (ROS 2's domain ID docs)."""


class CommandError(Exception):
    """One line for the user, and the exit status: 2 for bad input, 1 for the node's answer."""

    def __init__(self, message: str, status: int = 1) -> None:
        super().__init__(message)
        self.status = status


@contextmanager
def command_context() -> Iterator[Context]:
    """Yield an initialised rclpy context of this command's own; shut it down after."""
    context = Context()
    try:
        try:
            rclpy.init(args=[], context=context, signal_handler_options=SignalHandlerOptions.NO)
        except RuntimeError as err:  # rclpy's RCLError: ROS_DOMAIN_ID=abc, no DDS participant
            raise CommandError(f'cannot start ROS here: {str(err).splitlines()[0]}',
                               2) from None
        if context.get_domain_id() > MAX_DOMAIN_ID:  # Fast DDS would end the process
            raise CommandError(f'ROS_DOMAIN_ID {context.get_domain_id()} is beyond '
                               f'{MAX_DOMAIN_ID}, the largest DDS maps to ports', 2)
        yield context
    finally:
        rclpy.try_shutdown(context=context)


def command_node(context: Context, prefix: str, namespace: str):
    """
    Return this command's node, ``PREFIX_<pid>`` in ``namespace``, or a one-line error.

    Node creation is where the DDS participant comes up, so a middleware that cannot start
    (security enabled without keys, say) fails here, not in rclpy.init.
    """
    from rclpy.exceptions import NameValidationException
    from rclpy.node import Node
    try:
        return Node(f'{prefix}_{os.getpid()}', namespace=namespace, context=context,
                    start_parameter_services=False, enable_rosout=False)
    except NameValidationException as err:
        raise CommandError(f'--namespace {namespace!r} is not a valid ROS namespace '
                           f'({str(err).splitlines()[0]})', 2) from None
    except RuntimeError as err:  # rclpy's RCLError
        raise CommandError(f'cannot start ROS here: {str(err).splitlines()[0]}', 2) from None


def run_command(name: str, body) -> int:
    """
    Run ``body()``, which returns the lines to print; return the exit status.

    A :class:`CommandError` prints ``NAME: error: ...`` and returns its status; Ctrl-C
    prints that it was interrupted and returns 130.
    """
    try:
        lines = body()
    except CommandError as err:
        print(f'{name}: error: {err}', file=sys.stderr)
        return err.status
    except KeyboardInterrupt:
        print(f'{name}: interrupted', file=sys.stderr)
        return 130
    print('\n'.join(lines))
    return 0
