# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Replay a bag without rosbag2: which messages go out, in what order and when (ROS-free).

:func:`open_bag` checks a bag before anything is published: a ros2 MCAP profile, cdr
messages, ros2msg schemas named ``pkg/msg/Type``, a summary (a bag cut short by ``kill -9``
needs ``hyperarm recover`` first), rosbag2 QoS YAML. :func:`check_types` then checks each
topic against the message classes of this install, and :func:`check_hashes` against its
type hashes, which the caller looks up. Every refusal is one line (:class:`PlayError`) and
refuses the whole bag: a replay with a topic left out would feed the nodes downstream
another run than the bag holds (an analysis without the commands counts every state as
lost); ``topics`` leaves topics out on purpose, and only those it names are checked.

:class:`Schedule` maps the bag's log time onto the player's clock, which the caller reads
and passes in (nanoseconds, any origin): messages in log-time order, ``rate`` times as fast,
paused and resumed, looped. A bag that records its own clock (``rosgraph_msgs/msg/Clock``,
the lockstep simulator's sim time) has it replayed as recorded, since it is the time the
state stamps count in; otherwise ticks of a clock taken from log time are scheduled on
``/clock``, as ``ros2 bag play --clock`` publishes.
"""

from dataclasses import dataclass
import heapq
import itertools
import math
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator

from hyperarm_control.records.bag_reader import bag_files, BagReadError
from hyperarm_control.records.bag_writer import (MESSAGE_ENCODING, PROFILE, READ_ERRORS,
                                                 SCHEMA_ENCODING)
from hyperarm_sim.interface import QosSpec
from mcap.exceptions import InvalidMagic
from mcap.reader import make_reader
import yaml

CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'
CLOCK_TOPIC = '/clock'
"""Where the clock taken from log time goes, for a bag without a clock of its own."""
CLOCK_HZ = 40.0
"""Ticks per second of player time of that clock: ``ros2 bag play --clock``'s default."""
MIN_PASS_NS = 1_000_000
"""A looped pass takes the bag's span, and at least this: a one-instant bag is not a spin."""
UNKNOWN_DEPTH = 1000
"""Depth of a best-effort writer whose recorded history is unknown: a second at 1 kHz."""
_SCHEMA_ENCODINGS = (SCHEMA_ENCODING, 'ros2idl')


class PlayError(BagReadError):
    """A bag this player cannot replay; the message says why, in one line."""


@dataclass(frozen=True)
class Topic:
    """One topic of a bag as it is replayed."""

    name: str
    msg_type: str
    qos: QosSpec
    type_hash: str | None
    count: int


@dataclass(frozen=True)
class PlayBag:
    """A checked bag: its topics, its time span, and where its messages are."""

    path: Path
    files: tuple[Path, ...]
    topics: dict[str, Topic]
    start_ns: int
    end_ns: int
    own_clock: bool
    """Whether the bag records a clock of its own (then none is taken from log time)."""

    def messages(self) -> Iterator[tuple[int, str, bytes]]:
        """Yield (log time, topic, data) of the selected topics, in log-time order."""
        yield from heapq.merge(*(_file_messages(f, self.topics) for f in self.files),
                               key=lambda m: m[0])


def _file_messages(file: Path, topics: dict[str, Topic]) -> Iterator[tuple[int, str, bytes]]:
    with file.open('rb') as stream:
        try:
            for _, channel, message in make_reader(stream).iter_messages(
                    topics=list(topics), log_time_order=True):
                yield message.log_time, channel.topic, message.data
        except READ_ERRORS as err:
            raise PlayError(f'{file}: damaged MCAP data ({err})') from None


def _policy(entry: dict, key: str, names: dict[Any, str]) -> str:
    """Return a policy's name; rosbag2 before Jazzy wrote the rmw enum's integer."""
    value = entry.get(key, 'system_default')
    return names.get(value, str(value).lower())


_HISTORY = {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'}
_RELIABILITY = {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown'}
_DURABILITY = {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown'}


def offered_qos(text: str, where: str) -> QosSpec:
    """
    Return one writer QoS that every reader of the recorded writers matches.

    Reliable if any recorded writer was, transient local likewise: such a writer matches
    best-effort and volatile readers too. Discovery does not report a remote writer's
    history, so a recorder writes ``unknown``, depth 0: a reliable writer then keeps all, as
    the lockstep writers do, so a lagging reliable reader slows the replay down instead of
    missing messages; a best-effort one keeps the last ``UNKNOWN_DEPTH``.
    """
    try:
        profiles = yaml.safe_load(text or '[]') or []
        if not isinstance(profiles, list) or not all(isinstance(p, dict) for p in profiles):
            raise TypeError('not a list of profiles')
        reliable = any(_policy(p, 'reliability', _RELIABILITY) == 'reliable' for p in profiles)
        latched = any(_policy(p, 'durability', _DURABILITY) == 'transient_local'
                      for p in profiles)
        histories = [_policy(p, 'history', _HISTORY) for p in profiles]
        depth = max([int(p.get('depth', 0)) for p in profiles] + [0])
    except (yaml.YAMLError, TypeError, ValueError, AttributeError) as err:
        raise PlayError(f'{where}: offered_qos_profiles is not rosbag2 QoS YAML ({err})'
                        ) from None
    if not profiles:  # rosbag2 replays a topic without recorded QoS with rclcpp's default
        return QosSpec(depth=10, reliable=True)
    known = 'keep_last' in histories and depth > 0 and 'keep_all' not in histories
    keep_all = 'keep_all' in histories or (reliable and not known)
    return QosSpec(depth=depth if known else UNKNOWN_DEPTH, reliable=reliable,
                   transient_local=latched, keep_all=keep_all)


def open_bag(path: Path | str, topics: Iterable[str] | None = None) -> PlayBag:
    """Check a bag for replay and return it (PlayError, one line, if it cannot be)."""
    path = Path(path)
    files = tuple(bag_files(path))
    wanted = None if topics is None else set(topics)
    found: dict[str, Topic] = {}
    start, end, own_clock = math.inf, -math.inf, False
    for file in files:
        summary = _summary(file)
        for channel in summary.channels.values():
            where = f'{file}: topic {channel.topic}'
            schema = summary.schemas.get(channel.schema_id)
            if schema is None:
                raise PlayError(f'{where}: no schema, so no message type to publish')
            own_clock = own_clock or schema.name == CLOCK_TYPE
            if wanted is not None and channel.topic not in wanted:
                continue
            if channel.message_encoding != MESSAGE_ENCODING:
                raise PlayError(f'{where}: message encoding {channel.message_encoding!r}, '
                                f'not {MESSAGE_ENCODING}: not a ROS 2 message')
            if schema.encoding not in _SCHEMA_ENCODINGS or schema.name.count('/') != 2:
                raise PlayError(f'{where}: schema {schema.name!r} in {schema.encoding!r}, '
                                f'not a ROS 2 type pkg/msg/Type in {SCHEMA_ENCODING}')
            if schema.name.split('/')[1] != 'msg':
                raise PlayError(f'{where}: type {schema.name} is not a message type '
                                '(pkg/msg/Type): service and action events are not replayed')
            count = summary.statistics.channel_message_counts.get(channel.id, 0)
            topic = Topic(channel.topic, schema.name,
                          offered_qos(channel.metadata.get('offered_qos_profiles', ''), where),
                          channel.metadata.get('topic_type_hash') or None, count)
            known = found.get(channel.topic)
            if known is not None and known.msg_type != topic.msg_type:
                raise PlayError(f'{where}: type {topic.msg_type} here, {known.msg_type} in '
                                'another file')
            found[channel.topic] = topic if known is None else \
                Topic(known.name, known.msg_type, known.qos, known.type_hash,
                      known.count + count)
            if count:
                start = min(start, summary.statistics.message_start_time)
                end = max(end, summary.statistics.message_end_time)
    missing = sorted(wanted - set(found)) if wanted is not None else []
    if missing:
        raise PlayError(f'{path}: no topic {", ".join(missing)} in this bag')
    if not math.isfinite(start):
        raise PlayError(f'{path}: no message to replay')
    return PlayBag(path, files, found, int(start), int(end), own_clock)


def _summary(file: Path):
    with file.open('rb') as stream:
        try:
            reader = make_reader(stream)
            header = reader.get_header()
        except InvalidMagic:
            raise PlayError(f'{file}: not an MCAP file') from None
        except READ_ERRORS as err:
            raise PlayError(f'{file}: not a readable MCAP file ({err})') from None
        if header.profile != PROFILE:
            raise PlayError(f'{file}: MCAP profile {header.profile!r}, not {PROFILE}: not a '
                            f'ROS 2 bag (written by {header.library or "an unnamed library"})')
        try:
            summary = reader.get_summary()
        except READ_ERRORS:  # the end of the file is missing, or damaged
            summary = None
    if summary is None or summary.statistics is None:
        raise PlayError(f'{file}: no summary, so cut short (a recorder killed?): run '
                        '`hyperarm recover` on the bag first')
    return summary


def check_types(bag: PlayBag, message_class: Callable[[str], Any]) -> dict[str, Any]:
    """Return the message class of each topic (``message_class`` imports ``pkg/msg/Type``)."""
    classes = {}
    for topic in bag.topics.values():
        try:
            classes[topic.name] = message_class(topic.msg_type)
        except (ImportError, AttributeError, ValueError):
            raise PlayError(f'{bag.path}: topic {topic.name}: type {topic.msg_type} cannot be '
                            'imported here (its message package is not installed)') from None
    return classes


def check_hashes(bag: PlayBag, local: dict[str, str | None]) -> None:
    """
    Refuse a topic whose type hash differs from this install's (``local``, by topic).

    A topic without a recorded hash (rosbag2 before Iron), or without a local one, passes.
    """
    for topic in bag.topics.values():
        ours = local.get(topic.name)
        if topic.type_hash and ours and topic.type_hash != ours:
            raise PlayError(f'{bag.path}: topic {topic.name}: {topic.msg_type} has hash '
                            f'{topic.type_hash} in the bag, {ours} here: another version of '
                            'the type, whose bytes would be misread')


@dataclass(frozen=True)
class Due:
    """One thing to publish: a message's bytes, or a clock tick (data None) at bag_ns."""

    topic: str
    bag_ns: int
    data: bytes | None


class Schedule:
    """When each message of a bag is due on the player's clock (``now_ns`` arguments)."""

    def __init__(self, bag: PlayBag, now_ns: int, rate: float = 1.0, loop: bool = False,
                 paused: bool = False, clock_hz: float = CLOCK_HZ) -> None:
        if not (math.isfinite(rate) and rate > 0.0):
            raise ValueError(f'rate must be a finite number > 0 (got {rate})')
        self.bag, self.rate, self.loop = bag, rate, loop
        self._tick_ns = None if bag.own_clock else max(1, round(rate * 1e9 / clock_hz))
        self._events = self._timeline()
        self._next: tuple[int, Due] | None = next(self._events, None)
        self.paused = paused
        # player time now_ns is timeline time _anchor_bag
        self._anchor_now, self._anchor_bag = now_ns, bag.start_ns

    def _timeline(self) -> Iterator[tuple[int, Due]]:
        """Yield (timeline time, event); the timeline runs on across the passes of a loop."""
        span = max(self.bag.end_ns - self.bag.start_ns, MIN_PASS_NS)
        for number in itertools.count():
            if number and not self.loop:
                return
            ticks = (Due(CLOCK_TOPIC, t, None) for t in
                     range(self.bag.start_ns, self.bag.end_ns + 1, self._tick_ns)) \
                if self._tick_ns else iter(())
            messages = (Due(topic, t, data) for t, topic, data in self.bag.messages())
            # a tick before the messages of its instant: a node on sim time sees time first
            for due in heapq.merge(ticks, messages, key=lambda d: (d.bag_ns, d.data is not None)):
                yield due.bag_ns + number * span, due

    def _timeline_now(self, now_ns: int) -> int:
        if self.paused:
            return self._anchor_bag
        # integers: a float of an epoch in nanoseconds resolves only 256 ns
        return self._anchor_bag + round((now_ns - self._anchor_now) * self.rate)

    @property
    def finished(self) -> bool:
        """Whether every message has been handed out (never, with ``loop``)."""
        return self._next is None

    def pop(self, now_ns: int) -> Due | None:
        """Return the next event if it is due at ``now_ns`` (None if not, or paused)."""
        if self._next is None or self.paused or self._next[0] > self._timeline_now(now_ns):
            return None
        due = self._next[1]
        self._next = next(self._events, None)
        return due

    def wait_ns(self, now_ns: int) -> int | None:
        """Return how long until the next event is due, 0 if it is; None if paused or done."""
        if self._next is None or self.paused:
            return None
        return max(0, math.ceil((self._next[0] - self._timeline_now(now_ns)) / self.rate))

    def bag_time_ns(self, now_ns: int) -> int:
        """Return the log time of the bag the replay has reached (within the current pass)."""
        span = max(self.bag.end_ns - self.bag.start_ns, MIN_PASS_NS)
        into = self._timeline_now(now_ns) - self.bag.start_ns
        return self.bag.start_ns + (min(into, span) if not self.loop else into % span)

    def set_paused(self, paused: bool, now_ns: int) -> None:
        """Pause (the bag's time stands still) or resume from where it stood."""
        if paused != self.paused:
            self._anchor_bag = self._timeline_now(now_ns)
            self._anchor_now = now_ns
            self.paused = paused
