# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Metrics of one recorded closed-loop run, recomputed from the states with the run's parameters.

ROS-free. A :class:`RunRecord` holds what a run's topics carry (states, commands, applied
moments, parameter changes, the simulator's last loop diagnostics); it is filled from a bag
(:meth:`RunRecord.from_bag`) or online by the analysis node, and :func:`analyse` turns it
into the same numbers either way. y and e are recomputed from q with the same quadrature as
the simulator and the controller, and the q_d in force at each instant, so nothing depends
on what the controller happened to publish on /hyperarm/tracking.
"""

from dataclasses import dataclass, field
import math
from typing import Any, Callable

from hyperarm_control.law.controller_step import gravity_ratio
from hyperarm_control.law.metrics import series_limit_metrics, settling_time
from hyperarm_control.law.pd_law import PDLaw
from hyperarm_control.law.presets import Preset
from hyperarm_control.law.stability import certify
from hyperarm_control.records.bag_reader import (COMMAND_TOPIC, DIAGNOSTICS_TOPIC, MOMENT_TOPIC,
                                                 PARAMETER_EVENTS_TOPIC, STATE_TOPIC)
from hyperarm_control.records.errors import AnalysisError
from hyperarm_sim.config.params import coerce, defaults, FIELDS
from hyperarm_sim.errors import ParameterError
from hyperarm_sim.interface import is_status, SIM_LOOP_STATUS
from hyperarm_sim.loop.loop_stats import lost_between_answers
import numpy as np

ANALYSED_FIELDS = {STATE_TOPIC: {'position', 'velocity'}}
"""What the analysis decodes of a bag's stamped topics (read_bag's ``fields``): not effort."""

DECAY_WINDOW = (0.02, 0.5)
"""The decay rate is fitted where the envelope of |e - e_final| lies in this fraction of its
largest value: past the first transient, above the tail where e_final's own error shows."""
MIN_DECAY_POINTS = 10
PARAMETER_TYPES = {1: 'bool_value', 2: 'integer_value', 3: 'double_value', 4: 'string_value',
                   6: 'bool_array_value', 7: 'integer_array_value', 8: 'double_array_value',
                   9: 'string_array_value'}


@dataclass(frozen=True)
class ParameterChange:
    """A parameter set during the run: when (run time [s]), on which node, and to what."""

    t: float
    node: str
    name: str
    value: Any


@dataclass
class RunRecord:
    """What the run's topics carried, as arrays; times in ns unless named otherwise."""

    values: dict[str, Any]
    """Schema parameters in force at the start (both nodes' sections merged)."""
    state_stamp_ns: np.ndarray
    state_log_ns: np.ndarray
    """Receive times, to place parameter changes (received too) on the run's time axis."""
    state_publish_ns: np.ndarray
    """Source times: when the simulator sent each state."""
    q: np.ndarray
    v: np.ndarray
    command_stamp_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    command_publish_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    """Source times: when the controller sent each command."""
    moment_stamp_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    moment_tau: np.ndarray = field(default_factory=lambda: np.zeros(0))
    changes: list[tuple[int, str, str, Any]] = field(default_factory=list)
    """(log time [ns], node, name, value) of every parameter change seen."""
    sim_loop: dict[str, str] = field(default_factory=dict)
    """The simulator's last loop status values ('hyperarm_sim: loop')."""
    rejected_states: int = 0

    @classmethod
    def from_bag(cls, bag, values: dict[str, Any] | None = None) -> 'RunRecord':
        """Build from a :class:`~hyperarm_control.records.bag_reader.Bag`; ``values`` win."""
        merged = run_values(bag.parameters)
        if values:
            merged.update(values)
        if bag.stamped(STATE_TOPIC) is None:
            topics = ', '.join(sorted(bag.topics)) or 'none'
            raise AnalysisError(f'{bag.path}: no {STATE_TOPIC} messages, so not a hyperarm run '
                                f'(topics: {topics})')
        if not merged:
            raise AnalysisError(f'{bag.path}: the bag stores no parameters of the run; give '
                                'them with --params')
        return cls.from_topics(merged, bag.series, bag.events, bag.namespace)

    @classmethod
    def from_topics(cls, merged: dict[str, Any], series: dict, events: dict,
                    namespace: str = '/') -> 'RunRecord':
        """
        Build from decoded stamped series and (receive time, message) event lists.

        /parameter_events is global: only the changes of nodes in the arm's ``namespace``
        count, so a second arm on the domain does not leak into this one's analysis.
        """
        states = series.get(STATE_TOPIC)
        if states is None or not len(states):
            raise AnalysisError(f'no {STATE_TOPIC} messages yet')
        record = cls(merged, states.stamp_ns, states.log_ns, states.publish_ns,
                     states.fields['position'], states.fields['velocity'],
                     rejected_states=states.rejected)
        commands = series.get(COMMAND_TOPIC)
        if commands is not None and len(commands):
            record.command_stamp_ns = commands.stamp_ns
            record.command_publish_ns = commands.publish_ns
        moments = series.get(MOMENT_TOPIC)
        if moments is not None and len(moments):
            record.moment_stamp_ns = moments.stamp_ns
            record.moment_tau = moments.fields['torque_z']
        for log_ns, event in events.get(PARAMETER_EVENTS_TOPIC, []):
            if (event.node.rpartition('/')[0] or '/') == namespace:
                record.changes += parameter_event_changes(log_ns, event)
        for _, diag in events.get(DIAGNOSTICS_TOPIC, []):
            record.sim_loop.update(sim_loop_values(diag))
        return record


def run_values(parameters: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """Merge stored node parameters into schema values (schema defaults where none is)."""
    if not parameters:
        return {}
    values = defaults()
    for node_values in parameters.values():
        for name, value in node_values.items():
            if name in FIELDS:
                values[name] = coerce(name, value)
    return values


def parameter_event_changes(log_ns: int, event) -> list[tuple[int, str, str, Any]]:
    """Return the schema parameters a rcl_interfaces/ParameterEvent changes."""
    out = []
    for param in event.changed_parameters:
        if param.name not in FIELDS:
            continue
        attr = PARAMETER_TYPES.get(param.value.type)
        if attr is not None:
            value = getattr(param.value, attr)
            out.append((int(log_ns), event.node, param.name,
                        list(value) if isinstance(value, (list, tuple, np.ndarray)) else value))
    return out


def sim_loop_values(diag) -> dict[str, str]:
    """Return the key/values of the simulator's loop status in a DiagnosticArray, if any."""
    for status in diag.status:
        if is_status(status.name, SIM_LOOP_STATUS):
            return {kv.key: kv.value for kv in status.values}
    return {}


def fitted_decay_rate(t: np.ndarray, e: np.ndarray) -> float:
    """
    Fit the exponential decay rate [1/s] of e towards its final value.

    The fit is a least-squares line through log |e - e_final| at the samples that are the
    running maximum from the end (the peaks of an oscillation, every sample of a monotone
    decay), inside DECAY_WINDOW. NaN if too few samples fall into that window.
    """
    deviation = np.abs(e - e[-1])
    envelope = np.maximum.accumulate(deviation[::-1])[::-1]
    top = envelope.max() if envelope.size else 0.0
    if not top > 0.0:
        return math.nan
    low, high = DECAY_WINDOW
    inside = (deviation == envelope) & (envelope >= low * top) & (envelope <= high * top)
    if inside.sum() < MIN_DECAY_POINTS:
        return math.nan
    slope = np.polyfit(t[inside], np.log(envelope[inside]), 1)[0]
    return float(-slope)


def overshoot_percent(e: np.ndarray) -> float:
    """Return the largest excursion past e_final, against the initial distance, in %."""
    start = e[0] - e[-1]
    if start == 0.0:
        return 0.0
    past = -(e - e[-1]) * np.sign(start)
    return float(max(0.0, past.max()) / abs(start) * 100.0)


def law_segments(preset: Preset, changes: list[ParameterChange]) -> list[tuple[float, PDLaw]]:
    """Return (start time, law in force) for the run, one per change of a law parameter."""
    values = dict(preset.values)
    segments = [(-math.inf, preset.law)]
    for change in changes:
        if change.name in PDLaw.PARAMETERS:
            values[change.name] = coerce(change.name, change.value)
            segments.append((change.t, PDLaw.from_values(preset.arm, preset.output, values)))
    return segments


def analyse(record: RunRecord) -> dict[str, Any]:
    """Return the run's metrics (JSON-ready) and, under '_series', its time series."""
    try:
        preset = Preset(record.values, 'run parameters')
    except ParameterError as err:
        raise AnalysisError(f'the run parameters are not valid: {err}') from None
    if record.q.ndim != 2 or record.q.shape[1] != preset.grid.nodes:
        raise AnalysisError(f'states have {record.q.shape[-1]} nodes but the run parameters '
                            f'say grid.nodes = {preset.grid.nodes}')
    # A lockstep state sent again after command_timeout is the same state: keep its first copy.
    _, order = np.unique(record.state_stamp_ns, return_index=True)
    stamps = record.state_stamp_ns[order]
    q, v, log_ns = record.q[order], record.v[order], record.state_log_ns[order]
    sent_ns = record.state_publish_ns[order]
    if not record.values.get('lockstep', False):
        begin = last_offered_copy(q, v)
        stamps, q, v, log_ns, sent_ns = (a[begin:] for a in (stamps, q, v, log_ns, sent_ns))
    t0 = stamps[0]
    t = (stamps - t0) * 1e-9
    changes = [ParameterChange(float(np.interp(c[0], log_ns, t)) if log_ns.size > 1 else 0.0,
                               c[1], c[2], c[3]) for c in sorted(record.changes)]
    segments = law_segments(preset, changes)
    y = preset.output(q)
    y_desired = np.empty_like(y)
    for start, law in segments:
        y_desired[t >= start] = law.y_desired
    e = y - y_desired
    e_dot = preset.output(v)
    certificate = certify(preset.model, preset.law)

    latency_ms, lost, answered = _loop_figures(record, stamps, sent_ns)
    in_run = record.moment_stamp_ns >= t0
    tm = (record.moment_stamp_ns[in_run] - t0) * 1e-9
    tau = np.asarray(record.moment_tau, dtype=float)[in_run]
    eta = preset.model.gravity.eta
    metrics = {
        'states': int(t.size),
        'duration_s': float(t[-1]) if t.size else 0.0,
        'final_e': float(e[-1]),
        'predicted_final_e': float(certificate.equilibrium.closed_loop_final_e),
        'settling_time_s': settling_time(t, e),
        'overshoot_percent': overshoot_percent(e),
        'iae': float(np.trapezoid(np.abs(e), t)),
        'ise': float(np.trapezoid(e ** 2, t)),
        'max_abs_tau': float(np.abs(tau).max()) if tau.size else math.nan,
        'control_effort': float(np.trapezoid(tau ** 2, tm)) if tau.size > 1 else math.nan,
        'decay_rate': fitted_decay_rate(t, e),
        'certified_error_decay_rate': float(certificate.error.rate),
        'certified_spectral_abscissa': float(certificate.spectrum.abscissa),
        'certified_stable': bool(certificate.stable),
        **latency_metrics(lambda p: float(np.percentile(latency_ms, p)) if latency_ms.size
                          else math.nan),
        'lost_commands': lost,
        'answered_states': answered,
        'rejected_states': int(record.rejected_states),
        'watchdog_events': int(record.sim_loop['watchdog_events'])
        if 'watchdog_events' in record.sim_loop else None,
        'simulator_diverged': simulator_diverged(record.sim_loop),
        **series_limit_metrics(tau, preset.gains.tau_limit),
        'gravity_ratio': _gravity_ratio(preset, q),
        'eta': float(eta),
        'parameter_changes': [c.__dict__ for c in changes],
        'k1': float(preset.law.gains.k1), 'k2': float(preset.law.gains.k2),
    }
    metrics['_series'] = {'t': t, 'y': y, 'e': e, 'e_dot': e_dot, 'q': q, 'v': v, 'tm': tm,
                          'tau': tau, 'latency_ms': latency_ms,
                          'preset': preset, 'certificate': certificate, 'changes': changes}
    return metrics


def simulator_diverged(sim_loop: dict[str, str]) -> bool | None:
    """Whether the simulator's last loop status said the arm diverged; None without one."""
    return sim_loop['diverged'] == 'true' if 'diverged' in sim_loop else None


def last_offered_copy(q: np.ndarray, v: np.ndarray) -> int:
    """
    Return the row where a free run's simulated time starts: the last copy of its first state.

    A free-running simulator that waits for a controller (``start: on_first_command``) offers
    its initial state every control period, each copy stamped with the clock, and starts its
    clock when a command answers one. Time runs from the last copy, not from the first: the
    wait before it is no part of the run. Copies are bitwise equal; a run that starts
    stepping at once has none.
    """
    if len(q) < 2 or q.ndim != 2 or v.shape != q.shape:
        return 0
    same = np.all(q == q[0], axis=1) & np.all(v == v[0], axis=1)
    return int(np.argmin(same)) - 1 if not same.all() else len(q) - 1


def _loop_figures(record: RunRecord, stamps: np.ndarray, sent_ns: np.ndarray
                  ) -> tuple[np.ndarray, int, int]:
    """
    Answer latency [ms] of each answered state, lost and answered counts, from the stamps.

    A command carries the stamp of the state it answers; the answer latency is from the
    simulator sending the state to the controller sending its answer (both source times, one
    host clock). Receive times at the recorder would not do: it may get the answer before the
    state. Lost commands are counted by the loop's own rule
    (:func:`~hyperarm_sim.loop.loop_stats.lost_between_answers`).
    """
    if not record.command_stamp_ns.size:
        return np.zeros(0), 0, 0
    first_answer = {}
    for stamp, sent in zip(record.command_stamp_ns.tolist(),
                           record.command_publish_ns.tolist()):
        first_answer.setdefault(stamp, sent)
    index = {s: i for i, s in enumerate(stamps.tolist())}
    answered_rows = np.array(sorted(index[s] for s in first_answer if s in index), dtype=int)
    if not answered_rows.size:
        return np.zeros(0), int(stamps.size), 0
    latency = np.array([first_answer[stamps[i]] - sent_ns[i] for i in answered_rows]) * 1e-6
    answered = np.zeros(stamps.size, dtype=bool)
    answered[answered_rows] = True
    return latency, lost_between_answers(answered), int(answered_rows.size)


def latency_metrics(percentile: Callable[[float], float]) -> dict[str, float]:
    """
    Return the answer latency metrics, given that latency's percentile function [ms].

    One place for their names: :func:`analyse` gives numpy's percentile of every answer,
    the analysis node's streaming summary (:mod:`.streaming_run`) a histogram's.

    This is the **answer latency**: from the simulator sending a state to the controller
    sending the command that answers it, both source times in the bag. It is not the
    simulator's **loop latency** (its diagnostics' ``latency_*``, which ``hyperarm demo``
    prints), a round trip timed by the simulator. ``latency_p50_ms`` and ``latency_p99_ms``,
    the keys of older releases, stay as aliases of the answer latency.
    """
    p50, p99 = percentile(50), percentile(99)
    return {'answer_latency_p50_ms': p50, 'answer_latency_p99_ms': p99,
            'latency_p50_ms': p50, 'latency_p99_ms': p99}


GRAVITY_SAMPLES = 2000
"""The gravity ratio is the largest over at most this many states, evenly spaced."""


def gravity_rows(count: int, most: int = GRAVITY_SAMPLES) -> np.ndarray:
    """Return the rows, of ``count`` states, that the gravity ratio is taken over."""
    return np.unique(np.linspace(0, count - 1, min(count, most)).astype(int))


def _gravity_ratio(preset: Preset, q: np.ndarray, most: int = GRAVITY_SAMPLES) -> float:
    """Return the largest ||h(q)|| / ||q|| over (up to ``most`` of) the states."""
    rows = gravity_rows(len(q), most)
    return max((gravity_ratio(preset.model, q[i]) for i in rows), default=0.0)


def public(metrics: dict[str, Any]) -> dict[str, Any]:
    """Return the metrics without the series, NaN as None (strict JSON)."""
    def clean(value):
        if isinstance(value, float) and not math.isfinite(value):
            return None
        return value
    return {k: clean(v) for k, v in metrics.items() if not k.startswith('_')}
