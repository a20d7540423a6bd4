# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""``hyperarm demo`` end to end: its JSON summary, and Ctrl-C leaving no process behind."""

import json
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time

from hyperarm_control.law.presets import Preset
from hyperarm_control.records.bag_reader import (COMMAND_TOPIC, MOMENT_TOPIC, read_bag,
                                                 STATE_TOPIC)
import numpy as np
import pytest
from ros_harness import new_domain, ros_env

pytestmark = pytest.mark.ros
EXE = shutil.which('hyperarm', path=str(Path(sys.executable).parent))
SUMMARY_KEYS = {'final_e', 'settling_time_s', 'latency_p50_ms', 'latency_p99_ms',
                'lost_commands', 'bag'}


def children_of(run_dir: Path) -> list[str]:
    """
    Return the processes still running with ``run_dir`` in their arguments.

    That is the demo itself (``--out``) and both nodes (their override file lives there).
    """
    found = subprocess.run(['pgrep', '-f', str(run_dir)], capture_output=True, text=True)
    return found.stdout.split()


def test_demo_is_lockstep_with_gravity_by_default_and_recorded_from_the_first_state(tmp_path):
    proc = subprocess.run([EXE, 'demo', '--duration', '2', '--json', '--out',
                           str(tmp_path)], env=ros_env(new_domain()), capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert SUMMARY_KEYS <= summary.keys() and summary['bag'] == str(tmp_path)
    assert (tmp_path / 'metadata.yaml').is_file()
    assert summary['lost_commands'] == 0 and summary['answered_commands'] == 2001
    assert summary['duration_s'] == pytest.approx(2.0) and summary['mode'] == 'lockstep'
    # The default preset has gravity on; the controller's diagnostics saw it load the arm.
    eta = Preset.load('gravity').model.gravity.eta
    assert summary['eta'] == pytest.approx(eta) and eta > 0.0
    assert 0.1 * eta < summary['gravity_ratio_max'] < eta
    assert (tmp_path / 'error.png').is_file() and not children_of(tmp_path)
    tracking = np.load(tmp_path / 'tracking.npz')
    assert tracking['t'][0] == 0.0 and tracking['t'][-1] == pytest.approx(2.0, abs=0.011)
    bag = read_bag(tmp_path)
    for topic in (STATE_TOPIC, COMMAND_TOPIC, MOMENT_TOPIC):  # all from the first state
        assert bag.stamped(topic).stamp_ns[0] == 0, topic
    assert len(bag.stamped(STATE_TOPIC)) == len(bag.stamped(COMMAND_TOPIC)) == 2001


def test_a_free_run_demo_tracks_from_its_first_state(tmp_path):
    proc = subprocess.run([EXE, 'demo', '--free-run', '--duration', '3', '--json', '--out',
                           str(tmp_path)], env=ros_env(new_domain()), capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary['mode'] == 'free_run' and summary['answered_commands'] > 1000
    tracking = np.load(tmp_path / 'tracking.npz')
    assert tracking['t'][0] == 0.0 and np.diff(tracking['t']).max() < 0.5  # no gap at start
    bag = read_bag(tmp_path)
    states, commands = bag.stamped(STATE_TOPIC), bag.stamped(COMMAND_TOPIC)
    # The bag starts with the initial state offered until the controller answers it.
    assert commands.stamp_ns[0] - states.stamp_ns[0] < 0.2e9


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_interrupting_the_demo_stops_every_process(tmp_path, signum):
    proc = subprocess.Popen([EXE, 'demo', '--duration', '120', '--out', str(tmp_path)],
                            env=ros_env(new_domain()), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while len(children_of(tmp_path)) < 4:  # the demo, the recorder and both nodes are up
            assert time.monotonic() < deadline and proc.poll() is None
            time.sleep(0.2)
        time.sleep(2.0)
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130
    assert err.strip() == 'hyperarm demo: interrupted; every process it started is stopped'
    assert not children_of(tmp_path)
