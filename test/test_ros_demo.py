# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""``hyperarm demo`` end to end: its JSON summary, and Ctrl-C leaving no process behind."""

from concurrent.futures import ThreadPoolExecutor

import json
from pathlib import Path
import shutil
import signal
import socket
import subprocess
import sys
import time

from hyperarm_control.law.closed_loop import run_closed_loop
from hyperarm_control.law.presets import Preset
from hyperarm_control.records.analyze import analyze_bag
from hyperarm_control.records.bag_reader import (COMMAND_TOPIC, MOMENT_TOPIC, read_bag,
                                                 STATE_TOPIC)
from hyperarm_control.ros.demo import LIVE_ONLY, Observed, summarise
import numpy as np
import pytest
from ros_harness import new_domain, ros_env

pytestmark = pytest.mark.ros
EXE = shutil.which('hyperarm', path=str(Path(sys.executable).parent))
SUMMARY_KEYS = {'final_e', 'settling_time_s', 'loop_latency_p50_ms', 'loop_latency_p99_ms',
                'answer_latency_p50_ms', 'answer_latency_p99_ms', 'lost_commands', 'bag',
                'latency_p50_ms', 'latency_p99_ms', 'gravity_ratio', 'gravity_ratio_max'}
SAME_DIGITS = ('states', 'duration_s', 'final_e', 'settling_time_s', 'overshoot_percent', 'iae',
               'decay_rate', 'gravity_ratio', 'lost_commands', 'answered_states')
"""What two lockstep runs of the demo, and ``hyperarm analyze`` of either bag, agree on exactly."""


def demo(out: Path, *args: str) -> dict:
    """Run ``hyperarm demo ARGS --json --out OUT`` on a domain of its own; return its summary."""
    proc = subprocess.run([EXE, 'demo', *args, '--json', '--out', str(out)],
                          env=ros_env(new_domain()), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


@pytest.fixture(scope='module')
def two_runs(tmp_path_factory) -> list[tuple[Path, dict]]:
    """Two default demo runs (lockstep, gravity, recorded) of 2 s, side by side."""
    outs = [tmp_path_factory.mktemp(f'demo{i}') for i in (1, 2)]
    with ThreadPoolExecutor(2) as pool:  # the second draws no animation: it saves CPU
        summaries = list(pool.map(lambda args: demo(*args), [
            (outs[0], '--duration', '2'), (outs[1], '--duration', '2', '--no-animation')]))
    return list(zip(outs, summaries))


def children_of(run_dir: Path) -> list[str]:
    """
    Return the processes still running with ``run_dir`` in their arguments.

    That is the demo itself (``--out``) and both nodes (their override file lives there).
    """
    found = subprocess.run(['pgrep', '-f', str(run_dir)], capture_output=True, text=True)
    return found.stdout.split()


def test_demo_is_lockstep_with_gravity_by_default_and_recorded_from_the_first_state(two_runs):
    tmp_path, summary = two_runs[0]
    assert SUMMARY_KEYS <= summary.keys() and summary['bag'] == str(tmp_path)
    assert summary['source'] == 'bag' and summary['states'] == 2001
    assert (tmp_path / 'metadata.yaml').is_file()
    assert summary['lost_commands'] == 0 and summary['answered_commands'] == 2001
    assert summary['duration_s'] == pytest.approx(2.0) and summary['mode'] == 'lockstep'
    # The default preset has gravity on; the controller's diagnostics saw it load the arm.
    eta = Preset.load('gravity').model.gravity.eta
    assert summary['eta'] == pytest.approx(eta) and eta > 0.0
    assert 0.1 * eta < summary['gravity_ratio_max'] < eta
    assert (tmp_path / 'error.png').is_file() and not children_of(tmp_path)
    assert summary['animation'] == str(tmp_path / 'backbone.gif')
    assert (tmp_path / 'backbone.gif').stat().st_size > 10_000
    assert two_runs[1][1]['animation'] is None and not (two_runs[1][0] / 'backbone.gif').exists()
    tracking = np.load(tmp_path / 'tracking.npz')
    assert tracking['t'][0] == 0.0 and tracking['t'][-1] == pytest.approx(2.0, abs=0.011)
    bag = read_bag(tmp_path)
    for topic in (STATE_TOPIC, COMMAND_TOPIC, MOMENT_TOPIC):  # all from the first state
        assert bag.stamped(topic).stamp_ns[0] == 0, topic
    assert len(bag.stamped(STATE_TOPIC)) == len(bag.stamped(COMMAND_TOPIC)) == 2001
    assert set(summary['figures']) == {'error.png', 'shape_error.png', 'answer_latency.png',
                                       'backbone.png', 'error_offline_vs_dds.png'}
    assert all((tmp_path / name).read_bytes().startswith(b'\x89PNG')
               for name in summary['figures'])
    # What error_offline_vs_dds.png shows: in lockstep the DDS loop is the offline one.
    series = analyze_bag(tmp_path)[0]['_series']
    offline = run_closed_loop(Preset.load('gravity'), 2.0, progress=False).result
    np.testing.assert_allclose(series['t'], offline.t, rtol=0, atol=1e-9)  # stamps in ns
    assert np.abs(series['e'] - offline.e).max() < 1e-12


def test_lockstep_reruns_print_the_same_digits_as_analyze_of_their_bag(two_runs):
    """Final e, settling time and gravity ratio come from every recorded state, not live."""
    (first_bag, first), (_, second) = two_runs
    for key in SAME_DIGITS:
        assert first[key] == second[key], key
    proc = subprocess.run([EXE, 'analyze', str(first_bag), '--json'], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    analysed = json.loads(proc.stdout)
    for key in (*SAME_DIGITS, 'answer_latency_p50_ms', 'answer_latency_p99_ms', 'eta'):
        assert first[key] == analysed[key], key
    assert first['gravity_ratio_max'] == first['gravity_ratio']  # the older key
    assert first['answered_commands'] == first['answered_states']
    # The two latencies: the simulator's round trip, and the bag's state-to-answer span.
    assert first['latency_p50_ms'] == first['loop_latency_p50_ms']  # the older keys
    assert first['loop_latency_p50_ms'] > 0 and first['answer_latency_p50_ms'] > 0
    assert first['resent_states'] == first['lockstep_retries']
    report = subprocess.run([EXE, 'analyze', str(first_bag)], capture_output=True, text=True,
                            timeout=120).stdout
    assert 'answer latency (state sent to answer sent) p50' in report
    assert 'loop latency' not in report


def test_without_a_recorder_the_summary_says_where_it_comes_from():
    seen = Observed(t=[0.0, 0.01, 0.02], e=[-0.6, -0.3, -0.1], tau=[0.0] * 3,
                    sim_diagnostics={'latency_p50_ms': '0.3', 'latency_p99_ms': '1.2',
                                     'answered_commands': '21', 'sim_time_s': '0.02'})
    summary = summarise(seen, lockstep=True)
    assert summary['source'] == 'live' and summary['final_e'] == -0.1
    assert summary['loop_latency_p50_ms'] == summary['latency_p50_ms'] == 0.3
    assert summary['answer_latency_p50_ms'] is None and summary['bag'] is None
    assert 'vary between reruns' in LIVE_ONLY and 'no answer latency' in LIVE_ONLY


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(('127.0.0.1', 0))
        return sock.getsockname()[1]


def test_a_free_run_demo_tracks_from_its_first_state(tmp_path):
    port = free_port()
    proc = subprocess.run([EXE, 'demo', '--free-run', '--duration', '3', '--no-animation',
                           '--view', str(port), '--allow-set', '--json', '--out',
                           str(tmp_path)], env=ros_env(new_domain()),
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    # How many answers a free run gets depends on the machine's load: most, not a count.
    assert summary['mode'] == 'free_run' and summary['answered_states'] > summary['states'] / 2
    tracking = np.load(tmp_path / 'tracking.npz')
    # From the first state: the simulator's time stood still until the first answer. (A
    # stall later, of the controller on a busy machine, is a gap in the tracking, and the
    # simulator's watchdog's to report.)
    assert tracking['t'][0] == 0.0 and tracking['t'][-1] > 1.0
    bag = read_bag(tmp_path)
    states, commands = bag.stamped(STATE_TOPIC), bag.stamped(COMMAND_TOPIC)
    # The bag starts with the initial state offered until the controller answers it.
    assert commands.stamp_ns[0] - states.stamp_ns[0] < 0.2e9
    # The view ran beside it, and took sets from Foxglove (test_ros_view.py tests them).
    assert f'server on ws://127.0.0.1:{port} for /, its parameters can be set' in \
        (tmp_path / 'view.log').read_text()


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_interrupting_the_demo_stops_every_process(tmp_path, signum):
    """
    SIGINT (Ctrl-C, `kill -INT`) or SIGTERM stops the demo and every process it started.

    The demo starts as a script's `hyperarm demo &` starts it: with SIGINT ignored, which
    Python keeps unless the program installs its own handler. The signal comes twice, as
    from an impatient user: the second must not cut short the stopping of the nodes.
    """
    proc = subprocess.Popen(['sh', '-c', 'trap "" INT; exec "$0" "$@"', EXE, 'demo',
                             '--duration', '120', '--out', str(tmp_path)],
                            env=ros_env(new_domain()), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while len(children_of(tmp_path)) < 4:  # the demo, the recorder and both nodes are up
            assert time.monotonic() < deadline and proc.poll() is None
            time.sleep(0.2)
        time.sleep(2.0)
        proc.send_signal(signum)
        time.sleep(0.2)
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130
    assert err.strip() == 'hyperarm demo: interrupted; every process it started is stopped'
    assert not children_of(tmp_path)
