# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Soak: a long free run at 1 kHz with recording, reported window by window (a minute each).

First the transport floor (bench/pingpong.py) for ``--floor`` seconds; then the simulator,
the controller and the recorder, as ``hyperarm demo --free-run`` starts them, for
``--duration`` seconds. Per window: the commands lost (the simulator's own count, the one
definition of docs/RECORDS.md), the latency p99 from the bag (the controller sending its
answer minus the simulator sending the state, both source times) beside the floor's p99,
and each process's resident memory. Goals: 0 lost, p99 within 1.25 x the floor in every
window, memory growth under 10 MB per process.

    .venv/bin/python bench/soak.py [--duration 600] [--floor 60] [--window 60] [--json]
"""

import argparse
import json
import os
from pathlib import Path
import random
import sys
import tempfile

from bench_loop import transport_floor
from hyperarm_control.law.presets import Preset
from hyperarm_control.records.bag_reader import COMMAND_TOPIC, read_bag, STATE_TOPIC
from hyperarm_control.ros.demo import DemoError, run_loop
from machine import machine
import numpy as np
from tqdm import tqdm

GOAL_RATIO = 1.25
GOAL_GROWTH_MB = 10.0
NAMES = {'hyperarm_sim.ros.sim_node': 'sim', 'hyperarm_control.ros.controller_node':
         'controller', 'hyperarm_control.ros.recorder_node': 'recorder'}


def resident_mb(pid: int) -> float | None:
    """Resident memory of process ``pid`` [MB], from /proc; None once it is gone."""
    try:
        with open(f'/proc/{pid}/status') as status:
            for line in status:
                if line.startswith('VmRSS:'):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def bag_latency_by_window(bag: Path, window_s: float) -> dict[int, dict]:
    """Per window of state publish time: answered states and latency p50/p99 [ms]."""
    read = read_bag(bag, topics={STATE_TOPIC, COMMAND_TOPIC},
                    fields={STATE_TOPIC: set(), COMMAND_TOPIC: set()})
    states, commands = read.stamped(STATE_TOPIC), read.stamped(COMMAND_TOPIC)
    sent = dict(zip(states.stamp_ns.tolist(), states.publish_ns.tolist()))
    answered: dict[int, int] = {}
    for stamp, publish in zip(commands.stamp_ns.tolist(), commands.publish_ns.tolist()):
        answered.setdefault(stamp, publish)
    start = int(states.publish_ns.min())
    rows: dict[int, list[float]] = {}
    for stamp, answer_ns in answered.items():
        if stamp in sent:
            window = int((sent[stamp] - start) * 1e-9 // window_s)
            rows.setdefault(window, []).append((answer_ns - sent[stamp]) * 1e-6)
    return {w: {'answered': len(v), 'p50_ms': float(np.percentile(v, 50)),
                'p99_ms': float(np.percentile(v, 99))} for w, v in sorted(rows.items())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--preset', default='stable')
    parser.add_argument('--duration', type=float, default=600.0, help='free run [s, wall]')
    parser.add_argument('--floor', type=float, default=60.0, help='transport floor [s]')
    parser.add_argument('--window', type=float, default=60.0, help='report window [s]')
    parser.add_argument('--json', action='store_true')
    args = parser.parse_args()
    if not (args.duration > 0 and args.floor > 0 and args.window > 0):
        sys.exit('soak: --duration, --floor and --window must be > 0')
    os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(60, 100)))
    params = Path(Preset.load(args.preset).source)
    floor = transport_floor(args.floor, 'rcl')
    samples: list[dict] = []
    bar = tqdm(total=round(args.duration), unit='s', desc='soak', leave=False,
               disable=args.json or not sys.stderr.isatty())

    def watch(elapsed: float, seen, pids: dict[str, int]) -> None:
        bar.update(round(elapsed) - bar.n)
        window = int(elapsed // args.window)
        if samples and samples[-1]['window'] == window:
            return
        diag = seen.sim_diagnostics
        samples.append({'window': window, 't_s': round(elapsed, 1),
                        'lost_total': int(diag.get('lost_commands', 0)),
                        'answered_total': int(diag.get('answered_commands', 0)),
                        'rss_mb': {NAMES[m]: resident_mb(pid) for m, pid in pids.items()}})

    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / 'soak'
        try:
            seen = run_loop(params, args.duration, False, bag, track=False, record=True,
                            watch=watch)
        except DemoError as err:
            sys.exit(f'soak: {err}')
        finally:
            bar.close()
        latency = bag_latency_by_window(bag, args.window)
    final = seen.sim_diagnostics
    samples.append({'window': int(args.duration // args.window) + 1, 't_s': args.duration,
                    'lost_total': int(final['lost_commands']),
                    'answered_total': int(final['answered_commands']), 'rss_mb': {}})
    windows = []
    for before, after in zip(samples, samples[1:]):
        if before['t_s'] >= args.duration:
            break  # what follows is the shutdown
        row = latency.get(before['window'], {})
        windows.append({'window': before['window'], 'from_s': before['t_s'],
                        'lost': after['lost_total'] - before['lost_total'],
                        'answered': after['answered_total'] - before['answered_total'],
                        'p99_ms': row.get('p99_ms'),
                        'p99_over_floor': row['p99_ms'] / floor['latency_p99_ms']
                        if row else None, 'rss_mb': before['rss_mb']})
    rss = [w['rss_mb'] for w in windows if w['rss_mb']]
    growth = {name: rss[-1][name] - rss[0][name] for name in rss[0]
              if rss[0][name] is not None and rss[-1].get(name) is not None} if rss else {}
    ratios = [w['p99_over_floor'] for w in windows if w['p99_over_floor'] is not None]
    report = {**machine(), 'preset': args.preset, 'duration_s': args.duration,
              'window_s': args.window, 'transport_floor': floor, 'windows': windows,
              'lost_total': int(final['lost_commands']),
              'max_p99_over_floor': max(ratios) if ratios else None,
              'rss_growth_mb': growth,
              'goals': {'no_lost': int(final['lost_commands']) == 0,
                        'p99_within_ratio': bool(ratios) and max(ratios) <= GOAL_RATIO,
                        'memory_growth': all(g < GOAL_GROWTH_MB for g in growth.values())}}
    if args.json:
        print(json.dumps(report, indent=2))
        return
    print(f'{report["date"]}, {report["machine"]}, {report["cores"]} cores, {args.preset}, '
          f'{args.duration:g} s free run at 1 kHz with the recorder')
    print(f'transport floor {args.floor:g} s: p99 {floor["latency_p99_ms"]:.3f} ms')
    for w in windows:
        memory = ', '.join(f'{n} {mb:.1f}' for n, mb in w['rss_mb'].items() if mb)
        p99 = 'n/a' if w['p99_ms'] is None else \
            f'{w["p99_ms"]:.3f} ms ({w["p99_over_floor"]:.2f} x floor)'
        print(f'  from {w["from_s"]:6.1f} s: {w["lost"]} lost of {w["answered"] + w["lost"]}, '
              f'p99 {p99}; RSS [MB] {memory}')
    print(f'goals: 0 lost {report["goals"]["no_lost"]}, p99 <= {GOAL_RATIO} x floor '
          f'{report["goals"]["p99_within_ratio"]}, growth < {GOAL_GROWTH_MB} MB '
          f'{report["goals"]["memory_growth"]} ({growth})')


if __name__ == '__main__':
    main()
