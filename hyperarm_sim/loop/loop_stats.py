# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Loop timing bookkeeping: which published states were answered, how fast, how many not.

The one definition of a lost command, used live (:class:`LoopStats`) and on a recorded run
(:func:`lost_between_answers`): a state is lost when no command answers it although a state
published before it and one published after it are answered. Before the first answer the
loop is not yet closed (discovery), and after the last one it has been stopped: neither
counts.
"""

from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np

ANSWER_WINDOW = 50
"""Unanswered states kept pending at most; older ones wait for a later answer in a count."""

BIN_NS = 1_000
"""Latency histogram resolution: percentiles are exact to half of this [ns]."""
BINS = 100_000
"""Bins of the histogram: latencies up to BINS * BIN_NS = 100 ms; longer ones share the last."""


@dataclass
class LoopStats:
    """
    Latency from state publish to command receipt, keyed by the state's stamp.

    Latencies go into a fixed histogram, not a list: the diagnostics ask for percentiles
    every second, and sorting a list that grows by a thousand samples a second would hold
    the interpreter lock against the control loop longer the longer the run.
    """

    lost: int = 0
    late: int = 0
    """Commands that match no pending state: after a later state's answer, a second answer
    to a state sent again, or a stamp no state had."""
    answered_count: int = 0
    """How many states got their command."""
    _histogram: np.ndarray = field(default_factory=lambda: np.zeros(BINS, dtype=np.int64))
    _max_ns: int = 0
    _published: int = 0
    _first_answered: int | None = None
    """Publication index of the first answered state: the loop closed there."""
    _unresolved: int = 0
    """Unanswered states pushed out of the window since the last answer: lost at the next."""
    _offers_closed: bool = False
    """Whether :meth:`loop_closed` marked the states up to ``_first_answered`` as offers."""
    _pending: OrderedDict = field(default_factory=OrderedDict)
    """Stamp -> (monotonic send time, publication index) of the unanswered states, oldest first."""

    def published(self, stamp_ns: int, when_ns: int) -> None:
        """Note that the state stamped ``stamp_ns`` went out at monotonic time ``when_ns``."""
        self._published += 1
        self._pending[stamp_ns] = (when_ns, self._published)
        self._pending.move_to_end(stamp_ns)  # a state sent again is as young as its last send
        if len(self._pending) > ANSWER_WINDOW:
            _, (_, index) = self._pending.popitem(last=False)
            if self._first_answered is not None and index > self._first_answered:
                self._unresolved += 1

    def loop_closed(self) -> None:
        """
        Note that the run starts now: the states published so far were offers, not its states.

        A simulator that waits for a first answer offers its initial state every period. The
        controller's first answers are slow, and it skips copies that its queue overwrites;
        answers to offers still in flight arrive after the start. As in ``analyse``, which
        starts at the last offered copy, an offer skipped is no lost state, and an offer
        answered is no answered state of the run: the counts and latencies start again here.
        """
        self._first_answered = self._published
        self._offers_closed = True
        self._unresolved = 0
        self.answered_count = 0
        self._histogram[:] = 0
        self._max_ns = 0

    def answered(self, stamp_ns: int, when_ns: int) -> bool:
        """Note a command answering ``stamp_ns``; False if no such state is pending."""
        pending = self._pending.pop(stamp_ns, None)
        if pending is None:
            self.late += 1
            return False
        sent_ns, index = pending
        skipped = 0
        while self._pending:  # the states sent before this one get no answer any more
            _, (_, earlier) = next(iter(self._pending.items()))
            if earlier > index:
                break
            self._pending.popitem(last=False)
            skipped += self._first_answered is not None and earlier > self._first_answered
        if self._first_answered is None:
            self._first_answered = index  # what went before was sent before the loop closed
        else:
            self.lost += skipped + self._unresolved
        self._unresolved = 0
        if self._offers_closed and index <= self._first_answered:
            return True  # an offer's answer, late: no state of the run
        latency = max(0, when_ns - sent_ns)
        self._histogram[min(latency // BIN_NS, BINS - 1)] += 1
        self._max_ns = max(self._max_ns, latency)
        self.answered_count += 1
        return True

    def latencies(self) -> 'LatencySnapshot':
        """
        Copy the latency histogram, up to its largest latency, for percentiles elsewhere.

        The copy is cheap; the percentiles are not, so the node takes this under its loop
        lock and computes them outside it.
        """
        used = min(self._max_ns // BIN_NS, BINS - 1) + 1
        return LatencySnapshot(self._histogram[:used].copy(), self.answered_count,
                               self._max_ns)

    def percentiles_ms(self, *quantiles: float) -> list[float]:
        """Latency percentiles [ms]: see :meth:`LatencySnapshot.percentiles_ms`."""
        return self.latencies().percentiles_ms(*quantiles)

    def max_ms(self) -> float:
        """Largest latency [ms]."""
        return self._max_ns * 1e-6 if self.answered_count else float('nan')


@dataclass(frozen=True)
class LatencySnapshot:
    """The latency histogram of :class:`LoopStats` at one moment, up to its largest bin."""

    histogram: np.ndarray
    count: int
    max_ns: int

    def percentiles_ms(self, *quantiles: float) -> list[float]:
        """
        Latency percentiles [ms] (nan before the first answer), to within BIN_NS / 2.

        Each is the centre of the bin holding the order statistic that numpy's default
        (linear) percentile would start from; one beyond the histogram is the maximum.
        """
        if not self.count:
            return [float('nan')] * len(quantiles)
        cumulative = np.cumsum(self.histogram)
        out = []
        for q in quantiles:
            rank = round(q / 100.0 * (self.count - 1))
            index = int(np.searchsorted(cumulative, rank + 1))
            out.append(self.max_ns * 1e-6 if index >= BINS - 1
                       else (index + 0.5) * BIN_NS * 1e-6)
        return out


def lost_between_answers(answered: np.ndarray) -> int:
    """Count the states of a run, in publication order, lost by :class:`LoopStats`'s rule."""
    rows = np.flatnonzero(np.asarray(answered, dtype=bool))
    return int(rows[-1] - rows[0] + 1 - rows.size) if rows.size else 0
