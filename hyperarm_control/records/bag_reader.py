# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Read a recorded run back from its MCAP file(s), with the mcap libraries only.

One sequential pass with :class:`mcap.stream_reader.StreamReader` reads a complete bag and
the readable prefix of one whose recorder was killed alike; the index records, which such a
pass never uses, are passed over by their length. Chunks are decompressed and
CRC-checked by the mcap library; their message records are walked here in compiled code,
because building one record object per message costs more than everything else together
(bench/bench_bag.py compares the two). The 1 kHz topics (state, command, applied
moment) are decoded column-wise (:mod:`hyperarm_sim.wire.cdr_columns`); the rest, and any
message off the common layout, with mcap-ros2-support's decoder.
"""

from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from io import BytesIO
import os
from pathlib import Path
import struct
from typing import Any, BinaryIO, Callable, Iterator

from hyperarm_control.records.bag_writer import PARAMETERS_PREFIX, READ_ERRORS
from hyperarm_control.records.errors import BagReadError
from hyperarm_sim.interface import (COMMAND, DIAGNOSTICS, join_namespace, PARAMETER_EVENTS, STATE,
                                    TENDON_MOMENT)
from hyperarm_sim.wire.cdr_columns import (gather_rows, joint_state_layout, LayoutError,
                                           StampedLayout, wrench_stamped_layout)
from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, InvalidMagic, McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Footer, Header, McapRecord, Message, Metadata, Schema
from mcap.stream_reader import get_chunk_data_stream, StreamReader
from mcap_ros2.decoder import DecoderFactory
import numba
import numpy as np
import yaml

STATE_TOPIC = join_namespace('/', STATE)
COMMAND_TOPIC = join_namespace('/', COMMAND)
MOMENT_TOPIC = join_namespace('/', TENDON_MOMENT)
DIAGNOSTICS_TOPIC = join_namespace('/', DIAGNOSTICS)
PARAMETER_EVENTS_TOPIC = PARAMETER_EVENTS
"""The topics the analysis reads, keyed by their names in the root namespace: a bag of an
arm under ``/arm2`` has ``/arm2/hyperarm/state``, read as ``/hyperarm/state``."""


_YAML_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)


def _load_yaml(text: str):
    """Parse YAML safely, with libyaml when PyYAML has it (parsing is most of a short read)."""
    return yaml.load(text, Loader=_YAML_LOADER)


@dataclass
class TopicInfo:
    """One recorded topic: its type, offered QoS (as recorded) and message count."""

    name: str
    msg_type: str
    qos: list
    count: int = 0


@dataclass
class StampedSeries:
    """A stamped topic as columns: header stamp, log and publish times [ns], and fields."""

    stamp_ns: np.ndarray
    log_ns: np.ndarray
    publish_ns: np.ndarray
    fields: dict[str, np.ndarray]
    rejected: int = 0
    """Messages that did not fit the topic's layout (e.g. a state of another length)."""

    def __len__(self) -> int:
        return int(self.stamp_ns.size)


@dataclass
class Bag:
    """What a recorded run holds."""

    path: Path
    files: list[Path]
    topics: dict[str, TopicInfo] = field(default_factory=dict)
    parameters: dict[str, dict[str, Any]] = field(default_factory=dict)
    series: dict[str, StampedSeries] = field(default_factory=dict)
    events: dict[str, list[tuple[int, Any]]] = field(default_factory=dict)
    truncated: str = ''
    """Why reading stopped early ('' for a complete bag)."""
    message_count: int = 0
    namespace: str = '/'
    """The arm's namespace, found from its topics' names."""
    custom_data: dict[str, str] = field(default_factory=dict)
    """metadata.yaml's ``custom_data`` (the recorder's counts of repeats it kept once)."""

    def stamped(self, topic: str) -> StampedSeries | None:
        """Return a stamped topic's series, or None if the bag has none of it."""
        series = self.series.get(topic)
        return series if series is not None and len(series) else None


class _Columns:
    """
    Collects one stamped topic, chunk by chunk, into columns filled in place.

    The columns are allocated for ``expected`` messages (the count metadata.yaml gives) and
    grown by doubling past it, so a complete bag's fields are copied once, from the chunk
    into the column.
    """

    def __init__(self, layout_of: Callable[[bytes], StampedLayout],
                 one_by_one: Callable[[Any], dict[str, Any] | None], expected: int = 0,
                 keep: set[str] | None = None) -> None:
        self._layout_of = layout_of
        self._one_by_one = one_by_one
        self._keep = keep
        """Double fields to decode (None: all); the stamp is always kept."""
        self.layout: StampedLayout | None = None
        self.shape: dict[str, tuple] | None = None
        """Shape of every field; a message that differs is rejected."""
        self._columns: dict[str, np.ndarray] = {}
        self._capacity = max(expected, 1024)
        self.size = 0
        self.rejected = 0

    def add(self, buf: np.ndarray, starts: np.ndarray, ends: np.ndarray, log_ns: np.ndarray,
            publish_ns: np.ndarray, decode: Callable[[bytes], Any]) -> None:
        """Take messages buf[starts[i]:ends[i]] of one chunk, in order."""
        if not starts.size:
            return
        if self.layout is None:
            try:
                layout = self._layout_of(buf[starts[0]:ends[0]].tobytes())
            except LayoutError:
                pass  # decoded one by one below, and rejected if they do not fit
            else:
                if self._keep is not None:
                    layout = replace(layout, doubles={k: v for k, v in layout.doubles.items()
                                                      if k in self._keep})
                self.layout, self.shape = layout, layout.shapes()
        fast = np.zeros(starts.size, dtype=bool)
        if self.layout is not None:
            index = np.nonzero(ends - starts == self.layout.length)[0]
            if index.size:
                fast[index[self.layout.matches(buf, starts[index])]] = True
        if fast.all():  # the common case: straight into the columns
            rows = self._rows(starts.size)
            self.layout.columns_into(buf, starts, rows)
            rows['log_ns'][...], rows['publish_ns'][...] = log_ns, publish_ns
            return
        decoded: dict[int, dict[str, Any]] = {}
        for i in np.nonzero(~fast)[0]:
            row = self._decoded(decode, buf[starts[i]:ends[i]].tobytes())
            if row is None:
                self.rejected += 1
            else:
                decoded[int(i)] = row
        kept = np.nonzero(fast)[0] if not decoded else \
            np.union1d(np.nonzero(fast)[0], np.fromiter(decoded, dtype=np.int64))
        if not kept.size:
            return
        rows = self._rows(kept.size)
        fast_at = np.nonzero(fast[kept])[0]
        if fast_at.size:
            block = self._shaped(fast_at.size)
            self.layout.columns_into(buf, starts[kept[fast_at]], block)
            for name in self.shape:
                rows[name][fast_at] = block[name]
        for at, i in enumerate(kept):
            if not fast[i]:
                for name in self.shape:
                    rows[name][at] = decoded[int(i)][name]
        rows['log_ns'][...], rows['publish_ns'][...] = log_ns[kept], publish_ns[kept]

    def _shaped(self, count: int) -> dict[str, np.ndarray]:
        out = {name: np.empty((count, *shape), dtype=np.int64 if name == 'stamp_ns'
                              else np.float64) for name, shape in self.shape.items()}
        out['log_ns'] = np.empty(count, dtype=np.int64)
        out['publish_ns'] = np.empty(count, dtype=np.int64)
        return out

    def _rows(self, count: int) -> dict[str, np.ndarray]:
        """Return writable views of the next ``count`` rows of every column."""
        if not self._columns:
            self._columns = self._shaped(max(self._capacity, count))
        elif self.size + count > len(self._columns['log_ns']):
            grown = self._shaped(max(2 * len(self._columns['log_ns']), self.size + count))
            for name, column in self._columns.items():
                grown[name][:self.size] = column[:self.size]
            self._columns = grown
        rows = {name: column[self.size:self.size + count]
                for name, column in self._columns.items()}
        self.size += count
        return rows

    def _decoded(self, decode, data: bytes) -> dict[str, Any] | None:
        try:
            row = self._one_by_one(decode(data))
        except Exception:  # noqa: B902 - any undecodable message is rejected, not fatal
            return None
        if row is None:
            return None
        if self._keep is not None:
            row = {k: v for k, v in row.items() if k == 'stamp_ns' or k in self._keep}
        if self.shape is None:
            self.shape = {k: np.shape(v) for k, v in row.items()}
        return row if all(np.shape(row[k]) == size for k, size in self.shape.items()) else None

    def series(self) -> StampedSeries:
        if not self.size:
            empty = np.zeros(0, dtype=np.int64)
            return StampedSeries(empty, empty, empty, {}, self.rejected)
        kept = {name: column[:self.size] for name, column in self._columns.items()}
        return StampedSeries(kept.pop('stamp_ns'), kept.pop('log_ns'), kept.pop('publish_ns'),
                             kept, self.rejected)


def _joint_state_row(msg) -> dict[str, Any]:
    return {'stamp_ns': msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec,
            'position': np.asarray(msg.position, dtype=float),
            'velocity': np.asarray(msg.velocity, dtype=float),
            'effort': np.asarray(msg.effort, dtype=float)}


def _wrench_row(msg) -> dict[str, Any]:
    return {'stamp_ns': msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec,
            'torque_z': float(msg.wrench.torque.z)}


STAMPED_TOPICS = {
    STATE_TOPIC: (joint_state_layout, _joint_state_row),
    COMMAND_TOPIC: (wrench_stamped_layout, _wrench_row),
    MOMENT_TOPIC: (wrench_stamped_layout, _wrench_row),
}
EVENT_TOPICS = (DIAGNOSTICS_TOPIC, PARAMETER_EVENTS_TOPIC)


def decode_stamped(topic: str, messages: list[tuple[int, int, bytes]],
                   decode: Callable[[bytes], Any]) -> StampedSeries:
    """
    Decode (log time, publish time, serialised message) triples of a stamped topic.

    The same column decoding as a bag's, for messages that arrived over DDS (the analysis
    node); ``decode`` deserialises a message off the common layout.
    """
    columns = _Columns(*STAMPED_TOPICS[topic], len(messages))
    if messages:
        lengths = np.array([len(m[2]) for m in messages], dtype=np.int64)
        ends = np.cumsum(lengths)
        buf = np.frombuffer(b''.join(m[2] for m in messages), dtype=np.uint8)
        times = np.array([m[:2] for m in messages], dtype=np.int64)
        columns.add(buf, ends - lengths, ends, times[:, 0], times[:, 1], decode)
    return columns.series()


def bag_files(path: Path) -> list[Path]:
    """Return the MCAP file(s) of a bag directory or the file itself; BagReadError if none."""
    path = Path(path)
    if not path.exists():
        raise BagReadError(f'{path}: no such file or directory')
    if path.is_file():
        return [path]
    meta = path / 'metadata.yaml'
    if meta.is_file():
        try:
            info = _load_yaml(meta.read_text())['rosbag2_bagfile_information']
            listed = [path / name for name in info['relative_file_paths']]
        except (yaml.YAMLError, KeyError, TypeError):
            listed = []
        if listed and all(p.is_file() for p in listed):
            return listed
    files = sorted(path.glob('*.mcap'))
    if not files:
        raise BagReadError(f'{path}: no .mcap file in this directory, so not a bag')
    return files


def read_bag(path: Path, topics: set[str] | None = None,
             fields: dict[str, set[str]] | None = None) -> Bag:
    """
    Read a bag (directory or .mcap file); BagReadError if it holds nothing readable.

    ``topics`` limits which stamped and event topics are decoded (default: all known), and
    ``fields`` which fields of a stamped topic (e.g. {STATE_TOPIC: {'position'}}; a topic
    not named keeps all). Every message's layout is checked in full either way.
    """
    files = bag_files(path)
    bag = Bag(Path(path), files)
    wanted = set(STAMPED_TOPICS) | set(EVENT_TOPICS) if topics is None else set(topics)
    expected, bag.custom_data = _listed(Path(path))
    for file in files:
        _read_file(file, bag, wanted, expected, fields or {})
    return bag


def _listed(path: Path) -> tuple[dict[str, int], dict[str, str]]:
    """
    Return the message count per topic and the ``custom_data`` of a bag's metadata.yaml.

    Both are {} if the directory has none, or it cannot be read: the counts are only a hint
    for the column sizes.
    """
    meta = path / 'metadata.yaml'
    try:
        info = _load_yaml(meta.read_text())['rosbag2_bagfile_information']
        counts = {t['topic_metadata']['name']: int(t['message_count'])
                  for t in info['topics_with_message_count']}
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError):
        return {}, {}
    custom = info.get('custom_data')
    return counts, {str(k): str(v) for k, v in custom.items()} if isinstance(custom, dict) else {}


def _read_file(file: Path, bag: Bag, wanted: set[str], expected: dict[str, int],
               fields: dict[str, set[str]]) -> None:
    size = file.stat().st_size
    if size == 0:
        raise BagReadError(f'{file}: empty file, not an MCAP bag')
    reader = _FileReader(bag, wanted, expected, fields)
    pending: deque[Future] = deque()

    def take(keep: int) -> None:
        while len(pending) > keep:
            reader.chunk(pending.popleft().result())

    with file.open('rb') as stream, ThreadPoolExecutor(INFLATE_THREADS) as pool:
        if stream.read(len(MAGIC)) != MAGIC:
            raise BagReadError(f'{file}: not an MCAP file (no MCAP magic at its start)')
        try:
            try:
                for record in file_records(stream, size):
                    if isinstance(record, Chunk):
                        pending.append(pool.submit(inflate, record))
                        take(INFLATE_AHEAD)
                        continue
                    take(0)  # records keep their order: a channel comes before its messages
                    if isinstance(record, Header) and record.profile != 'ros2':
                        raise BagReadError(f'{file}: MCAP profile {record.profile!r}, not a '
                                           'ROS 2 bag (profile ros2)')
                    reader.record(record)
            finally:
                take(0)  # what was read before a damaged record still counts
        except READ_ERRORS as err:
            for future in pending:
                future.cancel()
            if bag.message_count == 0 and not reader.channels:
                raise BagReadError(f'{file}: unreadable MCAP ({type(err).__name__}'
                                   f'{": " + str(err) if str(err) else ""})') from None
            bag.truncated = (f'{file.name} ends early ({type(err).__name__}) after '
                             f'{bag.message_count} messages')
    reader.finish()


INFLATE_THREADS = 2
INFLATE_AHEAD = 4
"""Chunks decompressed ahead, on other threads (zstd and crc32 release the GIL), while the
one before is decoded: decompression is a large part of a read."""


def inflate(chunk: Chunk) -> np.ndarray:
    """Decompress and CRC-check one chunk (mcap's own routine); return its bytes."""
    stream, size = get_chunk_data_stream(chunk, validate_crc=True)
    return np.frombuffer(stream.read(size), dtype=np.uint8)


MAGIC = b'\x89MCAP0\r\n'
PASSED_OVER = frozenset({Opcode.MESSAGE_INDEX, Opcode.CHUNK_INDEX, Opcode.ATTACHMENT_INDEX,
                         Opcode.METADATA_INDEX, Opcode.SUMMARY_OFFSET})
"""Index records: only a reader that seeks uses them. mcap parses a message index entry by
entry, one per message of its chunk, which would cost about a third of a read."""


def file_records(stream: BinaryIO, size: int) -> Iterator[McapRecord]:
    """
    Yield an MCAP file's records after its magic, up to its footer, except ``PASSED_OVER``.

    Each record is read by a :class:`~mcap.stream_reader.StreamReader` made at its start;
    only the opcode and length in front of it are looked at here. ``size`` (the file's) bounds
    a record's length, so a damaged one fails at once. mcap's errors (EndOfFile for a file
    that ends early) pass through.
    """
    while True:
        head = stream.read(9)
        if len(head) < 9:
            raise EndOfFile()
        opcode, length = struct.unpack('<BQ', head)
        if opcode in PASSED_OVER:
            stream.seek(length, os.SEEK_CUR)
            continue
        stream.seek(-len(head), os.SEEK_CUR)
        record = next(StreamReader(stream, skip_magic=True, emit_chunks=True,
                                   record_size_limit=size).records)
        yield record
        if isinstance(record, Footer):
            end = stream.read(len(MAGIC))
            if end != MAGIC:
                raise InvalidMagic(end)
            return


_MESSAGE_HEAD = 22
"""Channel id (2), sequence (4), log time (8) and publish time (8) before a message's data."""


@numba.njit(cache=True)
def walk_records(buf: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Return opcode, body start and end of each record in an MCAP chunk's records.

    Compiled: a chunk of a 1 kHz run holds about 500 records, and a Python loop over them
    costs more than decoding their contents.
    """
    count, pos = 0, 0
    while pos + 9 <= buf.size:
        length = 0
        for k in range(8):
            length |= np.int64(buf[pos + 1 + k]) << (8 * k)
        pos += 9 + length
        count += 1
    opcodes = np.empty(count, dtype=np.uint8)
    bodies = np.empty(count, dtype=np.int64)
    ends = np.empty(count, dtype=np.int64)
    pos = 0
    for i in range(count):
        length = 0
        for k in range(8):
            length |= np.int64(buf[pos + 1 + k]) << (8 * k)
        opcodes[i] = buf[pos]
        bodies[i] = pos + 9
        ends[i] = pos + 9 + length
        pos += 9 + length
    return opcodes, bodies, ends


class _FileReader:
    """Routes one MCAP file's records to the bag: channels, columns, events, parameters."""

    def __init__(self, bag: Bag, wanted: set[str], expected: dict[str, int],
                 fields: dict[str, set[str]]) -> None:
        self.bag = bag
        self.wanted = wanted
        self.expected = expected
        self.fields = fields
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.decoders: dict[int, Callable[[bytes], Any]] = {}
        self.collectors: dict[int, _Columns] = {}
        self.keys: dict[int, str] = {}
        """Channel id -> the root-namespace name it is analysed under."""
        self.namespaced = False
        self.factory = DecoderFactory()

    def chunk(self, buf: np.ndarray) -> None:
        """Route a decompressed chunk's records; its messages go to the columns as indexes."""
        size = buf.size
        opcodes, bodies, ends = walk_records(buf)
        if ends.size and ends[-1] > size:
            raise McapError('a chunk record runs past the end of its chunk')
        for i in np.nonzero(opcodes != Opcode.MESSAGE)[0]:
            if opcodes[i] in (Opcode.CHANNEL, Opcode.SCHEMA):
                inner = ReadDataStream(BytesIO(buf[bodies[i]:ends[i]].tobytes()))
                self.record(Channel.read(inner) if opcodes[i] == Opcode.CHANNEL
                            else Schema.read(inner))
        is_message = opcodes == Opcode.MESSAGE
        self.messages(buf, bodies[is_message], ends[is_message])

    def messages(self, buf: np.ndarray, bodies: np.ndarray, ends: np.ndarray) -> None:
        """Take message records buf[bodies[i]:ends[i]] (bodies start at the channel id)."""
        count = bodies.size
        self.bag.message_count += count
        if not count:
            return
        head = gather_rows(buf, bodies, _MESSAGE_HEAD)
        channel_ids = head[:, 0:2].copy().view('<u2')[:, 0]
        log_ns = head[:, 6:14].copy().view('<i8')[:, 0]
        publish_ns = head[:, 14:22].copy().view('<i8')[:, 0]
        starts = bodies + _MESSAGE_HEAD
        for channel_id in np.unique(channel_ids):
            channel = self.channels.get(int(channel_id))
            if channel is None:
                continue
            mine = channel_ids == channel_id
            self.bag.topics[channel.topic].count += int(mine.sum())
            collector = self.collectors.get(int(channel_id))
            decode = self.decoders.get(int(channel_id))
            if collector is not None:
                collector.add(buf, starts[mine], ends[mine], log_ns[mine], publish_ns[mine],
                              decode)
            elif decode is not None:
                events = self.bag.events.setdefault(self.keys[int(channel_id)], [])
                for start, end, log in zip(starts[mine], ends[mine], log_ns[mine]):
                    events.append((int(log), decode(buf[start:end].tobytes())))

    def record(self, record) -> None:
        """Take one record from outside a chunk."""
        if isinstance(record, Message):
            body = struct.pack('<HIQQ', record.channel_id, record.sequence, record.log_time,
                               record.publish_time) + bytes(record.data)
            buf = np.frombuffer(body, dtype=np.uint8)
            self.messages(buf, np.array([0]), np.array([buf.size]))
        elif isinstance(record, Channel):
            self.channel(record)
        elif isinstance(record, Schema):
            self.schemas[record.id] = record
        elif isinstance(record, Metadata) and record.name.startswith(PARAMETERS_PREFIX):
            self.bag.parameters[record.name[len(PARAMETERS_PREFIX):]] = {
                k: _load_yaml(v) for k, v in record.metadata.items()}

    def channel(self, channel: Channel) -> None:
        if channel.id in self.channels:
            return  # the summary repeats every channel
        self.channels[channel.id] = channel
        schema = self.schemas.get(channel.schema_id)
        msg_type = schema.name if schema is not None else ''
        qos = _load_yaml(channel.metadata.get('offered_qos_profiles', '') or '[]') or []
        self.bag.topics.setdefault(channel.topic, TopicInfo(channel.topic, msg_type, qos))
        key = self.contract_key(channel.topic)
        if key is None or key not in self.wanted or schema is None:
            return
        decoder = self.factory.decoder_for(channel.message_encoding, schema)
        if decoder is None:
            return
        self.keys[channel.id] = key
        self.decoders[channel.id] = decoder
        if key in STAMPED_TOPICS:
            self.collectors[channel.id] = _Columns(*STAMPED_TOPICS[key],
                                                   self.expected.get(channel.topic, 0),
                                                   self.fields.get(key))

    def contract_key(self, topic: str) -> str | None:
        """Return the root-namespace name of an analysed topic; None for any other."""
        if topic == PARAMETER_EVENTS_TOPIC:
            return topic
        for key in (*STAMPED_TOPICS, DIAGNOSTICS_TOPIC):
            if topic == key or topic.endswith(key):
                namespace = topic[:len(topic) - len(key)] or '/'
                if namespace != self.bag.namespace and self.namespaced:
                    raise BagReadError(f'{self.bag.path}: holds more than one arm '
                                       f'({self.bag.namespace} and {namespace})')
                self.bag.namespace, self.namespaced = namespace, True
                return key
        return None

    def finish(self) -> None:
        for channel_id, collector in self.collectors.items():
            self.bag.series[self.keys[channel_id]] = collector.series()
