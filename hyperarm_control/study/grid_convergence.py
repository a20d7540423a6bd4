# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The simulator's own convergence: one preset's closed loop on successively refined grids.

Each grid keeps the preset's control period T and takes dt = T / m, with m the fewest steps
per period whose Courant number dt sqrt(EI / I_rho) / ds (``VerletStepper.cfl_number``, which
the stepper requires below 1) is at most the preset's own. The preset's grid thus keeps its
dt, and from there on dt halves with ds, so the scheme's second-order errors in space and in
time shrink together.

Every grid is run from the preset's initial state under its law, e, the tip slope q(t, l)
and the applied moment recorded at every control tick; the ticks are the same on every grid,
so the series are compared sample by sample, against the finest grid and against Richardson's
extrapolation of the two finest. Beside the runs, each grid's one-period map as the simulator
steps it (:mod:`hyperarm_control.law.sampled_data`) and its continuous-time spectrum, against
the arm's converged sampled-data loop (:mod:`hyperarm_control.law.sampled_arm`), which no
grid enters.

    python -m hyperarm_control.study.grid_convergence PRESET ... [--nodes N ...]
        [--duration T] [--set NAME=VALUE ...] [--plot DIR] [--json]
"""

import argparse
from dataclasses import dataclass, field
import json
import math
from pathlib import Path
import sys
from typing import Sequence

from hyperarm_control.law.presets import Preset
from hyperarm_control.law.sampled_arm import preset_arm_spectrum
from hyperarm_control.law.sampled_data import sampled_spectrum
from hyperarm_control.study.loop_spectrum import closed_loop_abscissa
from hyperarm_sim.errors import ParameterError
from hyperarm_sim.physics.grid import Grid
from hyperarm_sim.physics.model import ArmModel
from hyperarm_sim.physics.stepper import Trajectory
import numpy as np

NODES = (51, 101, 201, 401, 801)
"""The grids of the study; each interval count doubles the last."""

DURATIONS = {'stable': 20.0, 'gravity': 20.0, 'describing_function': 5.0,
             'paper_section4': 2.5}
"""Run length per preset [s]: e settled for the stable ones; paper_section4 before its
growing zero dynamics take the moment to its limit."""

PROBE_TIMES = (0.1, 0.5, 1.0, 2.0, 5.0)
"""Times at which e is compared grid by grid [s] (those within the run)."""

TOLERANCE = 0.01
"""A grid is converged when every series is within this fraction of its reference's largest
magnitude, the final e too, and the settling time within this fraction of its own."""

BAND = 0.02
"""Settling band, relative to e's largest excursion from its final value (as metrics)."""

TAIL_S = 1.0
"""The end of a run whose range of tau and q(t, l) tells rest from a limit cycle [s]."""

CHUNK = 2000
"""Control ticks recorded per kernel call (bounds the memory of a fine grid's record)."""


def steps_per_period(preset: Preset, nodes: int) -> int:
    """Return the fewest steps per control period at most the preset's Courant number."""
    courant = preset.stepper.cfl_number
    limit = ArmModel(preset.plant, Grid(preset.arm.length, nodes)).cfl_limit
    ratio = preset.sim.control_period / (courant * limit)
    # The preset's own grid gives a whole ratio up to round-off, and must keep its dt.
    return max(1, math.ceil(ratio - 1e-9 * ratio))


def refined(preset: Preset, nodes: int) -> Preset:
    """Return ``preset`` on ``nodes`` nodes, dt by the Courant rule of :func:`steps_per_period`."""
    dt = preset.sim.control_period / steps_per_period(preset, nodes)
    return preset.replace(grid__nodes=nodes, dt=dt)


@dataclass
class GridRun:
    """One grid's run, sampled at every control tick."""

    nodes: int
    dt: float
    steps_per_period: int
    courant: float
    t: np.ndarray
    e: np.ndarray
    tip: np.ndarray
    """q(t, l) [rad]."""
    tau: np.ndarray
    """The moment applied over each tick (after the actuator limit) [N m]."""
    diverged: bool

    @property
    def final_e(self) -> float:
        """Return e at the end of the run."""
        return float(self.e[-1])


def run_grid(preset: Preset, duration: float) -> GridRun:
    """Run ``preset`` under its law for ``duration``, recording e, q(t, l) and tau per tick."""
    stepper, law, steps = preset.stepper, preset.law, preset.sim.steps_per_tick
    ticks = max(1, round(duration / preset.sim.control_period))
    state = preset.initial_state()
    t, e, tip, tau = [], [], [], []
    done, diverged = 0, False
    while done < ticks and not diverged:
        chunk = min(CHUNK, ticks - done)
        record = Trajectory(chunk, preset.grid.nodes)
        step = stepper.advance(state, chunk, steps, law.feedback, record)
        record.trimmed()
        t.append(record.t)
        e.append(preset.output(record.q) - law.y_desired)
        tip.append(record.q[:, -1].copy())
        tau.append(record.tau.copy())
        done += step.ticks
        diverged = step.diverged
    if not diverged:
        t.append([state.t])
        e.append([preset.output(state.q) - law.y_desired])
        tip.append([state.q[-1]])
        tau.append([float(law.feedback(state.q, state.v))])
    return GridRun(preset.grid.nodes, preset.sim.dt, steps, preset.stepper.cfl_number,
                   *(np.concatenate(part) for part in (t, e, tip, tau)), diverged)


def settling_time(t: np.ndarray, e: np.ndarray, band: float = BAND) -> float:
    """
    Return when e last leaves the band about its final value, interpolated between ticks.

    The band is :func:`hyperarm_control.law.metrics.settling_time`'s; the crossing is
    interpolated so that the settling time varies continuously with the grid, not by ticks.
    """
    deviation = np.abs(e - e[-1])
    limit = band * deviation.max()
    outside = np.nonzero(deviation > limit)[0]
    if outside.size == 0:
        return 0.0
    i = int(outside[-1])
    if i + 1 >= t.size:
        return float(t[-1])
    fraction = (deviation[i] - limit) / (deviation[i] - deviation[i + 1])
    return float(t[i] + fraction * (t[i + 1] - t[i]))


def observed_order(coarse: float, middle: float, fine: float) -> float:
    """Return log2 |coarse - middle| / |middle - fine|: the order of three halving grids."""
    low, high = abs(coarse - middle), abs(middle - fine)
    if high == 0.0 or low == 0.0:
        return math.nan
    return math.log2(low / high)


@dataclass
class GridStudy:
    """The runs and the sampled-data loops of one preset over the grids."""

    name: str
    duration: float
    runs: list[GridRun]
    simulator_abscissa: list[float]
    """ln(spectral radius) / T of each grid's one-period map, as the simulator steps it."""
    continuous_abscissa: list[float]
    """Each grid's continuous-time closed-loop abscissa (the certificate's)."""
    arm: dict
    """The arm's converged sampled-data loop (sampled_arm), which no grid enters."""
    settles: bool = True
    tolerance: float = TOLERANCE
    summary: dict = field(default_factory=dict)

    def common(self) -> int:
        """Return the number of ticks every run recorded (a diverged run stops early)."""
        return min(run.t.size for run in self.runs)


def study(preset: Preset, name: str, nodes: Sequence[int] = NODES,
          duration: float | None = None, spectra: bool = True) -> GridStudy:
    """Run ``preset`` on every grid of ``nodes`` (coarse first) and gather the comparison."""
    nodes = sorted(int(n) for n in nodes)
    duration = DURATIONS.get(name, 10.0) if duration is None else float(duration)
    grids = [refined(preset, n) for n in nodes]
    runs = [run_grid(p, duration) for p in grids]
    simulator = [sampled_spectrum(p).abscissa if spectra else math.nan for p in grids]
    continuous = [closed_loop_abscissa(p.plant_model, p.law) for p in grids]
    arm = preset_arm_spectrum(preset).to_dict() if spectra else {}
    # A final e and a settling time mean something only for a loop that comes to rest.
    stable = arm.get('verdict') == 'stable' if spectra else continuous[-1] < 0.0
    settles = stable and not any(run.diverged for run in runs)
    result = GridStudy(name, duration, runs, simulator, continuous, arm, settles)
    result.summary = summarise(result)
    return result


def sampled_abscissae(preset: Preset, nodes: Sequence[int]) -> dict:
    """Return the simulator's one-period abscissa on each grid of ``nodes``, beside the arm's."""
    grids = {int(n): refined(preset, int(n)) for n in sorted(nodes)}
    arm = preset_arm_spectrum(preset)
    return {'arm': arm.abscissa, 'arm_verdict': arm.verdict,
            'simulator': {n: {'steps_per_period': p.sim.steps_per_tick,
                              'abscissa': sampled_spectrum(p).abscissa}
                          for n, p in grids.items()}}


def _series(run: GridRun, count: int) -> dict[str, np.ndarray]:
    return {'e': run.e[:count], 'tip': run.tip[:count], 'tau': run.tau[:count]}


NORMS = {'sup': lambda x: float(np.max(np.abs(x))),
         'rms': lambda x: float(np.sqrt(np.mean(np.square(x))))}
"""The norms over the run's ticks in which the series are compared."""

ORDER_RANGE = (0.5, 4.0)
"""Observed orders outside this range are not trusted for extrapolation (clamped)."""


def _tail(run: GridRun) -> dict[str, list[float]]:
    """Return the range of tau and q(t, l) over the run's last TAIL_S (a tenth if shorter)."""
    span = min(TAIL_S, 0.1 * float(run.t[-1] - run.t[0]))
    last = run.t >= run.t[-1] - span
    return {key: [float(np.min(values[last])), float(np.max(values[last]))]
            for key, values in (('tau', run.tau), ('tip', run.tip))}


def extrapolated(coarse: np.ndarray, fine: np.ndarray, order: float) -> np.ndarray:
    """Return Richardson's extrapolation of two halving grids at ``order``."""
    return fine + (fine - coarse) / (2.0 ** order - 1.0)


def reference_order(series: list[dict], key: str) -> float:
    """Return the sup-norm order of ``key`` observed on the three finest grids, clamped."""
    low = NORMS['sup'](series[-3][key] - series[-2][key])
    high = NORMS['sup'](series[-2][key] - series[-1][key])
    order = math.log2(low / high) if low > 0.0 and high > 0.0 else 2.0
    return min(max(order, ORDER_RANGE[0]), ORDER_RANGE[1])


def summarise(result: GridStudy) -> dict:
    """
    Return the comparison: errors against the extrapolated result, orders, the grid to use.

    The reference of each series is Richardson's extrapolation of the two finest grids at the
    order the three finest show (2 for a smooth series; a wave front's kink converges more
    slowly), so each grid's error includes the finest grid's own.
    """
    runs, count = result.runs, result.common()
    t = runs[-1].t[:count]
    series = [_series(run, count) for run in runs]
    orders_used = {key: reference_order(series, key) for key in series[-1]}
    reference = {key: extrapolated(series[-2][key], series[-1][key], orders_used[key])
                 for key in series[-1]}
    scale = {norm: {key: measure(reference[key]) for key in reference}
             for norm, measure in NORMS.items()}
    probes = [p for p in PROBE_TIMES if p <= t[-1] + 1e-12]
    probe_index = [int(round(p / (t[1] - t[0]))) for p in probes]
    grids = []
    for i, (run, values) in enumerate(zip(runs, series)):
        entry = {
            'nodes': run.nodes, 'dt': run.dt, 'steps_per_period': run.steps_per_period,
            'courant': run.courant, 'diverged': run.diverged,
            'relative_error': {norm: {key: measure(values[key] - reference[key])
                                      / scale[norm][key] for key in values}
                               for norm, measure in NORMS.items()},
            'e_at': {f'{p:g}': float(values['e'][j]) for p, j in zip(probes, probe_index)},
            'final_e': run.final_e if result.settles else None,
            'settling_time': settling_time(run.t, run.e) if result.settles else None,
            'simulator_abscissa': result.simulator_abscissa[i],
            'continuous_abscissa': result.continuous_abscissa[i],
            'tail': _tail(run)}
        grids.append(entry)
    final = settle = None
    if result.settles:
        final = extrapolated(grids[-2]['final_e'], grids[-1]['final_e'], 2.0)
        settle = extrapolated(grids[-2]['settling_time'], grids[-1]['settling_time'], 2.0)
    arm_verdict = result.arm.get('verdict')
    recommended = {'all_series': None, 'output': None}
    for entry in grids:
        sup = entry['relative_error']['sup']
        output_ok = sup['e'] <= result.tolerance
        if result.settles:
            entry['final_e_error'] = abs(entry['final_e'] - final) / scale['sup']['e']
            entry['settling_time_error'] = abs(entry['settling_time'] - settle) / settle
            output_ok = output_ok and entry['final_e_error'] <= result.tolerance \
                and entry['settling_time_error'] <= result.tolerance
        all_ok = output_ok and max(sup.values()) <= result.tolerance
        sim_verdict = 'stable' if entry['simulator_abscissa'] < 0.0 else 'unstable'
        entry['verdict_agrees'] = None if arm_verdict not in ('stable', 'unstable') \
            else sim_verdict == arm_verdict
        agrees = entry['verdict_agrees'] is not False
        for kind, ok in (('output', output_ok), ('all_series', all_ok)):
            if recommended[kind] is None and ok and agrees:
                recommended[kind] = entry['nodes']
    return {'preset': result.name, 'duration': result.duration, 'compared_until': float(t[-1]),
            'tolerance': result.tolerance, 'reference_orders': orders_used,
            'extrapolated_final_e': final, 'extrapolated_settling_time': settle,
            'grids': grids, 'orders': _orders(grids, series, probes, probe_index,
                                              result.settles),
            'arm_abscissa': result.arm.get('abscissa'), 'arm_verdict': arm_verdict,
            'arm_converged': result.arm.get('converged'), 'recommended_nodes': recommended}


def _orders(grids: list[dict], series: list[dict], probes: list[float],
            probe_index: list[int], settles: bool) -> list[dict]:
    """Return the observed order of each consecutive triple of grids."""
    orders = []
    for i in range(len(grids) - 2):
        a, b, c = grids[i:i + 3]
        entry = {'nodes': [a['nodes'], b['nodes'], c['nodes']]}
        for norm, measure in NORMS.items():
            for key in series[0]:
                low = measure(series[i][key] - series[i + 1][key])
                high = measure(series[i + 1][key] - series[i + 2][key])
                entry[f'{key}_{norm}'] = math.log2(low / high) if low > 0 and high > 0 \
                    else math.nan
        entry['e_at'] = {f'{p:g}': observed_order(*(series[i + k]['e'][j] for k in range(3)))
                         for p, j in zip(probes, probe_index)}
        if settles:
            entry['final_e'] = observed_order(a['final_e'], b['final_e'], c['final_e'])
            entry['settling_time'] = observed_order(a['settling_time'], b['settling_time'],
                                                    c['settling_time'])
        orders.append(entry)
    return orders


ENVELOPE_S = 0.02
"""Window of the running maximum that the error panels draw [s]."""


def _envelope(values: np.ndarray, width: int) -> np.ndarray:
    """Return the maximum of ``values`` over consecutive windows of ``width`` samples."""
    usable = values.size // width * width
    return np.abs(values[:usable]).reshape(-1, width).max(axis=1)


def plot(result: GridStudy, path: Path) -> None:
    """Write e, q(t, l) and tau on every grid, and their errors, to ``path``."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot

    count = result.common()
    series = [_series(run, count) for run in result.runs]
    t = result.runs[-1].t[:count]
    orders = result.summary['reference_orders']
    ref = {key: extrapolated(series[-2][key], series[-1][key], orders[key])
           for key in series[-1]}
    width = max(1, int(round(ENVELOPE_S / (t[1] - t[0]))))
    labels = {'e': 'e [rad m]', 'tip': 'q(t, l) [rad]', 'tau': 'tau [N m]'}
    figure, axes = pyplot.subplots(2, 3, figsize=(13, 6.5), sharex=True)
    for column, key in enumerate(labels):
        for run, values in zip(result.runs, series):
            axes[0, column].plot(t, values[key], lw=0.8, label=f'{run.nodes} nodes')
            if run is not result.runs[-1]:
                error = _envelope(values[key] - ref[key], width)
                axes[1, column].semilogy(t[:error.size * width:width], error + 1e-300,
                                         lw=0.9, label=f'{run.nodes}')
        axes[0, column].set_ylabel(labels[key])
        axes[1, column].set_ylabel(f'|{key} - extrapolated| (max per {1e3 * ENVELOPE_S:g} ms)')
        axes[1, column].set_title(f'reference: Richardson at order {orders[key]:.2f}',
                                  fontsize=9)
        axes[1, column].set_xlabel('t [s]')
        # Below round-off of the series' size, an error is an exact match (a saturated moment).
        axes[1, column].set_ylim(bottom=1e-12 * max(float(np.max(np.abs(ref[key]))), 1e-300))
    axes[0, 0].legend(fontsize=8)
    figure.suptitle(f'{result.name}: the simulated closed loop under grid refinement '
                    '(dt by the Courant rule)')
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=100)
    pyplot.close(figure)


def _number(value: float | None, form: str) -> str:
    return '-' if value is None else format(value, form)


def report(summary: dict) -> str:
    """Return the text report of one preset's study."""
    lines = [f'{summary["preset"]}: {summary["duration"]:g} s, compared over '
             f'{summary["compared_until"]:g} s; relative errors against Richardson at the '
             'observed orders '
             + ', '.join(f'{k} {v:.2f}' for k, v in summary['reference_orders'].items())]
    lines.append(' nodes  steps/T  courant  sup e     sup q_tip sup tau   rms q_tip rms tau  '
                 ' final e     settling [s]  sim. sampled  continuous')
    for g in summary['grids']:
        sup, rms = g['relative_error']['sup'], g['relative_error']['rms']
        lines.append(
            f' {g["nodes"]:5d}  {g["steps_per_period"]:7d}  {g["courant"]:.4f}   '
            f'{sup["e"]:.2e}  {sup["tip"]:.2e}  {sup["tau"]:.2e}  {rms["tip"]:.2e}  '
            f'{rms["tau"]:.2e}  {_number(g["final_e"], "+.7f"):>10}  '
            f'{_number(g["settling_time"], ".6f"):>9}    {g["simulator_abscissa"]:+9.4f}     '
            f'{g["continuous_abscissa"]:+9.4f}')
    lines.append(' at the end (last ' + f'{min(TAIL_S, 0.1 * summary["compared_until"]):g} s), '
                 'tau and q(t, l) ranges: ' + '; '.join(
                     f'{g["nodes"]}: {g["tail"]["tau"][0]:+.3f}..{g["tail"]["tau"][1]:+.3f} N m, '
                     f'{g["tail"]["tip"][0]:.3f}..{g["tail"]["tip"][1]:.3f} rad'
                     for g in summary['grids']))
    for o in summary['orders']:
        probes = ', '.join(f'{t} s {p:.2f}' for t, p in o['e_at'].items())
        text = f' order {o["nodes"]}: sup e {o["e_sup"]:.2f}, q_tip {o["tip_sup"]:.2f}, ' \
               f'tau {o["tau_sup"]:.2f}; rms q_tip {o["tip_rms"]:.2f}, tau {o["tau_rms"]:.2f}' \
               f'; e at {probes}'
        if 'final_e' in o:
            text += f'; final e {o["final_e"]:.2f}, settling {o["settling_time"]:.2f}'
        lines.append(text)
    if summary['extrapolated_final_e'] is not None:
        lines.append(f' extrapolated: final e {summary["extrapolated_final_e"]:+.7f}, '
                     f'settling time {summary["extrapolated_settling_time"]:.6f} s')
    arm = summary['arm_abscissa']
    lines.append(f' arm (sampled_arm, converged {summary["arm_converged"]}): '
                 f'{_number(arm, "+.4f")} 1/s, {summary["arm_verdict"]}; grids whose '
                 'simulator verdict agrees: '
                 f'{[g["nodes"] for g in summary["grids"] if g["verdict_agrees"]]}')
    rec = summary['recommended_nodes']
    lines.append(f' coarsest grid within {summary["tolerance"]:g} (sup) with the arm verdict '
                 f'(e, final e, settling time): {rec["output"]} nodes; every series '
                 f'(q_tip and tau too): {rec["all_series"]} nodes')
    return '\n'.join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the study for each preset given; print the report (or JSON), write the figures."""
    parser = argparse.ArgumentParser(prog='python -m hyperarm_control.study.grid_convergence',
                                     description=__doc__.split('\n\n')[0])
    parser.add_argument('presets', nargs='+', metavar='PRESET')
    parser.add_argument('--nodes', type=int, nargs='+', default=list(NODES))
    parser.add_argument('--duration', type=float, default=None,
                        help='run length [s] (default: per preset, DURATIONS)')
    parser.add_argument('--set', dest='overrides', action='append', default=[],
                        metavar='NAME=VALUE', help='override a parameter (repeatable)')
    parser.add_argument('--name', help='the name shown for the (single) preset')
    parser.add_argument('--plot', type=Path, metavar='DIR', help='write DIR/<preset>.png')
    parser.add_argument('--spectra-only', action='store_true',
                        help="only the one-period abscissa of each grid and the arm's "
                        'sampled-data one (no runs; a dense eigenvalue solve of 2 x nodes '
                        'states per grid)')
    parser.add_argument('--json', action='store_true')
    args = parser.parse_args(argv)
    if len(args.nodes) < 3 and not args.spectra_only:
        parser.error('--nodes needs at least 3 grids for an observed order')
    out = []
    for spec in args.presets:
        try:
            preset = Preset.load(spec, args.overrides)
            name = args.name or Path(spec).stem
            if args.spectra_only:
                spectra = sampled_abscissae(preset, args.nodes)
                out.append({'preset': name, **spectra})
                if not args.json:
                    print(f'{name}: arm {spectra["arm"]:+.4f} 1/s ({spectra["arm_verdict"]}); '
                          'simulator ' + ', '.join(
                              f'{n} nodes ({v["steps_per_period"]} steps) '
                              f'{v["abscissa"]:+.4f}' for n, v in spectra['simulator'].items()),
                          flush=True)
                continue
            result = study(preset, name, args.nodes, args.duration)
        except ParameterError as error:
            print(f'hyperarm: {error}', file=sys.stderr)
            return 2
        if args.plot is not None:
            plot(result, args.plot / f'{name}.png')
        out.append(result.summary)
        if not args.json:
            print(report(result.summary), flush=True)
    if args.json:
        print(json.dumps(out, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
