# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The recorder under faults, over DDS.

A state re-sent in lockstep is recorded once; kill -9 loses at most a flush period and
``hyperarm recover`` mends the bag; SIGTERM finalises it.
"""

from contextlib import contextmanager
import json
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time
from typing import Iterator

from bag_checks import assert_every_state_once, recorder_record
from diagnostic_msgs.msg import DiagnosticArray
from hyperarm_control.records.bag_reader import read_bag
from hyperarm_sim.interface import LOOP_QOS, RECORDER_NODE
from mcap.reader import make_reader
import numpy as np
import pytest
from ros_harness import (diagnostic_values, new_domain, node_process, output, probe, ROOT,
                         stop)
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import JointState
import yaml

pytestmark = pytest.mark.ros
EXE = shutil.which('hyperarm', path=str(Path(sys.executable).parent))
STABLE = ROOT / 'params' / 'stable.yaml'
SIM, RECORDER = 'hyperarm_sim.ros.sim_node', 'hyperarm_control.ros.recorder_node'
CONTROLLER = 'hyperarm_control.ros.controller_node'


def recorder_follows(p, topic: str) -> bool:
    """Whether the recorder has subscribed to ``topic``."""
    return any(i.node_name == RECORDER_NODE for i in p.node.get_subscriptions_info_by_topic(topic))


def sim_loop_values(diags: list) -> dict[str, str]:
    """Return the simulator's newest loop status values among recorded DiagnosticArrays."""
    return next(v for m in reversed(diags) if (v := diagnostic_values(m, 'hyperarm_sim: loop')))


def lockstep_retries(diags: list) -> int:
    """Return the simulator's newest count of lockstep retries, 0 before its first status."""
    return next((int(v.get('lockstep_retries', 0)) for m in reversed(diags)
                 if (v := diagnostic_values(m, 'hyperarm_sim: loop'))), 0)


def test_a_state_sent_again_is_recorded_once_and_the_repeats_are_counted(tmp_path):
    """
    The controller stopped (SIGSTOP) for 3 retries: the simulator re-sends the awaited state.

    Every command_timeout (0.1 s) it sends the same state, /clock and moment again, byte for
    byte, over DDS. The bag keeps one copy and counts the others, where each reader sees it.
    """
    domain = new_domain()
    bag = tmp_path / 'resent'
    duration = 3.0
    with node_process(domain, RECORDER, STABLE, output=str(bag)) as recorder, \
            probe(domain) as p:
        p.spin_until(lambda: RECORDER_NODE in p.node.get_node_names(), 120, 'recorder')
        states = p.record(JointState, '/hyperarm/state', LOOP_QOS)
        diags = p.record(DiagnosticArray, '/diagnostics')
        with node_process(domain, CONTROLLER, STABLE) as controller:
            p.spin_until(lambda: recorder_follows(p, '/hyperarm/tendon_moment_cmd'), 120,
                         'the recorder to follow the controller')
            # It starts once the controller, the recorder and this probe read its state.
            with node_process(domain, SIM, STABLE, lockstep=True, stop_after=duration,
                              wait_for_subscribers=3, wait_for_all_readers=True,
                              diagnostics_period=0.1):
                p.spin_until(lambda: states and (states[-1].header.stamp.sec, states[-1].header
                                                 .stamp.nanosec) >= (0, 300_000_000), 120,
                             't = 0.3 s')
                # The probe may read the state well behind the simulator on a busy machine, so
                # the pause lasts until the simulator reports its third retry, not a fixed time.
                before = lockstep_retries(diags)  # answers late on a busy host count too
                controller.send_signal(signal.SIGSTOP)
                try:
                    p.spin_until(lambda: lockstep_retries(diags) >= before + 3, 120,
                                 'three retries while the controller is stopped')
                finally:
                    controller.send_signal(signal.SIGCONT)
                p.spin_until(lambda: any(s.message.startswith('finished') for m in diags
                                         for s in m.status if s.name == 'hyperarm_sim: loop'),
                             120, 'the end of the run')
                retries = int(sim_loop_values(diags)['lockstep_retries'])
                p.spin_for(0.3)
        stop(recorder)
        log = output(recorder)
    ticks = round(duration * 1000) + 1
    assert_every_state_once(bag, ticks)
    record = recorder_record(bag)
    custom = yaml.safe_load((bag / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information']['custom_data']
    for topic in ('/hyperarm/state', '/hyperarm/tendon_moment'):
        assert record[f'dropped_repeats:{topic}'] == custom[f'dropped_repeats:{topic}'] == \
            str(retries), topic
    assert f'/hyperarm/state {retries}' in log and 'repeats kept once' in log
    proc = subprocess.run([EXE, 'analyze', str(bag), '--json'], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    analysed = json.loads(proc.stdout)
    assert analysed['states'] == analysed['answered_states'] == ticks
    assert analysed['resent_states'] == retries and analysed['lost_commands'] == 0


def wait_for_messages(bag: Path, at_least: int, timeout: float = 120) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        meta = bag / 'metadata.yaml'
        if meta.is_file() and 'message_count: ' in meta.read_text():
            count = int(meta.read_text().split('message_count: ')[1].split()[0])
            if count >= at_least:
                return
        time.sleep(0.2)
    raise AssertionError(f'the recorder did not reach {at_least} messages')


@contextmanager
def recording_free_run(bag: Path, at_least: int) -> Iterator[subprocess.Popen]:
    """Run the simulator in free run and the recorder; yield it once it holds ``at_least``."""
    domain = new_domain()
    with node_process(domain, SIM, STABLE, wait_for_subscribers=1), \
            node_process(domain, RECORDER, STABLE, output=str(bag)) as recorder:
        wait_for_messages(bag, at_least)
        yield recorder


def test_kill_9_of_the_recorder_loses_at_most_a_second_and_recovers(tmp_path):
    bag = tmp_path / 'bag'
    with recording_free_run(bag, 4000) as recorder:
        time.sleep(1.5)
        killed_ns = time.time_ns()  # the recorder stamps with this same system clock
        os.kill(recorder.pid, signal.SIGKILL)
        recorder.wait(10)
    prefix = read_bag(bag)
    states = prefix.series['/hyperarm/state']
    assert prefix.truncated and len(states) > 1000  # 4000 messages held: state and moment
    lost_s = (killed_ns - states.log_ns[-1]) * 1e-9
    assert 0.0 < lost_s < 1.5, lost_s  # flush_period 1 s, and some slack for a loaded host
    assert np.all(np.diff(states.stamp_ns) > 0)  # a clean, ordered prefix
    proc = subprocess.run([EXE, 'recover', str(bag)], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert 'recovered' in proc.stdout and (bag / next(bag.glob('*.mcap')).name).is_file()
    with AnyReader([bag]) as reader:
        recovered = {c.topic: c.msgcount for c in reader.connections}
    assert recovered['/hyperarm/state'] == len(states)
    assert not read_bag(bag).truncated


def test_sigterm_finalises_the_bag(tmp_path):
    bag = tmp_path / 'bag'
    with recording_free_run(bag, 1000) as recorder:
        recorder.send_signal(signal.SIGTERM)
        assert recorder.wait(30) == 0, output(recorder)
    assert not read_bag(bag).truncated
    with next(bag.glob('*.mcap')).open('rb') as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None and summary.statistics.message_count > 1000
    with AnyReader([bag]) as reader:
        assert sum(c.msgcount for c in reader.connections) == \
            summary.statistics.message_count
