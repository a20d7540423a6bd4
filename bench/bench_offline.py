# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Offline speed: real-time factor at 101 nodes, and the ratio against scipy's RK45.

Both integrators run the same semi-discretisation under the same PD law, on one core, in
this one process, so the ratio holds even on a noisy machine. "Matched accuracy": RK45's
tolerance is the loosest on a ladder whose error in the shape q at the end, against a DOP853
reference at rtol 1e-12 (continuous-time feedback), is no larger than the Verlet stepper's
(whose moment is held over each 1 ms step, as the ROS loop holds it).

Each preset is measured in the same run, its repeats interleaved with the others', so the
cost of one against another (``cost_ratio``, the first preset over each other) is a ratio
within one run: the default preset `gravity` against the gravity-free `stable`.

    .venv/bin/python bench/bench_offline.py [--presets gravity stable] [--duration 60] [--json]
"""

import argparse
import json
import os
import platform
import statistics
import time

from hyperarm_control.law.closed_loop import run_closed_loop
from hyperarm_control.law.presets import Preset
from machine import machine
import numpy as np
from scipy.integrate import solve_ivp


def real_time_factors(presets: dict[str, Preset], duration: float, repeats: int) -> dict:
    """Time ``repeats`` closed-loop runs of each preset, one of each in turn."""
    for preset in presets.values():
        run_closed_loop(preset, 1.0, progress=False)  # compile and warm caches
    walls: dict[str, list[float]] = {name: [] for name in presets}
    for _ in range(repeats):
        for name, preset in presets.items():
            walls[name].append(run_closed_loop(preset, duration, progress=False).result.wall_s)
    return {name: {'duration_s': duration, 'repeats': repeats,
                   'median_wall_s': statistics.median(w),
                   'real_time_factor': duration / statistics.median(w),
                   'best_real_time_factor': duration / min(w)}
            for name, w in walls.items()}


def verlet_final(preset: Preset, duration: float) -> tuple[np.ndarray, float]:
    state = preset.initial_state()
    ticks = round(duration / preset.sim.control_period)
    preset.stepper.advance(state.copy(), 1, preset.sim.steps_per_tick, preset.law.feedback)
    start = time.perf_counter()
    preset.stepper.advance(state, ticks, preset.sim.steps_per_tick, preset.law.feedback)
    return np.concatenate([state.q, state.v]), time.perf_counter() - start


def ivp_final(preset: Preset, duration: float, method: str,
              rtol: float) -> tuple[np.ndarray, float, int]:
    x0 = np.concatenate([preset.initial_state().q, preset.initial_state().v])
    start = time.perf_counter()
    sol = solve_ivp(preset.model.rhs, (0.0, duration), x0, method=method, rtol=rtol,
                    atol=rtol * 1e-3, args=(preset.law.feedback,))
    return sol.y[:, -1], time.perf_counter() - start, sol.nfev


def rk45_ratio(preset: Preset, duration: float) -> dict:
    reference, _, _ = ivp_final(preset, duration, 'DOP853', 1e-12)
    nodes = preset.grid.nodes
    scale = np.max(np.abs(reference[:nodes]))

    def error(x: np.ndarray) -> float:
        """Max error of the shape q at the end, relative to max |q|."""
        return float(np.max(np.abs(x[:nodes] - reference[:nodes])) / scale)

    verlet, verlet_wall = verlet_final(preset, duration)
    verlet_error = error(verlet)
    walls = [verlet_final(preset, duration)[1] for _ in range(5)]
    verlet_wall = statistics.median(walls + [verlet_wall])
    chosen = None
    for rtol in (1e-2, 3e-3, 1e-3, 3e-4, 1e-4, 3e-5, 1e-5, 3e-6, 1e-6, 1e-7, 1e-8):
        x, wall, nfev = ivp_final(preset, duration, 'RK45', rtol)
        if error(x) <= verlet_error:
            chosen = {'rtol': rtol, 'error': error(x), 'wall_s': wall, 'nfev': nfev}
            break
    result = {'duration_s': duration, 'verlet_error': verlet_error, 'verlet_wall_s': verlet_wall,
              'rk45': chosen}
    if chosen:
        result['speedup_vs_rk45'] = chosen['wall_s'] / verlet_wall
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--presets', nargs='+', default=['gravity', 'stable'],
                        help='the first is the one the others are compared with')
    parser.add_argument('--duration', type=float, default=60.0)
    parser.add_argument('--repeats', type=int, default=15)
    parser.add_argument('--rk45-duration', type=float, default=10.0)
    parser.add_argument('--json', action='store_true')
    args = parser.parse_args()
    presets = {name: Preset.load(name) for name in args.presets}
    report = {**machine(), 'python': platform.python_version(), 'presets': args.presets}
    offline = real_time_factors(presets, args.duration, args.repeats)
    report['runs'] = {
        name: {'preset': name, 'nodes': preset.grid.nodes, 'dt': preset.sim.dt,
               'control_period': preset.sim.control_period, 'offline': offline[name],
               'versus_rk45': rk45_ratio(preset, args.rk45_duration)}
        for name, preset in presets.items()}
    first = args.presets[0]
    report['cost_ratio'] = {
        f'{first}/{other}': offline[first]['median_wall_s'] / offline[other]['median_wall_s']
        for other in args.presets[1:]}
    report['load_average_1min_after'] = round(os.getloadavg()[0], 2)
    if args.json:
        print(json.dumps(report, indent=2))
        return
    print(f"{report['date']}  {report['machine']}  Python {report['python']}  load average "
          f"{report['load_average_1min']} before, {report['load_average_1min_after']} after")
    for name, run in report['runs'].items():
        off, rk = run['offline'], run['versus_rk45']
        print(f"preset {name}: {run['nodes']} nodes, dt {run['dt']} s, PD law every "
              f"{run['control_period']} s")
        print(f"  offline closed loop, {off['duration_s']:g} s x {off['repeats']}: median "
              f"{off['median_wall_s'] * 1e3:.2f} ms wall -> {off['real_time_factor']:.0f}x real "
              f"time (best {off['best_real_time_factor']:.0f}x)")
        if rk['rk45']:
            print(f"  vs RK45 over {rk['duration_s']:g} s: Verlet error {rk['verlet_error']:.2e}"
                  f" in {rk['verlet_wall_s'] * 1e3:.2f} ms; RK45 rtol {rk['rk45']['rtol']:g} "
                  f"error {rk['rk45']['error']:.2e} in {rk['rk45']['wall_s'] * 1e3:.0f} ms "
                  f"({rk['rk45']['nfev']} evaluations) -> {rk['speedup_vs_rk45']:.0f}x faster")
        else:
            print('  RK45 did not reach the Verlet accuracy on the tolerance ladder')
    for pair, ratio in report['cost_ratio'].items():
        print(f'cost {pair} (median wall, same run): {ratio:.2f}')


if __name__ == '__main__':
    main()
