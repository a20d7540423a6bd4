# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Real nodes in separate processes over DDS, and an in-test probe node to talk to them.

Every test gets its own ROS_DOMAIN_ID and localhost-only discovery; every process it starts
is ended (SIGINT, then SIGKILL) when the test ends, pass or fail.
"""

from contextlib import contextmanager
import itertools
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time
from typing import Callable, Iterator

from hyperarm_sim.config.params import section_key
from hyperarm_sim.interface import ANALYSIS_NODE, CONTROLLER_NODE, QosSpec, RECORDER_NODE, SIM_NODE
from hyperarm_sim.ros.node_support import qos_profile
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile
import yaml

ROOT = Path(__file__).resolve().parents[1]


def _domain_range() -> range:
    """
    Return the DDS domains this test process may use: 1..100, or its share under xdist.

    The workers of ``pytest -n N`` run tests at the same time on one host, so each takes a
    range of its own; tests within a worker run one after another and end their processes.
    """
    workers = int(os.environ.get('PYTEST_XDIST_WORKER_COUNT', '1'))
    worker = int(os.environ.get('PYTEST_XDIST_WORKER', 'gw0').removeprefix('gw'))
    span = 100 // workers
    return range(1 + worker * span, 1 + (worker + 1) * span)


_RANGE = list(_domain_range())
_START = os.getpid() % len(_RANGE)  # another suite on the host most likely starts elsewhere
_DOMAINS = itertools.cycle(_RANGE[_START:] + _RANGE[:_START])


def ros_env(domain: int) -> dict[str, str]:
    """Return an environment on a private DDS domain, discovery limited to this host."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.pop('ROS_STATIC_PEERS', None)
    return env


def new_domain() -> int:
    """Return a domain id no other test of this run uses."""
    return next(_DOMAINS)


NODE_SECTIONS = {'hyperarm_sim.ros.sim_node': section_key(SIM_NODE),
                 'hyperarm_control.ros.controller_node': section_key(CONTROLLER_NODE),
                 'hyperarm_control.ros.recorder_node': section_key(RECORDER_NODE),
                 'hyperarm_control.ros.analysis_node': section_key(ANALYSIS_NODE)}


def overlay_file(section: str, overrides: dict) -> Path:
    """Write a params file that sets ``overrides`` in ``section`` (it wins over the preset)."""
    tree: dict = {}
    for name, value in overrides.items():
        *parents, leaf = name.split('.')
        node = tree
        for key in parents:
            node = node.setdefault(key, {})
        node[leaf] = value
    handle = tempfile.NamedTemporaryFile('w', suffix='.yaml', delete=False)
    with handle:
        yaml.safe_dump({section: {'ros__parameters': tree}}, handle)
    return Path(handle.name)


@contextmanager
def node_process(domain: int, module: str, params: str | Path, *, ros_args: tuple = (),
                 process_group: int | None = None, **overrides) -> Iterator[subprocess.Popen]:
    """
    Run ``python -m module`` as a ROS node with a params file and node-level overrides.

    ``ros_args`` go after them (``-r __node:=NAME``, as launch passes ``name=``); with
    ``process_group`` 0 the node leads a new process group, as a terminal's foreground job
    does, and with a pid it joins that one's group.
    """
    args = [sys.executable, '-m', module, '--ros-args', '--params-file', str(params)]
    overlay = overlay_file(NODE_SECTIONS[module], overrides) if overrides else None
    if overlay:
        args += ['--params-file', str(overlay)]
    args += list(ros_args)
    try:
        with logged_process(args, module, env=ros_env(domain),
                            process_group=process_group) as proc:
            yield proc
    finally:
        if overlay:
            overlay.unlink()


@contextmanager
def logged_process(args: list[str], name: str, **popen) -> Iterator[subprocess.Popen]:
    """
    Run ``args``, its output in ``proc.stdout``; stop it on the way out.

    On a failure inside the block its output is printed, which pytest shows.
    """
    log = tempfile.TemporaryFile('w+')  # a pipe nobody reads could fill and block the node
    proc = subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT, text=True, **popen)
    proc.stdout = log
    try:
        yield proc
    except BaseException:
        stop(proc)
        log.seek(0)
        print(f'--- {name} output ---\n{log.read()[-4000:]}')
        raise
    finally:
        stop(proc)
        log.close()


def stop(proc: subprocess.Popen, grace: float = 10.0) -> None:
    """End ``proc``: SIGINT, then SIGKILL after ``grace`` s."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(grace)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def output(proc: subprocess.Popen) -> str:
    """Return everything ``proc`` (started by node_process) has printed so far."""
    proc.stdout.seek(0)
    return proc.stdout.read()


class Probe:
    """A node inside the test process, on its own context, that records topics."""

    def __init__(self, domain: int, name: str = 'probe') -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = Node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.messages: dict[str, list] = {}

    def record(self, msg_type, topic: str, qos: QosSpec | QoSProfile | int = 10) -> list:
        """Keep every message on ``topic``; returns the (live) list."""
        received = self.messages.setdefault(topic, [])
        self.node.create_subscription(msg_type, topic, received.append, qos_profile(qos))
        return received

    def spin_until(self, done: Callable[[], bool], timeout: float,
                   what: str | Callable[[], str] = '') -> None:
        """Spin until ``done()`` or fail after ``timeout`` seconds, saying ``what`` waited."""
        deadline = time.monotonic() + timeout
        while not done():
            if time.monotonic() > deadline:
                raise AssertionError(f'timed out after {timeout} s waiting for '
                                     f'{what() if callable(what) else what}')
            self.executor.spin_once(timeout_sec=0.05)

    def spin_for(self, seconds: float) -> None:
        """Spin for ``seconds``."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        """Destroy the node and shut the context down."""
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@contextmanager
def probe(domain: int) -> Iterator[Probe]:
    """Yield a Probe, closed afterwards."""
    p = Probe(domain)
    try:
        yield p
    finally:
        p.close()


def diagnostic_values(array_msg, name: str) -> dict[str, str] | None:
    """Return the key/values of the status called ``name`` in a DiagnosticArray, if any."""
    for status in array_msg.status:
        if status.name == name:
            return {kv.key: kv.value for kv in status.values}
    return None
