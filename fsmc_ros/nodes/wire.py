"""
The control path's messages as serialized CDR: raw inputs read in place, outputs patched.

rclpy converts each message between C and Python when it takes or publishes one: for a
``nav_msgs/Odometry`` (two covariances of 36 doubles) that costs about 40 us here, more than
the control law itself, and a publish costs 4-5 us against about 1 us for the same message
as bytes. The controllers therefore take ``/odom`` and ``/reference`` raw (``raw=True``) and
read the few fields they use at their CDR offsets, and publish their commands and states as
bytes: each output is serialized once by rclpy with marker values (a template), the
markers' offsets found, and only those bytes rewritten at each step.

CDR here is what Fast DDS writes on this machine: XCDR1 little endian (encapsulation
``00 01``), every primitive aligned to its size from the end of the 4-byte header, strings
as a uint32 length (with the NUL) and the bytes. Anything else (a big-endian writer) is read
through rclpy's deserializer, so it is accepted, only slower.
"""

from __future__ import annotations

import struct
from typing import Any
from collections.abc import Sequence

from fsmc_ros.nodes.messages import (BadInput, make_array, odometry_to_floats, odometry_values,
                                     require_finite, stamp_to_ns, twist_to_floats)
from fsmc_ros.topics import format_label, NS_PER_S
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

HEADER = 4                      # [bytes] CDR encapsulation header
LITTLE_ENDIAN = b'\x00\x01'     # CDR_LE
_STAMP = struct.Struct('<iI')   # builtin_interfaces/Time: sec, nanosec
_UINT32 = struct.Struct('<I')
_POSE = struct.Struct('<7d')    # position x y z, orientation x y z w
_TWIST = struct.Struct('<6d')   # linear x y z, angular x y z
_DOUBLE = struct.Struct('<d')
# Marker values of the templates: doubles and a stamp no message of a run carries.
_MARKS = tuple(-1.2345678912345679e-301 * (k + 2) for k in range(16))
_MARK_SEC, _MARK_NSEC = -1_987_654_321, 987_654_321


def _align(pos: int, size: int) -> int:
    return HEADER + -(-(pos - HEADER) // size) * size


def _skip_string(data: Any, pos: int) -> int:
    (length,) = _UINT32.unpack_from(data, _align(pos, 4))
    return _align(pos, 4) + 4 + length


def stamp_of(data: bytes) -> int | None:
    """Return the stamp [ns] of a raw message that starts with a std_msgs/Header, or None."""
    if data[:2] != LITTLE_ENDIAN or len(data) < HEADER + 8:
        return None
    sec, nsec = _STAMP.unpack_from(data, HEADER)
    return sec * NS_PER_S + nsec


def read_odometry(data: bytes) -> tuple[int, tuple[float, float, float, float, float]]:
    """
    Return (stamp [ns], (x [m], y [m], theta [rad], v [m/s], omega [rad/s])) of a raw Odometry.

    The checks of :func:`fsmc_ros.nodes.messages.odometry_to_floats` apply; a truncated or
    otherwise unreadable message raises :class:`BadInput` ``malformed``.
    """
    if data[:2] != LITTLE_ENDIAN:
        msg = _deserialize(data, Odometry)
        return stamp_to_ns(msg.header.stamp), odometry_to_floats(msg)
    try:
        sec, nsec = _STAMP.unpack_from(data, HEADER)
        pos = _skip_string(data, HEADER + 8)     # header.frame_id
        pos = _skip_string(data, pos)            # child_frame_id
        pos = _align(pos, 8)
        x, y, _, qx, qy, qz, qw = _POSE.unpack_from(data, pos)
        vx, _, _, _, _, wz = _TWIST.unpack_from(data, pos + 8 * (7 + 36))
        if len(data) < pos + 8 * (7 + 36 + 6 + 36):   # the twist covariance is cut off
            raise struct.error
    except struct.error:
        raise BadInput('malformed', f'odometry of {len(data)} bytes') from None
    return sec * NS_PER_S + nsec, odometry_values(x, y, qx, qy, qz, qw, vx, wz)


def read_twist(data: bytes, stamped: bool) -> tuple[int | None, tuple[float, float]]:
    """
    Return (stamp [ns] or None, (v [m/s], omega [rad/s])) of a raw TwistStamped or Twist.

    The checks of :func:`fsmc_ros.nodes.messages.twist_to_floats` apply.
    """
    if data[:2] != LITTLE_ENDIAN:
        msg = _deserialize(data, TwistStamped if stamped else Twist)
        return ((stamp_to_ns(msg.header.stamp) if stamped else None),
                twist_to_floats(msg.twist if stamped else msg))
    try:
        stamp = None
        pos = HEADER
        if stamped:
            sec, nsec = _STAMP.unpack_from(data, HEADER)
            stamp = sec * NS_PER_S + nsec
            pos = _skip_string(data, HEADER + 8)   # header.frame_id
        vx, _, _, _, _, wz = _TWIST.unpack_from(data, _align(pos, 8))
    except struct.error:
        raise BadInput('malformed', f'twist of {len(data)} bytes') from None
    require_finite((vx, wz), 'twist')
    return stamp, (vx, wz)


def read_array(data: bytes) -> tuple[str, tuple[float, ...]]:
    """Return (label of the first dimension, or '', data) of a raw Float64MultiArray."""
    if data[:2] != LITTLE_ENDIAN:
        msg = _deserialize(data, Float64MultiArray)
        return (msg.layout.dim[0].label if msg.layout.dim else '',
                tuple(float(v) for v in msg.data))
    try:
        (dims,) = _UINT32.unpack_from(data, HEADER)
        pos = HEADER + 4
        label = ''
        for i in range(dims):
            (length,) = _UINT32.unpack_from(data, _align(pos, 4))
            start = _align(pos, 4) + 4
            if i == 0:
                label = bytes(data[start:start + max(length - 1, 0)]).decode('utf-8')
            pos = start + length + 8                  # size, stride
        (count,) = _UINT32.unpack_from(data, _align(pos, 4) + 4)   # after data_offset
        start = _align(_align(pos, 4) + 8, 8) if count else 0
        values = struct.unpack_from(f'<{count}d', data, start) if count else ()
    except (struct.error, UnicodeDecodeError):
        raise BadInput('malformed', f'array of {len(data)} bytes') from None
    return label, values


def _deserialize(data: bytes, kind: Any) -> Any:
    """Read a message that is not little-endian CDR through rclpy (BadInput if unreadable)."""
    try:
        return deserialize_message(data, kind)
    except Exception as exc:  # rclpy raises a bare RuntimeError for a bad buffer
        raise BadInput('malformed', f'{kind.__name__}: {exc}') from None


class _Template:
    """A message serialized once by rclpy, with the offsets of its marker values."""

    def __init__(self, msg: Any) -> None:
        self.buf = bytearray(serialize_message(msg))

    def find(self, pattern: bytes) -> int:
        """Return the offset of the one occurrence of ``pattern`` in the template."""
        at = self.buf.find(pattern)
        if at < 0 or self.buf.find(pattern, at + 1) >= 0:
            raise RuntimeError('wire template: a marker is missing or not unique')
        return at


class MessageWire:
    """
    A message as bytes with some fields refilled at each step (a template, see the module).

    Build it from a message whose fields to refill hold ``marks(n)`` in fill order and,
    if ``stamped``, whose stamp is ``mark_stamp(stamp)``; :meth:`fill` then writes the stamp
    and the n doubles and returns the message.
    """

    def __init__(self, msg: Any, doubles: int, stamped: bool) -> None:
        t = _Template(msg)
        self.buf = t.buf
        self.at = [t.find(_DOUBLE.pack(m)) for m in _MARKS[:doubles]]
        self.stamp_at = t.find(_STAMP.pack(_MARK_SEC, _MARK_NSEC)) if stamped else -1
        self.fill(0, *([0.0] * doubles))

    def fill(self, stamp_ns: int, *values: float) -> bytes:
        """Return the message with the stamp [ns] (if stamped) and the doubles in order."""
        buf = self.buf
        for at, v in zip(self.at, values):
            _DOUBLE.pack_into(buf, at, v)
        if self.stamp_at >= 0:
            _STAMP.pack_into(buf, self.stamp_at, *divmod(stamp_ns, NS_PER_S))
        return bytes(buf)


def marks(n: int) -> tuple[float, ...]:
    """Return the first ``n`` marker doubles of a template."""
    return _MARKS[:n]


def mark_stamp(stamp: Any) -> None:
    """Set a builtin_interfaces/Time to the marker stamp of a template."""
    stamp.sec, stamp.nanosec = _MARK_SEC, _MARK_NSEC


def twist_wire(stamped: bool, frame_id: str = '') -> MessageWire:
    """``/cmd_vel``: fill(stamp [ns], v [m/s], omega [rad/s]); TwistStamped or Twist."""
    msg: Any = TwistStamped() if stamped else Twist()
    twist = msg.twist if stamped else msg
    twist.linear.x, twist.angular.z = marks(2)
    if stamped:
        msg.header.frame_id = frame_id
        mark_stamp(msg.header.stamp)
    return MessageWire(msg, 2, stamped)


def odometry_wire(frame_id: str, child_frame_id: str) -> MessageWire:
    """nav_msgs/Odometry: fill(stamp, x, y, qx, qy, qz, qw, v, omega), the rest zero."""
    msg = Odometry()
    msg.header.frame_id, msg.child_frame_id = frame_id, child_frame_id
    mark_stamp(msg.header.stamp)
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    m = marks(8)
    p.x, p.y, q.x, q.y, q.z, q.w = m[:6]
    msg.twist.twist.linear.x, msg.twist.twist.angular.z = m[6:]
    return MessageWire(msg, 8, True)


def pose_wire(frame_id: str) -> MessageWire:
    """geometry_msgs/PoseStamped: fill(stamp, x, y, qx, qy, qz, qw)."""
    msg = PoseStamped()
    msg.header.frame_id = frame_id
    mark_stamp(msg.header.stamp)
    p, q = msg.pose.position, msg.pose.orientation
    p.x, p.y, q.x, q.y, q.z, q.w = marks(6)
    return MessageWire(msg, 6, True)


def clock_wire() -> MessageWire:
    """rosgraph_msgs/Clock: fill(stamp)."""
    msg = Clock()
    mark_stamp(msg.clock)
    return MessageWire(msg, 0, True)


def joint_wire(names: Sequence[str], effort: bool) -> MessageWire:
    """sensor_msgs/JointState of ``names``: fill(stamp, positions, velocities[, efforts])."""
    n = len(names)
    m = marks(3 * n)
    msg = JointState(name=list(names), position=list(m[:n]), velocity=list(m[n:2 * n]),
                     effort=list(m[2 * n:]) if effort else [])
    mark_stamp(msg.header.stamp)
    return MessageWire(msg, (3 if effort else 2) * n, True)


class ArrayWire:
    """A labelled Float64MultiArray (:mod:`fsmc_ros.nodes.messages`) of ``fields`` as bytes."""

    def __init__(self, fields: Sequence[str]) -> None:
        self.fields = tuple(fields)
        self._values = struct.Struct(f'<{len(self.fields)}d')
        self.buf = bytearray()
        self.label_at = self.label_len = self.data_at = -1

    def _build(self, label: bytes) -> None:
        msg = make_array(self.fields, [_MARKS[0]] + [0.0] * (len(self.fields) - 1))
        msg.layout.dim[0].label = label.decode()
        t = _Template(msg)
        self.buf = t.buf
        self.label_at, self.label_len = t.find(label), len(label)
        self.data_at = t.find(_DOUBLE.pack(_MARKS[0]))

    def fill(self, values: Sequence[float], stamp_ns: int | None = None) -> bytes:
        """Return the message with ``values`` (one per field) and the label's stamp [ns]."""
        label = format_label(self.fields, stamp_ns).encode()
        if len(label) != self.label_len:
            self._build(label)   # a stamp with one more digit of seconds: new offsets
        else:
            self.buf[self.label_at:self.label_at + self.label_len] = label
        self._values.pack_into(self.buf, self.data_at, *values)
        return bytes(self.buf)


__all__ = ['ArrayWire', 'clock_wire', 'joint_wire', 'marks', 'mark_stamp', 'MessageWire',
           'odometry_wire', 'pose_wire', 'read_array', 'read_odometry', 'read_twist', 'stamp_of',
           'twist_wire']
