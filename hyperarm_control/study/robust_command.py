# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
CLI glue for an uncertain arm: ``certify --uncertainty`` and ``hyperarm tune``.

``certify PARAMS --uncertainty SPEC [SPEC ...]`` adds the worst closed loop over the box to the
certificate (hyperarm_control.cli calls :func:`add_uncertainty_arguments`,
:func:`uncertainty_report` and :func:`uncertainty_lines` from its certify command). ``tune``
searches the gains whose worst closed loop over the box decays fastest, and sets the preset's
gains beside them.
"""

import argparse
import json
import sys
from typing import Callable

from hyperarm_control.study import arguments
from hyperarm_sim.errors import ParameterError

SLOW_EVALUATIONS_S = 2.0
"""Show a progress bar (on a terminal) when the spectra are expected to take longer."""

FULL_SOLVE_S_AT_101 = 0.017
"""One full closed-loop spectrum at 101 nodes on the project's machine [s]; O(n^3)."""


def _usage(err: ParameterError, option: str) -> argparse.ArgumentTypeError:
    """Return ``err`` for argparse, which names the option itself."""
    name = err.name.removeprefix(option).strip()
    got = '' if err.value is None else f' (got {err.value!r})'
    return argparse.ArgumentTypeError(f'{name + ": " if name else ""}{err.rule}{got}')


def uncertainty_spec(text: str):
    """Read one NAME=P% or NAME=LO:HI for argparse (``type=``): one-line errors."""
    from hyperarm_control.study.uncertainty import parse_uncertainty
    try:
        return parse_uncertainty(text)
    except ParameterError as err:
        raise _usage(err, '--uncertainty') from None


def _gain_range(name: str) -> Callable[[str], tuple[float, float]]:
    def read(text: str) -> tuple[float, float]:
        from hyperarm_control.study.tuning import parse_gain_range
        try:
            return parse_gain_range(name, text)
        except ParameterError as err:
            raise _usage(err, f'--{name}') from None
    return read


class _Specs(argparse.Action):
    """Collect the specs of every --uncertainty; a constant given twice is a usage error."""

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        specs = list(getattr(namespace, self.dest) or [])
        for spec in values:
            twin = next((s for s in specs if s.name == spec.name), None)
            if twin is not None:
                parser.error(f'argument --uncertainty: {spec.alias} is given twice '
                             f'({twin.text} and {spec.text})')
            specs.append(spec)
        setattr(namespace, self.dest, specs)


def add_uncertainty_arguments(parser: argparse.ArgumentParser, required: bool = False) -> None:
    """Add --uncertainty, --samples, --seed and --refine to ``parser``."""
    names = ', '.join(f'{alias} ({dotted})' for alias, dotted in arguments.ALIASES.items())
    parser.add_argument('--uncertainty', nargs='+', type=uncertainty_spec, action=_Specs,
                        required=required, metavar='SPEC', default=None,
                        help='uncertain plant constants, each NAME=P%% (nominal +- P %%) or '
                        f'NAME=LO:HI; NAME is one of {names}. The law keeps the nominal '
                        'arm.* constants')
    parser.add_argument('--samples', type=arguments.count(0, arguments.MAX_SAMPLES),
                        default=arguments.DEFAULT_SAMPLES, metavar='N',
                        help="seeded uniform samples evaluated beside the box's corners "
                        f'(default: {arguments.DEFAULT_SAMPLES})')
    parser.add_argument('--seed', type=arguments.count(0, 2**32 - 1), default=0, metavar='S',
                        help='seed of the samples, numpy default_rng (default: 0)')
    parser.add_argument('--refine', action='store_true',
                        help='also look for a worse point near the sampled worst '
                        '(a few Nelder-Mead steps inside the box)')


def _progress(expected_s: float, description: str):
    """Return a tqdm bar on a terminal for a run expected to be slow, else None."""
    if not (sys.stderr.isatty() and expected_s > SLOW_EVALUATIONS_S):
        return None
    from tqdm import tqdm
    return tqdm(unit='spectrum', desc=description, leave=False)


def _solve_s(nodes: int) -> float:
    return FULL_SOLVE_S_AT_101 * (nodes / 101.0) ** 3


def _box(preset, args):
    from hyperarm_control.study.uncertainty import build_box
    box = build_box(preset.arm, args.uncertainty)
    if preset.plant != preset.arm:
        from dataclasses import replace
        box = replace(box, notes=box.notes + (
            'plant.* overrides are ignored here: the box is centred on arm.*, the constants '
            'of the law',))
    return box


def uncertainty_report(preset, args) -> dict | None:
    """Return the worst case over the --uncertainty box as a JSON dict; None without one."""
    if not getattr(args, 'uncertainty', None):
        return None
    from hyperarm_control.study.uncertainty import (arm_worst_case, sampled_worst_case,
                                                    worst_case)
    box = _box(preset, args)
    count = box.points(args.samples, args.seed).shape[0]
    bar = _progress(count * _solve_s(preset.grid.nodes), 'uncertainty')
    try:
        found = worst_case(preset, box, args.samples, args.seed, refine=args.refine,
                           on_evaluation=None if bar is None else bar.update)
    finally:
        if bar is not None:
            bar.close()
    return found.to_dict() | {'sampled': sampled_worst_case(preset, found),
                              'sampled_arm': arm_worst_case(preset, found)}


def _point(point: dict) -> str:
    return ', '.join(f'{name}={value:.6g}' for name, value in point.items())


def _sampled_line(name: str, sampled: dict) -> str:
    """Say how the simulator runs the loop at the box's points, at its own grid and dt."""
    where = f'the simulator: {sampled["nodes"]} nodes, dt {sampled["dt"]:g} s' \
        if 'nodes' in sampled else 'the simulator'
    if sampled['worst_abscissa'] is None:
        return (f'  as simulated ({where}; {name}): the stepper refuses every plant of the box '
                'at this dt (CFL or damping limit)')
    verdict = f'STABLE at every point run ({sampled["points"]})' if not \
        sampled['unstable_points'] else \
        f'UNSTABLE at {sampled["unstable_points"]} of {sampled["points"]} points run'
    refused = f', {sampled["refused"]} refused by the stepper at this dt (CFL or damping ' \
        'limit)' if sampled['refused'] else ''
    return (f'  as simulated ({where}; {name}, law held for {sampled["control_period"]:g} s): '
            f'{verdict}{refused}; worst one-period abscissa {sampled["worst_abscissa"]:+.6g} '
            f'1/s at {_point(sampled["worst_point"])}')


def _arm_line(name: str, sampled: dict) -> str:
    """Say how the arm's sampled-data loop (converged modal model) fares at the box's points."""
    points = sampled['points']
    if sampled['verdict'] == 'stable':
        verdict = f'STABLE at every point ({points}, each converged)'
    elif sampled['verdict'] == 'unstable':
        verdict = f'UNSTABLE at {sampled["unstable_points"]} of {points} points (each converged)'
    else:
        verdict = (f'NO VERDICT: {sampled["unconverged_points"]} of {points} points did not '
                   f'converge clear of 0 ({sampled["unstable_points"]} unstable, '
                   f'{sampled["stable_points"]} stable)')
    worst = 'n/a' if sampled['worst_abscissa'] is None else \
        f'{sampled["worst_abscissa"]:+.6g}'
    return (f'  sampled arm (modal model, exact hold, {sampled["modes"]} modes; {name}, law '
            f'held for {sampled["control_period"]:g} s): {verdict}; worst abscissa {worst} '
            f'1/s at {_point(sampled["worst_point"])}')


def _box_text(box: dict) -> str:
    return ', '.join(f'{name} in [{low:.6g}, {high:.6g}]' if low != high
                     else f'{name} = {low:.6g}' for name, (low, high) in box.items())


def uncertainty_lines(report: dict) -> list[str]:
    """Return the text lines of an uncertainty report (the certificate prints them)."""
    verdict = 'STABLE at every evaluated point' if report['stable_over_box'] else \
        f'UNSTABLE at {report["unstable_points"]} of {report["points"]} evaluated points' \
        + (f', {report["no_equilibrium"]} without a rest point' if report['no_equilibrium']
           else '')
    lines = [
        f'uncertain plant (law keeps arm.*): {_box_text(report["box"])}',
        f'  {report["corners"]} corners + {report["samples"]} samples (seed '
        f'{report["seed"]}) = {report["points"]} points, {report["nodes"]} nodes, '
        f'k1 {report["k1"]:.6g}, k2 {report["k2"]:.6g}',
        f'  nominal spectral abscissa {report["nominal_spectral_abscissa"]:+.6g} 1/s',
        f'  worst spectral abscissa   {report["worst_spectral_abscissa"]:+.6g} 1/s at '
        f'{_point(report["worst_point"])}',
        f'  -> {verdict}; a sampled box, no proof between the points',
        _arm_line('these gains', report['sampled_arm']),
        _sampled_line('these gains', report['sampled']),
        f'  structural damping: max -b / (2 I_rho) = '
        f'{report["structural_damping_abscissa"]:+.6g} 1/s, which no gains beat without '
        "gravity and with the law's EI",
    ]
    if report['no_equilibrium']:
        lines.append(f'  {report["no_equilibrium"]} points have no rest point under the law '
                     '(their spectrum is taken at q_d)')
    refined = report.get('refined')
    if refined is not None:
        lines.append(f'  refined (Nelder-Mead, {refined["evaluations"]} spectra): '
                     f'{refined["spectral_abscissa"]:+.6g} 1/s at {_point(refined["point"])}')
    lines += [f'  note: {note}' for note in report['notes']]
    return lines


def add_parser(commands, add_params) -> None:
    """Add ``tune`` to ``commands``; ``add_params`` adds PARAMS, --set and --json."""
    tune = commands.add_parser(
        'tune', help='gains (k1, k2) with the largest worst-case decay rate over an uncertain '
        'arm',
        description='Search k1, k2 (log-gain space: a coarse grid, then Nelder-Mead on the '
        "box's corners and its current worst points) for the largest worst-case decay rate, "
        '-max spectral abscissa, of the full closed loop over the --uncertainty box, the law '
        "keeping the nominal arm.* constants. The result and the preset's own gains are "
        "verified on every point on the preset's grid. When the rate is set by the "
        'structural damping -b / (2 I_rho), which no gains move, ties are broken by the '
        'worst-case decay rate of e. A sampled box is not a proof of robust stability '
        'between its points (docs/ROBUSTNESS.md).')
    add_params(tune)
    add_uncertainty_arguments(tune, required=True)
    low, high = arguments.GAIN_SPAN
    tune.add_argument('--k1', type=_gain_range('k1'), metavar='LO:HI',
                      help=f'search bounds of k1, 0 < LO <= HI (default: {low:g} to {high:g} '
                      "times the preset's k1; LO = HI fixes it)")
    tune.add_argument('--k2', type=_gain_range('k2'), metavar='LO:HI',
                      help=f'search bounds of k2 (default: {low:g} to {high:g} times the '
                      "preset's k2)")
    objective = tune.add_mutually_exclusive_group()
    objective.add_argument('--sampled', choices=('arm', 'simulator'), default=None,
                           help='maximise the worst decay rate of a sampled-data loop, the law '
                           "held for each control period, instead of the continuous one: 'arm' "
                           'the arm itself (converged modal model, exact hold), '
                           "'simulator' the simulator node at its own grid and dt (one period "
                           'of its stepper); slower')
    objective.add_argument('--as-simulated', dest='sampled', action='store_const',
                           const='simulator',
                           help='the same as --sampled simulator: the loop of the simulator '
                           "at its grid and dt, not the arm's (use --sampled arm for that)")
    tune.add_argument('--search-nodes', type=arguments.count(5, 10_001),
                      default=arguments.SEARCH_NODES, metavar='N',
                      help=f'grid of the search (default: {arguments.SEARCH_NODES}, or the '
                      "preset's if coarser); the result is verified on the preset's grid")


def _tune_lines(preset, data: dict) -> list[str]:
    rows = [('tuned', data['k1'], data['k2'], data['worst_spectral_abscissa'],
             data['search_worst_spectral_abscissa'], data['worst_e_rate'],
             data['worst_point']),
            ('preset', data['preset_k1'], data['preset_k2'],
             data['preset_worst_spectral_abscissa'],
             data['search_preset_worst_spectral_abscissa'], data['preset_worst_e_rate'],
             data['preset_worst_point'])]
    bounds = data['bounds']
    lines = [
        f'params: {preset.source}',
        f'uncertain plant (law keeps arm.*): {_box_text(data["box"])}',
        f'  {data["corners"]} corners + {data["samples"]} samples (seed {data["seed"]}) = '
        f'{data["points"]} points',
        f'search: k1 in [{bounds["k1"][0]:.4g}, {bounds["k1"][1]:.4g}], k2 in '
        f'[{bounds["k2"][0]:.4g}, {bounds["k2"][1]:.4g}], on {data["search_nodes"]} nodes; '
        f'verified on {data["nodes"]} nodes',
        f'{"":8}{"k1":>11} {"k2":>11}  {"worst abscissa [1/s]":>21} '
        f'{"(search grid)":>13}  {"worst e rate [1/s]":>18}  worst point',
    ]
    for name, k1, k2, worst, search, e_rate, point in rows:
        lines.append(f'{name:<8}{k1:>11.5g} {k2:>11.5g}  {worst:>+21.6g} {search:>+13.6g}  '
                     f'{e_rate:>18.5g}  {_point(point)}')
    lines.append(f'worst-case decay rate: tuned {-data["worst_spectral_abscissa"]:.6g} 1/s, '
                 f'preset {-data["preset_worst_spectral_abscissa"]:.6g} 1/s')
    objective = {'continuous': "the continuous loop (the certificate's spectrum)",
                 'arm': "the arm's sampled-data loop (converged modal model)",
                 'simulator': "the simulator's sampled-data loop (its grid and dt)"}
    lines.insert(4, f'objective: worst decay rate of {objective[data["objective"]]}')
    lines += [_arm_line('tuned', data['sampled_arm']),
              _arm_line('preset', data['preset_sampled_arm']),
              _sampled_line('tuned', data['sampled']),
              _sampled_line('preset', data['preset_sampled'])]
    limit = data['tau_limit']
    saturates = abs(data['first_moment']) > limit
    lines.append(f'first moment from the initial state: tuned {data["first_moment"]:+.4g} N m, '
                 f'preset {data["preset_first_moment"]:+.4g} N m, against tau_limit {limit:g} N m'
                 + (': the tuned gains saturate the actuator at the start, which this linear '
                    'analysis does not see (bound --k1 to avoid it)' if saturates else ''))
    line = data['structural_damping_abscissa']
    if data['limit'] == 'structural_damping':
        lines.append(f'limited by the structural damping, not by the gains: the worst abscissa '
                     f'sits on max -b / (2 I_rho) = {line:+.6g} 1/s, where the zero dynamics '
                     'lie whatever the gains')
    elif data['limit'] == 'gain_independent_mode':
        lines.append('limited by a mode the gains do not move (within '
                     f'{100 * data["tie_tolerance"]:g} %), not on -b / (2 I_rho) = '
                     f'{line:+.6g} 1/s')
    if data['tie_break']:
        before = data['before_tie_break']
        lines.append(f'tie broken by the {data["tie_break"]}, keeping the margin within '
                     f'{100 * data["tie_tolerance"]:g} % of the best (before the tie-break: '
                     f'k1 {before["k1"]:.5g}, k2 {before["k2"]:.5g}, worst abscissa '
                     f'{before["search_worst_spectral_abscissa"]:+.6g} 1/s on the search grid)')
    edges = [f'{k} at its {edge} bound' for k, edge in data['at_bound'].items() if edge]
    if edges:
        lines.append(f'note: {", ".join(edges)}: wider bounds may do better; large gains mean '
                     'large tip moments, which this linear analysis does not limit')
    if data['worst_spectral_abscissa'] >= 0.0:
        lines.append('no gains within the bounds make the loop stable at every evaluated '
                     'point: the tuned ones are the least unstable')
    elif not data['stable_over_box']:
        lines.append('the tuned loop is NOT stable at every evaluated point')
    if data['no_equilibrium']:
        lines.append(f'{data["no_equilibrium"]} points have no rest point under the tuned law')
    refined = data.get('refined')
    if refined is not None:
        lines.append(f'refined worst (Nelder-Mead, {refined["evaluations"]} spectra): '
                     f'{refined["spectral_abscissa"]:+.6g} 1/s at {_point(refined["point"])}')
    lines += [f'note: {note}' for note in data['notes']]
    lines.append(f'{data["evaluations"]} spectra in {data["wall_s"]:.3g} s wall; a sampled box '
                 'is no proof of robust stability between its points')
    return lines


def run(args) -> int:
    """Run ``hyperarm tune``: print text, or one JSON object with --json. Return 0."""
    from hyperarm_control.law.presets import Preset
    from hyperarm_control.study.tuning import (default_gain_bounds, first_moment, GainBounds,
                                               tune)
    from hyperarm_control.study.uncertainty import (arm_worst_case, PlantFamily,
                                                    sampled_worst_case)
    preset = Preset.load(args.params, args.overrides)
    box = _box(preset, args)
    default = default_gain_bounds(preset.gains)
    bounds = GainBounds(args.k1 or default.k1, args.k2 or default.k2)
    bar = _progress(float('inf'), 'tune')
    try:
        result = tune(preset, box, args.samples, args.seed, bounds, args.search_nodes,
                      refine=args.refine, on_evaluation=None if bar is None else bar.update,
                      loop=args.sampled or 'continuous')
    finally:
        if bar is not None:
            bar.close()
    data = result.to_dict()
    data['objective'] = args.sampled or 'continuous'
    arms = PlantFamily(preset, box, None, loop='arm')
    data['sampled_arm'] = arm_worst_case(preset, result.tuned, arms)
    data['preset_sampled_arm'] = arm_worst_case(preset, result.preset, arms)
    data['sampled'] = sampled_worst_case(preset, result.tuned)
    data['preset_sampled'] = sampled_worst_case(preset, result.preset)
    data['first_moment'] = first_moment(preset, result.k1, result.k2)
    data['preset_first_moment'] = first_moment(preset, preset.gains.k1, preset.gains.k2)
    data['tau_limit'] = preset.gains.tau_limit
    if args.json:
        print(json.dumps(data))
    else:
        print('\n'.join(_tune_lines(preset, data)))
    return 0
