# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Gain-map speed: ``hyperarm sweep``'s core on 64 x 64 gains at 101 nodes, against the goal.

Goal: the spectral-abscissa map (with the condition regions) in at most 10 s, for the stable
preset and for its gravity-on variant (sine model, rho g = 2 N/m). The settling-time
simulations are timed apart (they are not part of the goal), and so is the reference,
eigvals at every gain pair, extrapolated from a sample, whose answers the map must match.

    .venv/bin/python bench/bench_sweep.py [--grid 64] [--repeats 3] [--json]
"""

import argparse
import json
import platform
import statistics
import time

from hyperarm_control.law.presets import Preset
from hyperarm_control.law.stability import closed_loop_spectrum
from hyperarm_control.study.gain_map import gain_axis, gain_map, settling_map
from hyperarm_control.study.loop_spectrum import closed_loop_abscissa, law_for
from machine import machine
import numpy as np

GOAL_S = 10.0
K1 = (0.0, 60.0)
K2 = (0.0, 10.0)
VARIANTS = {'stable': [], 'stable+gravity': ['arm.gravity_model=sine', 'arm.rho_g=2.0']}
REFERENCE_SAMPLE = 48


def reference(preset: Preset, k1s: np.ndarray, k2s: np.ndarray, abscissa: np.ndarray,
              rng: np.random.Generator) -> dict:
    """Time eigvals on a sample of the grid; return its per-pair cost and the map's error."""
    picks = [(rng.integers(k1s.size), rng.integers(k2s.size)) for _ in range(REFERENCE_SAMPLE)]
    errors, start = [], time.perf_counter()
    for i, j in picks:
        exact = closed_loop_spectrum(preset.model, law_for(preset.law, k1s[i], k2s[j]))
        errors.append(abs(exact.abscissa - abscissa[i, j]))
    per_pair = (time.perf_counter() - start) / len(picks)
    return {'sample': len(picks), 'per_pair_ms': per_pair * 1e3,
            'extrapolated_grid_s': per_pair * abscissa.size,
            'max_abs_error_of_map': float(max(errors))}


def drop_in(preset: Preset, repeats: int = 20) -> dict:
    """Time one closed_loop_abscissa call against closed_loop_spectrum, alternating them."""
    fast, full = [], []
    for _ in range(repeats):
        start = time.perf_counter()
        ours = closed_loop_abscissa(preset.model, preset.law)
        fast.append(time.perf_counter() - start)
        start = time.perf_counter()
        theirs = closed_loop_spectrum(preset.model, preset.law).abscissa
        full.append(time.perf_counter() - start)
    return {'closed_loop_abscissa_ms': statistics.median(fast) * 1e3,
            'closed_loop_spectrum_ms': statistics.median(full) * 1e3,
            'difference': abs(ours - theirs)}


def bench_variant(name: str, overrides: list[str], points: int, repeats: int) -> dict:
    """Time the map, settling and the reference for one variant of the stable preset."""
    preset = Preset.load('stable', overrides)
    k1s, k2s = gain_axis('k1', *K1, points), gain_axis('k2', *K2, points)
    start = time.perf_counter()
    gain_map(preset, k1s[:3], k2s[:3], settling=False, progress=False)  # load numba caches
    warm_up = time.perf_counter() - start
    walls, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = gain_map(preset, k1s, k2s, settling=False, progress=False)
        walls.append(time.perf_counter() - start)
    settling = settling_map(preset, k1s, k2s, result.grid.abscissa, progress=False)
    median = statistics.median(walls)
    return {
        'variant': name, 'overrides': overrides, 'nodes': preset.grid.nodes,
        'grid': [points, points], 'k1': list(K1), 'k2': list(K2),
        'method': result.grid.method, 'fallbacks': result.grid.fallbacks,
        'error_bound': result.grid.error_bound,
        'warm_up_s': warm_up, 'repeats': repeats, 'map_wall_s': walls,
        'map_median_s': median, 'goal_s': GOAL_S, 'goal_met': median <= GOAL_S,
        'settling': {'runs': int(settling.simulated.sum()), 'stride': list(settling.stride),
                     'too_slow': settling.too_slow, 'wall_s': settling.wall_s},
        'reference_eigvals': reference(preset, k1s, k2s, result.grid.abscissa,
                                       np.random.default_rng(0)),
        'single_pair': drop_in(preset),
    }


def main() -> None:
    """Run both variants and print the report."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--grid', type=int, default=64, help='gains per axis')
    parser.add_argument('--repeats', type=int, default=3)
    parser.add_argument('--json', action='store_true')
    args = parser.parse_args()
    report = {**machine(), 'python': platform.python_version(), 'goal_s': GOAL_S,
              'variants': [bench_variant(name, overrides, args.grid, args.repeats)
                           for name, overrides in VARIANTS.items()]}
    report['goal_met'] = all(v['goal_met'] for v in report['variants'])
    report['load_average_1min_after'] = machine()['load_average_1min']
    if args.json:
        print(json.dumps(report, indent=2))
        return
    print(f"{report['date']}  {report['machine']}  Python {report['python']}  load "
          f"{report['load_average_1min']} -> {report['load_average_1min_after']}")
    for v in report['variants']:
        ref = v['reference_eigvals']
        print(f"{v['variant']}: {v['grid'][0]} x {v['grid'][1]} gains at {v['nodes']} nodes, "
              f"{v['method']} ({v['fallbacks']} fallbacks): median {v['map_median_s']:.3g} s "
              f"(runs {', '.join(f'{w:.3g}' for w in v['map_wall_s'])}) -> goal <= "
              f"{GOAL_S:g} s {'MET' if v['goal_met'] else 'NOT met'}")
        print(f"  settling: {v['settling']['runs']} runs in {v['settling']['wall_s']:.3g} s "
              '(not in the goal); eigvals at every pair would take '
              f"{ref['extrapolated_grid_s']:.3g} s ({ref['per_pair_ms']:.3g} ms each), "
              f"map error against it {ref['max_abs_error_of_map']:.2g} 1/s")
        one = v['single_pair']
        print(f"  one pair: closed_loop_abscissa {one['closed_loop_abscissa_ms']:.3g} ms, "
              f"closed_loop_spectrum {one['closed_loop_spectrum_ms']:.3g} ms")


if __name__ == '__main__':
    main()
