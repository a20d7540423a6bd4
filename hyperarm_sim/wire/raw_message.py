# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
One serialised message read or written in place, at the offsets of its CDR layout.

The control loop sends and receives the same layout a thousand times a second: a JointState
whose 101 joint names never change, a WrenchStamped. Converting such a message between
Python objects and CDR costs rclpy more than the physics step and the PD law together, so
the loop keeps one serialised message and rewrites only its stamp and numbers
(:class:`RawMessage`), and reads a received one through numpy views at the offsets its
layout gives (:class:`RawReader`). Both work on layouts from :mod:`hyperarm_sim.wire.cdr_columns`
and import no ROS.
"""

from typing import Callable

from hyperarm_sim.wire.cdr_columns import StampedLayout
import numpy as np

STAMP = slice(4, 12)
"""Bytes of header.stamp (sec int32, nanosec uint32) in every stamped message here."""

LayoutOf = Callable[[bytes], StampedLayout]


def stamp_bytes(ns: int) -> bytes:
    """Encode integer nanoseconds as a CDR builtin_interfaces/Time."""
    sec, nanosec = divmod(ns, 1_000_000_000)
    return sec.to_bytes(4, 'little', signed=True) + nanosec.to_bytes(4, 'little')


def read_stamp_ns(data: bytes) -> int:
    """Read header.stamp of a serialised stamped message as integer nanoseconds."""
    return (int.from_bytes(data[4:8], 'little', signed=True) * 1_000_000_000
            + int.from_bytes(data[8:12], 'little'))


class RawMessage:
    """A serialised message whose stamp and float64 fields are overwritten for each send."""

    def __init__(self, template: bytes, layout_of: LayoutOf) -> None:
        self.layout = layout_of(template)
        self._buffer = bytearray(template)
        self.fields = {name: np.frombuffer(self._buffer, dtype='<f8', count=count,
                                           offset=offset)
                       for name, (offset, count) in self.layout.doubles.items()}
        """Writable views: ``message.fields['position'][:] = q`` changes the message."""

    def set_stamp_ns(self, ns: int) -> None:
        """Set header.stamp from integer nanoseconds."""
        self._buffer[STAMP] = stamp_bytes(ns)

    def copy_stamp(self, data: bytes) -> None:
        """Give this message the header.stamp of another serialised stamped message."""
        self._buffer[STAMP] = data[STAMP]

    def serialized(self) -> bytes:
        """Return the message as it stands, ready for ``publisher.publish``."""
        return bytes(self._buffer)


class RawReader:
    """
    Reads float64 fields of received messages through the layout of the last one seen.

    The layout is learnt from the first message and again whenever a message's length or
    length prefixes differ, so a publisher with another frame_id or joint names is read
    correctly, and only a change of layout costs more than a few microseconds.
    """

    def __init__(self, layout_of: LayoutOf) -> None:
        self._layout_of = layout_of
        self.layout: StampedLayout | None = None

    def fields(self, data: bytes) -> dict[str, np.ndarray]:
        """
        Return read-only views of every float64 field of ``data``.

        Raises LayoutError if the bytes are not this message type's CDR.
        """
        if self.layout is None or not self.layout.fits(data):
            self.layout = self._layout_of(data)
        return {name: np.frombuffer(data, dtype='<f8', count=count, offset=offset)
                for name, (offset, count) in self.layout.doubles.items()}
