# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The package's nodes as processes of their own, started and stopped as launch does.

A node runs as ``python -m MODULE --ros-args ...``, in an environment that sets its domain,
its output going to a log file. It is stopped with SIGINT, as launch stops it; one still
running after the grace period is killed.
"""

from pathlib import Path
import signal
import subprocess
import sys
import time

STOP_GRACE_S = 10.0
"""How long a node has to end after SIGINT before it is killed [s]."""


def params_arguments(params: list[Path]) -> list[str]:
    """Return the ROS arguments that load each of ``params``, later files overriding."""
    args = ['--ros-args']
    for path in params:
        args += ['--params-file', str(path)]
    return args


def start_node(module: str, ros_arguments: list[str], env: dict, log: Path
               ) -> subprocess.Popen:
    """Run ``module`` with ``ros_arguments`` and ``env``, its output going to ``log``."""
    with Path(log).open('w') as out:
        return subprocess.Popen([sys.executable, '-m', module, *ros_arguments], env=env,
                                stdout=out, stderr=subprocess.STDOUT)


def stop_nodes(procs: list[subprocess.Popen], grace: float = STOP_GRACE_S) -> None:
    """Send SIGINT to each of ``procs``, then kill those still running after ``grace`` s."""
    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    deadline = time.monotonic() + grace
    for proc in procs:
        try:
            proc.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
