"""
MCAP records on the ``mcap`` library, with the bounds a hostile file needs.

Every record body is parsed by ``mcap.records`` (``Schema.read``, ``Channel.read``,
``Chunk.read``, ``MessageIndex.read``, ``Footer.read``, ...) and every file is written by
``mcap.writer.Writer``. What stays hand-written here, and why the library cannot do it:

- ``iter_records`` frames the records of the data section (opcode, length) and hands each
  parser only its record's declared body. ``mcap.StreamReader`` parses the fields straight
  from the file stream: a lying string or data length inside a record reads, and
  allocates, into the records that follow, up to the end of the file (for the summary,
  which ``read_summary`` reads with the library's ``SeekingReader``, that is only the
  summary and the footer); and a truncated tail raises before the reader can say which
  records were complete, which a killed recording needs (``fsmc bag recover`` keeps every
  complete chunk).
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
from typing import Any, Iterator
import zlib

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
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
           'iter_records', 'parse', 'read_summary', 'record_at', 'summary_crc_ok']
