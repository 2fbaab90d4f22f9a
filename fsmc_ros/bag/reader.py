"""
Bag reader: rosbag2 bag directories and bare ``.mcap`` files, strict or tolerant.

Records are parsed by the ``mcap`` library (see ``mcap_io`` for the bounds kept here). A
finished file is read through its summary (``SeekingReader.get_summary``): schemas,
channels, statistics, chunk indexes and message indexes, without decompressing a chunk
(except, when the summary repeats the channels but not their schemas, the first chunks, up
to those holding the Schema records); the Footer's summary CRC and the chunk CRCs are
checked. A file without a usable summary
(no chunk or message indexes, Schema and Channel records only inside chunks, top-level
messages), and every file in tolerant mode, is read linearly by the library's
StreamReader (data-section CRC checked when strict), decompressing each chunk once to
index its records (Schema and Channel records inside chunks included).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import heapq
import mmap
import os
from pathlib import Path
import struct
from typing import Any
from collections.abc import Iterator

from mcap.records import Attachment, Channel, Chunk, DataEnd, Message, Metadata, Schema
import numpy as np
import yaml

from . import mcap_io as mio
from .errors import BagError
from .mcap_io import Opcode


CDR = 'cdr'  # the only message encoding decoded (rosbag2's serialization format)
MAX_METADATA_BYTES = 1 << 20  # rosbag2 writes a few kB; PyYAML needs seconds per MB
# libyaml parses fast and refuses deep nesting early; the Python parser took a minute on
# 50 000 nested brackets and then overflowed the stack
_SAFE_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)
_YAML_ERRORS = (yaml.YAMLError, RecursionError, ValueError)
# rmw enum values, as rosbag2 before version 9 wrote them in the QoS YAML
_QOS_ENUMS = {
    'history': ('system_default', 'keep_last', 'keep_all', 'unknown'),
    'reliability': ('system_default', 'reliable', 'best_effort', 'unknown',
                    'best_available'),
    'durability': ('system_default', 'transient_local', 'volatile', 'unknown',
                   'best_available'),
    'liveliness': ('system_default', 'automatic', 'manual_by_node', 'manual_by_topic',
                   'unknown', 'best_available'),
}


def _safe_yaml(text: str) -> Any:
    return yaml.load(text, Loader=_SAFE_LOADER)  # noqa: S506 - a safe loader


def normalize_qos(profiles: Any) -> list[dict[str, Any]]:
    """Return QoS profiles (a list, or its YAML text) with every policy as a name."""
    if isinstance(profiles, str):
        try:
            profiles = _safe_yaml(profiles)
        except _YAML_ERRORS:
            return []
    if not isinstance(profiles, list):
        return []
    out = []
    for profile in profiles:
        if not isinstance(profile, dict):
            continue
        profile = dict(profile)
        for key, names in _QOS_ENUMS.items():
            value = profile.get(key)
            if isinstance(value, int) and not isinstance(value, bool) \
                    and 0 <= value < len(names):
                profile[key] = names[value]
        out.append(profile)
    return out


class _Fatal(BagError):
    """A problem that tolerant reading must not skip over (wrong profile, no schema)."""


@dataclass
class TopicInfo:
    """What a bag holds for one topic (a service-event topic has ``service`` True)."""

    name: str
    type: str
    count: int = 0
    qos: list[dict[str, Any]] = field(default_factory=list)
    definition: str = ''
    channel_ids: list[tuple[int, int]] = field(default_factory=list)  # (file, channel)
    serialization_format: str = 'cdr'
    type_hash: str = ''
    service: bool = False


def is_service_event(topic: str, type_name: str) -> bool:
    """Return True for a service-event topic (``.../_service_event``, ``pkg/srv/X_Event``)."""
    return topic.endswith('/_service_event') or '/srv/' in type_name


@dataclass
class _ChunkRef:
    file: int
    start: int
    end: int
    offset: int  # of the Chunk record in its file [bytes]
    index: dict[int, np.ndarray] | None  # channel -> record offsets, None when not indexed


@dataclass
class _FileScan:
    """The records of one file that describe its content (ids are per file)."""

    schemas: dict[int, Any] = field(default_factory=dict)
    channels: dict[int, Any] = field(default_factory=dict)


def _message_index(body: memoryview) -> tuple[int, np.ndarray]:
    """
    Parse a Message Index body into (channel id, record offsets).

    Hand-written for speed: ``MessageIndex.read`` builds a Python tuple per entry, seconds
    for the millions of messages of a long run; this is one ``np.frombuffer``.
    """
    if len(body) < 6:
        raise BagError('corrupt MCAP message index record (too short)')
    cid, size = struct.unpack_from('<HI', body, 0)
    if size % mio.INDEX_DTYPE.itemsize or 6 + size > len(body):
        raise BagError('corrupt MCAP message index record (a field runs past its end)')
    entries = np.frombuffer(body, mio.INDEX_DTYPE, size // mio.INDEX_DTYPE.itemsize, 6)
    return cid, entries['offset'].astype(np.int64)


class BagReader:
    """
    Read a bag directory (metadata.yaml + .mcap files) or a bare ``.mcap`` file.

    ``tolerant=True`` reads an unfinished file (no summary, no footer, a truncated last
    chunk, as a killed recorder leaves it) and keeps every complete chunk and record.
    A bag with topics and no messages is valid. All problems raise BagError with a
    one-line message. ``metadata_records`` lists the MCAP Metadata records (name, dict).
    """

    def __init__(self, path: str | os.PathLike, tolerant: bool = False) -> None:
        self.path = Path(path)
        self.tolerant = tolerant
        self.metadata: dict[str, Any] | None = None
        self.metadata_records: list[tuple[str, dict[str, str]]] = []
        self.attachment_count = 0
        self.libraries: list[str] = []
        self.skipped_chunks = 0
        self.orphan_messages = 0  # tolerant: messages whose Channel record was lost
        self._maps: list[mmap.mmap] = []
        self._views: list[memoryview] = []
        self._files = self._find_files()
        self.topics: dict[str, TopicInfo] = {}
        self._channels: dict[tuple[int, int], TopicInfo] = {}
        self._chunks: list[_ChunkRef] = []
        self._loose: list[tuple[int, int, int, int, bytes]] = []
        try:
            for number, file in enumerate(self._files):
                self._scan(number, file)
        except BaseException:
            self.close()
            raise
        self._count()

    @property
    def files(self) -> list[Path]:
        """Return the .mcap files of the bag, in order."""
        return list(self._files)

    # -- opening ------------------------------------------------------------------------

    def _find_files(self) -> list[Path]:
        if not self.path.exists():
            raise BagError(f'no such bag: {self.path}')
        if self.path.is_file():
            return [self.path]
        meta_path = self.path / 'metadata.yaml'
        if meta_path.is_file():
            try:
                if meta_path.stat().st_size > MAX_METADATA_BYTES:
                    raise ValueError('too large')
                meta = _safe_yaml(meta_path.read_text(encoding='utf-8'))
                info = meta['rosbag2_bagfile_information']
                storage = info.get('storage_identifier', '')
                files = [self.path / str(f) for f in info['relative_file_paths']]
            except (*_YAML_ERRORS, KeyError, TypeError, AttributeError, OSError):
                raise BagError(f'{meta_path}: not a rosbag2 metadata file') from None
            if storage != 'mcap':
                raise BagError(f'{self.path}: storage {storage!r} is not supported (only mcap)')
            missing = [str(f.name) for f in files if not f.is_file()]
            if missing:
                raise BagError(f'{self.path}: files listed in metadata.yaml are missing: '
                               f'{", ".join(missing)}')
            if not files:
                raise BagError(f'{meta_path}: lists no files')
            self.metadata = info
            return files
        files = sorted(self.path.glob('*.mcap'))
        if not files:
            raise BagError(f'{self.path}: no metadata.yaml and no .mcap file in the directory')
        return files

    def _map(self, file: Path) -> memoryview:
        try:
            with open(file, 'rb') as stream:
                size = os.fstat(stream.fileno()).st_size
                if size == 0:
                    raise BagError(f'{file}: empty file, not an MCAP file')
                mapped = mmap.mmap(stream.fileno(), 0, access=mmap.ACCESS_READ)
        except OSError as exc:
            raise BagError(f'cannot read {file}: {exc.strerror}') from None
        self._maps.append(mapped)
        view = memoryview(mapped)
        self._views.append(view)
        return view

    def _scan(self, number: int, file: Path) -> None:
        data = self._map(file)
        if bytes(data[:8]) != mio.MAGIC:
            raise BagError(f'{file}: not an MCAP file (bad magic)')
        finished = len(data) >= 16 + mio.FOOTER_SIZE and bytes(data[-8:]) == mio.MAGIC
        if not finished and not self.tolerant:
            raise BagError(f'{file}: MCAP file truncated or unfinished (no footer); '
                           'use `fsmc bag recover` to rescue it')
        scan = _FileScan()
        first = len(self._chunks), len(self._loose), len(self.metadata_records)
        try:
            self._header(file, data)
            indexed = finished and not self.tolerant and self._scan_summary(
                number, file, data, scan)
        except _Fatal:
            raise
        except BagError as exc:
            if self.tolerant:
                raise _Fatal(str(exc)) from None
            raise BagError(f'{file}: {exc}') from None
        if not indexed:
            # start again from the data section: nothing of the summary attempt is kept
            del self._chunks[first[0]:], self._loose[first[1]:]
            del self.metadata_records[first[2]:]
            scan = _FileScan()
            self._scan_linear(number, file, data, scan)
        self._resolve(number, file, scan)

    def _header(self, file: Path, data: memoryview) -> None:
        first = next(mio.iter_records(data, 8, tolerant=False), None)
        if first is None:
            raise _Fatal(f'{file}: MCAP file truncated before its header')
        opcode, _, body = first
        if opcode != Opcode.HEADER:
            raise _Fatal(f'{file}: MCAP file does not start with a header')
        header = mio.parse(opcode, body)
        if header.profile != 'ros2':
            raise _Fatal(f"{file}: wrong MCAP profile {header.profile!r} (expected 'ros2')")
        self.libraries.append(header.library)

    def _scan_summary(self, number: int, file: Path, data: memoryview,
                      scan: _FileScan) -> bool:
        """Index a finished file from its summary; False when the summary cannot do it."""
        footer_at = len(data) - 8 - mio.FOOTER_SIZE
        footer = mio.record_at(data, footer_at, Opcode.FOOTER)
        if not footer.summary_start:
            return False
        if not footer.summary_start < footer_at \
                or not mio.summary_crc_ok(data, footer_at, footer):
            raise BagError('corrupt MCAP summary (CRC mismatch or bad offset)')
        summary = mio.read_summary(self._maps[number])
        scan.schemas.update(summary.schemas)
        scan.channels.update(summary.channels)
        stats = summary.statistics
        chunk_indexes, metadata_indexes = summary.chunk_indexes, summary.metadata_indexes
        self.attachment_count += len(summary.attachment_indexes)
        if stats is None or stats.metadata_count != len(metadata_indexes):
            return False  # counts unknown, or metadata records the summary does not index
        # Everything the summary points to lies in the data section, before it. Like the
        # library's SeekingReader, the data-section CRC is not recomputed here (a whole-file
        # pass); the chunk CRCs are checked on every decompression, and the message indexes
        # against their chunks when messages() reads them.
        end_at = footer.summary_start
        first_chunk = len(self._chunks)
        indexed = 0
        for ci in chunk_indexes:
            if not ci.message_index_offsets or \
                    ci.chunk_start_offset + ci.chunk_length > end_at:
                return False
            index = {}
            for cid, offset in ci.message_index_offsets.items():
                found = next(mio.iter_records(data[:end_at], offset, tolerant=False), None)
                if found is None or found[0] != Opcode.MESSAGE_INDEX:
                    raise BagError(f'corrupt MCAP chunk index (no message index at {offset})')
                got, index[cid] = _message_index(found[2])
                if got != cid or cid not in scan.channels:
                    return False
                indexed += len(index[cid])
            self._chunks.append(_ChunkRef(number, ci.message_start_time, ci.message_end_time,
                                          ci.chunk_start_offset, index))
        if indexed != stats.message_count:
            return False  # top-level messages, or indexes that do not cover every message
        if not self._schemas_from_chunks(data[:end_at], self._chunks[first_chunk:], scan):
            return False  # a schema neither in the summary nor in a chunk: read linearly
        for mi in metadata_indexes:
            rec = mio.record_at(data[:end_at], mi.offset, Opcode.METADATA)
            self.metadata_records.append((rec.name, rec.metadata))
        return True

    @staticmethod
    def _schemas_from_chunks(data: memoryview, chunks: list[_ChunkRef],
                             scan: _FileScan) -> bool:
        """
        Find the schemas the summary's channels use but the summary does not repeat.

        The specification lets a summary repeat the channels without their schemas (the
        writer's ``repeat_channels`` without ``repeat_schemas``): each Schema record is then
        only inside a chunk, before the first message of a channel that uses it. The chunks
        are decompressed in file order until every such schema is found (usually the first
        one); False when one is in none of them.
        """
        missing = {c.schema_id for c in scan.channels.values()
                   if c.schema_id and c.schema_id not in scan.schemas}
        for ref in sorted(chunks, key=lambda c: c.offset):
            if not missing:
                break
            raw = mio.decompress_chunk(mio.record_at(data, ref.offset, Opcode.CHUNK))
            for opcode, _, body in mio.chunk_records(raw):
                if opcode == Opcode.SCHEMA:
                    rec = mio.parse(opcode, body)
                    if rec.id in missing:
                        scan.schemas[rec.id] = rec
                        missing.discard(rec.id)
        return not missing

    def _scan_linear(self, number: int, file: Path, data: memoryview,
                     scan: _FileScan) -> None:
        """Read the file record by record (tolerant: up to the first damage)."""
        in_summary = False
        try:
            for offset, rec in mio.stream_records(data, validate_crcs=not self.tolerant):
                if in_summary:
                    if isinstance(rec, Schema):
                        scan.schemas.setdefault(rec.id, rec)
                    elif isinstance(rec, Channel):
                        scan.channels.setdefault(rec.id, rec)
                elif isinstance(rec, DataEnd):
                    in_summary = True
                elif isinstance(rec, Schema):
                    scan.schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    scan.channels[rec.id] = rec
                elif isinstance(rec, Chunk):
                    self._take_chunk(number, offset, rec, scan)
                elif isinstance(rec, Message):
                    self._loose.append((rec.log_time, number, rec.channel_id,
                                        rec.publish_time, rec.data))
                elif isinstance(rec, Metadata):
                    self.metadata_records.append((rec.name, rec.metadata))
                elif isinstance(rec, Attachment):
                    self.attachment_count += 1
        except _Fatal:
            raise
        except BagError as exc:
            if not self.tolerant:
                raise BagError(f'{file}: {exc}') from None
            # tolerant: keep everything complete before the damage

    def _take_chunk(self, number: int, offset: int, chunk: Any, scan: _FileScan) -> None:
        try:
            raw = mio.decompress_chunk(chunk)
        except BagError:
            if not self.tolerant:
                raise
            self.skipped_chunks += 1
            return
        index: dict[int, list[int]] = {}
        for opcode, at, body in mio.chunk_records(raw):
            if opcode == Opcode.MESSAGE:
                if len(body) < mio.MESSAGE_HEAD.size:
                    raise BagError('corrupt MCAP message record (too short)')
                index.setdefault(struct.unpack_from('<H', body, 0)[0], []).append(at)
            elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
                rec = mio.parse(opcode, body)
                table = scan.schemas if opcode == Opcode.SCHEMA else scan.channels
                table[rec.id] = rec
        self._chunks.append(_ChunkRef(number, chunk.message_start_time,
                                      chunk.message_end_time, offset,
                                      {k: np.array(v, np.int64) for k, v in index.items()}))

    def _resolve(self, number: int, file: Path, scan: _FileScan) -> None:
        """Turn the file's channels into topics (the same topic may span several files)."""
        for channel in scan.channels.values():
            schema = scan.schemas.get(channel.schema_id)
            if schema is None:
                if self.tolerant:
                    continue  # the chunk with its Schema record was lost: orphan messages
                raise _Fatal(f'{file}: channel {channel.topic} refers to missing schema '
                             f'{channel.schema_id}')
            # any encoding is listed (like ros2 bag info); only decoding refuses non-cdr
            info = self.topics.get(channel.topic)
            if info is None:
                info = TopicInfo(
                    channel.topic, schema.name,
                    qos=normalize_qos(channel.metadata.get('offered_qos_profiles', '')),
                    definition=schema.data.decode('utf-8', 'replace'),
                    serialization_format=channel.message_encoding,
                    type_hash=channel.metadata.get('topic_type_hash', ''),
                    service=is_service_event(channel.topic, schema.name))
                self.topics[channel.topic] = info
            elif info.type != schema.name:
                raise BagError(f'{file}: topic {channel.topic} has two types, {info.type} '
                               f'and {schema.name}')
            elif info.serialization_format != channel.message_encoding:
                raise BagError(f'{file}: topic {channel.topic} has two message encodings, '
                               f'{info.serialization_format!r} and '
                               f'{channel.message_encoding!r}')
            info.channel_ids.append((number, channel.id))
            self._channels[(number, channel.id)] = info

    def _chunk_raw(self, chunk: _ChunkRef) -> bytes | None:
        try:
            rec = mio.record_at(self._views[chunk.file], chunk.offset, Opcode.CHUNK)
            return mio.decompress_chunk(rec)
        except BagError:
            if self.tolerant:
                return None
            raise

    def _count(self) -> None:
        if self.tolerant and not self._channels:
            raise BagError(f'{self.path}: nothing readable (no complete record names a '
                           'channel)')
        for chunk in self._chunks:
            for cid, offsets in list(chunk.index.items()):
                info = self._channels.get((chunk.file, cid))
                if info is None:
                    if not self.tolerant:
                        raise BagError(f'{self._files[chunk.file]}: message on unknown '
                                       f'channel {cid}')
                    # tolerant: the chunk that held its Channel record was lost
                    self.orphan_messages += len(offsets)
                    del chunk.index[cid]
                    continue
                info.count += len(offsets)
        self._chunks.sort(key=lambda c: c.start)
        loose = []
        for message in self._loose:
            info = self._channels.get((message[1], message[2]))
            if info is None:
                if not self.tolerant:
                    raise BagError(f'{self._files[message[1]]}: message on unknown channel '
                                   f'{message[2]}')
                self.orphan_messages += 1
                continue
            info.count += 1
            loose.append(message)
        self._loose = loose
        self._loose.sort(key=lambda m: m[0])
        starts = [c.start for c in self._chunks if c.index] + [m[0] for m in self._loose]
        ends = [c.end for c in self._chunks if c.index] + [m[0] for m in self._loose]
        self.start_ns = min(starts, default=0)
        self.end_ns = max(ends, default=0)

    # -- queries ------------------------------------------------------------------------

    @property
    def ros_distro(self) -> str:
        """Return the ROS distribution that recorded the bag ('' when it does not say)."""
        if self.metadata is not None and self.metadata.get('ros_distro'):
            return str(self.metadata['ros_distro'])
        for name, items in self.metadata_records:
            if name == 'rosbag2':
                try:
                    meta = _safe_yaml(items.get('serialized_metadata', '')[:MAX_METADATA_BYTES])
                    if isinstance(meta, dict) and meta.get('ros_distro'):
                        return str(meta['ros_distro'])
                except _YAML_ERRORS:
                    pass
        return ''

    def check_decodable(self, topics: list[str] | None = None) -> None:
        """
        Raise BagError if one of ``topics`` (default: all) is not CDR-encoded.

        Such a topic is listed (``bag info``) but its bytes cannot be decoded or republished
        as CDR: every reader of message data calls this first.
        """
        names = self.topics if topics is None else topics
        for name in names:
            info = self.topics.get(name)
            if info is not None and info.serialization_format != CDR:
                raise BagError(f'{self.path}: topic {name} has message encoding '
                               f'{info.serialization_format!r}; only {CDR} messages can be '
                               'decoded (fsmc bag info lists it)')

    def metadata_record(self, name: str) -> dict[str, str] | None:
        """Return the last MCAP Metadata record called ``name``, None when there is none."""
        found = [items for n, items in self.metadata_records if n == name]
        return found[-1] if found else None

    @property
    def message_count(self) -> int:
        """Return the number of messages in the bag."""
        return sum(t.count for t in self.topics.values())

    @property
    def chunk_count(self) -> int:
        """Return the number of readable chunks (after tolerant-mode skipping)."""
        return len(self._chunks)

    @property
    def duration_ns(self) -> int:
        """Time from the first to the last message log time [ns]."""
        return self.end_ns - self.start_ns

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Release the mapped files."""
        self._chunks = []
        views, self._views = self._views, []
        for view in views:
            try:
                view.release()
            except BufferError:
                pass
        maps, self._maps = self._maps, []
        for mapped in maps:
            try:
                mapped.close()
            except BufferError:
                pass  # a caller still holds a view; the map goes with the last reference

    def messages(self, topics: list[str] | None = None
                 ) -> Iterator[tuple[str, str, bytes, int, int]]:
        """
        Yield (topic, type, serialized CDR bytes, log_time_ns, publish_time_ns).

        Messages come in log-time order (ties keep file order); only ``topics`` if given.
        Raises BagError (see :meth:`check_decodable`) for a topic that is not CDR.
        """
        self.check_decodable(topics)
        wanted = None if topics is None else set(topics)
        heap: list[tuple[int, int, int, int, int, bytes]] = []
        serial = 0
        for log_time, number, cid, pub, data in self._loose:
            info = self._channels[(number, cid)]
            if wanted is None or info.name in wanted:
                heap.append((log_time, serial, number, cid, pub, data))
                serial += 1
        heapq.heapify(heap)
        chunks = list(self._chunks)
        pos = 0
        while pos < len(chunks) or heap:
            if pos < len(chunks) and (not heap or heap[0][0] >= chunks[pos].start):
                chunk = chunks[pos]
                pos += 1
                raw = self._chunk_raw(chunk)
                if raw is None:
                    continue
                found: dict[int, int] = {}
                for cid, log_time, pub, data in mio.chunk_messages(raw):
                    info = self._channels.get((chunk.file, cid))
                    if info is None:  # the counts came from the index: never skip silently
                        if self.tolerant:
                            continue  # counted in orphan_messages
                        raise BagError(f'{self.path}: message on unknown channel {cid}')
                    found[cid] = found.get(cid, 0) + 1
                    if not chunk.start <= log_time <= chunk.end:
                        # The merge relies on the declared range: a message outside it would
                        # come out of order.
                        raise BagError(f'{self.path}: a chunk holds a message at {log_time} ns '
                                       f'outside its declared time range (corrupt file)')
                    if wanted is not None and info.name not in wanted:
                        continue
                    heapq.heappush(heap, (log_time, serial, chunk.file, cid, pub,
                                          bytes(data)))
                    serial += 1
                if found != {k: len(v) for k, v in chunk.index.items() if len(v)}:
                    raise BagError(f'{self._files[chunk.file]}: a message index disagrees '
                                   'with its chunk (corrupt file)')
                continue
            log_time, _, number, cid, pub, data = heapq.heappop(heap)
            info = self._channels[(number, cid)]
            yield info.name, info.type, data, log_time, pub

    def chunk_buffers(self, channels: set[int] | None = None
                      ) -> Iterator[tuple[int, np.ndarray, dict[int, np.ndarray]]]:
        """
        Yield (file number, chunk bytes as uint8 array, record offsets per channel).

        Chunks without any of ``channels`` are not decompressed. The loose (unchunked)
        messages come last as one pseudo-chunk per file.
        """
        for chunk in self._chunks:
            if channels is not None and not channels.intersection(chunk.index):
                continue
            raw = self._chunk_raw(chunk)
            if raw is None:
                continue
            yield chunk.file, np.frombuffer(raw, np.uint8), chunk.index
        for number in range(len(self._files)):
            loose = [m for m in self._loose if m[1] == number]
            if not loose:
                continue
            buf = bytearray()
            index: dict[int, list[int]] = {}
            for log_time, _, cid, pub, data in loose:
                index.setdefault(cid, []).append(len(buf))
                buf += struct.pack('<BQHIQQ', Opcode.MESSAGE, 22 + len(data), cid, 0,
                                   log_time, pub) + data
            yield number, np.frombuffer(bytes(buf), np.uint8), {
                k: np.array(v, np.int64) for k, v in index.items()}


def open_bag(path: str | os.PathLike, tolerant: bool = False) -> BagReader:
    """Open a bag directory or ``.mcap`` file (see BagReader)."""
    return BagReader(path, tolerant=tolerant)
