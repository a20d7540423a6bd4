# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""Loop timing bookkeeping: which published states were answered, how fast, how many not."""

from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np

ANSWER_WINDOW = 50
"""A state still unanswered this many states later counts as a lost command."""

BIN_NS = 1_000
"""Latency histogram resolution: percentiles are exact to half of this [ns]."""
BINS = 100_000
"""Bins of the histogram: latencies up to BINS * BIN_NS = 100 ms; longer ones share the last."""


@dataclass
class LoopStats:
    """
    Latency from state publish to command receipt, keyed by the state's stamp.

    Latencies go into a fixed histogram, not a list: the diagnostics ask for percentiles
    every second, and sorting a list that grows by a thousand samples a second held the
    interpreter lock against the control loop for 10 ms after one minute.
    """

    lost: int = 0
    late: int = 0
    """Answers that arrived after their state was already counted lost."""
    answered_count: int = 0
    """How many states got their command."""
    _histogram: np.ndarray = field(default_factory=lambda: np.zeros(BINS, dtype=np.int64))
    _max_ns: int = 0
    _published: int = 0
    _pending: OrderedDict = field(default_factory=OrderedDict)
    """Stamp -> (monotonic send time, publication index) of the unanswered states, oldest first."""

    def published(self, stamp_ns: int, when_ns: int) -> None:
        """Note that the state stamped ``stamp_ns`` went out at monotonic time ``when_ns``."""
        self._published += 1
        self._pending[stamp_ns] = (when_ns, self._published)
        self._pending.move_to_end(stamp_ns)  # a state sent again is as young as its last send
        while True:
            _, (_, index) = next(iter(self._pending.items()))
            if index > self._published - ANSWER_WINDOW:
                return
            self._pending.popitem(last=False)
            if self.answered_count:  # before the first answer nobody is listening yet
                self.lost += 1

    def answered(self, stamp_ns: int, when_ns: int) -> bool:
        """Note a command answering ``stamp_ns``; False if no such state is pending."""
        pending = self._pending.pop(stamp_ns, None)
        if pending is None:
            self.late += 1
            return False
        latency = max(0, when_ns - pending[0])
        self._histogram[min(latency // BIN_NS, BINS - 1)] += 1
        self._max_ns = max(self._max_ns, latency)
        self.answered_count += 1
        return True

    def percentiles_ms(self, *quantiles: float) -> list[float]:
        """
        Latency percentiles [ms] (nan before the first answer), to within BIN_NS / 2.

        Each is the centre of the bin holding the order statistic that numpy's default
        (linear) percentile would start from; one beyond the histogram is the maximum.
        """
        count = self.answered_count
        if not count:
            return [float('nan')] * len(quantiles)
        cumulative = np.cumsum(self._histogram)
        out = []
        for q in quantiles:
            rank = round(q / 100.0 * (count - 1))
            index = int(np.searchsorted(cumulative, rank + 1))
            out.append(self._max_ns * 1e-6 if index >= BINS - 1
                       else (index + 0.5) * BIN_NS * 1e-6)
        return out

    def max_ms(self) -> float:
        """Largest latency [ms]."""
        return self._max_ns * 1e-6 if self.answered_count else float('nan')
