"""
CDR (XCDR1, little endian) codec for ROS 2 messages, in pure Python and numpy.

Decoded messages are plain nested dicts keyed by field name: scalars are Python
bool/int/float, strings are str, sequences and arrays of numeric primitives are 1-D numpy
arrays, sequences of strings or of messages are lists. ``encode`` accepts the same form
(lists are fine where arrays are returned); a missing field takes the .msg default or zero.
The bytes are identical to ``rclpy.serialization.serialize_message``.
"""

from __future__ import annotations

from collections.abc import Callable
import struct
from typing import Any

import numpy as np

from .errors import BagError
from .msgdefs import Field, fields_of, normalize_type, PRIMITIVES

ENCAPSULATION = b'\x00\x01\x00\x00'  # CDR, little endian
_HDR = len(ENCAPSULATION)
_NP = {'?': np.bool_, 'B': np.uint8, 'b': np.int8, 'h': np.int16, 'H': np.uint16,
       'i': np.int32, 'I': np.uint32, 'q': np.int64, 'Q': np.uint64, 'f': np.float32,
       'd': np.float64}
_U32 = struct.Struct('<I')

Resolver = Callable[[str], tuple[Field, ...]]


def _align(pos: int, size: int) -> int:
    # Alignment is relative to the payload, which starts after the encapsulation header.
    rem = (pos - _HDR) % size
    return pos + (size - rem) % size


def _scalar_default(field: Field) -> Any:
    if field.base in ('string', 'wstring'):
        return (field.default or '').strip('\'"')
    code = PRIMITIVES.get(field.base, (None,))[0]
    if code is None:
        return None
    if field.default is None:
        return False if code == '?' else 0
    if code == '?':
        return field.default.lower() == 'true'
    return float(field.default) if code in 'fd' else int(field.default, 0)


def zero_message(type_name: str, resolver: Resolver = fields_of) -> dict[str, Any]:
    """Return a message of the type with every field at its .msg default (or zero)."""
    out: dict[str, Any] = {}
    for field in resolver(normalize_type(type_name)):
        if field.array is not None:
            if field.base in PRIMITIVES:
                out[field.name] = np.zeros(max(field.array, 0),
                                           _NP[PRIMITIVES[field.base][0]])
            elif field.array > 0:
                out[field.name] = [_zero_element(field, resolver)
                                   for _ in range(field.array)]
            else:
                out[field.name] = []
        else:
            out[field.name] = _zero_element(field, resolver)
    return out


def _zero_element(field: Field, resolver: Resolver) -> Any:
    if field.base in PRIMITIVES or field.base in ('string', 'wstring'):
        return _scalar_default(field)
    return zero_message(field.base, resolver)


class _Encoder:
    def __init__(self, resolver: Resolver) -> None:
        self.resolver = resolver
        self.buf = bytearray(ENCAPSULATION)
        # Position in rclpy's serialized-size estimate, which can run ahead of the content;
        # rclpy's buffer has the estimated length, so the tail is padded up to it.
        self.calc = len(self.buf)

    def pad(self, size: int) -> None:
        pos = len(self.buf)
        self.buf += b'\x00' * (_align(pos, size) - pos)
        self.calc = _align(self.calc, size)

    def add(self, data: bytes) -> None:
        self.buf += data
        self.calc += len(data)

    def finish(self) -> bytes:
        return bytes(self.buf) + b'\x00' * max(self.calc - len(self.buf), 0)

    def string(self, value: str) -> None:
        raw = value.encode('utf-8') if isinstance(value, str) else bytes(value)
        self.pad(4)
        self.add(_U32.pack(len(raw) + 1) + raw + b'\x00')

    def message(self, type_name: str, msg: dict[str, Any]) -> None:
        fields = self.resolver(type_name)
        if not fields:
            # a structure with no fields is one uint8 in CDR (rosidl's placeholder member)
            self.add(b'\x00')
            return
        for field in fields:
            value = msg.get(field.name) if isinstance(msg, dict) else getattr(msg, field.name)
            if value is None:
                value = zero_message(type_name, self.resolver)[field.name]
            self.field(field, value)

    def field(self, field: Field, value: Any) -> None:
        base = field.base
        if field.array is not None:
            if field.array >= 0 and len(value) != field.array:
                raise BagError(f'field {field.name} needs {field.array} elements, '
                               f'got {len(value)}')
            if field.array < 0:
                self.pad(4)
                self.add(_U32.pack(len(value)))
            if base in PRIMITIVES:
                code, size = PRIMITIVES[base]
                if len(value):
                    self.pad(size)
                    self.add(np.asarray(value, dtype=_NP[code]).astype(
                        np.dtype(_NP[code]).newbyteorder('<')).tobytes())
                else:
                    # Fast CDR's size estimate aligns an empty sequence, its writer does not
                    self.calc = _align(self.calc, size)
            elif base in ('string', 'wstring'):
                for item in value:
                    self.string(item)
            else:
                for item in value:
                    self.message(base, item)
        elif base in PRIMITIVES:
            code, size = PRIMITIVES[base]
            self.pad(size)
            self.add(struct.pack('<' + code, value))
        elif base in ('string', 'wstring'):
            self.string(value)
        else:
            self.message(base, value)


def is_plain(type_name: str, resolver: Resolver = fields_of) -> bool:
    """Return True for a fixed-size type: no strings and no sequences, recursively."""
    for field in resolver(normalize_type(type_name)):
        if field.base in ('string', 'wstring') or (field.array is not None
                                                   and field.array < 0):
            return False
        if field.base not in PRIMITIVES and not is_plain(field.base, resolver):
            return False
    return True


def encode(type_name: str, msg: dict[str, Any], resolver: Resolver = fields_of) -> bytes:
    """Serialize a message dict of the given type to CDR bytes (with encapsulation header)."""
    type_name = normalize_type(type_name)
    enc = _Encoder(resolver)
    enc.message(type_name, msg)
    if is_plain(type_name, resolver):
        # rmw sizes the buffer of a fixed-size type with its payload rounded up to 4 bytes
        enc.calc = _align(max(enc.calc, len(enc.buf)), 4)
    return enc.finish()


class _Decoder:
    """Decoder that optionally records the byte layout of what it reads (for fast paths)."""

    def __init__(self, data: bytes, resolver: Resolver, record: bool = False) -> None:
        self.data = data
        self.pos = _HDR
        self.resolver = resolver
        self.record = record
        # path -> (offset, numpy dtype, count or None for a scalar)
        self.fields: dict[str, tuple[int, np.dtype, int | None]] = {}
        # byte ranges whose content fixes the layout: length prefixes and string bytes
        self.structure: list[tuple[int, int]] = []

    def need(self, size: int, what: str) -> None:
        if size < 0 or self.pos + size > len(self.data):
            raise BagError(f'CDR message truncated or corrupt while reading {what} '
                           f'(needs {size} bytes at offset {self.pos}, has {len(self.data)})')

    def u32(self, what: str) -> int:
        self.pos = _align(self.pos, 4)
        self.need(4, what)
        if self.record:
            self.structure.append((self.pos, 4))
        (value,) = _U32.unpack_from(self.data, self.pos)
        self.pos += 4
        return value

    def string(self, what: str) -> str:
        size = self.u32(what)
        self.need(size, what)
        if self.record:
            self.structure.append((self.pos, size))
        raw = self.data[self.pos:self.pos + max(size - 1, 0)]
        self.pos += size
        return raw.decode('utf-8', errors='replace')

    def message(self, type_name: str, path: str) -> dict[str, Any]:
        out: dict[str, Any] = {}
        fields = self.resolver(type_name)
        if not fields:
            self.need(1, path or type_name)  # the one uint8 of a structure with no fields
            if self.record:
                self.structure.append((self.pos, 1))
            self.pos += 1
            return out
        for field in fields:
            out[field.name] = self.field(field, f'{path}{field.name}')
        return out

    def field(self, field: Field, path: str) -> Any:
        base = field.base
        if field.array is not None:
            count = field.array if field.array >= 0 else self.u32(path)
            if base in PRIMITIVES:
                code, size = PRIMITIVES[base]
                if count:
                    self.pos = _align(self.pos, size)
                self.need(count * size, path)
                dtype = np.dtype(_NP[code]).newbyteorder('<')
                if self.record:
                    self.fields[path] = (self.pos, dtype, count)
                arr = np.frombuffer(self.data, dtype, count, self.pos).astype(_NP[code])
                self.pos += count * size
                return arr
            # every element takes at least one byte: a count beyond the data is corrupt
            self.need(count, path)
            if base in ('string', 'wstring'):
                return [self.string(path) for _ in range(count)]
            return [self.message(base, f'{path}.{i}.') for i in range(count)]
        if base in PRIMITIVES:
            code, size = PRIMITIVES[base]
            self.pos = _align(self.pos, size)
            self.need(size, path)
            if self.record:
                self.fields[path] = (self.pos, np.dtype(_NP[code]).newbyteorder('<'), None)
            (value,) = struct.unpack_from('<' + code, self.data, self.pos)
            self.pos += size
            return value
        if base in ('string', 'wstring'):
            return self.string(path)
        return self.message(base, path + '.')


def _check_header(data: bytes) -> None:
    if len(data) < _HDR or data[1] != 1 or data[0] != 0:
        raise BagError('not a little-endian CDR message (bad encapsulation header)')


def decode(type_name: str, data: bytes, resolver: Resolver = fields_of) -> dict[str, Any]:
    """Deserialize CDR bytes of the given type into a message dict."""
    data = bytes(data)
    _check_header(data)
    return _Decoder(data, resolver).message(normalize_type(type_name), '')


def layout(type_name: str, data: bytes, resolver: Resolver = fields_of) -> _Decoder:
    """
    Decode one message and return the decoder with its recorded layout.

    ``fields`` maps dotted paths (``pose.pose.position.x``, ``layout.dim.0.size``) to
    (offset, dtype, count) and ``structure`` lists the (offset, length) byte ranges that every
    message must share for the same offsets to hold.
    """
    data = bytes(data)
    _check_header(data)
    dec = _Decoder(data, resolver, record=True)
    dec.result = dec.message(normalize_type(type_name), '')
    return dec


def header_stamp_ns(data: bytes) -> int:
    """Return the header stamp (ns) read from the first 8 bytes after the CDR header."""
    sec, nanosec = struct.unpack_from('<iI', data, _HDR)
    return sec * 1_000_000_000 + nanosec


class RowEncoder:
    """
    Encode many messages of one layout at once: a sample's bytes, numeric fields replaced.

    The sample fixes every string and every sequence length, hence every offset
    (:func:`layout`). :meth:`encode_rows` writes each column given (a dotted path of a
    numeric field, one value per row, or (rows, count) for an array field) at its offset in
    a copy of the sample's bytes per row: each row is :func:`encode` of the sample with those
    fields set, byte for byte, at a copy's cost (``fsmc sim --out`` writes every step so).
    """

    def __init__(self, type_name: str, sample: dict[str, Any],
                 resolver: Resolver = fields_of) -> None:
        self.type_name = normalize_type(type_name)
        data = encode(self.type_name, sample, resolver)
        self.fields = layout(self.type_name, data, resolver).fields
        self.template = np.frombuffer(data, np.uint8)

    def encode_rows(self, columns: dict[str, Any], rows: int) -> list[bytes]:
        """Return the CDR bytes of ``rows`` messages, the ``columns`` set in each."""
        buf = np.tile(self.template, (rows, 1))
        for path, values in columns.items():
            if path not in self.fields:
                raise BagError(f'{self.type_name} has no numeric field {path!r}')
            offset, dtype, count = self.fields[path]
            width = dtype.itemsize * (1 if count is None else count)
            cells = np.ascontiguousarray(np.asarray(values).astype(dtype).reshape(rows, -1))
            if cells.shape[1] * dtype.itemsize != width:
                raise BagError(f'{self.type_name}.{path}: {cells.shape[1]} values a row, the '
                               f'layout holds {width // dtype.itemsize}')
            buf[:, offset:offset + width] = cells.view(np.uint8)
        return [row.tobytes() for row in buf]
