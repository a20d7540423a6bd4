# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Loop speed over DDS: latency and lost commands in free run at 1 kHz, lockstep steps per second.

The simulator and the controller run as separate processes on a private domain, as in
``hyperarm demo``. The figures are the simulator's own: the time from publishing a state
to receiving the command that answers it, per state, and the states left unanswered. Just
before, in the same run and for as long, bench/pingpong.py sends the same messages over
the same DDS between two processes that do no work: the floor that this machine, at that
moment, puts under any loop.

Both ways of serving the loop's subscriptions are measured in the same run, floor and nodes
each (``HYPERARM_LOOP_WAIT``, :mod:`hyperarm_sim.ros.loop_thread`): ``rcl``, rcl's wait
set directly, the default; and ``executor``, rclpy's public SingleThreadedExecutor.

    .venv/bin/python bench/bench_loop.py [--duration 60] [--lockstep-duration 10] [--json]
"""

import argparse
import json
import os
from pathlib import Path
import random
import subprocess
import sys
import tempfile
import time

from hyperarm_control.law.presets import Preset
from hyperarm_control.ros.demo import DemoError, run_loop
from hyperarm_sim.ros.loop_thread import WAIT_ENV, WAYS
from machine import machine

PINGPONG = Path(__file__).with_name('pingpong.py')


def transport_floor(duration: float, way: str) -> dict:
    """Run bench/pingpong.py's echo and ping for ``duration`` s; return ping's figures."""
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', **{WAIT_ENV: way})
    echo = subprocess.Popen([sys.executable, str(PINGPONG), 'echo'], env=env)
    try:
        ping = subprocess.run([sys.executable, str(PINGPONG), 'ping', '--duration',
                               str(duration)], env=env, capture_output=True, text=True,
                              timeout=duration + 90)
    finally:
        echo.terminate()
        echo.wait(10)
    if ping.returncode != 0:
        sys.exit(f'bench_loop: the transport floor run failed: {ping.stderr.strip()[-300:]}')
    time.sleep(1.0)  # the echo's DDS participant leaves the domain
    return json.loads(ping.stdout.splitlines()[-1])


def loop_figures(params: Path, duration: float, lockstep_duration: float, way: str) -> dict:
    """Measure the floor, then the nodes in free run and in lockstep, served one ``way``."""
    floor = transport_floor(duration, way)
    os.environ[WAIT_ENV] = way  # the nodes inherit it
    with tempfile.TemporaryDirectory() as tmp:
        try:
            free = run_loop(params, duration, False, Path(tmp) / 'free', track=False)
            lock = run_loop(params, lockstep_duration, True, Path(tmp) / 'lock', track=False)
        except DemoError as err:
            sys.exit(f'bench_loop: {err}')
    f, s = free.sim_diagnostics, lock.sim_diagnostics
    return {
        'transport_floor': floor,
        'free_run': {'duration_s': duration, 'latency_p50_ms': float(f['latency_p50_ms']),
                     'latency_p99_ms': float(f['latency_p99_ms']),
                     'latency_max_ms': float(f['latency_max_ms']),
                     'answered': int(f['answered_commands']),
                     'lost_commands': int(f['lost_commands']),
                     'step_overruns': int(f['step_overruns'])},
        'p99_over_floor': float(f['latency_p99_ms']) / floor['latency_p99_ms'],
        'lockstep': {'sim_s': lockstep_duration, 'steps': int(s['ticks']),
                     'wall_s': float(s['wall_s']),
                     'steps_per_s': int(s['ticks']) / float(s['wall_s']),
                     'latency_p50_ms': float(s['latency_p50_ms']),
                     'latency_p99_ms': float(s['latency_p99_ms'])},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--preset', default='stable')
    parser.add_argument('--duration', type=float, default=60.0, help='free run [s, wall]')
    parser.add_argument('--lockstep-duration', type=float, default=10.0,
                        help='lockstep [s, simulated]')
    parser.add_argument('--ways', nargs='+', choices=WAYS, default=list(WAYS),
                        help='ways of serving the loop to measure (default: both)')
    parser.add_argument('--json', action='store_true')
    args = parser.parse_args()
    # Linux: domains above 101 map to ports in the ephemeral range, which can collide.
    os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(60, 100)))
    params = Path(Preset.load(args.preset).source)
    report = {**machine(), 'preset': args.preset,
              'ways': {way: loop_figures(params, args.duration, args.lockstep_duration, way)
                       for way in args.ways}}
    if args.json:
        print(json.dumps(report, indent=2))
        return
    print(f'{report["date"]}, {report["machine"]}, {report["cores"]} cores, '
          f'preset {args.preset}')
    for way, figures in report['ways'].items():
        floor, fr, ls = figures['transport_floor'], figures['free_run'], figures['lockstep']
        print(f"[{way}] transport floor {fr['duration_s']:g} s at 1 kHz (bench/pingpong.py): "
              f"latency p50 {floor['latency_p50_ms']:.3f} ms, p99 "
              f"{floor['latency_p99_ms']:.3f} ms; {floor['lost_commands']} lost of "
              f"{floor['answered'] + floor['lost_commands']}")
        print(f"[{way}] nodes, free run: latency p50 {fr['latency_p50_ms']:.3f} ms, p99 "
              f"{fr['latency_p99_ms']:.3f} ms ({figures['p99_over_floor']:.2f} x the floor), "
              f"max {fr['latency_max_ms']:.2f} ms; {fr['lost_commands']} lost of "
              f"{fr['answered'] + fr['lost_commands']}; {fr['step_overruns']} step overruns")
        print(f"[{way}] nodes, lockstep {ls['sim_s']:g} s simulated: {ls['steps']} steps in "
              f"{ls['wall_s']:.2f} s wall = {ls['steps_per_s']:.0f} steps/s")


if __name__ == '__main__':
    main()
