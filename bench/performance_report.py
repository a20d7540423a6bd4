# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Write docs/PERFORMANCE.md from the JSON that ``make bench``'s benchmarks printed.

    .venv/bin/python bench/performance_report.py OFFLINE.json LOOP.json BAG.json \
        [--sweep SWEEP.json] [--out FILE]

Every figure in that page comes from these files, so the page says when, where and how it
was measured, and how to measure it again.
"""

import argparse
import json
from pathlib import Path
import sys

from hyperarm_control.law.presets import Preset
from hyperarm_sim.config.params import DEFAULT_PRESET

GOALS = {'p99_over_floor': 1.25, 'steps_per_s': 1500, 'read_bag_states_per_s': 100_000,
         'offline_cost_ratio': 1.5, 'offline_real_time': 3000}
"""The goals of issues 9 and 16, as ratios or rates within one run."""
NOT_MEASURED = 'not measured'


def measured(r: dict, key: str) -> object:
    """Return ``r[key]``, or say that the benchmark did not measure it (older output)."""
    return r.get(key, NOT_MEASURED)


def gravity_free(preset: str) -> bool:
    """Return whether ``preset`` steps no gravity load, the reference of issue 16's cost goal."""
    plant = Preset.load(preset).plant
    return plant.gravity_model == 'none' or plant.rho_g == 0.0


def verdict(met: bool) -> str:
    return 'met' if met else '**not met**'


def offline_section(r: dict) -> list[str]:
    runs = r['runs'] if 'runs' in r else {r['preset']: r}  # one preset, as before issue 16
    first = next(iter(runs.values()))
    lines = ['## Offline stepping (`bench/bench_offline.py`)', '',
             f'{first["nodes"]} nodes, dt {first["dt"]} s, the PD law every '
             f'{first["control_period"]} s, one core, Python {r["python"]}; the runs of the '
             'presets take turns, so they share the load of the machine. Load average '
             f'{measured(r, "load_average_1min")} before, '
             f'{measured(r, "load_average_1min_after")} after.', '',
             '| preset | closed loop | median wall [ms] | real time | best | against RK45 at '
             'matched accuracy |',
             '|---|---|---|---|---|---|']
    for name, run in runs.items():
        off, rk = run['offline'], run['versus_rk45']
        versus = 'RK45 did not reach the Verlet accuracy'
        if rk.get('rk45'):
            versus = (f'Verlet error {rk["verlet_error"]:.2e} in {rk["verlet_wall_s"] * 1e3:.1f} '
                      f'ms; RK45 (rtol {rk["rk45"]["rtol"]:g}) {rk["rk45"]["error"]:.2e} in '
                      f'{rk["rk45"]["wall_s"] * 1e3:.0f} ms over {rk["duration_s"]:g} s: '
                      f'**{rk["speedup_vs_rk45"]:.0f}x**')
        lines.append(f'| {name} | {off["duration_s"]:g} s x {off["repeats"]} | '
                     f'{off["median_wall_s"] * 1e3:.1f} | **{off["real_time_factor"]:.0f}x** | '
                     f'{off["best_real_time_factor"]:.0f}x | {versus} |')
    lines.append('')
    # Issue 16 sets its goals for the default preset: at most 1.5 times the cost of a
    # gravity-free one and 3000x real time, whichever presets the benchmark ran and in what
    # order (bench_offline.py divides its first preset by each other one).
    default = runs.get(DEFAULT_PRESET)
    if default is None:
        return lines + [f'The default preset `{DEFAULT_PRESET}` was not measured: the goals of '
                        'issue 16 are not checked.', '']
    goal, other = {}, {}
    for pair, ratio in r.get('cost_ratio', {}).items():
        first, second = pair.split('/')
        if first == DEFAULT_PRESET and gravity_free(second):
            goal[pair] = ratio
        elif second == DEFAULT_PRESET and gravity_free(first):  # run with the default second
            goal[f'{DEFAULT_PRESET}/{first}'] = 1.0 / ratio
        else:
            other[pair] = ratio
    lines.append(f'Goals of issue 16, for the default preset `{DEFAULT_PRESET}`:')
    lines += [f'- cost {pair} (median wall) at most {GOALS["offline_cost_ratio"]}: {ratio:.2f}, '
              f'{verdict(ratio <= GOALS["offline_cost_ratio"])}' for pair, ratio in goal.items()]
    if not goal:
        lines.append(f'- cost against a gravity-free preset: {NOT_MEASURED}')
    rate = default['offline']['real_time_factor']
    lines.append(f'- at least {GOALS["offline_real_time"]}x real time: {rate:.0f}x, '
                 f'{verdict(rate >= GOALS["offline_real_time"])}')
    if other:
        lines += ['', 'Other costs (median wall), with no goal: ' + ', '.join(
            f'{pair} {ratio:.2f}' for pair, ratio in other.items()) + '.']
    return lines + ['']


def loop_section(r: dict) -> list[str]:
    lines = ['## The loop over DDS (`bench/bench_loop.py`)', '',
             'Latency: from the simulator publishing a state to it receiving the command '
             'that answers it. The transport floor (`bench/pingpong.py`) sends the same '
             'messages over the same DDS between two processes that compute nothing, in the '
             'same run, just before the nodes. Each way of serving the loop '
             '(`HYPERARM_LOOP_WAIT`) is measured with its own floor.', '',
             '| way | floor p50 / p99 [ms] | nodes p50 / p99 [ms] | p99 / floor | lost '
             '(nodes) | lost (floor) | lockstep [steps/s] |',
             '|---|---|---|---|---|---|---|']
    for way, w in r['ways'].items():
        floor, fr, ls = w['transport_floor'], w['free_run'], w['lockstep']
        lines.append(
            f'| `{way}` | {floor["latency_p50_ms"]:.3f} / {floor["latency_p99_ms"]:.3f} | '
            f'{fr["latency_p50_ms"]:.3f} / {fr["latency_p99_ms"]:.3f} | '
            f'{w["p99_over_floor"]:.2f} | {fr["lost_commands"]} of '
            f'{fr["answered"] + fr["lost_commands"]} | {floor["lost_commands"]} of '
            f'{floor["answered"] + floor["lost_commands"]} | {ls["steps_per_s"]:.0f} |')
    lines += ['', f'Free run {next(iter(r["ways"].values()))["free_run"]["duration_s"]:g} s at '
              '1 kHz; lockstep '
              f'{next(iter(r["ways"].values()))["lockstep"]["sim_s"]:g} s simulated.', '',
              'Goals, for the default way:']
    default = r['ways'].get('rcl') or next(iter(r['ways'].values()))
    ratio, rate = default['p99_over_floor'], default['lockstep']['steps_per_s']
    lost = default['free_run']['lost_commands']
    lines += [f'- nodes p99 at most {GOALS["p99_over_floor"]} x the floor: {ratio:.2f}, '
              f'{verdict(ratio <= GOALS["p99_over_floor"])}',
              f'- 0 lost commands in free run: {lost}, {verdict(lost == 0)}',
              f'- lockstep at least {GOALS["steps_per_s"]} steps/s: {rate:.0f}, '
              f'{verdict(rate >= GOALS["steps_per_s"])}', '']
    return lines


def bag_section(r: dict) -> list[str]:
    rec, read = r['recorder'], r['read']
    rate = read['read_bag_states_per_s']
    return ['## Recording and reading (`bench/bench_bag.py`)', '',
            f'A {r["duration_s"]:g} s free run at 1 kHz, recorded as `hyperarm demo` records '
            'it; drops are counted from the sequence numbers that the bag keeps of each '
            'publisher.', '',
            f'- recorder: **{rec["dropped"]} messages dropped**, '
            f'{verdict(rec["dropped"] == 0)} (goal 0); bag {rec["bag_mb"]:.1f} MB; the loop '
            f'meanwhile: p99 {rec["loop_latency_p99_ms"]:.3f} ms, '
            f'{rec["loop_lost_commands"]} commands lost',
            f'- `read_bag` as `analyze` reads it: **{rate:,.0f} states/s**, '
            f'{verdict(rate >= GOALS["read_bag_states_per_s"])} (goal 100,000); every field '
            f'{read["read_bag_all_fields_states_per_s"]:,.0f}/s; mcap-ros2-support one by one '
            f'{read["plain_decode_states_per_s"]:,.0f}/s ({read["speedup"]:.1f}x)',
            f'- `hyperarm analyze` of the bag, every metric: {read["analyze_total_s"]:.2f} s', '']


def sweep_section(r: dict) -> list[str]:
    lines = ['## The gain map (`bench/bench_sweep.py`)', '',
             f'The core of `hyperarm sweep` on a {r["variants"][0]["grid"][0]} x '
             f'{r["variants"][0]["grid"][1]} gain grid at {r["variants"][0]["nodes"]} nodes, '
             'the median of its repeats; the settling time of e on a sub-grid is timed apart. '
             'The reference is np.linalg.eigvals of the full closed-loop matrix at sampled '
             f'pairs, extrapolated to the grid. Load average {measured(r, "load_average_1min")} '
             f'before, {measured(r, "load_average_1min_after")} after.', '',
             '| preset | method | map [s] | goal 10 s | fallbacks | eigvals per pair [ms] | '
             'map vs eigvals, max difference [1/s] | settling sub-grid [s] |',
             '|---|---|---|---|---|---|---|---|']
    for v in r['variants']:
        ref = v['reference_eigvals']
        lines.append(
            f'| {v["variant"]} | {v["method"]} | {v["map_median_s"]:.3f} | '
            f'{verdict(v["goal_met"])} | {v["fallbacks"]} | {ref["per_pair_ms"]:.1f} | '
            f'{ref["max_abs_error_of_map"]:.1e} | {v["settling"]["wall_s"]:.2f} '
            f'({v["settling"]["runs"]} runs) |')
    return lines + ['']


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('offline', type=Path)
    parser.add_argument('loop', type=Path)
    parser.add_argument('bag', type=Path)
    parser.add_argument('--sweep', type=Path, help='bench_sweep.py --json output')
    parser.add_argument('--out', type=Path, default=Path('docs/PERFORMANCE.md'))
    args = parser.parse_args()
    try:
        offline, loop, bag = (json.loads(p.read_text()) for p in (args.offline, args.loop,
                                                                  args.bag))
        sweep = json.loads(args.sweep.read_text()) if args.sweep else None
    except (OSError, ValueError) as err:
        sys.exit(f'performance_report: cannot read the benchmark output: {err}')
    lines = ['# Performance', '',
             '<!-- Written by `make bench` (bench/performance_report.py): do not edit. -->', '',
             f'Measured on {loop["date"]} on {loop["machine"]}, {loop["cores"]} cores, load '
             f'average {measured(loop, "load_average_1min")} at the start of the loop '
             'benchmark. The machine is shared: compare figures within one run, as ratios. '
             'Run `make bench` to measure again and rewrite this page.', '']
    lines += offline_section(offline) + loop_section(loop) + bag_section(bag)
    if sweep is not None:
        lines += sweep_section(sweep)
    args.out.write_text('\n'.join(lines))
    print(f'performance_report: wrote {args.out}')


if __name__ == '__main__':
    main()
