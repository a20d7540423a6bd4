# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""Loop timing bookkeeping: which published states were answered, how fast, how many not."""

from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np

ANSWER_WINDOW = 50
"""A state still unanswered this many states later counts as a lost command."""


@dataclass
class LoopStats:
    """Latency from state publish to command receipt, keyed by the state's stamp."""

    latencies_ns: list[int] = field(default_factory=list)
    lost: int = 0
    late: int = 0
    """Answers that arrived after their state was already counted lost."""
    _pending: OrderedDict = field(default_factory=OrderedDict)

    def published(self, stamp_ns: int, when_ns: int) -> None:
        """Note that the state stamped ``stamp_ns`` went out at monotonic time ``when_ns``."""
        self._pending[stamp_ns] = when_ns
        while len(self._pending) > ANSWER_WINDOW:
            self._pending.popitem(last=False)
            if self.latencies_ns:  # before the first answer nobody is listening yet
                self.lost += 1

    def answered(self, stamp_ns: int, when_ns: int) -> bool:
        """Note a command answering ``stamp_ns``; False if no such state is pending."""
        sent = self._pending.pop(stamp_ns, None)
        if sent is None:
            self.late += 1
            return False
        self.latencies_ns.append(when_ns - sent)
        return True

    @property
    def answered_count(self) -> int:
        """How many states got their command."""
        return len(self.latencies_ns)

    def percentiles_ms(self, *quantiles: float) -> list[float]:
        """Latency percentiles [ms] (nan before the first answer)."""
        if not self.latencies_ns:
            return [float('nan')] * len(quantiles)
        values = np.percentile(np.asarray(self.latencies_ns) * 1e-6, quantiles)
        return [float(v) for v in np.atleast_1d(values)]

    def max_ms(self) -> float:
        """Largest latency [ms]."""
        return max(self.latencies_ns) * 1e-6 if self.latencies_ns else float('nan')
