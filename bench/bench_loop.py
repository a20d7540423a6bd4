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

    .venv/bin/python bench/bench_loop.py [--duration 60] [--lockstep-duration 10] [--json]
"""

import argparse
from datetime import date
import json
import os
from pathlib import Path
import platform
import random
import subprocess
import sys
import tempfile
import time

from hyperarm_control.law.presets import Preset
from hyperarm_control.ros.demo import DemoError, run_loop

PINGPONG = Path(__file__).with_name('pingpong.py')


def transport_floor(duration: float) -> dict:
    """Run bench/pingpong.py's echo and ping for ``duration`` s; return ping's figures."""
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--preset', default='stable')
    parser.add_argument('--duration', type=float, default=60.0, help='free run [s, wall]')
    parser.add_argument('--lockstep-duration', type=float, default=10.0,
                        help='lockstep [s, simulated]')
    parser.add_argument('--json', action='store_true')
    args = parser.parse_args()
    # Linux: domains above 101 map to ports in the ephemeral range, which can collide.
    os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(60, 100)))
    params = Path(Preset.load(args.preset).source)
    floor = transport_floor(args.duration)
    with tempfile.TemporaryDirectory() as tmp:
        try:
            free = run_loop(params, args.duration, False, Path(tmp) / 'free', track=False)
            lock = run_loop(params, args.lockstep_duration, True, Path(tmp) / 'lock',
                            track=False)
        except DemoError as err:
            sys.exit(f'bench_loop: {err}')
    f, s = free.sim_diagnostics, lock.sim_diagnostics
    report = {
        'date': date.today().isoformat(), 'machine': platform.processor() or 'unknown',
        'cores': os.cpu_count(), 'preset': args.preset,
        'free_run': {'duration_s': args.duration, 'latency_p50_ms': float(f['latency_p50_ms']),
                     'latency_p99_ms': float(f['latency_p99_ms']),
                     'latency_max_ms': float(f['latency_max_ms']),
                     'answered': int(f['answered_commands']),
                     'lost_commands': int(f['lost_commands']),
                     'step_overruns': int(f['step_overruns'])},
        'transport_floor': floor,
        'lockstep': {'sim_s': args.lockstep_duration, 'steps': int(s['ticks']),
                     'wall_s': float(s['wall_s']),
                     'steps_per_s': int(s['ticks']) / float(s['wall_s']),
                     'latency_p50_ms': float(s['latency_p50_ms']),
                     'latency_p99_ms': float(s['latency_p99_ms'])},
    }
    if args.json:
        print(json.dumps(report, indent=2))
        return
    fr, ls = report['free_run'], report['lockstep']
    print(f"{report['date']}, {report['cores']} cores, preset {args.preset}")
    print(f"transport floor {fr['duration_s']:g} s at 1 kHz (bench/pingpong.py): latency p50 "
          f"{floor['latency_p50_ms']:.3f} ms, p99 {floor['latency_p99_ms']:.3f} ms, max "
          f"{floor['latency_max_ms']:.2f} ms; {floor['lost_commands']} lost of "
          f"{floor['answered'] + floor['lost_commands']}")
    print(f"free run {fr['duration_s']:g} s at 1 kHz: latency p50 {fr['latency_p50_ms']:.3f} ms, "
          f"p99 {fr['latency_p99_ms']:.3f} ms, max {fr['latency_max_ms']:.2f} ms; "
          f"{fr['lost_commands']} lost of {fr['answered'] + fr['lost_commands']}; "
          f"{fr['step_overruns']} step overruns")
    print(f"lockstep {ls['sim_s']:g} s simulated: {ls['steps']} steps in {ls['wall_s']:.2f} s "
          f"wall = {ls['steps_per_s']:.0f} steps/s (latency p50 {ls['latency_p50_ms']:.3f} ms, "
          f"p99 {ls['latency_p99_ms']:.3f} ms)")


if __name__ == '__main__':
    main()
