"""
Fast columnar decoding of one topic into numpy arrays, for analysis.

Messages of one topic usually share their byte length and their string fields, so the
field offsets found by decoding the first message hold for all of them: the messages are
gathered into one (N, length) byte matrix per chunk and read through a structured dtype.
Messages whose layout differs fall back to the per-message decoder. The message records are
read by their offsets in the decompressed chunk (from the message indexes), not through
the mcap library, whose readers build one Python object per message: that per-message
cost is what this module exists to avoid (``fsmc bench --only bag_decode``).

Keys returned per type (times in s, lengths in m, angles in rad):

- every type: ``t`` (log time), ``publish_time``;
- nav_msgs/msg/Odometry: ``stamp``, ``x``, ``y``, ``yaw`` (from the quaternion),
  ``v`` (twist.linear.x) [m/s], ``omega`` (twist.angular.z) [rad/s];
- geometry_msgs/msg/TwistStamped: ``stamp``, ``v``, ``omega``; geometry_msgs/msg/Twist:
  ``v``, ``omega``;
- geometry_msgs/msg/PoseStamped: ``stamp``, ``x``, ``y``, ``yaw``;
- std_msgs/msg/Float64MultiArray: ``data`` (N, M) (rows padded with NaN when lengths differ)
  and ``labels`` (the dim labels of the first message, numpy str array);
- sensor_msgs/msg/JointState: ``stamp``, ``name`` (of the first message), ``position``,
  ``velocity``, ``effort`` (N, J), NaN-padded;
- rosgraph_msgs/msg/Clock: ``clock``;
- any other type: ``stamp`` when it has a header, and every numeric scalar field by its
  dotted path (``status.0.level``) when the layout is uniform.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from . import cdr
from .errors import BagError
from .msgdefs import fields_from_schema, fields_of, normalize_type
from .reader import BagReader, CDR

_REC_HEAD = 31  # opcode u8, length u64, channel u16, sequence u32, log u64, publish u64

_SCALARS = {
    'nav_msgs/msg/Odometry': {
        'stamp_sec': 'header.stamp.sec', 'stamp_nsec': 'header.stamp.nanosec',
        'x': 'pose.pose.position.x', 'y': 'pose.pose.position.y',
        'qx': 'pose.pose.orientation.x', 'qy': 'pose.pose.orientation.y',
        'qz': 'pose.pose.orientation.z', 'qw': 'pose.pose.orientation.w',
        'v': 'twist.twist.linear.x', 'omega': 'twist.twist.angular.z'},
    'geometry_msgs/msg/TwistStamped': {
        'stamp_sec': 'header.stamp.sec', 'stamp_nsec': 'header.stamp.nanosec',
        'v': 'twist.linear.x', 'omega': 'twist.angular.z'},
    'geometry_msgs/msg/Twist': {'v': 'linear.x', 'omega': 'angular.z'},
    'geometry_msgs/msg/PoseStamped': {
        'stamp_sec': 'header.stamp.sec', 'stamp_nsec': 'header.stamp.nanosec',
        'x': 'pose.position.x', 'y': 'pose.position.y',
        'qx': 'pose.orientation.x', 'qy': 'pose.orientation.y',
        'qz': 'pose.orientation.z', 'qw': 'pose.orientation.w'},
    'rosgraph_msgs/msg/Clock': {'clock_sec': 'clock.sec', 'clock_nsec': 'clock.nanosec'},
    'sensor_msgs/msg/JointState': {
        'stamp_sec': 'header.stamp.sec', 'stamp_nsec': 'header.stamp.nanosec'},
}
_ARRAYS = {
    'std_msgs/msg/Float64MultiArray': ('data',),
    'sensor_msgs/msg/JointState': ('position', 'velocity', 'effort'),
}


_ARANGE8 = np.arange(8)


def _u64_at(buf: np.ndarray, positions: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(buf[positions[:, None] + _ARANGE8]).view('<u8')[:, 0]


class _Columns:
    """Accumulates per-message columns (scalars and fixed-length arrays) in order."""

    def __init__(self) -> None:
        self.parts: dict[str, list[np.ndarray]] = {}

    def add(self, key: str, values: np.ndarray) -> None:
        self.parts.setdefault(key, []).append(values)


class _Plan:
    """
    Byte positions valid for every message with the same length and structure bytes.

    Only the bytes of the wanted fields and of the structure (length prefixes, strings) are
    gathered, into a compact (N, K) matrix read through a structured dtype.
    """

    def __init__(self, type_name: str, sample: bytes, resolver, wanted: set[str]) -> None:
        dec = cdr.layout(type_name, sample, resolver)
        self.first = dec.result
        self.length = len(sample)
        fields = [(p, o, d, c) for p, (o, d, c) in dec.fields.items()
                  if (p in wanted or (not wanted and c is None)) and c != 0]
        picks, names, formats, offsets = [], [], [], []
        pos = 0
        for path, offset, dtype, count in fields:
            size = dtype.itemsize * (count or 1)
            picks.append(np.arange(offset, offset + size))
            names.append(path)
            formats.append(dtype if count is None else (dtype, count))
            offsets.append(pos)
            pos += size
        struct_start = pos
        for offset, size in dec.structure:
            picks.append(np.arange(offset, offset + size))
            pos += size
        self.pick = np.concatenate(picks) if picks else np.zeros(0, np.int64)
        self.struct_cols = slice(struct_start, pos)
        self.struct_ref = np.frombuffer(sample, np.uint8)[self.pick[self.struct_cols]]
        self.dtype = np.dtype({'names': names, 'formats': formats, 'offsets': offsets,
                               'itemsize': max(pos, 1)})

    def matches(self, mat: np.ndarray) -> np.ndarray:
        if not len(self.struct_ref):
            return np.ones(len(mat), bool)
        return (mat[:, self.struct_cols] == self.struct_ref).all(axis=1)


def _flat_scalars(msg: Any, prefix: str = '') -> dict[str, Any]:
    out = {}
    if isinstance(msg, dict):
        for key, value in msg.items():
            out.update(_flat_scalars(value, f'{prefix}{key}.'))
    elif isinstance(msg, list):
        for i, value in enumerate(msg):
            out.update(_flat_scalars(value, f'{prefix}{i}.'))
    elif isinstance(msg, np.ndarray):
        out[prefix[:-1]] = msg
    elif isinstance(msg, (int, float, bool)):
        out[prefix[:-1]] = msg
    return out


def read_topic_arrays(bag: str | os.PathLike | BagReader, topic: str,
                      tolerant: bool = False) -> dict[str, np.ndarray]:
    """Decode every message of ``topic`` into column arrays (keys: see the module doc)."""
    return read_arrays(bag, [topic], tolerant)[topic]


def read_arrays(bag: str | os.PathLike | BagReader, topics: list[str] | None = None,
                tolerant: bool = False) -> dict[str, dict[str, np.ndarray]]:
    """Decode several topics (default: all) in one pass over the chunks; topic -> arrays."""
    reader = BagReader(bag, tolerant=tolerant) if isinstance(bag, (str, os.PathLike)) else bag
    try:
        # service-event topics and other encodings are listed by `bag info`, not decoded
        names = [n for n, t in reader.topics.items()
                 if not t.service and t.serialization_format == CDR] if topics is None \
            else list(topics)
        reader.check_decodable(names)
        decoders = {name: _TopicDecoder(reader, name) for name in names}
        by_channel = {}
        for name in names:
            for key in reader.topics[name].channel_ids:
                by_channel[key] = decoders[name]
        for file, buf, index in reader.chunk_buffers({k[1] for k in by_channel}):
            for cid, offsets in index.items():
                decoder = by_channel.get((file, cid))
                if decoder is not None:
                    decoder.add(buf, offsets)
        return {name: decoders[name].finish() for name in names}
    finally:
        if reader is not bag:
            reader.close()


class _TopicDecoder:
    """Collects one topic's messages chunk by chunk and decodes them in large batches."""

    BATCH_BYTES = 32 << 20

    def __init__(self, reader: BagReader, topic: str) -> None:
        info = reader.topics.get(topic)
        if info is None:
            raise BagError(f'{reader.path}: no topic {topic} in the bag '
                           f'(has {", ".join(sorted(reader.topics)) or "none"})')
        self.path = reader.path
        self.topic = topic
        self.type_name = normalize_type(info.type)
        try:
            defs = fields_from_schema(self.type_name, info.definition) \
                if info.definition else {}
        except BagError:
            defs = {}

        def resolver(name: str):
            return defs[name] if name in defs else fields_of(name)

        self.resolver = resolver
        self.plans: dict[int, _Plan] = {}
        self.pending: dict[int, list[tuple[np.ndarray, ...]]] = {}
        self.pending_bytes = 0
        self.rows: list[dict[str, Any]] = []
        self.wanted = set(_SCALARS.get(self.type_name, {}).values()) | set(
            _ARRAYS.get(self.type_name, ()))

    def add(self, buf: np.ndarray, offsets: np.ndarray) -> None:
        if len(offsets) and (offsets.min() < 0 or offsets.max() + _REC_HEAD > len(buf)) \
                or not (buf[offsets] == 5).all():
            raise BagError(f'{self.path}: corrupt message index in topic {self.topic}')
        lengths = _u64_at(buf, offsets + 1).astype(np.int64) - 22
        if (lengths < 4).any() or (offsets + _REC_HEAD + lengths > len(buf)).any():
            raise BagError(f'{self.path}: corrupt message record in topic {self.topic}')
        log_t = _u64_at(buf, offsets + 15)
        pub_t = _u64_at(buf, offsets + 23)
        first = int(lengths[0])
        groups = [first] if (lengths == first).all() else np.unique(lengths).tolist()
        for length in groups:
            sel = slice(None) if len(groups) == 1 else np.nonzero(lengths == length)[0]
            starts = offsets[sel] + _REC_HEAD
            plan = self.plans.get(int(length))
            if plan is None:
                sample = buf[int(starts[0]):int(starts[0]) + int(length)].tobytes()
                plan = self.plans[int(length)] = _Plan(self.type_name, sample,
                                                       self.resolver, self.wanted)
            mat = buf[starts[:, None] + plan.pick]
            self.pending.setdefault(int(length), []).append(
                (mat, log_t[sel], pub_t[sel], starts, buf))
            self.pending_bytes += mat.nbytes
        if self.pending_bytes > self.BATCH_BYTES:
            self._process()

    def _process(self) -> None:
        for length, parts in self.pending.items():
            mat = np.concatenate([p[0] for p in parts]) if len(parts) > 1 else parts[0][0]
            log_t = np.concatenate([p[1] for p in parts])
            pub_t = np.concatenate([p[2] for p in parts])
            plan = self.plans[length]
            ok = plan.matches(mat)
            good = np.nonzero(ok)[0]
            if len(good):
                rows = np.ascontiguousarray(mat if len(good) == len(mat) else mat[good])
                view = rows.view(plan.dtype)[:, 0]
                self.rows.append({'_order': log_t[good], '_pub': pub_t[good], '_plan': plan,
                                  '_cols': {n: view[n].copy() for n in view.dtype.names}})
            starts = np.concatenate([p[3] for p in parts])
            bufs = [b for p in parts for b in [p[4]] * len(p[3])] if not ok.all() else []
            for i in np.nonzero(~ok)[0]:
                start = int(starts[i])
                data = bufs[i][start:start + length].tobytes()
                msg = cdr.decode(self.type_name, data, self.resolver)
                self.rows.append({'_order': log_t[i:i + 1], '_pub': pub_t[i:i + 1],
                                  '_msg': msg})
        self.pending = {}
        self.pending_bytes = 0

    def finish(self) -> dict[str, np.ndarray]:
        self._process()
        return _assemble(self.type_name, self.rows)


def _column(rows: list[dict[str, Any]], path: str, width: int | None) -> np.ndarray:
    parts = []
    for row in rows:
        if '_cols' in row:
            if path in row['_cols']:
                col = row['_cols'][path]
            else:
                col = np.zeros((len(row['_order']), 0)) if width is not None \
                    else np.full(len(row['_order']), np.nan)
        else:
            value = _lookup(row['_msg'], path)
            col = np.asarray([value], dtype=float) if width is None \
                else np.asarray(value, dtype=float)[None, :]
        if width is not None:
            col = np.asarray(col, dtype=float).reshape(len(col), -1)
            if col.shape[1] < width:
                col = np.hstack([col, np.full((len(col), width - col.shape[1]), np.nan)])
        parts.append(np.asarray(col, dtype=float))
    if not parts:
        return np.zeros((0, width or 0)) if width is not None else np.zeros(0)
    return np.concatenate(parts)


def _lookup(msg: Any, path: str) -> Any:
    for part in path.split('.'):
        msg = msg[int(part)] if isinstance(msg, list) else msg[part]
    return msg


def _width(rows: list[dict[str, Any]], path: str) -> int:
    width = 0
    for row in rows:
        if '_cols' in row:
            if path in row['_cols']:
                col = row['_cols'][path]
                width = max(width, col.shape[1] if col.ndim > 1 else 1)
        else:
            width = max(width, len(_lookup(row['_msg'], path)))
    return width


def _first(rows: list[dict[str, Any]]) -> dict[str, Any]:
    row = rows[0]
    return row['_plan'].first if '_cols' in row else row['_msg']


def _assemble(type_name: str, rows: list[dict[str, Any]]) -> dict[str, np.ndarray]:
    order_ns = np.concatenate([r['_order'] for r in rows]) if rows else np.zeros(0, '<u8')
    pub_ns = np.concatenate([r['_pub'] for r in rows]) if rows else np.zeros(0, '<u8')
    perm = np.argsort(order_ns, kind='stable')
    out: dict[str, np.ndarray] = {'t': order_ns[perm] * 1e-9,
                                  'publish_time': pub_ns[perm] * 1e-9}
    if type_name in _SCALARS:
        cols = {k: _column(rows, p, None)[perm] for k, p in _SCALARS[type_name].items()}
        if 'stamp_sec' in cols:
            out['stamp'] = cols.pop('stamp_sec') + cols.pop('stamp_nsec') * 1e-9
        if 'clock_sec' in cols:
            out['clock'] = cols.pop('clock_sec') + cols.pop('clock_nsec') * 1e-9
        if 'qw' in cols:
            qx, qy, qz, qw = (cols.pop(k) for k in ('qx', 'qy', 'qz', 'qw'))
            out['yaw'] = np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        out.update(cols)
    for key in _ARRAYS.get(type_name, ()):
        out[key] = _column(rows, key, _width(rows, key))[perm]
    if type_name == 'std_msgs/msg/Float64MultiArray':
        first = _first(rows) if rows else {'layout': {'dim': []}}
        out['labels'] = np.array([d['label'] for d in first['layout']['dim']], dtype=str)
    elif type_name == 'sensor_msgs/msg/JointState':
        out['name'] = np.array(_first(rows)['name'] if rows else [], dtype=str)
    elif type_name not in _SCALARS and rows:
        first = _flat_scalars(_first(rows))
        if 'header.stamp.sec' in first:
            out['stamp'] = (_column(rows, 'header.stamp.sec', None)
                            + _column(rows, 'header.stamp.nanosec', None) * 1e-9)[perm]
        uniform = all('_cols' in r for r in rows) and len({r['_plan'] for r in rows}) == 1
        if uniform:
            for path, value in first.items():
                if not isinstance(value, np.ndarray):
                    out[path] = _column(rows, path, None)[perm]
    return out
