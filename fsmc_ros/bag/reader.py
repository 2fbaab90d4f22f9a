"""Bag reader: rosbag2 bag directories and bare ``.mcap`` files, strict or tolerant."""

from __future__ import annotations

from dataclasses import dataclass, field
import heapq
import mmap
import os
from pathlib import Path
import struct
from typing import Any, Iterator

import numpy as np
import yaml

from . import mcap_io as mio
from .errors import BagError


MAX_METADATA_BYTES = 1 << 20  # rosbag2 writes a few kB; PyYAML needs seconds per MB
# libyaml parses fast and refuses deep nesting early; the Python parser took a minute on
# 50 000 nested brackets and then overflowed the stack
_SAFE_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)
_YAML_ERRORS = (yaml.YAMLError, RecursionError, ValueError)


def _safe_yaml(text: str) -> Any:
    return yaml.load(text, Loader=_SAFE_LOADER)  # noqa: S506 - a safe loader


class _Fatal(BagError):
    """A problem that tolerant reading must not skip over (wrong profile, no schema)."""


@dataclass
class TopicInfo:
    """What a bag holds for one topic."""

    name: str
    type: str
    count: int = 0
    qos: list[dict[str, Any]] = field(default_factory=list)
    definition: str = ''
    channel_ids: list[tuple[int, int]] = field(default_factory=list)  # (file, channel)


@dataclass
class _ChunkRef:
    file: int
    start: int
    end: int
    body: memoryview
    index: dict[int, np.ndarray] | None  # channel -> record offsets, None when not indexed


class BagReader:
    """
    Read a bag directory (metadata.yaml + .mcap files) or a bare ``.mcap`` file.

    ``tolerant=True`` reads an unfinished file (no summary, no footer, a truncated last
    chunk, as a killed recorder leaves it) and keeps every complete chunk and record.
    All problems raise BagError with a one-line message.
    """

    def __init__(self, path: str | os.PathLike, tolerant: bool = False) -> None:
        self.path = Path(path)
        self.tolerant = tolerant
        self.metadata: dict[str, Any] | None = None
        self.skipped_chunks = 0
        self._maps: list[mmap.mmap] = []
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
        if self.message_count == 0:
            self.close()
            raise BagError(f'{self.path}: empty bag (no messages)')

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
                files = [self.path / f for f in info['relative_file_paths']]
            except (*_YAML_ERRORS, KeyError, TypeError, AttributeError, OSError):
                raise BagError(f'{meta_path}: not a rosbag2 metadata file') from None
            if storage != 'mcap':
                raise BagError(f'{self.path}: storage {storage!r} is not supported (only mcap)')
            missing = [str(f.name) for f in files if not f.is_file()]
            if missing:
                raise BagError(f'{self.path}: files listed in metadata.yaml are missing: '
                               f'{", ".join(missing)}')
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
        return memoryview(mapped)

    def _scan(self, number: int, file: Path) -> None:
        data = self._map(file)
        if bytes(data[:8]) != mio.MAGIC:
            raise BagError(f'{file}: not an MCAP file (bad magic)')
        finished = len(data) >= 16 and bytes(data[-8:]) == mio.MAGIC
        if not finished and not self.tolerant:
            raise BagError(f'{file}: MCAP file truncated or unfinished (no footer); '
                           'use `fsmc bag recover` to rescue it')
        state = {'schemas': {}, 'chunk': None, 'header': False}
        records = mio.iter_records(data, 8, tolerant=self.tolerant)
        while True:
            try:
                opcode, _, body = next(records)
                if not self._record(number, file, opcode, body, state):
                    break
            except StopIteration:
                break
            except _Fatal:
                raise
            except (BagError, struct.error) as exc:
                if self.tolerant:
                    break  # keep everything complete before the damage
                if isinstance(exc, struct.error):
                    raise BagError(f'{file}: corrupt MCAP record ({exc})') from None
                raise
        if not state['header']:
            raise BagError(f'{file}: MCAP file truncated before its header')

    def _record(self, number: int, file: Path, opcode: int, body: memoryview,
                state: dict[str, Any]) -> bool:
        """Take one data-section record; False at the end of the data section."""
        if not state['header']:
            if opcode != mio.OP_HEADER:
                raise _Fatal(f'{file}: MCAP file does not start with a header')
            profile, _ = mio.parse_header(body)
            if profile != 'ros2':
                raise _Fatal(f"{file}: wrong MCAP profile {profile!r} (expected 'ros2')")
            state['header'] = True
        elif opcode == mio.OP_SCHEMA:
            schema = mio.parse_schema(body)
            state['schemas'][schema.id] = schema
        elif opcode == mio.OP_CHANNEL:
            self._add_channel(number, file, mio.parse_channel(body), state['schemas'])
        elif opcode == mio.OP_CHUNK:
            start, end = struct.unpack_from('<QQ', body, 0)
            state['chunk'] = _ChunkRef(number, start, end, body, None)
            self._chunks.append(state['chunk'])
        elif opcode == mio.OP_MESSAGE_INDEX and state['chunk'] is not None:
            cur = mio.Cursor(body, 'message index')
            (cid,) = cur.unpack('H')
            entries = np.frombuffer(cur.bytes32(), mio.INDEX_DTYPE)
            chunk = state['chunk']
            if chunk.index is None:
                chunk.index = {}
            chunk.index[cid] = entries['offset'].astype(np.int64)
        elif opcode == mio.OP_MESSAGE:
            cid, _, log_time, pub_time = struct.unpack_from('<HIQQ', body, 0)
            self._loose.append((log_time, number, cid, pub_time, bytes(body[22:])))
        elif opcode == mio.OP_DATA_END:
            return False  # the summary repeats what the data section said
        return True

    def _add_channel(self, number: int, file: Path, channel: mio.Channel,
                     schemas: dict[int, mio.Schema]) -> None:
        schema = schemas.get(channel.schema_id)
        if schema is None:
            raise _Fatal(f'{file}: channel {channel.topic} refers to missing schema '
                         f'{channel.schema_id}')
        if channel.message_encoding != 'cdr':
            raise _Fatal(f'{file}: channel {channel.topic} has message encoding '
                         f'{channel.message_encoding!r} (expected cdr)')
        info = self.topics.get(channel.topic)
        if info is None:
            try:
                qos = _safe_yaml(channel.metadata.get('offered_qos_profiles', '')) or []
            except _YAML_ERRORS:
                qos = []
            info = TopicInfo(channel.topic, schema.name, qos=qos if isinstance(qos, list)
                             else [], definition=schema.data.decode('utf-8', 'replace'))
            self.topics[channel.topic] = info
        elif info.type != schema.name:
            raise BagError(f'{file}: topic {channel.topic} has two types, {info.type} and '
                           f'{schema.name}')
        info.channel_ids.append((number, channel.id))
        self._channels[(number, channel.id)] = info

    def _chunk_raw(self, chunk: _ChunkRef) -> bytes | None:
        try:
            return mio.decompress_chunk(chunk.body)[2]
        except BagError:
            if self.tolerant:
                return None
            raise

    def _chunk_index(self, chunk: _ChunkRef, raw: bytes) -> dict[int, np.ndarray]:
        """Record offsets per channel, from the message indexes or by scanning the chunk."""
        if chunk.index is not None:
            return chunk.index
        found: dict[int, list[int]] = {}
        for opcode, offset, body in mio.iter_records(raw, 0, tolerant=False):
            if opcode == mio.OP_MESSAGE and len(body) >= 22:
                found.setdefault(struct.unpack_from('<H', body, 0)[0], []).append(offset)
        chunk.index = {k: np.array(v, np.int64) for k, v in found.items()}
        return chunk.index

    def _count(self) -> None:
        keep = []
        for chunk in self._chunks:
            if chunk.index is None or self.tolerant:
                raw = self._chunk_raw(chunk)
                if raw is None:
                    self.skipped_chunks += 1
                    continue
                chunk.index = None if self.tolerant else chunk.index
                self._chunk_index(chunk, raw)
            keep.append(chunk)
            for cid, offsets in chunk.index.items():
                info = self._channels.get((chunk.file, cid))
                if info is None:
                    raise BagError(f'{self.path}: message on unknown channel {cid}')
                info.count += len(offsets)
        self._chunks = sorted(keep, key=lambda c: c.start)
        for _, number, cid, _, _ in self._loose:
            info = self._channels.get((number, cid))
            if info is None:
                raise BagError(f'{self.path}: message on unknown channel {cid}')
            info.count += 1
        self._loose.sort(key=lambda m: m[0])
        self.start_ns = min([c.start for c in self._chunks] + [m[0] for m in self._loose],
                            default=0)
        self.end_ns = max([c.end for c in self._chunks] + [m[0] for m in self._loose],
                          default=0)

    # -- queries ------------------------------------------------------------------------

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

    def __enter__(self) -> 'BagReader':
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Release the mapped files."""
        self._chunks = []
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
        """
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
                for cid, log_time, pub, data in mio.chunk_messages(raw):
                    info = self._channels.get((chunk.file, cid))
                    if info is None:  # the counts came from the index: never skip silently
                        raise BagError(f'{self.path}: message on unknown channel {cid}')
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
            if channels is not None and chunk.index is not None \
                    and not channels.intersection(chunk.index):
                continue
            raw = self._chunk_raw(chunk)
            if raw is None:
                continue
            yield chunk.file, np.frombuffer(raw, np.uint8), self._chunk_index(chunk, raw)
        for number in range(len(self._files)):
            loose = [m for m in self._loose if m[1] == number]
            if not loose:
                continue
            buf = bytearray()
            index: dict[int, list[int]] = {}
            for log_time, _, cid, pub, data in loose:
                index.setdefault(cid, []).append(len(buf))
                buf += struct.pack('<BQHIQQ', mio.OP_MESSAGE, 22 + len(data), cid, 0,
                                   log_time, pub) + data
            yield number, np.frombuffer(bytes(buf), np.uint8), {
                k: np.array(v, np.int64) for k, v in index.items()}


def open_bag(path: str | os.PathLike, tolerant: bool = False) -> BagReader:
    """Open a bag directory or ``.mcap`` file (see BagReader)."""
    return BagReader(path, tolerant=tolerant)
