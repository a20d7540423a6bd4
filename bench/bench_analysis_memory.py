# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The analysis node's memory over a long free run at 1 kHz: bounded, or growing with the run.

The simulator and the controller run in free run, as ``hyperarm demo --free-run`` starts them
(:func:`hyperarm_control.ros.demo.run_loop`), and the real analysis node (``analysis_node``)
beside them in its own process, on the same preset. Its resident memory (VmRSS) is sampled
when the loop starts and then every ``--interval`` seconds. Reported: the RSS per sample, the
growth per minute (a least-squares line through the samples after the first minute, which
holds the start-up allocations), and the line's value at one hour. Goal: what the node holds
for the run, the line at one hour minus the RSS when the loop started, at most 50 MB (the
node kept every serialised message before, about 150 MB a minute). A line from the first
minute on also extrapolates the allocator's high-water mark, which rises for some minutes
and then stays: the same figures from the second half of the samples alone show whether
the growth goes on. At the end the node's final report shows that it took the whole run in.

    .venv/bin/python bench/bench_analysis_memory.py [--duration 600] [--interval 60] [--json]
"""

import argparse
import json
import os
from pathlib import Path
import random
import sys
import tempfile

from hyperarm_control.law.presets import Preset
from hyperarm_control.processes import params_arguments, start_node, stop_nodes
from hyperarm_control.ros.demo import DemoError, run_loop
from hyperarm_sim.config.params import section_key
from hyperarm_sim.interface import ANALYSIS_NODE
from machine import machine
import numpy as np
from soak import resident_mb
import yaml

GOAL_MB = 50.0
"""At most this much memory held for the run after an hour at 1 kHz."""
ANALYSIS = 'hyperarm_control.ros.analysis_node'


def cpu_s(pid: int) -> float | None:
    """CPU time (user and system) of process ``pid`` so far [s]; None once it is gone."""
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def growth(samples: list[dict], from_s: float) -> dict:
    """Fit RSS against time from ``from_s`` on: slope [MB/min], and the line at one hour."""
    kept = [(s['t_s'], s['rss_mb']) for s in samples if s['t_s'] >= from_s]
    if len(kept) < 2:
        kept = [(s['t_s'], s['rss_mb']) for s in samples[-2:]]
    t, rss = np.array(kept).T
    slope, intercept = np.polyfit(t / 60.0, rss, 1)
    at_hour = float(intercept + 60.0 * slope)
    held = at_hour - samples[0]['rss_mb']
    return {'from_s': float(t[0]), 'growth_mb_per_min': float(slope), 'rss_at_1h_mb': at_hour,
            'held_at_1h_mb': held, 'goal_met': held <= GOAL_MB}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--preset', default='stable')
    parser.add_argument('--duration', type=float, default=600.0, help='free run [s, wall]')
    parser.add_argument('--interval', type=float, default=60.0, help='RSS sample period [s]')
    parser.add_argument('--json', action='store_true')
    args = parser.parse_args()
    if not (args.duration > 0 and args.interval > 0):
        sys.exit('bench_analysis_memory: --duration and --interval must be > 0')
    os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(60, 100)))
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    params = Path(Preset.load(args.preset).source)
    samples: list[dict] = []

    with tempfile.TemporaryDirectory() as tmp:
        run_dir, report_path = Path(tmp) / 'run', Path(tmp) / 'analysis.json'
        run_dir.mkdir()
        overlay = Path(tmp) / 'analysis.yaml'
        overlay.write_text(yaml.safe_dump({section_key(ANALYSIS_NODE): {'ros__parameters': {
            'params_file': str(params), 'report': str(report_path)}}}))
        analysis = start_node(ANALYSIS, params_arguments([overlay]), env, run_dir / 'analysis.log')

        def watch(elapsed: float, seen, pids: dict[str, int]) -> None:
            if analysis.poll() is not None:
                raise DemoError(f'the analysis node exited with code {analysis.returncode}')
            if not samples or elapsed >= samples[-1]['t_s'] + args.interval - 0.5:
                samples.append({'t_s': round(elapsed, 1), 'rss_mb': resident_mb(analysis.pid),
                                'cpu_s': cpu_s(analysis.pid),
                                'answered_total': int(seen.sim_diagnostics.get(
                                    'answered_commands', 0))})
        try:
            seen = run_loop(params, args.duration, False, run_dir, track=False, watch=watch)
        except DemoError as err:
            sys.exit(f'bench_analysis_memory: {err} (see {run_dir})')
        finally:
            stop_nodes([analysis])
        if analysis.returncode != 0 or not report_path.is_file():
            sys.exit(f'bench_analysis_memory: the analysis node exited with code '
                     f'{analysis.returncode} and no report:\n'
                     f'{(run_dir / "analysis.log").read_text()[-2000:]}')
        final = json.loads(report_path.read_text())
    samples = [s for s in samples if s['rss_mb'] is not None]
    after_first = growth(samples, 60.0)
    second_half = growth(samples, samples[len(samples) // 2]['t_s'])
    report = {**machine(), 'preset': args.preset, 'duration_s': args.duration,
              'interval_s': args.interval, 'samples': samples, **after_first,
              'second_half': second_half,
              'analysis_states': final['states'],
              'states_per_s': final['states'] / args.duration,
              'analysis_answered_states': final['answered_states'],
              'analysis_runs': final.get('runs'),
              'simulator_answered_commands': int(seen.sim_diagnostics.get(
                  'answered_commands', 0)),
              'goal_mb': GOAL_MB}
    if args.json:
        print(json.dumps(report, indent=2))
        return
    print(f'{report["date"]}, {report["machine"]}, {report["cores"]} cores, {args.preset}, '
          f'{args.duration:g} s free run at 1 kHz with the analysis node')
    for s in samples:
        print(f'  at {s["t_s"]:6.1f} s: RSS {s["rss_mb"]:.1f} MB, CPU {s["cpu_s"]:.1f} s '
              f'({s["answered_total"]} states answered)')
    for name, fit in (('after the first minute', after_first),
                      (f'from {second_half["from_s"]:g} s', second_half)):
        print(f'growth {fit["growth_mb_per_min"]:+.3f} MB/min {name}; at 1 h: RSS '
              f'{fit["rss_at_1h_mb"]:.1f} MB, {fit["held_at_1h_mb"]:+.1f} MB since the loop '
              f'started (goal <= {GOAL_MB:g} MB: {fit["goal_met"]})')
    print(f'analysis report: {final["states"]} states ({report["states_per_s"]:.0f} a second), '
          f'{final["answered_states"]} answered (simulator: '
          f'{report["simulator_answered_commands"]} answered)')


if __name__ == '__main__':
    main()
