# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""``hyperarm sweep``: the gain map of a preset, as text, JSON and a figure."""

import argparse
from dataclasses import replace
import json
import math
from pathlib import Path
import time

from hyperarm_control.study import arguments
import numpy as np

DESCRIPTION = (
    'Map the closed loop over a grid of gains (k1, k2): the spectral abscissa of the full '
    'linearised loop at every pair (exact: split or certified secular solve, eigvals as '
    'fallback), where Theorem 1 (3.4)-(3.7) and the exact error-dynamics conditions hold, and '
    'the simulated 2 % settling time of e on a sub-grid of the stable pairs. '
    'docs/GAIN_MAP.md explains the method and how to read the map.')


def gain_range(text: str) -> tuple[float, float, int]:
    """Parse LO:HI:N (an argparse type): N >= 2 gains from LO to HI, LO < HI, both finite."""
    parts = text.split(':')
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f'must be LO:HI:N (got {text!r})')
    try:
        low, high = (arguments.number(part, 'a number') for part in parts[:2])
        count = arguments.count(2, arguments.MAX_AXIS)(parts[2])
    except argparse.ArgumentTypeError as err:
        raise argparse.ArgumentTypeError(f'LO:HI:N: {err}') from None
    if not low < high:
        raise argparse.ArgumentTypeError(f'needs LO < HI (got {text!r})')
    return low, high, count


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'must be an integer (got {text!r})') from None
    if value < 1:
        raise argparse.ArgumentTypeError(f'must be >= 1 (got {text})')
    return value


def add_parser(commands, add_params) -> None:
    """
    Add ``sweep`` to ``commands`` (argparse subparsers with one-line errors).

    ``add_params(parser)`` adds PARAMS, the repeatable --set NAME=VALUE and --json.
    """
    sweep = commands.add_parser('sweep', help='gain map: stability over the (k1, k2) plane',
                                description=DESCRIPTION)
    add_params(sweep)
    sweep.add_argument('--k1', type=gain_range, required=True, metavar='LO:HI:N',
                       help='k1 axis: N >= 2 gains from LO to HI [N m/(rad m)]')
    sweep.add_argument('--k2', type=gain_range, required=True, metavar='LO:HI:N',
                       help='k2 axis: N >= 2 gains from LO to HI [N m s/(rad m)]')
    sweep.add_argument('--plot', type=arguments.figure_path, metavar='FILE',
                       help='write the heat map (and the settling panel) to this PNG')
    sweep.add_argument('--no-settling', dest='settling', action='store_false',
                       help='skip the settling-time simulations')
    sweep.add_argument('--settling-grid', type=_positive_int, default=arguments.SETTLING_GRID,
                       metavar='N', help='simulate at most N gains per axis, every '
                       f'ceil(points / N)-th (default: {arguments.SETTLING_GRID})')
    sweep.add_argument('--as-simulated', dest='sampled_grid', type=_positive_int, nargs='?',
                       const=arguments.SETTLING_GRID, metavar='N',
                       help='also map the loop as the simulator runs it (one control period '
                       'of its stepper at its own grid and dt, the law held), on at most N '
                       f'gains per axis (default N: {arguments.SETTLING_GRID}); drawn as its '
                       'abscissa = 0 edge. It speaks for the simulator, not the arm: see '
                       '--sampled-arm')
    sweep.add_argument('--sampled-arm', dest='arm_grid', type=_positive_int, nargs='?',
                       const=arguments.SETTLING_GRID, metavar='N',
                       help="also map the arm's own sampled-data loop (the law held for each "
                       'control period, exact hold on the converged modal model), on at most '
                       f'N gains per axis (default N: {arguments.SETTLING_GRID}); a pair whose '
                       'refinement does not converge clear of 0 gets no verdict. --plot marks '
                       'the pairs that are not stable')
    sweep.add_argument('--method', choices=('auto', 'full'), default='auto',
                       help="'full' takes eigvals at every pair, the reference "
                       '(default: auto, the exact fast path)')


def _title(args, preset) -> str:
    name = Path(preset.source).stem
    return f'gain map of {name}' + (f' with {", ".join(args.overrides)}' if args.overrides
                                    else '')


def _count(mask: np.ndarray) -> str:
    return f'{int(np.sum(mask))} of {mask.size}'


def _print_map(gain_map, written: Path | None, arm: dict | None = None) -> None:
    grid, c, s = gain_map.grid, gain_map.conditions, gain_map.settling
    k1, k2 = gain_map.k1, gain_map.k2
    print(f'params: {gain_map.source} ({gain_map.nodes} nodes)')
    if gain_map.plant:
        changed = ', '.join(f'{k}={v}' for k, v in gain_map.plant.items())
        print(f'simulated plant differs from the arm of the law: {changed}; the abscissa and '
              "the runs are the plant's, the conditions the law's arm's")
    exactness = {'split': 'exact split', 'full': 'eigvals'}.get(
        grid.method, f'roots certified to {grid.error_bound:.2g} 1/s')
    print(f'gain map: {k1.size} x {k2.size}, k1 {k1[0]:g}..{k1[-1]:g}, k2 {k2[0]:g}..'
          f'{k2[-1]:g}; method {grid.method} ({exactness}), {grid.fallbacks} fallbacks; '
          f'{gain_map.wall_s:.3g} s')
    low = float(np.min(grid.abscissa))
    floor = np.abs(grid.abscissa - low) <= 1e-9 * max(1.0, abs(low))
    print(f'full loop stable at {_count(gain_map.stable)} gain pairs; abscissa '
          f'{low:+.4g}..{np.max(grid.abscissa):+.4g} 1/s, its lowest at {int(floor.sum())} '
          'pairs')
    paper, error = c.theorem1 > 0.0, c.error > 0.0
    print(f'Theorem 1 (3.4)-(3.7) holds at {_count(paper)} (k1 > 0, k2 > 0, '
          f'k1 > {c.theorem1_k1:.4g}, k2 > {c.error_k2:.4g}); Remark 2 (3.22) at '
          f'{_count(c.remark2 > 0.0)} (k1 > {c.remark2_k1:.4g})')
    print(f'exact error dynamics stable at {_count(error)} (k1 > {c.error_k1:.4g}, '
          f'k2 > {c.error_k2:.4g})')
    print(f'Theorem 1 holds but the loop is unstable at {int(np.sum(paper & ~gain_map.stable))}'
          f'; stable outside Theorem 1 at {int(np.sum(~paper & gain_map.stable))}')
    rest = grid.equilibrium_max_abs_q
    if rest is not None:
        print(f'rest shapes linearised at (gravity): max |q*| {np.min(rest):.3g}..'
              f'{np.max(rest):.3g} rad along k1 (a jump means the equilibrium solve from q_d '
              'changed branch)')
    k1_own, k2_own = gain_map.preset_gains
    print(f'preset gains k1={k1_own:g}, k2={k2_own:g}: abscissa '
          f'{gain_map.preset_abscissa:+.4g} 1/s')
    if s is not None:
        times = s.times[np.isfinite(s.times)]
        spread = f', {np.min(times):.3g}..{np.max(times):.3g} s' if times.size else ''
        print(f'settling time of e (2 %): {int(s.simulated.sum())} runs, one in every '
              f'{s.stride[0]} k1 and {s.stride[1]} k2 gains{spread}; {s.too_slow} too slow to '
              f'run, {s.diverged} diverged, {s.saturated} chattering at the actuator limit; '
              f'{s.wall_s:.3g} s')
    m = gain_map.sampled
    if m is not None:
        ran = np.isfinite(m.abscissa)
        print(f'as simulated (the simulator: {gain_map.nodes} nodes, its dt; law held for '
              f'{m.period:g} s): stable at '
              f'{int(np.sum(m.abscissa[ran] < 0.0))} of {int(ran.sum())} pairs on every '
              f'{m.stride[0]} x {m.stride[1]} gains; stable in continuous time but not as '
              f'simulated at {int(np.sum(ran & gain_map.stable & ~(m.abscissa < 0.0)))}; '
              f'{m.wall_s:.3g} s')
    if arm is not None:
        verdict = np.array(arm['verdict'])
        ran = verdict != ''
        stable, unstable = verdict == 'stable', verdict == 'unstable'
        lost = int(np.sum(ran & gain_map.stable & ~stable))
        print(f"sampled arm (modal model, exact hold; law held for {arm['control_period']:g} "
              f's): stable at {int(stable.sum())} of {int(ran.sum())} pairs on every '
              f"{arm['stride'][0]} x {arm['stride'][1]} gains, unstable at "
              f'{int(unstable.sum())}, no verdict (unconverged or marginal) at '
              f'{int(np.sum(ran & ~stable & ~unstable))}; stable in continuous time but not '
              f"on the sampled arm at {lost}; {arm['wall_s']:.3g} s")
    if written is not None:
        print(f'wrote {written}')


def run(args) -> int:
    """Run the sweep; print text, or one JSON object with --json. Return the exit code."""
    from hyperarm_control.law.presets import Preset
    from hyperarm_control.study.gain_map import gain_axis, gain_map
    preset = Preset.load(args.params, args.overrides)
    result = gain_map(preset, gain_axis('k1', *args.k1), gain_axis('k2', *args.k2),
                      settling=args.settling, settling_grid=args.settling_grid,
                      method=args.method, sampled_grid=args.sampled_grid)
    arm = None
    if args.arm_grid is not None:
        arm = arm_map(preset, result.k1, result.k2, args.arm_grid)
    written = None
    if args.plot is not None:
        from hyperarm_control.study.gain_map_figure import save_gain_map
        written = save_gain_map(args.plot, result, _title(args, preset), arm=arm)
    if args.json:
        data = result.to_dict()
        if data.get('sampled') is not None:
            data['sampled'] |= {'loop': 'simulator', 'nodes': result.nodes}
        data['sampled_arm'] = arm
        print(json.dumps(data))
    else:
        _print_map(result, written, arm)
    return 0


def arm_map(preset, k1s: np.ndarray, k2s: np.ndarray, grid: int) -> dict:
    """
    Return the arm's sampled-data loop on a sub-grid of k1s x k2s, as JSON.

    Every ceil(points / grid)-th gain per axis, as the simulator's map takes them; each pair's
    abscissa is the finest refinement level's and its verdict 'stable', 'unstable',
    'marginal' or 'unconverged' (hyperarm_control/law/sampled_arm.py). Off the sub-grid the
    abscissa is null and the verdict ''.
    """
    from hyperarm_control.law.pd_law import PDLaw
    from hyperarm_control.law.sampled_arm import SampledArm
    start = time.perf_counter()
    stride = [max(1, -(-len(axis) // grid)) for axis in (k1s, k2s)]
    loop = SampledArm(preset.plant_model, preset.sim.control_period)
    abscissa = [[None] * len(k2s) for _ in k1s]
    verdict = [[''] * len(k2s) for _ in k1s]
    for i in range(0, len(k1s), stride[0]):
        for j in range(0, len(k2s), stride[1]):
            gains = replace(preset.gains, k1=float(k1s[i]), k2=float(k2s[j]))
            found = loop.spectrum(PDLaw(preset.arm, preset.output, preset.desired, gains))
            value = found.abscissa
            abscissa[i][j] = value if math.isfinite(value) else None
            verdict[i][j] = found.verdict
    return {'loop': 'arm', 'model': 'modal Galerkin, exact hold', 'stride': stride,
            'control_period': preset.sim.control_period, 'abscissa': abscissa,
            'verdict': verdict, 'wall_s': time.perf_counter() - start}
