# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Messages lost before the recorder, counted from the publishers' sequence numbers.

rmw gives every message its writer's publication sequence number. On a topic with one
writer a gap in those numbers is a message the recorder never got; on a topic with more
writers the numbers interleave and say nothing, so such a topic is no longer counted.
"""

from dataclasses import dataclass, field


@dataclass
class SequenceGaps:
    """Per topic: the last sequence number seen, and the numbers skipped since the first."""

    gaps: dict[str, int] = field(default_factory=dict)
    _last: dict[str, int] = field(default_factory=dict)
    _shared: set[str] = field(default_factory=set)

    @property
    def total(self) -> int:
        """Messages lost over every single-writer topic."""
        return sum(self.gaps.values())

    def writers(self, topic: str, count: int) -> None:
        """Note how many writers ``topic`` has: from two on, its gaps are not counted."""
        if count > 1:
            self._shared.add(topic)
            self.gaps.pop(topic, None)

    def received(self, topic: str, sequence: int) -> None:
        """Note a message of ``topic`` with publication sequence number ``sequence``."""
        if topic in self._shared or not sequence:
            return
        last = self._last.get(topic)
        if last is not None and sequence > last + 1:
            self.gaps[topic] = self.gaps.get(topic, 0) + sequence - last - 1
        self._last[topic] = sequence
