# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
``hyperarm demo``: the simulator and the controller as separate processes over DDS.

The demo starts the recorder, then both nodes, on one params file, watches the loop through
/hyperarm/tracking and both nodes' /diagnostics from a small node of its own, and ends
every process it started, on success, on error and on Ctrl-C.

The summary of a recorded run is ``hyperarm analyze`` of its bag (:func:`summarise_bag`):
final e, settling time, gravity ratio, lost and answered commands and the answer latency
come from every recorded state, so a lockstep rerun prints the same digits and the demo
cannot disagree with the analysis. Only the loop latency (the simulator's own round trip)
and the wall time come from the simulator's diagnostics. Without a recorder the demo can
only summarise what it saw live (:func:`summarise`): /hyperarm/tracking, every
``tracking_every``-th answered state (re-sent states shift which ones), and the gravity
ratio the controller reported every ``diagnostics_period`` of wall time. Those figures are
close to the bag's, not equal, and vary between reruns; there is no answer latency.
"""

from contextlib import contextmanager
from dataclasses import dataclass, field
import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time
from typing import Callable, Iterator

from diagnostic_msgs.msg import DiagnosticArray
from hyperarm_control.law.metrics import settling_time
from hyperarm_control.law.presets import Preset
from hyperarm_control.processes import params_arguments, start_node, stop_nodes
from hyperarm_control.records.analyze import analyze_bag, demo_figures
from hyperarm_control.records.animation import animate_run
from hyperarm_control.records.bag_reader import BagReadError
from hyperarm_control.records.run_analysis import AnalysisError, public
from hyperarm_control.view.process import start_view
from hyperarm_sim.config.params import section_key
from hyperarm_sim.interface import (COMMAND, CONTROLLER_NODE, DIAGNOSTICS, GRAVITY_STATUS,
                                    RECORDER_NODE, SIM_LOOP_STATUS, SIM_NODE, status_name,
                                    TRACKING)
import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray
import yaml

STARTUP_TIMEOUT_S = 120.0
"""Both nodes import numpy, scipy and numba and compile on a cold cache: allow for it."""
TRACKING_DRAINED_S = 0.5
"""After a lockstep run, tracking silent this long means the last sample has arrived [s]."""
DEMO_ANIMATION_FPS = 10.0
"""Frame rate of the demo's backbone.gif: 101 frames for the 10 s default."""
CONTROLLER_TOPICS = ('/' + COMMAND, '/' + TRACKING)


class DemoError(RuntimeError):
    """The demo could not run; the message says why."""


@dataclass
class Observed:
    """What the demo node saw of the loop."""

    t: list[float] = field(default_factory=list)
    e: list[float] = field(default_factory=list)
    tau: list[float] = field(default_factory=list)
    sim_diagnostics: dict[str, str] = field(default_factory=dict)
    diagnostics_seen: int = 0
    gravity_ratio_max: float = 0.0
    """Largest ||h(q)|| / ||q|| the controller reported during the run."""
    eta: float = float('nan')
    """The controller's gravity bound eta of (2.4)."""
    gravity_reports: int = 0


def _overlay(run_dir: Path, lockstep: bool, duration: float, extra: dict, record: bool,
             view: bool = False) -> Path:
    """Write the node settings the demo adds on top of the preset."""
    sim = {'lockstep': lockstep, 'diagnostics_period': 0.5,
           'wait_for_subscribers': int(record) + 1 + int(view), 'wait_for_all_readers': record,
           **extra}
    if lockstep:
        sim['stop_after'] = float(duration)
    path = run_dir / 'demo_overrides.yaml'
    path.write_text(yaml.safe_dump({
        section_key(SIM_NODE): {'ros__parameters': sim},
        section_key(CONTROLLER_NODE): {'ros__parameters': {'diagnostics_period': 0.5}},
        section_key(RECORDER_NODE): {'ros__parameters': {'output': str(run_dir)}}}))
    return path


@contextmanager
def signals_held() -> Iterator[None]:
    """
    Hold SIGINT and SIGTERM for the duration; then deliver the first that came, if any.

    The demo stops what it started within this: an interrupt that lands there, in a run that
    ended normally or with an error, must not leave the recorder or a node running. Once
    the old handlers are back, the held signal goes to them, so the caller's own rule
    decides (the CLI's, or Python's KeyboardInterrupt).
    """
    if threading.current_thread() is not threading.main_thread():
        yield  # only the main thread may set handlers
        return
    held: list[int] = []
    previous = {each: signal.signal(each, lambda signum, _: held.append(signum))
                for each in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for each, handler in previous.items():
            if handler is not None:  # None: installed from C, which Python cannot restore
                signal.signal(each, handler)
        if held:
            signal.raise_signal(held[0])


class _Watcher:
    """The demo's own node: collects tracking, the simulator's diagnostics and /clock."""

    def __init__(self, env: dict, lockstep: bool, track: bool = True) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=int(env['ROS_DOMAIN_ID']))
        self.node = Node('hyperarm_demo', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.seen = Observed()
        self.lockstep = lockstep
        self._t0 = 0.0
        self.last_tracking = 0.0
        """Monotonic time of the last tracking message [s]."""
        self._tracking = self.node.create_subscription(
            Float64MultiArray, TRACKING, self._on_tracking, 100) if track else None
        self.node.create_subscription(DiagnosticArray, DIAGNOSTICS, self._on_diagnostics,
                                      10)

    def _on_tracking(self, msg: Float64MultiArray) -> None:
        self.last_tracking = time.monotonic()
        seen = self.seen
        if not seen.t and not self.lockstep:
            self._t0 = msg.data[6]  # free run: wall stamps, counted from the first seen
        seen.t.append(msg.data[6] - self._t0)  # lockstep: the simulated time itself
        seen.e.append(msg.data[2])
        seen.tau.append(msg.data[5])

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        seen = self.seen
        for status in msg.status:
            if status.name == status_name(SIM_NODE, SIM_LOOP_STATUS):
                seen.sim_diagnostics = {kv.key: kv.value for kv in status.values}
                seen.sim_diagnostics['message'] = status.message
                seen.diagnostics_seen += 1
            elif status.name == status_name(CONTROLLER_NODE, GRAVITY_STATUS):
                values = {kv.key: kv.value for kv in status.values}
                try:
                    ratio, seen.eta = float(values['observed_ratio']), float(values['eta'])
                except (KeyError, ValueError):
                    continue  # another writer's status of that name: not the controller's
                seen.gravity_ratio_max = max(seen.gravity_ratio_max, ratio)
                seen.gravity_reports += 1

    def tracking_matched(self) -> bool:
        """Whether this node's tracking reader is matched to the controller's writer."""
        return self._tracking.get_publisher_count() > 0

    def recorder_follows(self, topics: tuple[str, ...]) -> bool:
        """Whether the recorder has subscribed to every one of ``topics``."""
        return all(any(info.node_name == RECORDER_NODE for info in
                       self.node.get_subscriptions_info_by_topic(topic)) for topic in topics)

    def spin_until(self, done, timeout: float, procs: list[subprocess.Popen], what: str
                   ) -> None:
        deadline = time.monotonic() + timeout
        while not done():
            for proc in procs:
                if proc.poll() is not None:
                    raise DemoError(f'{proc.args[2]} exited with code {proc.returncode} '
                                    f'(see its log)')
            if time.monotonic() > deadline:
                raise DemoError(f'timed out after {timeout:.0f} s waiting for {what}')
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        # Bounded: an interrupt that lands inside a callback must not hold the demo's exit.
        self.executor.shutdown(timeout_sec=5.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


Watch = Callable[[float, Observed, dict[str, int]], None]
"""Called about once a second of a free run with the seconds run, what was seen so far and
the pid of each process by module name (the soak benchmark samples them)."""


def run_loop(params: Path, duration: float, lockstep: bool, run_dir: Path, track: bool = True,
             sim_overrides: dict | None = None, record: bool = False,
             watch: Watch | None = None, view_port: int | None = None,
             view_allow_set: bool = False) -> Observed:
    """
    Run the loop for ``duration`` seconds (simulated in lockstep) and return what was seen.

    With ``track`` False the demo's node listens to /diagnostics only, so the loop runs
    without a third process decoding 1 kHz messages (for the benchmarks). With ``record``
    the recorder runs too, started with the controller and stopped last, and run_dir becomes
    its bag. With ``view_port`` the Foxglove view serves the run on that port
    (docs/FOXGLOVE.md), and sets parameters with ``view_allow_set``; the simulator waits for
    it as a reader of the state.
    """
    run_dir.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ)
    env.setdefault('ROS_DOMAIN_ID', '0')
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    arguments = params_arguments([params, _overlay(run_dir, lockstep, duration,
                                                   sim_overrides or {}, record,
                                                   view_port is not None)])
    procs: list[subprocess.Popen] = []
    recorder: list[subprocess.Popen] = []
    viewer: list[subprocess.Popen] = []
    watcher = _Watcher(env, lockstep, track)
    seen = watcher.seen
    try:
        if view_port is not None:
            viewer.append(start_view(env, run_dir / 'view.log', port=view_port,
                                     allow_set=view_allow_set))
        # The recorder and the controller start together; the simulator once the recorder
        # is seen to follow the controller: DDS discovery here can take up to 3 s, and the
        # simulator starts stepping as soon as its own two readers are there.
        if record:
            recorder.append(start_node('hyperarm_control.ros.recorder_node', arguments, env,
                                       run_dir / 'recorder.log'))
        procs.append(start_node('hyperarm_control.ros.controller_node', arguments, env,
                                run_dir / 'controller.log'))
        # The simulator holds the first state until its readers are there (the recorder's
        # on every one of its topics); the controller's readers must be there before that.
        if record:
            watcher.spin_until(lambda: watcher.recorder_follows(CONTROLLER_TOPICS),
                               STARTUP_TIMEOUT_S, procs + recorder + viewer,
                               'the recorder to follow the controller')
        if track:
            watcher.spin_until(watcher.tracking_matched, STARTUP_TIMEOUT_S,
                               procs + recorder + viewer,
                               'the demo to follow the controller')
        procs.insert(0, start_node('hyperarm_sim.ros.sim_node', arguments, env,
                                   run_dir / 'sim.log'))

        def answered() -> int:
            return int(seen.sim_diagnostics.get('answered_commands', 0))
        watcher.spin_until(lambda: seen.t or answered() > 0, STARTUP_TIMEOUT_S,
                           procs + recorder + viewer, 'the loop to close')
        if lockstep:
            watcher.spin_until(lambda: seen.sim_diagnostics.get('message', '').startswith(
                'finished'), 100 * duration + 60, procs, 'the lockstep run to finish')
            if track:  # the loop can outrun this node: take what is still on its way
                watcher.spin_until(lambda: time.monotonic() - watcher.last_tracking
                                   > TRACKING_DRAINED_S, 60, procs,
                                   'the last tracking messages')
        else:
            start = time.monotonic()
            pids = {proc.args[2]: proc.pid for proc in procs + recorder + viewer}
            watched = [0]

            def done() -> bool:
                elapsed = time.monotonic() - start
                if watch is not None and elapsed >= watched[0] + 1.0:
                    watched[0] = int(elapsed)
                    watch(elapsed, seen, pids)
                return elapsed >= duration
            watcher.spin_until(done, duration + 60, procs, f'{duration:g} s of the loop')
        marker, reports = seen.diagnostics_seen, seen.gravity_reports
        watcher.spin_until(lambda: seen.diagnostics_seen > marker
                           and seen.gravity_reports > reports, 10, procs,
                           'the final loop statistics')
    finally:
        with signals_held():
            stop_nodes(procs)
            stop_nodes(recorder)  # last, so that it has every message the nodes sent
            stop_nodes(viewer)
            watcher.close()
    if record and recorder[0].returncode != 0:
        raise DemoError(f'the recorder exited with code {recorder[0].returncode} (see '
                        f'{run_dir / "recorder.log"})')
    return seen


def run_demo(params: Path, duration: float, lockstep: bool, run_dir: Path,
             record: bool = True, animate: bool = True, view_port: int | None = None,
             view_allow_set: bool = False) -> dict:
    """
    Run the demo loop and return its summary; the tracking series and bag go to run_dir.

    Recorded, the summary is the analysis of the bag (:func:`summarise_bag`), and with
    ``animate`` backbone.gif is drawn from it (the summary's ``animation``); without a
    recorder, what the demo saw live (:func:`summarise`), with a note on stderr of what that
    cannot give. The figures of :func:`~hyperarm_control.records.analyze.demo_figures` go to
    run_dir too, their names in the summary's ``figures``.
    """
    seen = run_loop(params, duration, lockstep, run_dir, record=record, view_port=view_port,
                    view_allow_set=view_allow_set)
    tracking = np.asarray(seen.t), np.asarray(seen.e)
    np.savez_compressed(run_dir / 'tracking.npz', t=tracking[0], e=tracking[1],
                        tau=np.asarray(seen.tau))
    preset = Preset.load(str(params))
    if not record:
        print(f'hyperarm demo: {LIVE_ONLY}', file=sys.stderr)
        drawn = demo_figures(run_dir, preset, tracking, lockstep)
        return {**summarise(seen, lockstep), 'animation': None,
                'figures': [path.name for path in drawn]}
    try:
        metrics, warning = analyze_bag(run_dir)
    except (AnalysisError, BagReadError) as err:
        raise DemoError(f"the run's bag cannot be analysed: {err}") from None
    if warning:
        print(f'hyperarm demo: warning: {warning}', file=sys.stderr)
    summary = summarise_bag(public(metrics), seen, lockstep)
    summary['bag'] = str(run_dir)
    # The bag's analysis is at hand: the animation costs no second read of the bag.
    summary['animation'] = str(animate_run(run_dir / 'backbone.gif', metrics,
                                           DEMO_ANIMATION_FPS, run_dir.name)) if animate else None
    drawn = demo_figures(run_dir, preset, tracking, lockstep, metrics)
    summary['figures'] = [path.name for path in drawn]
    return summary


LIVE_ONLY = ('no recorder: final e and settling time are from /hyperarm/tracking (every '
             'tracking_every-th answered state) and the gravity ratio is the largest the '
             'controller reported in its diagnostics, so they vary between reruns; there is no '
             'answer latency. Record (the default) to summarise every state.')
"""What a run without the recorder cannot report."""

FROM_THE_BAG = ('states', 'duration_s', 'final_e', 'predicted_final_e', 'settling_time_s',
                'overshoot_percent', 'iae', 'ise', 'max_abs_tau', 'decay_rate',
                'answer_latency_p50_ms', 'answer_latency_p99_ms', 'lost_commands',
                'answered_states', 'resent_states', 'watchdog_events', 'gravity_ratio', 'eta')
"""The metrics of ``hyperarm analyze`` that a recorded demo's summary reports, unchanged."""


def _duration(t: np.ndarray, diag: dict, lockstep: bool) -> float:
    """Lockstep: the simulated time the simulator reached; free run: the tracked wall span."""
    if lockstep and 'sim_time_s' in diag:
        return float(diag['sim_time_s'])  # tracking samples every n-th state, retries shift it
    return float(t[-1] - (0.0 if lockstep else t[0])) if t.size else 0.0


def _loop_latency(diag: dict) -> dict:
    """
    Return the simulator's loop latency [ms], from its diagnostics: publish to answer taken.

    ``latency_p50_ms`` and ``latency_p99_ms``, the demo's keys of older releases, stay as
    aliases; ``answer_latency_*`` (from a bag) is another span.
    """
    p50, p99 = (float(diag.get(f'latency_{p}_ms', 'nan')) for p in ('p50', 'p99'))
    return {'loop_latency_p50_ms': p50, 'loop_latency_p99_ms': p99,
            'loop_latency_max_ms': float(diag.get('latency_max_ms', 'nan')),
            'latency_p50_ms': p50, 'latency_p99_ms': p99}


def summarise_bag(metrics: dict, seen: Observed, lockstep: bool) -> dict:
    """
    Return a recorded demo's summary: ``hyperarm analyze``'s metrics of its bag.

    ``metrics`` is the analysis's JSON (:func:`~hyperarm_control.records.run_analysis.public`);
    every key of FROM_THE_BAG is taken as it is there. The simulator's diagnostics add the
    loop latency, the wall time and the lockstep re-sends. ``answered_commands`` and
    ``gravity_ratio_max``, the keys of older releases, repeat ``answered_states`` and
    ``gravity_ratio``.
    """
    diag = seen.sim_diagnostics
    return {
        'mode': 'lockstep' if lockstep else 'free_run',
        'source': 'bag',
        **{key: metrics.get(key) for key in FROM_THE_BAG},
        'answered_commands': metrics.get('answered_states'),
        'gravity_ratio_max': metrics.get('gravity_ratio'),
        **_loop_latency(diag),
        'lockstep_retries': int(diag.get('lockstep_retries', 0)),
        'wall_s': float(diag.get('wall_s', 'nan')),
        'bag': None,
    }


def summarise(seen: Observed, lockstep: bool) -> dict:
    """
    Return the summary of what the demo saw live, for a run without the recorder.

    Final e and settling time from /hyperarm/tracking, the gravity ratio the controller
    reported, the simulator's counts and loop latency. Not reproducible to the digit
    (LIVE_ONLY says why); the bag's summary is :func:`summarise_bag`.
    """
    diag = seen.sim_diagnostics
    t, e = np.asarray(seen.t), np.asarray(seen.e)
    return {
        'mode': 'lockstep' if lockstep else 'free_run',
        'source': 'live',
        'duration_s': _duration(t, diag, lockstep),
        'final_e': float(e[-1]) if e.size else float('nan'),
        'settling_time_s': settling_time(t, e, start=0.0 if lockstep else None),
        **_loop_latency(diag),
        'answer_latency_p50_ms': None,
        'answer_latency_p99_ms': None,
        'lost_commands': int(diag.get('lost_commands', 0)),
        'answered_commands': int(diag.get('answered_commands', 0)),
        'watchdog_events': int(diag.get('watchdog_events', 0)),
        'wall_s': float(diag.get('wall_s', 'nan')),
        'gravity_ratio_max': seen.gravity_ratio_max,
        'eta': seen.eta,
        'bag': None,
    }
