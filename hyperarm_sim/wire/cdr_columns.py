# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Column-wise decoding of many CDR messages that share one byte layout.

A run's state messages differ only in their numbers: the joint names, and so every offset,
are the same in each. The layout is worked out once from the first message; then a block of
messages becomes one 2-D byte array and each field one strided view of it, which numpy turns
into columns at memory speed. A message whose length or name bytes differ from the layout
is left to the caller to decode one by one, so the fast path never guesses.
"""

from dataclasses import dataclass
from functools import cached_property

import numba
import numpy as np

ENCAPSULATION = b'\x00\x01\x00\x00'
"""CDR little-endian encapsulation header, which every message here starts with."""
_HEADER = len(ENCAPSULATION)
_FIRST = np.zeros(1, dtype=np.int64)


class LayoutError(ValueError):
    """The bytes do not hold the message this layout expects."""


class _Cursor:
    """Reads CDR primitives, aligned relative to the end of the encapsulation header."""

    def __init__(self, data: bytes) -> None:
        if data[:_HEADER] != ENCAPSULATION:
            raise LayoutError('not little-endian CDR')
        self.data = data
        self.pos = _HEADER
        self.prefixes: list[tuple[int, int]] = []

    def align(self, size: int) -> None:
        self.pos += (-(self.pos - _HEADER)) % size

    def uint32(self) -> int:
        self.align(4)
        if self.pos + 4 > len(self.data):
            raise LayoutError('message ends early')
        value = int.from_bytes(self.data[self.pos:self.pos + 4], 'little')
        self.prefixes.append((self.pos, value))
        self.pos += 4
        return value

    def skip(self, size: int, count: int = 1) -> None:
        """Step over ``count`` primitives of ``size`` bytes."""
        self.align(size)
        self.pos += size * count

    def string(self) -> None:
        length = self.uint32()  # moves pos past the prefix first
        self.pos += length

    def doubles(self) -> tuple[int, int]:
        count = self.uint32()
        if count:
            self.align(8)
        start = self.pos
        self.pos += 8 * count
        if self.pos > len(self.data):
            raise LayoutError('message ends early')
        return start, count


@dataclass(frozen=True)
class StampedLayout:
    """Byte offsets of one message layout: its length, the prefixes that fix it, and fields."""

    length: int
    prefixes: tuple[tuple[int, int], ...]
    """(byte offset, value) of every uint32 length prefix; equal prefixes, equal offsets."""
    doubles: dict[str, tuple[int, int]]
    """Field name -> (byte offset, count) of float64 runs."""
    scalars: frozenset = frozenset()
    """Fields that are one double, not a sequence."""

    @cached_property
    def _prefix_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        return (np.array([o for o, _ in self.prefixes], dtype=np.int64),
                np.array([v for _, v in self.prefixes], dtype=np.int64))

    def matches(self, buf: np.ndarray, starts: np.ndarray) -> np.ndarray:
        """Return which messages buf[starts[i]:] carry this layout's length prefixes."""
        return prefixes_match(buf, starts, *self._prefix_arrays)

    def fits(self, data: bytes) -> bool:
        """Whether one serialised message has this layout's length, header and prefixes."""
        if len(data) != self.length or data[:_HEADER] != ENCAPSULATION:
            return False  # a header that is not little-endian CDR fails as it would first
        return bool(prefixes_match(np.frombuffer(data, dtype=np.uint8), _FIRST,
                                   *self._prefix_arrays)[0])

    def shapes(self) -> dict[str, tuple]:
        """Shape of one message's value of 'stamp_ns' and of every double field."""
        out: dict[str, tuple] = {'stamp_ns': ()}
        out.update({k: () if k in self.scalars else (n,) for k, (_, n) in self.doubles.items()})
        return out

    def columns_into(self, buf: np.ndarray, starts: np.ndarray,
                     out: dict[str, np.ndarray]) -> None:
        """
        Decode messages buf[starts[i]:] into row i of ``out``'s arrays, in place.

        ``out`` maps 'stamp_ns' (int64) and every double field (float64, of
        :meth:`shapes`) to C-contiguous arrays of ``starts.size`` rows: each field is
        copied once, straight from the chunk into its column.
        """
        stamp = gather_rows(buf, starts + _HEADER, 8)
        sec = stamp[:, :4].copy().view('<i4')[:, 0].astype(np.int64)
        nanosec = stamp[:, 4:].copy().view('<u4')[:, 0].astype(np.int64)
        out['stamp_ns'][...] = sec * 1_000_000_000 + nanosec
        for name, (offset, count) in self.doubles.items():
            gather_into(buf, starts + offset, 8 * count, out[name].reshape(-1).view(np.uint8))


@numba.njit(cache=True)
def gather_into(buf: np.ndarray, starts: np.ndarray, length: int, out: np.ndarray) -> None:
    """Copy buf[starts[i]:starts[i] + length] to out[i * length:(i + 1) * length]."""
    at = 0
    for i in range(starts.size):
        out[at:at + length] = buf[starts[i]:starts[i] + length]
        at += length


def gather_rows(buf: np.ndarray, starts: np.ndarray, length: int) -> np.ndarray:
    """Return buf[starts[i]:starts[i] + length] for every i, as the rows of one array."""
    rows = np.empty((starts.size, length), dtype=np.uint8)
    gather_into(buf, starts, length, rows.reshape(-1))
    return rows


@numba.njit(cache=True)
def prefixes_match(buf: np.ndarray, starts: np.ndarray, offsets: np.ndarray,
                   expected: np.ndarray) -> np.ndarray:
    """Return, per message, whether the uint32 at each offset equals its expected value."""
    ok = np.ones(starts.size, dtype=np.bool_)
    for i in range(starts.size):
        for j in range(offsets.size):
            at = starts[i] + offsets[j]
            word = (np.int64(buf[at]) | (np.int64(buf[at + 1]) << 8)
                    | (np.int64(buf[at + 2]) << 16) | (np.int64(buf[at + 3]) << 24))
            if word != expected[j]:
                ok[i] = False
                break
    return ok


def _after_header(data: bytes) -> _Cursor:
    cursor = _Cursor(data)
    cursor.pos += 8  # builtin_interfaces/Time
    cursor.string()  # frame_id
    return cursor


def joint_state_layout(data: bytes) -> StampedLayout:
    """Work out the layout of a sensor_msgs/JointState from one serialised message."""
    cursor = _after_header(data)
    for _ in range(cursor.uint32()):
        cursor.string()
    fields = {name: cursor.doubles() for name in ('position', 'velocity', 'effort')}
    return StampedLayout(len(data), tuple(cursor.prefixes), fields)


def wrench_stamped_layout(data: bytes) -> StampedLayout:
    """Work out the layout of a geometry_msgs/WrenchStamped; 'torque_z' is the field kept."""
    cursor = _after_header(data)
    cursor.align(8)
    torque_z = cursor.pos + 5 * 8  # force x, y, z, torque x, y, then z
    if torque_z + 8 > len(data):
        raise LayoutError('message ends early')
    return StampedLayout(len(data), tuple(cursor.prefixes), {'torque_z': (torque_z, 1)},
                         frozenset({'torque_z'}))


def marker_points_layout(data: bytes) -> StampedLayout:
    """
    Work out the layout of a visualization_msgs/Marker; 'points' is its x, y, z run.

    Only the fields before the points are walked: ns, id, type, action, pose, scale, color,
    lifetime and frame_locked, in the order of Marker.msg.
    """
    cursor = _after_header(data)
    cursor.string()  # ns
    cursor.skip(4, 3)  # id, type, action
    cursor.skip(8, 7 + 3)  # pose (position, orientation), scale
    cursor.skip(4, 4 + 2)  # color (r, g, b, a), lifetime (sec, nanosec)
    cursor.skip(1)  # frame_locked
    count = cursor.uint32()
    if count:
        cursor.align(8)
    start = cursor.pos
    if start + 24 * count > len(data):
        raise LayoutError('message ends early')
    return StampedLayout(len(data), tuple(cursor.prefixes), {'points': (start, 3 * count)})
