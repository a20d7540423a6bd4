# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Write bags in rosbag2's layout: a directory holding ``metadata.yaml`` and one MCAP file.

The MCAP file follows rosbag2's MCAP storage plugin, so ``ros2 bag info``, ``ros2 bag play``,
Foxglove and the ``rosbags`` library read it: profile ``ros2``; schemas ``pkg/msg/Type`` in
``ros2msg`` encoding, each with its dependencies; message encoding ``cdr``; per-channel
metadata ``offered_qos_profiles`` (YAML, as rosbag2 9 writes it) and ``topic_type_hash``;
zstd chunks; a summary with statistics; and the ``rosbag2`` metadata record holding the
serialised ``metadata.yaml``. ROS-free: messages arrive here already serialised.

Messages are written in log-time order, as rosbag2 writes them and as streaming readers
expect, so chunks do not overlap in time either. A recorder draining several subscriptions
in turn hands them over a few milliseconds out of order; :class:`BagWriter` holds them in a
reorder buffer for ``reorder_window_ns`` of log time before writing them. One that comes
later still is written at once with its log time raised to the last one written (its
publish time keeps the true time) and counted in :attr:`BagWriter.late_messages`.

:meth:`BagWriter.flush` writes out the reorder buffer, closes the open chunk and rewrites
``metadata.yaml``, so a process killed without warning leaves a readable prefix and a
metadata file that describes it; :func:`recover_bag` turns such a prefix into a complete bag
again.

A topic registered with ``drop_repeats`` keeps one copy of a message sent again: a message
whose bytes equal those of the message before it on that topic is not written, and is
counted (:attr:`BagWriter.repeats`). The counts go into ``metadata.yaml``'s
``custom_data`` (rosbag2's place for a bag's own key/value pairs), so a reader sees them.
"""

from dataclasses import dataclass, field
import functools
import heapq
import os
from pathlib import Path
import struct
from typing import Any, Iterable, Mapping

from hyperarm_control.records.errors import BagWriteError
from mcap.exceptions import McapError
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer
from rosbags.typesys import get_typestore, Stores
import yaml

PROFILE = 'ros2'
SCHEMA_ENCODING = 'ros2msg'
MESSAGE_ENCODING = 'cdr'
ROSBAG2_VERSION = 9
ROS_DISTRO = 'jazzy'
LIBRARY = 'hyperarm_recorder 0.1.0'
PARAMETERS_PREFIX = 'hyperarm/parameters:'
"""Name prefix of the MCAP metadata records holding a node's parameters, then its name."""
DROPPED_REPEATS = 'dropped_repeats'
"""``custom_data`` key of the repeats dropped over every topic; ``dropped_repeats:<topic>``
holds one topic's, for each topic that drops them."""
READ_ERRORS = (McapError, ValueError, EOFError, struct.error)
"""What mcap raises on a damaged or cut MCAP file; a record cut short inside its fields gets
as far as ``struct``, which refuses the bytes that are there."""


@functools.cache
def _typestore():
    """Return Jazzy's message store, built on first use: every CLI command imports this."""
    return get_typestore(Stores.ROS2_JAZZY)


class _PlainDumper(yaml.SafeDumper):
    """YAML without anchors and aliases, which rosbag2's yaml-cpp reader does not expect."""

    def ignore_aliases(self, data: Any) -> bool:
        return True


def _dump(data: Any, **kwargs) -> str:
    return yaml.dump(data, Dumper=_PlainDumper, sort_keys=False, **kwargs)


def message_definition(msg_type: str) -> str:
    """Return the ros2msg text of ``msg_type`` (``pkg/msg/Type``) with its dependencies."""
    try:
        text, _ = _typestore().generate_msgdef(msg_type, ros_version=2)
    except Exception as err:  # noqa: B902 - the typestore raises its own KeyError variants
        raise BagWriteError(f'no message definition known for {msg_type}: {err}') from None
    return text


def type_hash(msg_type: str) -> str:
    """Return the RIHS01 type-description hash of ``msg_type``."""
    return _typestore().hash_rihs01(msg_type)


def yaml_value(value: Any) -> str:
    """Return ``value`` as one line of YAML (``yaml.safe_load`` gives it back)."""
    text = yaml.safe_dump(value, default_flow_style=True)
    return text.removesuffix('\n...\n').strip()


def qos_yaml(profiles: Iterable[dict]) -> str:
    """Serialise offered QoS profiles as rosbag2 9 writes them into channel metadata."""
    return _dump(list(profiles), default_flow_style=False)


@dataclass
class _Topic:
    name: str
    msg_type: str
    qos: list[dict]
    type_hash: str
    channel_id: int
    count: int = 0
    """Messages written (or waiting in the reorder buffer), repeats not counted."""
    drop_repeats: bool = False
    repeats: int = 0
    """Messages not written because their bytes equalled the previous message's."""
    last: bytes | None = None
    """The previous message given, kept only while repeats are dropped."""


@dataclass
class BagWriter:
    """
    One bag directory being written; ``close`` finalises it.

    ``directory`` may exist (a run directory with logs in it) but must not hold a bag yet.
    A message is written once its log time is more than ``reorder_window_ns`` older than
    the newest one given. ``flush`` and ``close`` write out every message given before, so
    one still on its way at a flush and older than what it wrote comes late.
    """

    directory: Path
    chunk_size: int = 1 << 20
    reorder_window_ns: int = 50_000_000
    topics: dict[str, _Topic] = field(default_factory=dict, init=False)
    late_messages: int = field(default=0, init=False)
    """Messages that came after a later one was written, so were written with a later log
    time than their own (publish time unchanged)."""
    custom_data: dict[str, str] = field(default_factory=dict, init=False)
    """Key/value pairs for metadata.yaml's ``custom_data``; the repeat counts are added."""

    def __post_init__(self) -> None:
        self.directory = Path(self.directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        if (self.directory / 'metadata.yaml').exists():
            raise BagWriteError(f'{self.directory} already holds a bag (metadata.yaml)')
        self.path = self.directory / f'{self.directory.resolve().name}_0.mcap'
        try:
            self._stream = self.path.open('xb')
        except FileExistsError:
            raise BagWriteError(f'{self.path} exists already, not overwriting') from None
        self._writer = Writer(self._stream, chunk_size=self.chunk_size,
                              compression=CompressionType.ZSTD)
        self._writer.start(profile=PROFILE, library=LIBRARY)
        self._schemas: dict[str, int] = {}
        # (log time, arrival, channel id, publish time, sequence, data): the arrival number
        # keeps messages of equal log time in the order they came, and, being unique, keeps
        # the heap from ever comparing what follows it
        self._pending: list[tuple[int, int, int, int, int, bytes]] = []
        self._arrivals = 0
        self._newest_ns: int | None = None
        self.start_ns: int | None = None
        self.end_ns = 0
        self.closed = False
        self._write_metadata_file()

    @property
    def message_count(self) -> int:
        """Messages given so far, over all topics (those still in the reorder buffer too)."""
        return sum(t.count for t in self.topics.values())

    @property
    def repeats(self) -> dict[str, int]:
        """Repeats dropped so far, per topic that drops them."""
        return {t.name: t.repeats for t in self.topics.values() if t.drop_repeats or t.repeats}

    def add_topic(self, name: str, msg_type: str, qos: list[dict],
                  topic_type_hash: str | None = None, drop_repeats: bool = False) -> int:
        """
        Register a topic (once) and return its channel id.

        With ``drop_repeats`` a message equal, byte for byte, to the one given before it on
        this topic is counted and not written; ``stop_dropping_repeats`` ends that.
        """
        if name in self.topics:
            return self.topics[name].channel_id
        schema_id = self._schemas.get(msg_type)
        if schema_id is None:
            schema_id = self._writer.register_schema(
                msg_type, SCHEMA_ENCODING, message_definition(msg_type).encode())
            self._schemas[msg_type] = schema_id
        digest = topic_type_hash or type_hash(msg_type)
        channel_id = self._writer.register_channel(
            name, MESSAGE_ENCODING, schema_id,
            metadata={'offered_qos_profiles': qos_yaml(qos), 'topic_type_hash': digest})
        self.topics[name] = _Topic(name, msg_type, list(qos), digest, channel_id,
                                   drop_repeats=drop_repeats)
        return channel_id

    def stop_dropping_repeats(self, topic: str) -> None:
        """Write every message of ``topic`` from now on (its count so far stays)."""
        entry = self.topics.get(topic)
        if entry is not None:
            entry.drop_repeats, entry.last = False, None

    def write(self, topic: str, data: bytes, log_ns: int, publish_ns: int | None = None,
              sequence: int = 0) -> bool:
        """
        Add one serialised message of a registered topic; it is written in log-time order.

        Return False for a repeat that was dropped (see ``add_topic``), True otherwise.
        """
        entry = self.topics[topic]
        if entry.drop_repeats:
            if data == entry.last:
                entry.repeats += 1
                return False
            entry.last = bytes(data)
        entry.count += 1
        publish_ns = log_ns if publish_ns is None else publish_ns
        sequence &= 0xFFFFFFFF
        if self.start_ns is not None and log_ns < self.end_ns:
            # too late to be put in its place: written now, at the latest time written
            self.late_messages += 1
            self._add(self.end_ns, entry.channel_id, publish_ns, sequence, data)
            return True
        heapq.heappush(self._pending, (log_ns, self._arrivals, entry.channel_id, publish_ns,
                                       sequence, data))
        self._arrivals += 1
        if self._newest_ns is None or log_ns > self._newest_ns:
            self._newest_ns = log_ns
        self._write_pending(self._newest_ns - self.reorder_window_ns)
        return True

    def _write_pending(self, before_ns: int | None = None) -> None:
        """Write the buffered messages older than ``before_ns`` (all of them if None)."""
        pending = self._pending
        while pending and (before_ns is None or pending[0][0] < before_ns):
            log_ns, _, channel_id, publish_ns, sequence, data = heapq.heappop(pending)
            self._add(log_ns, channel_id, publish_ns, sequence, data)

    def _add(self, log_ns: int, channel_id: int, publish_ns: int, sequence: int,
             data: bytes) -> None:
        self._writer.add_message(channel_id, log_time=log_ns, data=data,
                                 publish_time=publish_ns, sequence=sequence)
        if self.start_ns is None:
            self.start_ns = log_ns
        self.end_ns = log_ns

    def add_parameters(self, node: str, values: dict[str, Any]) -> None:
        """Store a node's parameters, each value as YAML text, in an MCAP metadata record."""
        self.add_metadata(PARAMETERS_PREFIX + node,
                          {name: yaml_value(value) for name, value in sorted(values.items())})

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Write one MCAP metadata record."""
        self._writer.add_metadata(name, data)

    def flush(self) -> None:
        """Write out the reorder buffer and the open chunk, fsync, and rewrite metadata.yaml."""
        self._write_pending()
        self._writer.flush()
        os.fsync(self._stream.fileno())
        self._write_metadata_file()

    def recorder_record(self, gap_total: int, gaps: Mapping[str, int]) -> dict[str, str]:
        """Return the recorder's own record: sequence gaps, late messages, counts, repeats."""
        repeats = self.repeats
        return {'sequence_gaps': str(gap_total), 'late_messages': str(self.late_messages),
                DROPPED_REPEATS: str(sum(repeats.values())),
                **{f'gaps:{name}': str(n) for name, n in gaps.items()},
                **{f'count:{name}': str(t.count) for name, t in self.topics.items()},
                **{f'{DROPPED_REPEATS}:{name}': str(n) for name, n in repeats.items()}}

    def written_line(self, gap_total: int) -> str:
        """One line on what the closed bag holds, for the recorder's last log line."""
        dropped = ', '.join(f'{name} {n}' for name, n in self.repeats.items() if n) or 'none'
        return (f'wrote {self.message_count} messages on {len(self.topics)} topics to '
                f'{self.directory} ({gap_total} lost before the recorder; repeats kept once: '
                f'{dropped})')

    def close(self) -> None:
        """Finalise the MCAP file (summary, statistics, rosbag2 record) and metadata.yaml."""
        if self.closed:
            return
        self.closed = True
        self._write_pending()
        self._writer.add_metadata('rosbag2', {'serialized_metadata': _dump(
            self.metadata()['rosbag2_bagfile_information'])})
        self._writer.finish()
        self._stream.close()
        self._write_metadata_file()

    def metadata(self) -> dict:
        """Return the rosbag2 metadata.yaml content (after ``flush``: of what was written)."""
        custom = dict(self.custom_data)
        repeats = self.repeats
        if repeats:
            custom[DROPPED_REPEATS] = str(sum(repeats.values()))
            custom.update({f'{DROPPED_REPEATS}:{name}': str(n) for name, n in repeats.items()})
        return bag_metadata(self.path.name, self.topics.values(), self.start_ns or 0,
                            self.end_ns, custom)

    def _write_metadata_file(self) -> None:
        target = self.directory / 'metadata.yaml'
        tmp = target.with_suffix('.yaml.tmp')
        tmp.write_text(_dump(self.metadata()))
        tmp.replace(target)


def bag_metadata(file_name: str, topics: Iterable, start_ns: int, end_ns: int,
                 custom_data: dict[str, str] | None = None) -> dict:
    """Build rosbag2's metadata.yaml (version 9) for one MCAP file."""
    topics = list(topics)
    count = sum(t.count for t in topics)
    duration = {'nanoseconds': max(0, end_ns - start_ns)}
    start = {'nanoseconds_since_epoch': start_ns}
    return {'rosbag2_bagfile_information': {
        'version': ROSBAG2_VERSION,
        'storage_identifier': 'mcap',
        'duration': duration,
        'starting_time': start,
        'message_count': count,
        'topics_with_message_count': [
            {'topic_metadata': {'name': t.name, 'type': t.msg_type,
                                'serialization_format': MESSAGE_ENCODING,
                                'offered_qos_profiles': t.qos,
                                'type_description_hash': t.type_hash},
             'message_count': t.count} for t in topics],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [file_name],
        'files': [{'path': file_name, 'starting_time': start, 'duration': duration,
                   'message_count': count}],
        'custom_data': dict(custom_data) if custom_data else None,
        'ros_distro': ROS_DISTRO,
    }}


@dataclass(frozen=True)
class Recovery:
    """What :func:`recover_bag` kept of a bag whose writer died."""

    messages: int
    topics: int
    backup: Path
    error: str


def recover_bag(directory: Path) -> Recovery:
    """
    Rewrite a bag whose writer was killed into a complete one, keeping every readable record.

    ``directory`` may also be the bag's MCAP file. The original MCAP file is kept beside it
    as ``*.mcap.truncated``. A bag that is already complete is left alone (Recovery.error is
    empty and nothing is rewritten).
    """
    directory = Path(directory)
    if directory.is_file():
        directory = directory.parent
    files = sorted(directory.glob('*.mcap'))
    if len(files) != 1:
        raise BagWriteError(f'{directory}: expected one .mcap file, found {len(files)}')
    source = files[0]
    records, error = _readable_records(source)
    if not error:
        return Recovery(sum(isinstance(r, Message) for r in records), 0, source, '')
    backup = source.with_name(source.name + '.truncated')
    custom = _custom_data(directory / 'metadata.yaml')
    source.replace(backup)
    (directory / 'metadata.yaml').unlink(missing_ok=True)
    writer = BagWriter(directory)
    writer.custom_data.update(custom)  # the repeat counts of the last flush, say
    schemas = {r.id: r for r in records if isinstance(r, Schema)}
    channels: dict[int, str] = {}
    messages: list[Message] = []
    for record in records:
        if isinstance(record, Channel):
            qos = yaml.safe_load(record.metadata.get('offered_qos_profiles', '[]')) or []
            writer.add_topic(record.topic, schemas[record.schema_id].name, qos,
                             record.metadata.get('topic_type_hash'))
            channels[record.id] = record.topic
        elif isinstance(record, Message) and record.channel_id in channels:
            messages.append(record)
        elif isinstance(record, Metadata) and record.name != 'rosbag2':
            writer.add_metadata(record.name, record.metadata)
    # sorted in full: a bag from an older writer may be out of order by more than the window
    for message in sorted(messages, key=lambda m: m.log_time):
        writer.write(channels[message.channel_id], message.data, message.log_time,
                     message.publish_time, message.sequence)
    writer.close()
    return Recovery(len(messages), len(channels), backup, error)


def _custom_data(path: Path) -> dict[str, str]:
    """Return the ``custom_data`` of a metadata.yaml ({} if it has none or cannot be read)."""
    try:
        info = yaml.safe_load(path.read_text())['rosbag2_bagfile_information']
        return {str(k): str(v) for k, v in (info.get('custom_data') or {}).items()}
    except (OSError, yaml.YAMLError, KeyError, TypeError, AttributeError):
        return {}


def _readable_records(path: Path) -> tuple[list, str]:
    """Read records up to the first damaged one; return them and what stopped the read."""
    records: list = []
    with path.open('rb') as stream:
        try:
            for record in StreamReader(stream, validate_crcs=True).records:
                records.append(record)
        except READ_ERRORS as err:
            return records, f'{type(err).__name__} {err}'.strip()
    return records, ''


TIME_TYPES = ('std_msgs/Header', 'builtin_interfaces/Time')


def stamps_itself(msg_class) -> bool:
    """
    Whether messages of ``msg_class`` carry their own time, as a field of TIME_TYPES.

    Two such messages with equal bytes have one stamp and one content: one sample, sent
    twice. A message without a time (a std_msgs/Bool, say) can rightly repeat itself.
    """
    return any(t in TIME_TYPES for t in msg_class.get_fields_and_field_types().values())
