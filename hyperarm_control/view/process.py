# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Start and stop the view node as a process of its own, as ``hyperarm demo --view`` does.

A process, not a node in the caller's: the view then has its own interpreter for its 1 kHz
relay, and its own rclpy context. It reads the state, so a simulator that waits for
``wait_for_subscribers`` readers of it counts the view too (docs/FOXGLOVE.md).
"""

from pathlib import Path
import subprocess

from hyperarm_control.processes import start_node, STOP_GRACE_S, stop_nodes
from hyperarm_control.view import DEFAULT_HOST, DEFAULT_PORT

VIEW_MODULE = 'hyperarm_control.ros.view_node'


def ros_arguments(namespace: str = '/', host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
                  allow_set: bool = False) -> list[str]:
    """Return the ROS arguments that run the view in ``namespace``, serving ``host:port``."""
    return ['--ros-args', '-r', f'__ns:={namespace}', '-p', f'host:={host}',
            '-p', f'port:={port}', '-p', f'allow_set:={str(allow_set).lower()}']


def start_view(env: dict, log: Path, namespace: str = '/', host: str = DEFAULT_HOST,
               port: int = DEFAULT_PORT, allow_set: bool = False) -> subprocess.Popen:
    """Start the view node with ``env`` (its ROS_DOMAIN_ID), its output going to ``log``."""
    return start_node(VIEW_MODULE, ros_arguments(namespace, host, port, allow_set), env, log)


def stop_view(proc: subprocess.Popen, grace: float = STOP_GRACE_S) -> int:
    """Stop a view started by :func:`start_view`; return its exit code."""
    stop_nodes([proc], grace)
    return proc.returncode
