# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
A run's metrics from its messages as they arrive, in bounded memory: the analysis node's core.

:func:`~hyperarm_control.records.run_analysis.analyse` takes a whole run's arrays; at 1 kHz
the serialised messages alone grow by about 9 GB an hour. :class:`StreamingAnalysis` takes
the same messages batch by batch instead, decodes each batch as it comes (the bag's column
decoding, :func:`~hyperarm_control.records.bag_reader.decode_stamped`) and folds it into
summaries whose size does not grow with the run. It computes every metric the way
``analyse`` does, from what each one truly needs:

- **Counts, extremes, sums** (states, duration, final e, overshoot, max |tau|, lost and
  answered states, the certificate's figures): exact. The integrals (IAE, ISE, control
  effort) are numpy's trapezoid terms, summed batch by batch with compensation: exact to
  rounding. y = output(q) is the same matrix product, on smaller blocks; BLAS may round a
  few rows differently in the last bit.
- **Settling time and decay rate**, which depend on the final e, known only at the end: both
  only ever look at samples that are a running maximum or minimum of e taken from the end
  (the last sample outside a band around e_final is one, and so is every point of the decay
  fit's envelope). :class:`SuffixRecords` keeps exactly those (a monotone stack, with
  contiguous runs of equal values as one group), so both are exact: the fit sees the same
  points as ``analyse`` and calls the same ``np.polyfit`` (a group of equal values enters by
  its moments, the same least squares to rounding; a sample that only rounding of
  |e - e_final| ties with a later one would be missed). For a converging e the stack holds
  the transient, and then the samples of its slow creep to rest, each a little closer: past
  ``RECORD_LIMIT`` groups the neighbours closest in value are merged. Those are the creep's,
  inside the settling band and below the fit's window, so both metrics stay exact as a
  rule; where a merged group is what the settling time rests on, the report gives how far
  the merge leaves it open (``streaming``).
- **Latency percentiles**: a histogram of the integer latencies [ns] whose bin width starts at
  1 ns (exact) and doubles whenever more than ``LATENCY_KEYS`` distinct bins are in use; a
  percentile is exact to half a bin, and the report gives the bin width.
- **Gravity ratio**: ``analyse`` takes the largest ratio over (up to 2000) evenly spaced
  states of the final count, unknown before the end. The ratio of every state is kept for
  the first ``RATIO_LIMIT`` states (exact), then as block maxima whose width doubles; the
  result then lies between ``analyse``'s and the largest over all states.
- **Commands** are matched to the last ``MATCH_WINDOW`` states by stamp: an answer later than
  that is not counted.
- **Parameter changes** are placed on the run's time axis as ``analyse`` places them, by
  interpolating over the states' receive times: a state's e is folded in only once it is
  ``HOLD_NS`` old, so a change event that reaches the node up to that much after later
  states still applies where it belongs (a later one counts in ``late_parameter_changes``).

**Runs.** A lockstep ``~/reset`` of the simulator starts a new run: the state stamp (simulated
time) goes back. In free run the stamp is the clock; a reset there shows as the initial state
coming back bitwise right after a state away from it (the simulator offers its initial state
until a command answers, ``start: on_first_command``), or, failing that (``start:
immediately``, or a run whose start this node did not see), as the loop status's ``ticks``
going back, from the status's stamp on (late by up to one diagnostics period). A stamp
counts as gone back below half the one before (:func:`went_back`): a message out of order is
dropped, not taken for a reset. Command and applied-moment messages follow the state's run:
a stamp that goes back on their topic too moves them to the next run; within a run they
wait until the states have caught up with their stamp. The report covers the current run,
counts the runs seen, and gives the previous run's metrics. A run after the first starts
with the parameter values in force when it began (the first run's changes applied).
"""

import copy
import inspect
import math
from typing import Any, Callable

from hyperarm_control.law.controller_step import gravity_ratio
from hyperarm_control.law.metrics import limit_counts, limit_metrics, settling_time
from hyperarm_control.law.pd_law import PDLaw
from hyperarm_control.law.presets import Preset
from hyperarm_control.law.stability import certify
from hyperarm_control.records.bag_reader import (COMMAND_TOPIC, decode_stamped, DIAGNOSTICS_TOPIC,
                                                 MOMENT_TOPIC, PARAMETER_EVENTS_TOPIC,
                                                 StampedSeries, STATE_TOPIC)
from hyperarm_control.records.run_analysis import (AnalysisError, DECAY_WINDOW, gravity_rows,
                                                   latency_metrics, law_segments,
                                                   MIN_DECAY_POINTS, overshoot_percent,
                                                   parameter_event_changes, ParameterChange,
                                                   public, sim_loop_values, simulator_diverged)
from hyperarm_sim.config.params import coerce
from hyperarm_sim.errors import ParameterError
import numpy as np

SETTLING_BAND = inspect.signature(settling_time).parameters['band'].default
"""The band of ``analyse``'s settling time: settling_time's default."""
HOLD_NS = 2_000_000_000
"""States wait this long (receive time) before their e is folded in, so that a parameter
change that arrives a little after them on another thread still applies where it belongs."""
MATCH_WINDOW = 10_000
"""Commands are matched against the last this many states of a run."""
QUEUE_LIMIT = 20_000
"""Command or moment messages waiting for their states, at most, per topic."""
RECORD_LIMIT = 16_384
"""Groups kept per side by :class:`SuffixRecords` before it merges neighbours."""
LATENCY_KEYS = 65_536
"""Distinct latency bins at most; the bin width doubles past this."""
LATENCY_BUFFER = 8_192
RATIO_LIMIT = 131_072
"""States whose gravity ratio is kept one by one; then as block maxima."""
FAR = 1e-9
"""A state counts as away from the initial state when q or v differs by more than this."""


class _Sum:
    """A float sum with Neumaier's compensation: batch sums added in any order agree."""

    def __init__(self) -> None:
        self.total = 0.0
        self.compensation = 0.0

    def add(self, value: float) -> None:
        total = self.total + value
        if abs(self.total) >= abs(value):
            self.compensation += (self.total - total) + value
        else:
            self.compensation += (value - total) + self.total
        self.total = total

    @property
    def value(self) -> float:
        return self.total + self.compensation


def _grow(array: np.ndarray, size: int) -> np.ndarray:
    if size <= len(array):
        return array
    grown = np.empty(max(size, 2 * len(array)), dtype=array.dtype)
    grown[:len(array)] = array
    return grown


class SuffixRecords:
    """
    The samples of a series that are at least every later sample, as a monotone stack.

    These are the candidates for 'the last sample above a level' for every level, and for
    the points of a decaying envelope taken from the end. Samples come in order (index and
    time); a group is a run of consecutive samples of one value. Per group: value, first and
    last index, count, first time, mean time and the sum of squared deviations of its times
    (for a least-squares fit), and ``tn_lo``/``tn_hi``, the time of the sample after it (nan
    while it is the newest). A group that merging made from several has ``merged`` set, its
    first member's value, and ``tn_lo`` after its first member, ``tn_hi`` after its last.
    """

    FIELDS = {'value': np.float64, 'first': np.int64, 'last': np.int64, 'count': np.int64,
              't0': np.float64, 'mean': np.float64, 'm2': np.float64, 'tn_lo': np.float64,
              'tn_hi': np.float64, 'merged': np.bool_}

    def __init__(self, limit: int | None = None) -> None:
        self.limit = limit or RECORD_LIMIT
        self.size = 0
        self.merges = 0
        self._a = {name: np.empty(64, dtype=kind) for name, kind in self.FIELDS.items()}

    def view(self) -> dict[str, np.ndarray]:
        """Return every field of the groups, oldest first (views: read them only)."""
        return {name: column[:self.size] for name, column in self._a.items()}

    def push(self, v: np.ndarray, t: np.ndarray, start: int) -> None:
        """Append samples ``v`` at times ``t``, indices ``start``, ``start + 1``, ..."""
        m = v.size
        if not m:
            return
        a, size = self._a, self.size
        top = size - 1
        if size and math.isnan(a['tn_hi'][top]):  # the newest sample so far is followed
            a['tn_hi'][top] = t[0]
            if math.isnan(a['tn_lo'][top]):
                a['tn_lo'][top] = t[0]
        cut = np.flatnonzero(v[1:] != v[:-1]) + 1
        starts = np.concatenate(([0], cut))
        ends = np.concatenate((cut, [m]))
        values, count = v[starts], ends - starts
        t0 = t[starts]
        rel = t - np.repeat(t0, count)
        s1, s2 = np.add.reduceat(rel, starts), np.add.reduceat(rel * rel, starts)
        mean = t0 + s1 / count
        m2 = np.maximum(s2 - s1 * s1 / count, 0.0)
        after = np.full(starts.size, np.nan)
        after[:-1] = t[ends[:-1]]
        later = np.maximum.accumulate(values[::-1])[::-1]
        keep = np.ones(starts.size, dtype=bool)
        keep[:-1] = values[:-1] >= later[1:]
        kept_old = int(np.searchsorted(-a['value'][:size], -later[0], side='right'))
        if kept_old == size and size and values[0] == a['value'][top] \
                and a['last'][top] == start - 1:  # one run of equal values across batches
            n_a, n_b = a['count'][top], count[0]
            delta = mean[0] - a['mean'][top]
            total = n_a + n_b
            a['m2'][top] += m2[0] + delta * delta * n_a * n_b / total
            a['mean'][top] += delta * n_b / total
            a['count'][top] = total
            a['last'][top] = start + ends[0] - 1
            a['tn_hi'][top] = after[0]
            if not a['merged'][top]:
                a['tn_lo'][top] = after[0]
            keep[0] = False
        new = {'value': values, 'first': starts + start, 'last': ends - 1 + start,
               'count': count, 't0': t0, 'mean': mean, 'm2': m2, 'tn_lo': after,
               'tn_hi': after, 'merged': np.zeros(starts.size, dtype=bool)}
        added = int(keep.sum())
        self.size = kept_old + added
        for name, column in new.items():
            a[name] = _grow(a[name], self.size)
            a[name][kept_old:self.size] = column[keep]
        if self.size > self.limit:
            self._merge()

    def _merge(self) -> None:
        """
        Merge the neighbours closest in value until at most half the limit are left.

        Dense values are where e creeps (a slow drift to its rest): inside the settling band
        and below the decay fit's window, once it has settled. A transient's records, far
        apart in value, stay as they are, so both metrics usually stay exact.
        """
        a, size = self._a, self.size
        gaps = a['value'][:size - 1] - a['value'][1:size]
        need = size - self.limit // 2
        join = gaps <= np.partition(gaps, need - 1)[need - 1]
        first = np.flatnonzero(np.concatenate(([True], ~join)))
        lengths = np.diff(np.concatenate((first, [size])))
        last = first + lengths - 1
        t0, count = a['t0'][:size], a['count'][:size]
        total = np.add.reduceat(count, first)
        shift = np.repeat(t0[first], lengths)
        mean = t0[first] + np.add.reduceat(count * (a['mean'][:size] - shift), first) / total
        spread = a['mean'][:size] - np.repeat(mean, lengths)
        m2 = np.add.reduceat(a['m2'][:size] + count * spread * spread, first)
        merged = (lengths > 1) | a['merged'][first]
        out = {'value': a['value'][first], 'first': a['first'][first], 'last': a['last'][last],
               'count': total, 't0': t0[first], 'mean': mean, 'm2': m2,
               'tn_lo': a['tn_lo'][first], 'tn_hi': a['tn_hi'][last], 'merged': merged}
        for name, column in out.items():
            a[name][:first.size] = column
        self.size = int(first.size)
        self.merges += 1


class LatencyHistogram:
    """Integer latencies [ns] in bins of a width that starts at 1 ns and doubles as needed."""

    def __init__(self, keys: int | None = None) -> None:
        self.limit = keys or LATENCY_KEYS
        self.width = 1
        self.keys = np.zeros(0, dtype=np.int64)
        self.counts = np.zeros(0, dtype=np.int64)
        self._buffer: list[np.ndarray] = []
        self._buffered = 0

    @property
    def count(self) -> int:
        return int(self.counts.sum()) + self._buffered

    def add(self, latency_ns: np.ndarray) -> None:
        if latency_ns.size:
            self._buffer.append(np.asarray(latency_ns, dtype=np.int64))
            self._buffered += latency_ns.size
            if self._buffered >= LATENCY_BUFFER:
                self._fold()

    def _fold(self) -> None:
        if not self._buffer:
            return
        fresh = np.concatenate(self._buffer) // self.width
        self._buffer, self._buffered = [], 0
        keys = np.concatenate((self.keys, fresh))
        counts = np.concatenate((self.counts, np.ones(fresh.size, dtype=np.int64)))
        while True:
            self.keys, inverse = np.unique(keys, return_inverse=True)
            self.counts = np.bincount(inverse, weights=counts).astype(np.int64)
            if self.keys.size <= self.limit:
                return
            self.width *= 2
            keys, counts = self.keys // 2, self.counts

    def percentile_ms(self, p: float) -> float:
        """Return numpy's (linear) percentile [ms], each order statistic to half a bin."""
        self._fold()
        count = int(self.counts.sum())
        if not count:
            return math.nan
        index = p / 100.0 * (count - 1)
        low = math.floor(index)
        cumulative = np.cumsum(self.counts)
        bins = np.searchsorted(cumulative, [low + 1, min(low + 1, count - 1) + 1])
        centre = self.keys[bins] * self.width + (self.width - 1) / 2.0
        return float((centre[0] + (index - low) * (centre[1] - centre[0])) * 1e-6)


class RatioBlocks:
    """Per-state gravity ratios: one by one up to a limit, then block maxima of width 2^k."""

    def __init__(self, limit: int | None = None) -> None:
        self.limit = limit or RATIO_LIMIT
        self.values = np.empty(self.limit)
        self.size = 0
        self.width = 1
        self.partial = -math.inf
        self.partial_count = 0

    def extend(self, ratios: np.ndarray) -> None:
        i = 0
        while i < ratios.size:
            take = min(self.width - self.partial_count, ratios.size - i)
            self.partial = max(self.partial, float(ratios[i:i + take].max()))
            self.partial_count += take
            i += take
            if self.partial_count == self.width:
                if self.size == self.limit:
                    pairs = self.values.reshape(-1, 2).max(axis=1)
                    self.values[:pairs.size] = pairs
                    self.size, self.width = pairs.size, 2 * self.width
                    if self.partial_count < self.width:
                        continue  # the block now has room for more
                self.values[self.size] = self.partial
                self.size += 1
                self.partial, self.partial_count = -math.inf, 0

    def largest(self, rows: np.ndarray) -> float:
        """Return the largest ratio at ``rows`` (exact) or in the blocks holding them."""
        blocks = np.unique(rows // self.width)
        stored = blocks[blocks < self.size]
        found = [float(self.values[stored].max())] if stored.size else []
        if (blocks >= self.size).any():
            found.append(self.partial)
        return max(found, default=0.0)


def records_settling_time(upper: SuffixRecords, lower: SuffixRecords, count: int,
                          t_last: float, ef: float, deviation_max: float
                          ) -> tuple[float, float]:
    """
    Return settling_time(t, e) of ``count`` samples from the records of e and of -e.

    ``ef`` is the last e, ``deviation_max`` the largest |e - ef|. The second value is how far
    merged groups leave the answer open [s]: the true value lies that much below at most.
    """
    if count < 2:
        return math.nan, 0.0
    limit = SETTLING_BAND * deviation_max
    best = None
    for records, sign in ((upper.view(), 1.0), (lower.view(), -1.0)):
        e = sign * records['value']
        side = e > ef if sign > 0 else e < ef
        outside = np.flatnonzero(side & (np.abs(e - ef) > limit))
        if outside.size and (best is None or records['last'][outside[-1]] > best[0]):
            g = outside[-1]
            best = (int(records['last'][g]), float(records['tn_lo'][g]),
                    float(records['tn_hi'][g]))
    if best is None:
        return 0.0, 0.0
    last, low, high = best
    if last >= count - 1:
        return float(t_last - 0.0), 0.0
    return float(high - 0.0), float(high - low)


def records_decay_rate(upper: SuffixRecords, lower: SuffixRecords, ef: float, top: float
                       ) -> tuple[float, bool]:
    """
    Return fitted_decay_rate(t, e) from the records of e and of -e; ``top`` = max |e - ef|.

    The second value says whether the fit took groups (equal values, or merged ones) by
    their moments rather than as the points ``np.polyfit`` takes: equal to rounding then.
    """
    up, low = upper.view(), lower.view()
    first = np.concatenate((up['first'], low['first']))
    order = np.argsort(first, kind='stable')
    order = order[np.concatenate(([True], np.diff(first[order]) != 0))]  # one of a pair

    def both(name: str) -> np.ndarray:
        return np.concatenate((up[name], low[name]))[order]
    e = np.concatenate((up['value'], -low['value']))[order]
    count, mean, m2, merged = both('count'), both('mean'), both('m2'), both('merged')
    deviation = np.abs(e - ef)
    envelope = np.maximum.accumulate(deviation[::-1])[::-1]
    if not top > 0.0:
        return math.nan, False
    lo, hi = DECAY_WINDOW
    inside = (deviation == envelope) & (envelope >= lo * top) & (envelope <= hi * top)
    if count[inside].sum() < MIN_DECAY_POINTS:
        return math.nan, False
    x, y, n = mean[inside], np.log(envelope[inside]), count[inside]
    if (n == 1).all() and not merged[inside].any():
        return float(-np.polyfit(x, y, 1)[0]), False  # the very points analyse fits
    total = n.sum()
    x_bar, y_bar = (n * x).sum() / total, (n * y).sum() / total
    sxx = (m2[inside] + n * (x - x_bar) ** 2).sum()
    slope = (n * (x - x_bar) * (y - y_bar)).sum() / sxx
    return float(-slope), True


class _Run:
    """One run's summaries: what ``analyse`` needs of it, in bounded memory."""

    def __init__(self, session: 'StreamingAnalysis', values: dict[str, Any], number: int,
                 epoch: int, stamp: int, log_ns: int) -> None:
        self.session = session
        self.values = dict(values)
        """In force at the start; a run after the first folds in changes from before it."""
        self.number, self.epoch = number, epoch
        self.t0, self.first_log = int(stamp), int(log_ns)
        self.began = self.t0
        """Stamp of the run's first message, where the run before it ends; t0 may be later."""
        self.n = 0
        self.last_stamp = self.last_log = None
        self.first_state: tuple[np.ndarray, np.ndarray] | None = None
        self.only_copies = True
        """Every state so far is a copy of the first: the simulator may still be waiting."""
        self.last_state: tuple[np.ndarray, np.ndarray] | None = None
        self.error: str | None = None
        self.rejected = 0
        self.sim_loop: dict[str, str] = {}
        # states waiting for their e, and the last one folded in
        self.tail_t = np.zeros(0)
        self.tail_log = np.zeros(0, dtype=np.int64)
        self.tail_y = np.zeros(0)
        self.committed = 0
        self.last_t = self.last_e = self.last_log_f = math.nan
        self.e_first = math.nan
        self.e_min, self.e_max = math.inf, -math.inf
        self.upper, self.lower = SuffixRecords(), SuffixRecords()
        """Records of e and of -e."""
        self.iae, self.ise = _Sum(), _Sum()
        # the law in force
        self.changes: list[tuple[int, str, str, Any, float]] = []
        self.pending: list[tuple[int, str, str, Any]] = []
        self.late_changes = 0
        self.segments: list[tuple[float, float]] = []
        # commands
        self.window_stamp = np.zeros(0, dtype=np.int64)
        self.window_sent = np.zeros(0, dtype=np.int64)
        self.window_answered = np.zeros(0, dtype=bool)
        self.window_first_row = 0
        self.commands_seen = False
        self.answered = 0
        self.first_answered = self.last_answered = -1
        self.latency = LatencyHistogram()
        # applied moments
        self.moments = 0
        self.at_limit = self.limit_switches = 0
        self.last_tau = math.nan
        self.max_abs_tau = 0.0
        self.effort = _Sum()
        self.last_tm = self.last_tau2 = math.nan
        self.ratios = RatioBlocks()
        self._build()

    def __deepcopy__(self, memo):
        """Copy the summaries; the session, presets and laws are shared (never changed)."""
        clone = copy.copy(self)
        memo[id(self)] = clone
        for name, value in self.__dict__.items():
            if name not in ('session', 'preset'):
                setattr(clone, name, copy.deepcopy(value, memo))
        return clone

    # --- the law -------------------------------------------------------------------------
    def _build(self) -> None:
        try:
            self.preset = Preset(self.values, 'run parameters')
            self._rebuild_segments()
        except ParameterError as err:
            self.preset = None
            self.error = f'the run parameters are not valid: {err}'

    def _rebuild_segments(self) -> None:
        changes = [ParameterChange(c[4], c[1], c[2], c[3]) for c in self.changes]
        self.segments = [(start, law.y_desired)
                         for start, law in law_segments(self.preset, changes)]

    def values_at_end(self) -> dict[str, Any]:
        """Return the values in force after every change seen in this run."""
        values = dict(self.values)
        for change in sorted([c[:4] for c in self.changes] + self.pending, key=_change_order):
            try:
                values[change[2]] = coerce(change[2], change[3])
            except ParameterError:
                pass
        return values

    def fold(self, change: tuple[int, str, str, Any]) -> None:
        """Take a change from before this run into its start values."""
        try:
            self.values[change[2]] = coerce(change[2], change[3])
        except ParameterError:
            return
        self._build()

    def add_change(self, change: tuple[int, str, str, Any]) -> None:
        self.pending.append(change)
        self.pending.sort(key=_change_order)
        if self.n:
            self._commit(final=False)

    def _resolve(self, xp: np.ndarray, fp: np.ndarray, final: bool) -> None:
        """Place the pending changes that the states ``xp`` (receive times), ``fp`` bracket."""
        resolved = False
        while self.pending:
            change = self.pending[0]
            if not final and not change[0] < xp[-1]:
                break
            if self.committed and change[0] < self.last_log_f:
                self.late_changes += 1  # its states are folded in already
            t = float(np.interp(change[0], xp, fp)) if self.n > 1 else 0.0
            self.changes.append((*change, t))
            self.pending.pop(0)
            resolved = resolved or change[2] in PDLaw.PARAMETERS
        if resolved:
            self._rebuild_segments()

    # --- states --------------------------------------------------------------------------
    def add_states(self, stamps: np.ndarray, logs: np.ndarray, sent: np.ndarray,
                   q: np.ndarray, v: np.ndarray) -> None:
        """Take states of this run, new stamps in increasing order."""
        m = stamps.size
        if not m:
            return
        if self.first_state is None:
            self.first_state = (q[0].copy(), v[0].copy())
        self.last_state = (q[-1].copy(), v[-1].copy())
        self.n += m
        self.last_stamp, self.last_log = int(stamps[-1]), int(logs[-1])
        if self.error is None and (q.ndim != 2 or q.shape[1] != self.preset.grid.nodes):
            self.error = (f'states have {q.shape[-1]} nodes but the run parameters say '
                          f'grid.nodes = {self.preset.grid.nodes}')
        if self.error is not None:
            return
        t = (stamps - self.t0) * 1e-9
        model = self.preset.model
        self.ratios.extend(np.array([gravity_ratio(model, row) for row in q]))
        self.window_stamp = np.concatenate((self.window_stamp, stamps))
        self.window_sent = np.concatenate((self.window_sent, sent))
        self.window_answered = np.concatenate((self.window_answered, np.zeros(m, dtype=bool)))
        if self.window_stamp.size > 2 * MATCH_WINDOW:
            drop = self.window_stamp.size - MATCH_WINDOW
            self.window_stamp = self.window_stamp[drop:]
            self.window_sent = self.window_sent[drop:]
            self.window_answered = self.window_answered[drop:]
            self.window_first_row += drop
        self.tail_t = np.concatenate((self.tail_t, t))
        self.tail_log = np.concatenate((self.tail_log, logs))
        self.tail_y = np.concatenate((self.tail_y, self.preset.output(q)))
        self._commit(final=False)

    def _commit(self, final: bool) -> None:
        """Fold in the e of the states old enough (all, if ``final``), never the newest."""
        if self.error is not None or not self.tail_t.size:
            return
        size = self.tail_t.size
        if final:
            upto = size
        else:
            young = np.flatnonzero(self.tail_log >= self.tail_log[-1] - HOLD_NS)
            upto = min(int(young[0]) if young.size else size, size - 1)
        before = ([self.last_log_f], [self.last_t]) if self.committed else ([], [])
        reach = min(upto + 1, size)
        xp = np.concatenate((before[0], self.tail_log[:reach].astype(np.float64)))
        fp = np.concatenate((before[1], self.tail_t[:reach]))
        self._resolve(xp, fp, final)
        if upto <= 0:
            return
        t, y = self.tail_t[:upto], self.tail_y[:upto]
        y_desired = np.empty_like(y)
        for start, value in self.segments:
            y_desired[t >= start] = value
        e = y - y_desired
        if self.committed:
            t_ext, e_ext = np.concatenate(([self.last_t], t)), np.concatenate(([self.last_e], e))
        else:
            self.e_first = float(e[0])
            t_ext, e_ext = t, e
        self.iae.add(float(np.trapezoid(np.abs(e_ext), t_ext)))
        self.ise.add(float(np.trapezoid(e_ext ** 2, t_ext)))
        self.e_min, self.e_max = min(self.e_min, float(e.min())), max(self.e_max, float(e.max()))
        self.upper.push(e, t, self.committed)
        self.lower.push(-e, t, self.committed)
        self.committed += upto
        self.last_t, self.last_e = float(t[-1]), float(e[-1])
        self.last_log_f = float(self.tail_log[upto - 1])
        self.tail_t, self.tail_log = self.tail_t[upto:], self.tail_log[upto:]
        self.tail_y = self.tail_y[upto:]

    # --- commands and moments ------------------------------------------------------------
    def add_commands(self, stamps: np.ndarray, sent: np.ndarray) -> None:
        """Take commands (in arrival order): the first that answers a state counts."""
        if not stamps.size:
            return
        self.commands_seen = True
        if self.error is not None or not self.window_stamp.size:
            return
        unique, first = np.unique(stamps, return_index=True)
        at = np.minimum(np.searchsorted(self.window_stamp, unique), self.window_stamp.size - 1)
        hit = (self.window_stamp[at] == unique) & ~self.window_answered[at]
        rows = at[hit]
        if not rows.size:
            return
        self.window_answered[rows] = True
        self.latency.add(sent[first[hit]] - self.window_sent[rows])
        rows = rows + self.window_first_row
        self.answered += int(rows.size)
        low, high = int(rows.min()), int(rows.max())
        self.first_answered = low if self.first_answered < 0 else min(self.first_answered, low)
        self.last_answered = max(self.last_answered, high)

    def add_moments(self, stamps: np.ndarray, tau: np.ndarray) -> None:
        """Take applied moments (in arrival order); those from before the run began go."""
        in_run = stamps >= self.t0
        stamps, tau = stamps[in_run], np.asarray(tau)[in_run]
        if not stamps.size:
            return
        tm = (stamps - self.t0) * 1e-9
        tau = np.asarray(tau, dtype=float)
        tau2 = tau ** 2
        self.max_abs_tau = max(self.max_abs_tau, float(np.abs(tau).max()))
        at_limit, switches, self.last_tau = limit_counts(tau, self.last_tau,
                                                         self.preset.gains.tau_limit)
        self.at_limit += at_limit
        self.limit_switches += switches
        if self.moments:
            tm = np.concatenate(([self.last_tm], tm))
            tau2 = np.concatenate(([self.last_tau2], tau2))
        self.effort.add(float(np.trapezoid(tau2, tm)))
        self.moments += stamps.size
        self.last_tm, self.last_tau2 = float(tm[-1]), float(tau2[-1])

    # --- the report ----------------------------------------------------------------------
    def metrics(self) -> dict[str, Any]:
        """Return analyse's metrics for this run (folds in every state: call it on a copy)."""
        if self.error is not None:
            raise AnalysisError(self.error)
        self._commit(final=True)
        preset, n = self.preset, self.n
        certificate = self.session.certificate(preset)
        ef = self.last_e
        deviation_max = float(np.abs(np.array([self.e_min, self.e_max]) - ef).max())
        settling, span = records_settling_time(self.upper, self.lower, n, self.last_t, ef,
                                               deviation_max)
        decay, grouped = records_decay_rate(self.upper, self.lower, ef, deviation_max)
        if not self.commands_seen:
            lost = 0
        elif not self.answered:
            lost = n  # as analyse: commands, but none answers a state
        else:
            lost = self.last_answered - self.first_answered + 1 - self.answered
        changes = [ParameterChange(c[4], c[1], c[2], c[3]) for c in self.changes]
        metrics = {
            'states': n,
            'duration_s': self.last_t if n else 0.0,
            'final_e': ef,
            'predicted_final_e': float(certificate.equilibrium.closed_loop_final_e),
            'settling_time_s': settling,
            'overshoot_percent': overshoot_percent(np.array([self.e_first, self.e_min,
                                                             self.e_max, ef])),
            'iae': self.iae.value,
            'ise': self.ise.value,
            'max_abs_tau': self.max_abs_tau if self.moments else math.nan,
            'control_effort': self.effort.value if self.moments > 1 else math.nan,
            'decay_rate': decay,
            'certified_error_decay_rate': float(certificate.error.rate),
            'certified_spectral_abscissa': float(certificate.spectrum.abscissa),
            'certified_stable': bool(certificate.stable),
            **latency_metrics(self.latency.percentile_ms),
            'lost_commands': lost,
            'answered_states': self.answered,
            'rejected_states': self.rejected,
            'watchdog_events': int(self.sim_loop['watchdog_events'])
            if 'watchdog_events' in self.sim_loop else None,
            'simulator_diverged': simulator_diverged(self.sim_loop),
            **limit_metrics(self.at_limit, self.limit_switches, self.moments),
            'gravity_ratio': self.ratios.largest(gravity_rows(n)),
            'eta': float(preset.model.gravity.eta),
            'parameter_changes': [c.__dict__ for c in changes],
            'k1': float(preset.law.gains.k1), 'k2': float(preset.law.gains.k2),
        }
        out = public(metrics)
        out['streaming'] = {
            'latency_bin_ns': self.latency.width,
            'settling_time_uncertainty_s': span,
            'decay_rate_from_groups': grouped,
            'gravity_ratio_block': self.ratios.width,
            'late_parameter_changes': self.late_changes,
        }
        return out


class _Follower:
    """A command or moment topic: its own resets (stamp going back), and what waits."""

    def __init__(self) -> None:
        self.epoch = 0
        self.last_stamp: int | None = None
        self.queue: list[dict[str, np.ndarray]] = []
        self.queued = 0
        self.dropped = 0

    def add(self, stamps: np.ndarray, values: np.ndarray) -> None:
        if not stamps.size:
            return
        epochs = np.empty(stamps.size, dtype=np.int64)
        i = 0
        while i < stamps.size:
            if self.last_stamp is None:
                self.last_stamp = int(stamps[i])
            before = np.maximum.accumulate(np.concatenate(([self.last_stamp], stamps[i:-1])))
            back = np.flatnonzero(went_back(stamps[i:], before))
            end = i + int(back[0]) if back.size else stamps.size
            epochs[i:end] = self.epoch
            self.last_stamp = max(self.last_stamp, int(stamps[i:end].max(initial=0)))
            if end < stamps.size:  # the run this topic follows was reset
                self.epoch += 1
                self.last_stamp = int(stamps[end])
            i = end
        self.queue.append({'epoch': epochs, 'stamp': stamps, 'value': values})
        self.queued += stamps.size
        while self.queued > QUEUE_LIMIT:
            oldest = self.queue.pop(0)
            self.queued -= oldest['stamp'].size
            self.dropped += oldest['stamp'].size

    def take(self, ready: Callable[[np.ndarray, np.ndarray], np.ndarray]
             ) -> dict[str, np.ndarray] | None:
        """Remove and return the leading messages for which ``ready(epoch, stamp)`` holds."""
        if not self.queue:
            return None
        joined = {k: np.concatenate([b[k] for b in self.queue]) for k in self.queue[0]}
        ok = ready(joined['epoch'], joined['stamp'])
        count = int(np.argmin(ok)) if not ok.all() else ok.size
        if not count:
            return None
        rest = {k: v[count:] for k, v in joined.items()}
        self.queue = [rest] if rest['stamp'].size else []
        self.queued = rest['stamp'].size
        return {k: v[:count] for k, v in joined.items()}


class StreamingAnalysis:
    """
    The metrics of the current run, from batches of a run's messages as they arrive.

    Feed it with :meth:`add_messages` (serialised stamped messages, as the analysis node
    receives them) or :meth:`add_series` (already decoded), and :meth:`add_event`
    (/diagnostics, /parameter_events); :meth:`report` returns what ``public(analyse(...))``
    returns for the current run's messages, plus ``runs``, ``previous_run`` and
    ``streaming`` (the resolution of the bounded summaries).
    """

    def __init__(self, values: dict[str, Any], namespace: str = '/') -> None:
        self.values = dict(values)
        self.namespace = namespace
        self.runs = 0
        self.current: _Run | None = None
        self.previous: _Run | None = None
        self.epoch = 0
        self.shapes: dict[str, dict[str, tuple]] = {}
        self.followers = {COMMAND_TOPIC: _Follower(), MOMENT_TOPIC: _Follower()}
        self.free_run: bool = not values.get('lockstep', False)
        self.reset_from_ns: int | None = None
        """A loop status showed a free-run reset: the next state stamped after this starts
        a run."""
        self._status: tuple[int, int] | None = None
        """Ticks and stamp of the last loop status."""
        self._early_status: dict[str, str] = {}
        self._early_rejected = 0
        self._early_changes: list[tuple[int, str, str, Any]] = []
        self._certificates: dict[str, Any] = {}
        try:
            initial = Preset(self.values, 'run parameters').initial_state()
            self.initial: tuple[np.ndarray, np.ndarray] | None = (initial.q, initial.v)
        except ParameterError:
            self.initial = None

    def certificate(self, preset: Preset):
        """Certify a run's preset once for its values (it takes a fraction of a second)."""
        key = repr(sorted(preset.values.items()))
        if key not in self._certificates:
            self._certificates[key] = certify(preset.model, preset.law)
        return self._certificates[key]

    # --- input ---------------------------------------------------------------------------
    def add_messages(self, topic: str, messages: list[tuple[int, int, bytes]],
                     decode: Callable[[bytes], Any]) -> None:
        """Take (receive time, source time, serialised message) of a stamped topic, in order."""
        if not messages:
            return
        series = decode_stamped(topic, messages, decode)
        shapes = _shapes(series)
        expected = self.shapes.setdefault(topic, shapes) if len(series) else None
        if expected is not None and shapes != expected:
            # This batch's first message has another layout than the topic's first one did:
            # decode one by one, and keep what has the topic's shape, as a bag's reader does.
            parts = [decode_stamped(topic, [m], decode) for m in messages]
            kept = [p for p in parts if len(p) and _shapes(p) == expected]
            series = _joined(kept, expected, len(messages) - len(kept))
        self.add_series(topic, series)

    def add_series(self, topic: str, series: StampedSeries) -> None:
        """Take a decoded batch of a stamped topic (messages in arrival order)."""
        if topic == STATE_TOPIC:
            self._add_states(series)
        elif topic in self.followers and len(series):
            self.followers[topic].add(series.stamp_ns, series.publish_ns if topic == COMMAND_TOPIC
                                      else series.fields['torque_z'])
        self._route(final=False)

    def add_event(self, topic: str, log_ns: int, msg) -> None:
        """Take a /diagnostics or /parameter_events message received at ``log_ns``."""
        if topic == DIAGNOSTICS_TOPIC:
            self._on_status(msg)
        elif topic == PARAMETER_EVENTS_TOPIC \
                and (msg.node.rpartition('/')[0] or '/') == self.namespace:
            for change in parameter_event_changes(log_ns, msg):
                self._on_change(change)

    # --- runs ----------------------------------------------------------------------------
    def _new_run(self, stamp: int, log_ns: int, stamp_went_back: bool) -> None:
        values = self.current.values_at_end() if self.current else self.values
        if stamp_went_back:
            self.epoch += 1
        self.runs += 1
        self.previous = self.current
        self.current = _Run(self, values, self.runs, self.epoch, stamp, log_ns)
        if self.runs == 1:
            self.current.sim_loop.update(self._early_status)
            self.current.rejected += self._early_rejected
            for change in self._early_changes:
                self.current.add_change(change)
        self.reset_from_ns = None

    def _add_states(self, series: StampedSeries) -> None:
        if self.current is None:
            self._early_rejected += series.rejected
        else:
            self.current.rejected += series.rejected
        if not len(series):
            return
        stamps, logs, sent = series.stamp_ns, series.log_ns, series.publish_ns
        q, v = series.fields['position'], series.fields['velocity']
        i = 0
        while i < stamps.size:
            run = self.current
            if run is None:
                self._new_run(int(stamps[i]), int(logs[i]), False)
                continue
            new, boundary, back = self._boundaries(run, stamps[i:], q[i:], v[i:])
            end = stamps.size if boundary is None else i + boundary
            keep = np.flatnonzero(new[:end - i]) + i
            if self.free_run and run.only_copies and keep.size:
                keep = self._after_the_wait(run, keep, stamps, logs, q, v)
                run = self.current
            run.add_states(stamps[keep], logs[keep], sent[keep], q[keep], v[keep])
            if boundary is None:
                return
            self._new_run(int(stamps[end]), int(logs[end]), back)
            self.current.add_states(stamps[end:end + 1], logs[end:end + 1],
                                    sent[end:end + 1], q[end:end + 1], v[end:end + 1])
            i = end + 1

    def _after_the_wait(self, run: _Run, keep: np.ndarray, stamps: np.ndarray,
                        logs: np.ndarray, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """
        Start the run again at the last copy of its first state offered so far.

        As in ``analyse`` (:func:`~hyperarm_control.records.run_analysis.last_offered_copy`):
        a simulator waiting for a controller offers its first state every period, and the
        run's time starts at the last copy. Return the rows of ``keep`` the run takes.
        """
        first = run.first_state or (q[keep[0]], v[keep[0]])
        if q.ndim != 2 or v.shape != q.shape or first[0].shape != q.shape[1:]:
            run.only_copies = False
            return keep
        same = np.all(q[keep] == first[0], axis=1) & np.all(v[keep] == first[1], axis=1)
        lead = keep.size if same.all() else int(np.argmin(same))
        all_copies = lead == keep.size
        if lead and (run.n or lead > 1):
            last = keep[lead - 1]
            restarted = _Run(self, run.values, run.number, run.epoch, int(stamps[last]),
                             int(logs[last]))
            restarted.sim_loop, restarted.rejected = run.sim_loop, run.rejected
            restarted.began = run.began
            for change in sorted([c[:4] for c in run.changes] + run.pending, key=_change_order):
                restarted.add_change(change)
            self.current, keep = restarted, keep[lead - 1:]
        self.current.only_copies = all_copies
        return keep

    def _boundaries(self, run: _Run, stamps: np.ndarray, q: np.ndarray, v: np.ndarray
                    ) -> tuple[np.ndarray, int | None, bool]:
        """
        Say which states are new, where the next run starts, and whether its stamp went back.

        A state is not new when it is a copy sent again or comes out of stamp order.
        """
        fresh = run.last_stamp is None  # the first of these is the run's first state
        before = np.maximum.accumulate(np.concatenate((
            [stamps[0] - 1 if fresh else run.last_stamp], stamps[:-1])))
        back = went_back(stamps, before)
        new = (stamps > before) | back  # a copy sent again, or out of order: not new
        start = back.copy()
        if self.reset_from_ns is not None:
            start |= stamps >= self.reset_from_ns
        if self.free_run and q.ndim == 2 and v.shape == q.shape:
            last = (q[0], v[0]) if fresh else run.last_state
            prev_q, prev_v = np.concatenate((last[0][None], q[:-1])), \
                np.concatenate((last[1][None], v[:-1]))
            for reference in (self.initial, run.first_state or (q[0], v[0])):
                if reference is None or reference[0].shape != q.shape[1:] \
                        or reference[1].shape != v.shape[1:]:
                    continue
                at = np.all(q == reference[0], axis=1) & np.all(v == reference[1], axis=1)
                if at.any():
                    away = (np.abs(prev_q - reference[0]).max(axis=1, initial=0.0) > FAR) | \
                        (np.abs(prev_v - reference[1]).max(axis=1, initial=0.0) > FAR)
                    start |= at & away
        start &= new
        if fresh:
            start[0] = False
        where = np.flatnonzero(start)
        if not where.size:
            return new, None, False
        return new, int(where[0]), bool(back[where[0]])

    def _owners(self, epoch: np.ndarray, stamp: np.ndarray) -> list[tuple[_Run, np.ndarray]]:
        """Split messages by the run they belong to (those of older runs belong to none)."""
        current, previous = self.current, self.previous
        mine = epoch == current.epoch
        if previous is None:
            return [(current, mine)]
        if previous.epoch == current.epoch:  # a free-run reset: the stamps tell them apart
            before = mine & (stamp < current.began)
            return [(previous, before), (current, mine & ~before)]
        return [(previous, epoch == previous.epoch), (current, mine)]

    def _route(self, final: bool, into: dict | None = None,
               followers: dict[str, '_Follower'] | None = None) -> None:
        """Hand command and moment messages to their run once the states are past them."""
        current = self.current
        if current is None:
            return

        def ready(epoch: np.ndarray, stamp: np.ndarray) -> np.ndarray:
            if final:
                return epoch <= current.epoch
            covered = current.last_stamp if current.last_stamp is not None else -1
            return (epoch < current.epoch) | ((epoch == current.epoch) & (stamp <= covered))

        for topic, follower in (followers or self.followers).items():
            batch = follower.take(ready)
            if batch is None:
                continue
            for run, mine in self._owners(batch['epoch'], batch['stamp']):
                if not mine.any():
                    continue
                target = into.get(id(run), run) if into is not None else run
                if topic == COMMAND_TOPIC:
                    target.add_commands(batch['stamp'][mine], batch['value'][mine])
                else:
                    target.add_moments(batch['stamp'][mine], batch['value'][mine])

    def _on_change(self, change: tuple[int, str, str, Any]) -> None:
        current, previous = self.current, self.previous
        if current is None:
            self._early_changes.append(change)
            return
        if previous is not None and previous.last_log is not None \
                and change[0] <= previous.last_log:
            previous.add_change(change)
            current.fold(change)  # it was in force when the current run began
        elif current.number > 1 and change[0] < current.first_log:
            current.fold(change)
        else:
            current.add_change(change)

    def _on_status(self, msg) -> None:
        values = sim_loop_values(msg)
        if not values:
            return
        mode = values.get('mode')
        if mode in ('free_run', 'lockstep'):
            self.free_run = mode == 'free_run'
        try:
            ticks = int(values.get('ticks', ''))
        except ValueError:
            ticks = None
        stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        # The ticks went back: a reset since the last status. Unless a run began after that
        # status (free run: state stamps and status stamps are the same clock), the states
        # did not show it: the run starts at the next state stamped after this status.
        if self.free_run and ticks is not None and self._status is not None \
                and ticks < self._status[0] and self.current is not None \
                and self.current.began < self._status[1]:
            self.reset_from_ns = stamp_ns
        if ticks is not None:
            self._status = (ticks, stamp_ns)
        if self.current is None:
            self._early_status.update(values)
        else:
            self.current.sim_loop.update(values)

    # --- output --------------------------------------------------------------------------
    def report(self) -> dict[str, Any]:
        """Return the current run's metrics; AnalysisError if there is no run to report."""
        if self.current is None:
            raise AnalysisError(f'no {STATE_TOPIC} messages yet')
        current = copy.deepcopy(self.current)
        previous = copy.deepcopy(self.previous) if self.previous is not None else None
        into = {id(self.current): current}
        if previous is not None:
            into[id(self.previous)] = previous
        # What still waits (moments and commands past the last state) counts, as in analyse.
        self._route(final=True, into=into, followers=copy.deepcopy(self.followers))
        out = current.metrics()
        out['runs'] = self.runs
        try:
            out['previous_run'] = previous.metrics() if previous is not None else None
        except AnalysisError as err:
            out['previous_run'] = {'error': str(err)}
        return out


def went_back(stamps: np.ndarray, before: np.ndarray) -> np.ndarray:
    """
    Say where a stamp goes back far enough to be a reset: below half the stamp before it.

    A lockstep reset takes the stamp (simulated time) back to 0. A stamp a little below the
    one before is a message out of order (two writers, say), not a reset.
    """
    return stamps < before // 2


def _change_order(change: tuple) -> tuple:
    """Return the key of analyse's order of changes: receive time, node, name."""
    return change[:3]


def _shapes(series: StampedSeries) -> dict[str, tuple]:
    return {name: column.shape[1:] for name, column in series.fields.items()}


def _joined(parts: list[StampedSeries], shapes: dict[str, tuple], rejected: int
            ) -> StampedSeries:
    """Concatenate one-message series of one shape into a series."""
    if not parts:
        empty = np.zeros(0, dtype=np.int64)
        return StampedSeries(empty, empty, empty, {}, rejected)
    return StampedSeries(np.concatenate([p.stamp_ns for p in parts]),
                         np.concatenate([p.log_ns for p in parts]),
                         np.concatenate([p.publish_ns for p in parts]),
                         {name: np.concatenate([p.fields[name] for p in parts])
                          for name in shapes}, rejected)
