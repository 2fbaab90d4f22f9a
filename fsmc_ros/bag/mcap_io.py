"""
MCAP records: a chunked, indexed writer and a bounded, tolerant record parser.

Only what rosbag2's MCAP storage uses is implemented: header, schema, channel, message,
chunk (zstd, lz4 or none), message index, chunk index, statistics, metadata, metadata index,
summary offset, data end and footer records. Specification: https://mcap.dev/spec.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import struct
from typing import BinaryIO, Iterator
import zlib

import numpy as np
import zstandard

from .errors import BagError

MAGIC = b'\x89MCAP0\r\n'
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE = 0x01, 0x02, 0x03, 0x04, 0x05
OP_CHUNK, OP_MESSAGE_INDEX, OP_CHUNK_INDEX = 0x06, 0x07, 0x08
OP_ATTACHMENT, OP_ATTACHMENT_INDEX, OP_STATISTICS = 0x09, 0x0A, 0x0B
OP_METADATA, OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 0x0C, 0x0D, 0x0E, 0x0F

_REC = struct.Struct('<BQ')
_MSG_HEAD = struct.Struct('<HIQQ')
_CHUNK_HEAD = struct.Struct('<QQQI')
INDEX_DTYPE = np.dtype([('log_time', '<u8'), ('offset', '<u8')])


def _str(value: str) -> bytes:
    raw = value.encode('utf-8')
    return struct.pack('<I', len(raw)) + raw


def _map(items: dict[str, str]) -> bytes:
    body = b''.join(_str(k) + _str(v) for k, v in items.items())
    return struct.pack('<I', len(body)) + body


def record(opcode: int, body: bytes) -> bytes:
    """Return one framed record: opcode u8, length u64, body."""
    return _REC.pack(opcode, len(body)) + body


def schema_record(schema_id: int, name: str, encoding: str, data: bytes) -> bytes:
    """Return a Schema record."""
    return record(OP_SCHEMA, struct.pack('<H', schema_id) + _str(name) + _str(encoding)
                  + struct.pack('<I', len(data)) + data)


def channel_record(channel_id: int, schema_id: int, topic: str, encoding: str,
                   metadata: dict[str, str]) -> bytes:
    """Return a Channel record."""
    return record(OP_CHANNEL, struct.pack('<HH', channel_id, schema_id) + _str(topic)
                  + _str(encoding) + _map(metadata))


@dataclass
class _Chunk:
    buf: bytearray = field(default_factory=bytearray)
    start: int = 0
    end: int = 0
    indexes: dict[int, list[tuple[int, int]]] = field(default_factory=dict)


class McapWriter:
    """Writes a chunked, zstd-compressed, indexed MCAP stream with a summary on finish."""

    def __init__(self, stream: BinaryIO, profile: str, library: str,
                 chunk_size: int = 1 << 20, level: int = 3) -> None:
        self.stream = stream
        self.chunk_size = chunk_size
        self.compressor = zstandard.ZstdCompressor(level=level)
        self.schemas: list[bytes] = []
        self.channels: list[bytes] = []
        self.chunk_indexes: list[bytes] = []
        self.metadata_indexes: list[bytes] = []
        self.counts: dict[int, int] = {}
        self.start = None
        self.end = 0
        self.chunk = _Chunk()
        self.pos = 0
        self._write(MAGIC + record(OP_HEADER, _str(profile) + _str(library)))

    def _write(self, data: bytes) -> None:
        self.stream.write(data)
        self.pos += len(data)

    def add_schema(self, schema_id: int, name: str, encoding: str, data: bytes) -> None:
        """Write a schema record (outside chunks, so a recovery never loses it)."""
        self.flush_chunk()
        rec = schema_record(schema_id, name, encoding, data)
        self.schemas.append(rec)
        self._write(rec)

    def add_channel(self, channel_id: int, schema_id: int, topic: str, encoding: str,
                    metadata: dict[str, str]) -> None:
        """Write a channel record (outside chunks, like the schema)."""
        self.flush_chunk()
        rec = channel_record(channel_id, schema_id, topic, encoding, metadata)
        self.channels.append(rec)
        self.counts[channel_id] = 0
        self._write(rec)

    def add_message(self, channel_id: int, sequence: int, log_time: int, publish_time: int,
                    data: bytes) -> None:
        """Append a message to the open chunk; flush the chunk when it is full."""
        chunk = self.chunk
        if not chunk.buf:
            chunk.start = chunk.end = log_time
        chunk.indexes.setdefault(channel_id, []).append((log_time, len(chunk.buf)))
        chunk.buf += _REC.pack(OP_MESSAGE, _MSG_HEAD.size + len(data))
        chunk.buf += _MSG_HEAD.pack(channel_id, sequence, log_time, publish_time)
        chunk.buf += data
        chunk.start = min(chunk.start, log_time)
        chunk.end = max(chunk.end, log_time)
        self.counts[channel_id] += 1
        self.start = log_time if self.start is None else min(self.start, log_time)
        self.end = max(self.end, log_time)
        if len(chunk.buf) >= self.chunk_size:
            self.flush_chunk()

    @property
    def chunk_start_time(self) -> int | None:
        """Log time (ns) of the earliest message in the open chunk, None when empty."""
        return self.chunk.start if self.chunk.buf else None

    def flush_chunk(self) -> None:
        """Compress and write the open chunk and its message indexes, then flush the file."""
        chunk = self.chunk
        if not chunk.buf:
            return
        raw = bytes(chunk.buf)
        compressed = self.compressor.compress(raw)
        body = (_CHUNK_HEAD.pack(chunk.start, chunk.end, len(raw), zlib.crc32(raw))
                + _str('zstd') + struct.pack('<Q', len(compressed)) + compressed)
        chunk_offset = self.pos
        self._write(record(OP_CHUNK, body))
        chunk_length = self.pos - chunk_offset
        index_offsets = {}
        index_start = self.pos
        for channel_id, entries in sorted(chunk.indexes.items()):
            arr = np.array(sorted(entries), dtype=INDEX_DTYPE)
            index_offsets[channel_id] = self.pos
            self._write(record(OP_MESSAGE_INDEX, struct.pack('<HI', channel_id, arr.nbytes)
                               + arr.tobytes()))
        offsets = b''.join(struct.pack('<HQ', k, v) for k, v in index_offsets.items())
        self.chunk_indexes.append(record(
            OP_CHUNK_INDEX,
            struct.pack('<QQQQ', chunk.start, chunk.end, chunk_offset, chunk_length)
            + struct.pack('<I', len(offsets)) + offsets
            + struct.pack('<Q', self.pos - index_start) + _str('zstd')
            + struct.pack('<QQ', len(compressed), len(raw))))
        self.chunk = _Chunk()
        self.stream.flush()

    def add_metadata(self, name: str, items: dict[str, str]) -> None:
        """Write a metadata record (outside chunks)."""
        self.flush_chunk()
        offset = self.pos
        self._write(record(OP_METADATA, _str(name) + _map(items)))
        self.metadata_indexes.append(record(
            OP_METADATA_INDEX, struct.pack('<QQ', offset, self.pos - offset) + _str(name)))

    def finish(self) -> None:
        """Write the last chunk, the data end, the summary and the footer."""
        self.flush_chunk()
        self._write(record(OP_DATA_END, struct.pack('<I', 0)))
        summary_start = self.pos
        groups = []
        counts = b''.join(struct.pack('<HQ', k, v) for k, v in sorted(self.counts.items()))
        stats = record(OP_STATISTICS, struct.pack(
            '<QHIIII', sum(self.counts.values()), len(self.schemas), len(self.channels), 0,
            len(self.metadata_indexes), len(self.chunk_indexes))
            + struct.pack('<QQ', self.start or 0, self.end)
            + struct.pack('<I', len(counts)) + counts)
        for opcode, recs in ((OP_SCHEMA, self.schemas), (OP_CHANNEL, self.channels),
                             (OP_STATISTICS, [stats]), (OP_CHUNK_INDEX, self.chunk_indexes),
                             (OP_METADATA_INDEX, self.metadata_indexes)):
            if not recs:
                continue
            start = self.pos
            self._write(b''.join(recs))
            groups.append((opcode, start, self.pos - start))
        offset_start = self.pos
        self._write(b''.join(record(OP_SUMMARY_OFFSET, struct.pack('<BQQ', *g))
                             for g in groups))
        # a summary CRC of 0 means 'not computed', which the spec allows
        footer = record(OP_FOOTER, struct.pack('<QQI', summary_start, offset_start, 0))
        self._write(footer + MAGIC)
        self.stream.flush()


# ---------------------------------------------------------------------------------------
# Reading


@dataclass
class Schema:
    """A schema record."""

    id: int
    name: str
    encoding: str
    data: bytes


@dataclass
class Channel:
    """A channel record."""

    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


class Cursor:
    """Bounds-checked reads from a bytes-like record body."""

    def __init__(self, data: bytes | memoryview, what: str) -> None:
        self.data = data
        self.pos = 0
        self.what = what

    def take(self, size: int) -> bytes | memoryview:
        if size < 0 or self.pos + size > len(self.data):
            raise BagError(f'corrupt MCAP {self.what} record (field runs past its end)')
        out = self.data[self.pos:self.pos + size]
        self.pos += size
        return out

    def unpack(self, fmt: str) -> tuple:
        size = struct.calcsize(fmt)
        return struct.unpack('<' + fmt, self.take(size))

    def string(self) -> str:
        (size,) = self.unpack('I')
        return bytes(self.take(size)).decode('utf-8', errors='replace')

    def bytes32(self) -> bytes:
        (size,) = self.unpack('I')
        return bytes(self.take(size))

    def map(self) -> dict[str, str]:
        (size,) = self.unpack('I')
        sub = Cursor(self.take(size), self.what)
        out = {}
        while sub.pos < size:
            key = sub.string()
            out[key] = sub.string()
        return out


def parse_schema(body: bytes | memoryview) -> Schema:
    """Parse a schema record body."""
    cur = Cursor(body, 'schema')
    (sid,) = cur.unpack('H')
    return Schema(sid, cur.string(), cur.string(), cur.bytes32())


def parse_channel(body: bytes | memoryview) -> Channel:
    """Parse a channel record body."""
    cur = Cursor(body, 'channel')
    cid, sid = cur.unpack('HH')
    return Channel(cid, sid, cur.string(), cur.string(), cur.map())


def parse_header(body: bytes | memoryview) -> tuple[str, str]:
    """Parse a header record body into (profile, library)."""
    cur = Cursor(body, 'header')
    return cur.string(), cur.string()


def decompress_chunk(body: bytes | memoryview) -> tuple[int, int, bytes]:
    """Return (start_time, end_time, uncompressed records) of a chunk record body."""
    cur = Cursor(body, 'chunk')
    start, end, size, crc = cur.unpack('QQQI')
    compression = cur.string()
    (length,) = cur.unpack('Q')
    payload = cur.take(length)
    if size > (1 << 32) or size > 1000 * max(len(payload), 1) + 4096:
        raise BagError(f'corrupt MCAP chunk (claims {size} uncompressed bytes)')
    try:
        # Never inflate more than the size the chunk claims (+1 to see that it lies): a
        # frame's own content size is not trusted, a few kB of zstd can claim gigabytes.
        if compression == 'zstd':
            with zstandard.ZstdDecompressor().stream_reader(bytes(payload)) as stream:
                raw = stream.read(size + 1)
        elif compression == 'lz4':
            import lz4.frame
            raw = lz4.frame.LZ4FrameDecompressor().decompress(bytes(payload),
                                                              max_length=size + 1)
        elif compression == '':
            raw = bytes(payload)
        else:
            raise BagError(f'unsupported MCAP chunk compression {compression!r}')
    except BagError:
        raise
    except Exception as exc:  # noqa: B902 - any decompressor failure means a corrupt chunk
        raise BagError(f'corrupt MCAP chunk ({compression}: {exc})') from None
    if len(raw) != size:
        raise BagError(f'corrupt MCAP chunk ({len(raw)} bytes, header says {size})')
    if crc and zlib.crc32(raw) != crc:
        raise BagError('corrupt MCAP chunk (CRC mismatch)')
    return start, end, raw


def iter_records(data: bytes | memoryview, start: int,
                 tolerant: bool) -> Iterator[tuple[int, int, memoryview]]:
    """
    Yield (opcode, offset, body) of the records in ``data`` from ``start``.

    A record that runs past the end raises BagError, or ends the iteration when tolerant.
    """
    view = memoryview(data)
    pos = start
    end = len(view)
    while pos < end:
        if pos + 9 > end:
            if tolerant:
                return
            raise BagError(f'MCAP file truncated (incomplete record at byte {pos})')
        opcode, length = _REC.unpack_from(view, pos)
        if length > end - pos - 9:
            if tolerant:
                return
            raise BagError(f'MCAP file truncated or corrupt (record at byte {pos} claims '
                           f'{length} bytes, {end - pos - 9} left)')
        yield opcode, pos, view[pos + 9:pos + 9 + length]
        pos += 9 + length
        if opcode == OP_FOOTER:
            return


def chunk_messages(raw: bytes) -> Iterator[tuple[int, int, int, memoryview]]:
    """Yield (channel_id, log_time, publish_time, data) of the messages in chunk records."""
    for opcode, _, body in iter_records(raw, 0, tolerant=False):
        if opcode == OP_MESSAGE:
            if len(body) < _MSG_HEAD.size:
                raise BagError('corrupt MCAP message record (too short)')
            cid, _, log_time, pub_time = _MSG_HEAD.unpack_from(body, 0)
            yield cid, log_time, pub_time, body[_MSG_HEAD.size:]


def open_bytes(path: str) -> bytes:
    """Read a whole file (bounded by its size, never by a length field)."""
    try:
        with open(path, 'rb') as stream:
            return stream.read()
    except OSError as exc:
        raise BagError(f'cannot read {path}: {exc.strerror}') from None


__all__ = ['McapWriter', 'Schema', 'Channel', 'iter_records', 'decompress_chunk',
           'chunk_messages', 'parse_schema', 'parse_channel', 'parse_header']
