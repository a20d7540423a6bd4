# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""``hyperarm analyze``: a recorded run's metrics, figures and comparison with another run."""

from pathlib import Path
from typing import Any

from hyperarm_control.law.closed_loop import closed_loop_series
from hyperarm_control.law.lyapunov import error_acceleration, lyapunov
from hyperarm_control.law.metrics import limit_warning, unsettled
from hyperarm_control.law.stability import certify
from hyperarm_control.records import figures
from hyperarm_control.records.bag_reader import Bag, read_bag, STATE_TOPIC
from hyperarm_control.records.bag_writer import DROPPED_REPEATS
from hyperarm_control.records.rest_point import RestPoint, run_rest_point
from hyperarm_control.records.run_analysis import (analyse, ANALYSED_FIELDS, law_segments,
                                                   RunRecord)
from hyperarm_sim.config.params import read_params_file, resolve_preset
from hyperarm_sim.interface import join_namespace, STATE, TRACKING
from hyperarm_sim.physics.kinematics import backbone
from matplotlib.figure import Figure
import numpy as np

MAX_LYAPUNOV_SAMPLES = 2000
BACKBONE_SNAPSHOTS = 6
LATENCY_FIGURE = 'answer_latency.png'


def analyze_bag(path: Path, params: str | None = None) -> tuple[dict[str, Any], str]:
    """Read and analyse one bag; return the metrics and a warning ('' if the bag is whole)."""
    bag = read_bag(Path(path), fields=ANALYSED_FIELDS)
    values = read_params_file(resolve_preset(params)) if params else None
    metrics = analyse(RunRecord.from_bag(bag, values))
    # Why e has not settled ('' if it has): the settling time's band is centred on the last
    # sample, so a run that grows settles by its rule at its end (the figure's rule too).
    metrics['unsettled'] = unsettled(metrics['_series']['t'], metrics['_series']['e'])
    metrics['resent_states'] = resent_states(bag)
    metrics['bag'] = str(path)
    metrics['messages'] = bag.message_count
    metrics['truncated'] = bool(bag.truncated)
    warning = ''
    if bag.truncated:
        warning = (f'{bag.truncated}; analysed the readable part. `hyperarm recover {path}` '
                   'rewrites it as a complete bag')
    return metrics, warning


def resent_states(bag: Bag) -> int:
    """
    Count the state messages that repeat an earlier state: lockstep re-sends.

    The recorder keeps one copy of a re-sent state and counts the others in metadata.yaml's
    ``custom_data``; a bag from another recorder holds them all, with one stamp, and the
    analysis keeps the first of each stamp. Either way each state counts once.
    """
    state = join_namespace(bag.namespace, STATE)
    dropped = int(bag.custom_data.get(f'{DROPPED_REPEATS}:{state}', 0))
    series = bag.stamped(STATE_TOPIC)
    kept = 0 if series is None else len(series) - np.unique(series.stamp_ns).size
    return dropped + kept


def lyapunov_series(metrics: dict[str, Any], rest: RestPoint | None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """
    Return t and V(t) (3.13) on up to MAX_LYAPUNOV_SAMPLES states, with the applied moment.

    V twice: of e = y - y_d, and about the rest point ``rest`` (:func:`run_rest_point`'s), of
    e - e*, the one that decays where q_d is no equilibrium; None where the arm rests nowhere.
    e'' is the recorded arm's, the plant model's where plant.* overrides make it differ.
    """
    series = metrics['_series']
    t, q = series['t'], series['q']
    rows = np.unique(np.linspace(0, t.size - 1, min(t.size, MAX_LYAPUNOV_SAMPLES)).astype(int))
    preset = series['preset']
    v_rows = series['v'][rows]
    tau = np.interp(t[rows], series['tm'], series['tau']) if series['tau'].size else \
        np.full(rows.size, preset.law.gains.tau_d)
    e_ddot = error_acceleration(preset.plant_model, preset.law, q[rows], v_rows, tau)
    weights = series['certificate'].weights
    value = lyapunov(weights, preset.arm.inertia_density, series['e'][rows],
                     series['e_dot'][rows], e_ddot)
    about_rest = None if rest is None else lyapunov(
        weights, preset.arm.inertia_density, series['e'][rows] - rest.e,
        series['e_dot'][rows], e_ddot)
    return t[rows], value, about_rest


def backbone_snapshots(preset, t: np.ndarray, q: np.ndarray, count: int = BACKBONE_SNAPSHOTS):
    """Return (t, x, z) backbones at ``count`` instants across the run, and q_d's (x, z)."""
    rows = np.unique(np.linspace(0, t.size - 1, min(t.size, count)).astype(int))
    curves = [(float(t[i]), *backbone(preset.model, q[i])) for i in rows]
    return curves, backbone(preset.model, preset.law.q_desired)


def write_plots(metrics: dict[str, Any], out: Path, label: str) -> list[Path]:
    """
    Write the run's PNGs into ``out``: Figures 6 and 7 style, tau, V, and the rest below.

    The rest are :func:`recorded_run_figures`': the shape errors, latency and backbones.
    """
    out.mkdir(parents=True, exist_ok=True)
    series = metrics['_series']
    preset, t = series['preset'], series['t']
    certificate = series['certificate']
    marks = _marks(series['changes'])
    caption = figures.run_caption(preset)
    rest = run_rest_point(preset, certificate, series['changes'])
    written = [
        figures.state_surface(out / 'state_surface.png', t, preset.grid.s, series['q'],
                              preset.law.q_desired, f'q(t, s), {label}',
                              q_rest=None if rest is None else rest.q, caption=caption),
        figures.error_plot(out / 'error.png', t, series['e'],
                           None if rest is None else rest.e, f'e(t), {label}',
                           caption=caption),
        figures.moment_plot(out / 'moment.png', series['tm'], series['tau'],
                            f'applied tendon moment, {label}', preset=preset,
                            first_state=(series['q'][0], series['v'][0]),
                            tau_rest=None if rest is None else rest.tau, caption=caption),
    ]
    tv, value, about_rest = lyapunov_series(metrics, rest)
    about = {} if rest is None else {'v_rest': about_rest, 'e_rest': rest.e,
                                     'alpha': certificate.weights.alpha}
    slopes = [figures.e_rate_slope('fitted', metrics['decay_rate']),
              figures.e_rate_slope('certified e rate', metrics['certified_error_decay_rate'])]
    written.append(figures.lyapunov_plot(
        out / 'lyapunov.png', tv, value, slopes, f'V(t), {label}',
        gravity=bool(preset.plant.rho_g), abscissa=metrics['certified_spectral_abscissa'],
        caption=caption, **about))
    written += save_all(recorded_run_figures(metrics, label), out)
    if marks:
        written.append(figures.compare_plot(out / 'error_changes.png',
                                            [(label, t, series['e'], marks)],
                                            f'e(t) and live parameter changes, {label}',
                                            caption=caption))
    return written


def desired_shapes(preset, t: np.ndarray, changes) -> np.ndarray:
    """Return the q_d(s) in force at the times ``t``: one shape, or a row per time."""
    segments = law_segments(preset, changes)
    if len(segments) == 1:
        return preset.law.q_desired
    rows = np.empty((t.size, preset.grid.nodes))
    for start, law in segments:
        rows[t >= start] = law.q_desired
    return rows


def shape_figures(preset, t: np.ndarray, q: np.ndarray, q_desired: np.ndarray,
                  rest: RestPoint | None, label: str) -> dict[str, Figure]:
    """Return the shape errors and the backbones of a run, with q* where it rests, by name."""
    caption = figures.run_caption(preset)
    return {
        'shape_error.png': figures.shape_error_figure(
            t, q, q_desired, preset.grid, f'shape errors, {label}',
            q_rest=None if rest is None else rest.q, caption=caption),
        'backbone.png': figures.backbone_figure(
            *backbone_snapshots(preset, t, q), f'backbone snapshots, {label}',
            rest=None if rest is None else backbone(preset.model, rest.q), caption=caption)}


def recorded_run_figures(metrics: dict[str, Any], label: str) -> dict[str, Figure]:
    """
    Return a recorded run's shape errors, answer latency and backbones with q*, by file name.

    From ``metrics``, :func:`analyze_bag`'s. A bag without answers has no latency figure.
    """
    series = metrics['_series']
    preset, t, changes = series['preset'], series['t'], series['changes']
    rest = run_rest_point(preset, series['certificate'], changes)
    drawn = shape_figures(preset, t, series['q'], desired_shapes(preset, t, changes), rest,
                          label)
    if series['latency_ms'].size:
        drawn[LATENCY_FIGURE] = figures.latency_figure(
            series['latency_ms'], f'answer latency, {label}', lost=metrics['lost_commands'],
            caption=figures.run_caption(preset))
    return drawn


def offline_overlay_figure(preset, dds: tuple[np.ndarray, np.ndarray], lockstep: bool,
                           source: str, changes=()) -> Figure:
    """
    Return e(t) over DDS beside the offline closed loop of ``preset``, as simulate runs it.

    The offline run lasts as long as the DDS series ``dds`` = (t, e) spans; ``source`` says
    where that series comes from, and ``changes`` (a run's ParameterChange list) are marked.
    """
    t, e = dds
    offline = closed_loop_series(preset, float(t[-1]), progress=False)
    return figures.offline_dds_figure(
        (t, e), (offline.t, offline.e), f'e(t) offline and over DDS, {Path(preset.source).stem}',
        lockstep=lockstep, source=source, changes=_marks(changes),
        caption=figures.run_caption(preset))


TRACKING_SOURCE = f'{TRACKING}, every tracking_every-th state'


def demo_figures(out: Path, preset, tracking: tuple[np.ndarray, np.ndarray], lockstep: bool,
                 metrics: dict[str, Any] | None = None) -> list[Path]:
    """
    Write a demo's figures into ``out``; return their paths.

    error.png from the ``tracking`` series (t, e) it saw live; with a recorded run's
    ``metrics`` (:func:`analyze_bag`'s) those of :func:`recorded_run_figures`; and
    error_offline_vs_dds.png, from every state of the bag if there is one.
    """
    t, e = tracking
    drawn: dict[str, Figure] = {}
    if t.size:
        certificate = certify(preset.model, preset.law) if metrics is None \
            else metrics['_series']['certificate']  # the bag's preset is the run's
        rest = run_rest_point(preset, certificate, ())
        drawn['error.png'] = figures.error_figure(
            t, e, None if rest is None else rest.e,
            f'e(t) over DDS, {"lockstep" if lockstep else "free run"}',
            caption=figures.run_caption(preset))
    dds, source, changes = (t, e), TRACKING_SOURCE, ()
    if metrics is not None:
        drawn.update(recorded_run_figures(metrics, out.name))
        series = metrics['_series']
        dds, source, changes = (series['t'], series['e']), 'the bag, every state', \
            series['changes']
    if dds[0].size > 1:
        drawn['error_offline_vs_dds.png'] = offline_overlay_figure(preset, dds, lockstep,
                                                                   source, changes)
    return save_all(drawn, out)


def save_all(drawn: dict[str, Figure], out: Path) -> list[Path]:
    """Write each figure of ``drawn`` to ``out`` under its name; return the paths."""
    out.mkdir(parents=True, exist_ok=True)
    return [figures.save(fig, out / name) for name, fig in drawn.items()]


def compare_figure(out: Path, runs: list[tuple[str, dict[str, Any]]]) -> Path:
    """Overlay e(t) of the runs, each run's parameter changes marked."""
    out.mkdir(parents=True, exist_ok=True)
    return figures.compare_plot(
        out / 'compare_error.png',
        [(label, m['_series']['t'], m['_series']['e'], _marks(m['_series']['changes']))
         for label, m in runs])


def _marks(changes) -> list[tuple[float, str]]:
    return [(c.t, f'{c.node} {c.name} = {c.value}') for c in changes]


COMPARED = ('final_e', 'settling_time_s', 'overshoot_percent', 'iae', 'ise', 'max_abs_tau',
            'control_effort', 'decay_rate', 'answer_latency_p50_ms', 'answer_latency_p99_ms',
            'lost_commands')


def report_lines(metrics: dict[str, Any]) -> list[str]:
    """Return the human-readable report of one run."""
    m = metrics

    def num(key: str, fmt: str = '.4g') -> str:
        value = m.get(key)
        return 'n/a' if value is None or (isinstance(value, float) and value != value) \
            else format(value, fmt)
    resent = m.get('resent_states') or 0
    lines = [
        f'{m["bag"]}: {m["states"]} states over {m["duration_s"]:.4g} s'
        f'{f" ({resent} re-sent copies counted once)" if resent else ""}, k1 {m["k1"]:g}, '
        f'k2 {m["k2"]:g}',
        f'final e {num("final_e", "+.6g")} (certificate predicts '
        f'{num("predicted_final_e", "+.6g")}), settling time (2 %) '
        + (f'n/a: not settled, {m["unsettled"]}' if m.get('unsettled') else
           f'{num("settling_time_s")} s') + f', overshoot {num("overshoot_percent", ".3g")} %',
        f'IAE {num("iae")}, ISE {num("ise")}, max |tau| {num("max_abs_tau")} N m, control '
        f'effort {num("control_effort")} N^2 m^2 s',
        f'decay rate {num("decay_rate")} 1/s fitted; certified: e-dynamics '
        f'{num("certified_error_decay_rate")} 1/s, full loop abscissa '
        f'{num("certified_spectral_abscissa", "+.4g")} 1/s',
        f'answer latency (state sent to answer sent) p50 {num("answer_latency_p50_ms", ".3f")} '
        f'ms, p99 {num("answer_latency_p99_ms", ".3f")} ms, {m["lost_commands"]} lost commands'
        f' of {m["answered_states"] + m["lost_commands"]}, watchdog events '
        f'{m["watchdog_events"] if m["watchdog_events"] is not None else "n/a"}',
        f'gravity ratio ||h(q)||/||q|| {num("gravity_ratio")} against eta {num("eta")}',
    ]
    if m.get('simulator_diverged'):
        lines.append('WARNING: the simulator reported that the arm diverged, and stopped '
                     'stepping: the metrics above describe a run that was lost')
    if m['answered_states'] == 0:
        lines.append('WARNING: no command in the bag answers a state: the loop never closed '
                     '(was a controller running?), or its commands were not recorded')
    warning = limit_warning(m.get('at_limit_fraction'), m.get('limit_switch_fraction'))
    if warning:
        lines.append(warning)
    for change in m['parameter_changes']:
        lines.append(f'parameter change at t = {change["t"]:.4g} s: {change["node"]} '
                     f'{change["name"]} = {change["value"]}')
    return lines
