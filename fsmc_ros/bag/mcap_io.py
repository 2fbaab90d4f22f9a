"""
MCAP records on the ``mcap`` library, with the bounds a hostile file needs.

Every record body is parsed by ``mcap.records`` (``Schema.read``, ``Channel.read``,
``Chunk.read``, ``MessageIndex.read``, ``Footer.read``, ...) and every file is written by
``mcap.writer.Writer``. What stays hand-written here, and why the library cannot do it:

- ``_RecordBounded`` is the stream ``stream_records`` gives the library's StreamReader:
  StreamReader parses a record's fields straight from the file stream, so a lying string
  or data length inside a record would read, and allocate, into the records that follow,
  up to the end of the file; this stream ends every read at its record's declared end.
  (The summary, read by ``read_summary`` with the library's ``SeekingReader``, needs no
  such stream: past it there is only the footer.) ``iter_records`` frames the records of
  a decompressed chunk the same way, for ``chunk_records``.
- ``decompress_chunk`` inflates at most the uncompressed size that the Chunk record declares
  (+1 byte to see a lie) and checks the CRC: the library's ``get_chunk_data_stream`` trusts
  the zstd frame's own content size and inflates lz4 without a bound, so a few kB chunk can
  allocate gigabytes.
- ``chunk_records`` yields the offset of each record inside a decompressed chunk: the
  columnar decoder (``arrays``) reads message records by offset, and ``breakup_chunk``
  returns records without them.
"""

from __future__ import annotations

import struct
from typing import Any
from collections.abc import Iterator
import zlib

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.stream_reader import StreamReader
from mcap.records import (Attachment, AttachmentIndex, Channel, Chunk, ChunkIndex, DataEnd,
                          Footer, Header, Message, MessageIndex, Metadata, MetadataIndex,
                          Schema, Statistics, SummaryOffset)
from mcap.summary import Summary
import numpy as np
import zstandard

from .errors import BagError

MAGIC = b'\x89MCAP0\r\n'
RECORD_HEAD = struct.Struct('<BQ')  # opcode u8, length u64
MESSAGE_HEAD = struct.Struct('<HIQQ')  # channel u16, sequence u32, log u64, publish u64
FOOTER_SIZE = 9 + 20  # a Footer record: head + summary_start, summary_offset_start, crc
INDEX_DTYPE = np.dtype([('log_time', '<u8'), ('offset', '<u8')])

_PARSERS: dict[int, Any] = {
    Opcode.HEADER: Header, Opcode.FOOTER: Footer, Opcode.SCHEMA: Schema,
    Opcode.CHANNEL: Channel, Opcode.MESSAGE: Message, Opcode.CHUNK: Chunk,
    Opcode.MESSAGE_INDEX: MessageIndex,
    Opcode.CHUNK_INDEX: ChunkIndex, Opcode.ATTACHMENT: Attachment,
    Opcode.ATTACHMENT_INDEX: AttachmentIndex, Opcode.STATISTICS: Statistics,
    Opcode.METADATA: Metadata, Opcode.METADATA_INDEX: MetadataIndex,
    Opcode.SUMMARY_OFFSET: SummaryOffset, Opcode.DATA_END: DataEnd,
}


class _Body:
    """A record body as the library's ReadDataStream source: a short read is an error."""

    def __init__(self, data: bytes | memoryview, what: str) -> None:
        self.data = data
        self.pos = 0
        self.what = what

    def read(self, size: int) -> bytes:
        if size < 0 or self.pos + size > len(self.data):
            raise BagError(f'corrupt MCAP {self.what} record (a field runs past its end)')
        out = bytes(self.data[self.pos:self.pos + size])
        self.pos += size
        return out


def parse(opcode: int, body: bytes | memoryview) -> Any:
    """Parse one record body with ``mcap.records``; None for an opcode it does not know."""
    cls = _PARSERS.get(opcode)
    if cls is None:
        return None
    name = Opcode(opcode).name.lower().replace('_', ' ')
    source = _Body(body, name)
    try:
        if cls is Message:
            if len(body) < MESSAGE_HEAD.size:
                raise BagError('corrupt MCAP message record (too short)')
            return Message.read(ReadDataStream(source), len(body))
        return cls.read(ReadDataStream(source))
    except BagError:
        raise
    except (UnicodeDecodeError, struct.error, ValueError) as exc:
        raise BagError(f'corrupt MCAP {name} record ({type(exc).__name__})') from None


def iter_records(data: bytes | memoryview, start: int,
                 tolerant: bool) -> Iterator[tuple[int, int, memoryview]]:
    """
    Yield (opcode, offset, body) of the records in ``data`` from ``start``, up to a Footer.

    A record that runs past the end raises BagError, or ends the iteration when tolerant.
    """
    view = memoryview(data)
    pos = start
    end = len(view)
    while pos < end:
        if pos + RECORD_HEAD.size > end:
            if tolerant:
                return
            raise BagError(f'MCAP file truncated (incomplete record at byte {pos})')
        opcode, length = RECORD_HEAD.unpack_from(view, pos)
        if length > end - pos - RECORD_HEAD.size:
            if tolerant:
                return
            raise BagError(f'MCAP file truncated or corrupt (record at byte {pos} claims '
                           f'{length} bytes, {end - pos - RECORD_HEAD.size} left)')
        body = view[pos + RECORD_HEAD.size:pos + RECORD_HEAD.size + length]
        yield opcode, pos, body
        pos += RECORD_HEAD.size + length
        if opcode == Opcode.FOOTER:
            return


def record_at(data: bytes | memoryview, offset: int, opcode: int) -> Any:
    """Parse the record at ``offset`` of a file (an index points there); check its opcode."""
    for found, _, body in iter_records(memoryview(data)[:], offset, tolerant=False):
        if found != opcode:
            break
        return parse(opcode, body)
    raise BagError(f'corrupt MCAP index (no {Opcode(opcode).name.lower()} record at byte '
                   f'{offset})')


def decompress_chunk(chunk: Chunk) -> bytes:
    """Return the uncompressed records of a Chunk; never inflate beyond its declared size."""
    size = chunk.uncompressed_size
    payload = chunk.data
    if size > (1 << 32) or size > 1000 * max(len(payload), 1) + 4096:
        raise BagError(f'corrupt MCAP chunk (claims {size} uncompressed bytes)')
    compression = chunk.compression
    try:
        # A frame's own content size is not trusted: a few kB of zstd can claim gigabytes.
        if compression == 'zstd':
            with zstandard.ZstdDecompressor().stream_reader(payload) as stream:
                raw = stream.read(size + 1)
        elif compression == 'lz4':
            import lz4.frame
            raw = lz4.frame.LZ4FrameDecompressor().decompress(payload, max_length=size + 1)
        elif compression == '':
            raw = payload
        else:
            raise BagError(f'unsupported MCAP chunk compression {compression!r}')
    except BagError:
        raise
    except Exception as exc:  # noqa: B902 - any decompressor failure means a corrupt chunk
        raise BagError(f'corrupt MCAP chunk ({compression}: {exc})') from None
    if len(raw) != size:
        raise BagError(f'corrupt MCAP chunk ({len(raw)} bytes, header says {size})')
    if chunk.uncompressed_crc and zlib.crc32(raw) != chunk.uncompressed_crc:
        raise BagError('corrupt MCAP chunk (CRC mismatch)')
    return raw


def chunk_records(raw: bytes) -> Iterator[tuple[int, int, memoryview]]:
    """Yield (opcode, offset, body) of the records inside a decompressed chunk."""
    return iter_records(raw, 0, tolerant=False)


def chunk_messages(raw: bytes) -> Iterator[tuple[int, int, int, memoryview]]:
    """Yield (channel_id, log_time, publish_time, data) of the messages in a chunk."""
    for opcode, _, body in chunk_records(raw):
        if opcode == Opcode.MESSAGE:
            if len(body) < MESSAGE_HEAD.size:
                raise BagError('corrupt MCAP message record (too short)')
            cid, _, log_time, pub_time = MESSAGE_HEAD.unpack_from(body, 0)
            yield cid, log_time, pub_time, body[MESSAGE_HEAD.size:]


class _RecordBounded:
    """
    A file as the input of the library's StreamReader, each read bounded by its record.

    StreamReader reads a record as opcode (1 byte), length (8 bytes), then the fields. This
    stream follows that order: a length that runs past the end of the file, and a field
    read past the end of its record, raise BagError instead of reading (and allocating)
    into what follows. ``record_start`` is the offset of the record being read.
    """

    def __init__(self, data: bytes | memoryview) -> None:
        self.data = data
        self.pos = 0
        self.end = 0
        self.expect = 'magic'
        self.record_start = 0

    def _take(self, size: int, limit: int) -> bytes:
        size = max(0, min(size, limit - self.pos))
        out = bytes(self.data[self.pos:self.pos + size])
        self.pos += size
        return out

    def read(self, size: int) -> bytes:
        if size < 0:
            raise BagError(f'corrupt MCAP record at byte {self.record_start} (negative size)')
        if self.expect == 'body' and self.pos >= self.end:
            self.expect = 'opcode'
        if self.expect == 'opcode' and size == 1:
            self.record_start = self.pos
            self.expect = 'length'
            return self._take(1, len(self.data))
        if self.expect == 'length' and size == 8:
            raw = self._take(8, len(self.data))
            if len(raw) == 8:
                (length,) = struct.unpack('<Q', raw)
                left = len(self.data) - self.pos
                if length > left:
                    raise BagError(f'MCAP file truncated or corrupt (record at byte '
                                   f'{self.record_start} claims {length} bytes, {left} left)')
                self.end = self.pos + length
                self.expect = 'body'
            return raw
        if self.expect == 'body':
            if self.pos + size > self.end:
                name = _opcode_name(self.data[self.record_start])
                raise BagError(f'corrupt MCAP {name} record at byte {self.record_start} '
                               '(a field runs past its end)')
            return self._take(size, self.end)
        self.expect = 'opcode'  # the magic, at the start and after the footer
        return self._take(size, len(self.data))


def _opcode_name(opcode: int) -> str:
    try:
        return Opcode(opcode).name.lower().replace('_', ' ')
    except ValueError:
        return f'0x{opcode:02x}'


def stream_records(data: bytes | memoryview, validate_crcs: bool) -> Iterator[tuple[int, Any]]:
    """
    Yield (offset, record) of a whole file, read by the library's StreamReader.

    Chunks come as Chunk records (decompress them with ``decompress_chunk``). A truncated
    or corrupt file ends in BagError after every complete record before the damage.
    """
    stream = _RecordBounded(data)
    reader = StreamReader(stream, emit_chunks=True, validate_crcs=validate_crcs,
                          record_size_limit=None)
    records = reader.records
    while True:
        try:
            record = next(records)
        except StopIteration:
            return
        except BagError:
            raise
        except (McapError, struct.error, UnicodeDecodeError, ValueError,
                OverflowError) as exc:
            text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise BagError(f'corrupt MCAP file near byte {stream.record_start} ({text})') \
                from None
        yield stream.record_start, record


def read_summary(stream: Any) -> Summary:
    """
    Return the summary section of a finished file, read by the library's SeekingReader.

    ``stream`` is the file's mmap: a read past its end returns what is left, so a lying
    field inside a summary record allocates at most the summary and footer that follow.
    """
    stream.seek(0)
    try:
        summary = SeekingReader(stream, record_size_limit=len(stream)).get_summary()
    except BagError:
        raise
    except (McapError, struct.error, UnicodeDecodeError, ValueError, KeyError,
            OverflowError) as exc:
        raise BagError(f'corrupt MCAP summary ({type(exc).__name__}: '
                       f'{str(exc).splitlines()[0] if str(exc) else "?"})') from None
    return summary if summary is not None else Summary()


def summary_crc_ok(data: bytes | memoryview, footer_offset: int, footer: Footer) -> bool:
    """Check the Footer's summary CRC (0 means not computed) over the summary section."""
    if not footer.summary_crc or not footer.summary_start:
        return True
    if footer.summary_start > footer_offset:
        return False
    # from the summary start up to the footer's summary_offset_start field, inclusive
    covered = memoryview(data)[footer.summary_start:footer_offset + 9 + 16]
    return zlib.crc32(covered) == footer.summary_crc


__all__ = ['MAGIC', 'Opcode', 'chunk_messages', 'chunk_records', 'decompress_chunk',
           'iter_records', 'parse', 'read_summary', 'record_at', 'stream_records',
           'summary_crc_ok']
