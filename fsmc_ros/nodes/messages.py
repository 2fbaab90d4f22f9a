"""
Messages <-> floats: stamps, headings, odometry, twists and the labelled arrays.

Labelled arrays. Every ``std_msgs/Float64MultiArray`` published by the package has one
dimension whose ``label`` lists the fields in data order, comma-separated, then ``@`` and the
stamp of the state the values belong to as ``<sec>.<nanosec, 9 digits>``, e.g.
``tau_r,tau_l@12.345000000`` (the text codec is :mod:`fsmc_ros.topics`). A plain consumer
reads ``data`` and ignores the label; the graph uses the stamp for the lockstep handshake (the
plant accepts the torques computed from the state it last published) and for time series of
``~/state``.
"""

from __future__ import annotations

import math
from typing import Any
from collections.abc import Iterable, Sequence

from builtin_interfaces.msg import Time as TimeMsg
from fsmc_ros.topics import format_label, NS_PER_S, parse_label
from nav_msgs.msg import Odometry
from std_msgs.msg import Float64MultiArray, MultiArrayDimension


class BadInput(ValueError):
    """An input message that is ignored; ``reason`` is a short key for /diagnostics."""

    def __init__(self, reason: str, detail: str = '') -> None:
        super().__init__(f'{reason}: {detail}' if detail else reason)
        self.reason = reason


def stamp_to_ns(stamp: Any) -> int:
    """Return a builtin_interfaces/Time as integer nanoseconds."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def ns_to_stamp(ns: int) -> TimeMsg:
    """Return integer nanoseconds as a builtin_interfaces/Time."""
    sec, nsec = divmod(int(ns), NS_PER_S)
    return TimeMsg(sec=sec, nanosec=nsec)


def seconds_to_ns(t: float) -> int:
    """Seconds [s] to the nearest integer nanosecond."""
    return int(round(t * NS_PER_S))


def ns_to_seconds(ns: int) -> float:
    """Integer nanoseconds to seconds [s] (exact for the step sizes of a run)."""
    return ns / NS_PER_S


def yaw_to_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """Planar heading [rad] to a unit quaternion (x, y, z, w) about +z (REP 103)."""
    return 0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)


def quaternion_to_yaw(x: float, y: float, z: float, w: float) -> float:
    """Heading [rad] in (-pi, pi] of a quaternion (rotation about +z of its projection)."""
    if x == 0.0 and y == 0.0:
        return 2.0 * math.atan2(z, w) if w >= 0.0 else 2.0 * math.atan2(-z, -w)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def require_finite(values: Iterable[float], what: str) -> None:
    """Raise :class:`BadInput` ``nan_or_inf`` if any value is NaN or infinite."""
    for v in values:
        if not math.isfinite(v):
            raise BadInput('nan_or_inf', f'{what} has a non-finite value')


def odometry_to_floats(msg: Odometry) -> tuple[float, float, float, float, float]:
    """
    Return (x [m], y [m], theta [rad], v [m/s], omega [rad/s]) of a nav_msgs/Odometry.

    The twist is the body-frame twist of ``child_frame_id`` (REP 105); a zero quaternion is
    rejected like a NaN, since it has no heading.
    """
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    tw = msg.twist.twist
    return odometry_values(p.x, p.y, q.x, q.y, q.z, q.w, tw.linear.x, tw.angular.z)


def odometry_values(x: float, y: float, qx: float, qy: float, qz: float, qw: float, v: float,
                    omega: float) -> tuple[float, float, float, float, float]:
    """
    Return (x, y, theta, v, omega) of an odometry's position [m], quaternion and twist.

    Raise :class:`BadInput` for a non-finite value or a zero quaternion (no heading).
    """
    require_finite((x, y, qx, qy, qz, qw, v, omega), 'odometry')
    if qx * qx + qy * qy + qz * qz + qw * qw < 1e-12:
        raise BadInput('nan_or_inf', 'zero quaternion')
    return x, y, quaternion_to_yaw(qx, qy, qz, qw), v, omega


def make_odometry(stamp_ns: int, frame_id: str, child_frame_id: str, x: float, y: float,
                  theta: float, v: float, omega: float) -> Odometry:
    """Build a nav_msgs/Odometry from a pose [m, m, rad] and body twist [m/s, rad/s]."""
    msg = Odometry()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x = float(x)
    msg.pose.pose.position.y = float(y)
    qx, qy, qz, qw = yaw_to_quaternion(float(theta))
    o = msg.pose.pose.orientation
    o.x, o.y, o.z, o.w = qx, qy, qz, qw
    msg.twist.twist.linear.x = float(v)
    msg.twist.twist.angular.z = float(omega)
    return msg


def twist_to_floats(twist: Any) -> tuple[float, float]:
    """Return (v [m/s], omega [rad/s]) of a geometry_msgs/Twist, rejecting NaN/inf."""
    v, w = twist.linear.x, twist.angular.z
    require_finite((v, w), 'twist')
    return v, w


def make_array(fields: Sequence[str], values: Sequence[float],
               stamp_ns: int | None = None) -> Float64MultiArray:
    """Build a labelled Float64MultiArray (see the module docstring)."""
    msg = Float64MultiArray()
    n = len(fields)
    msg.layout.dim = [MultiArrayDimension(label=format_label(fields, stamp_ns), size=n,
                                          stride=n)]
    msg.data = [float(v) for v in values]
    return msg


def array_stamp_ns(msg: Float64MultiArray) -> int | None:
    """Stamp [ns] carried by a labelled array, None if it carries none."""
    return parse_label(msg.layout.dim[0].label)[1] if msg.layout.dim else None


def array_fields(msg: Float64MultiArray) -> list[str]:
    """Field names of a labelled array (empty if unlabelled)."""
    return list(parse_label(msg.layout.dim[0].label)[0]) if msg.layout.dim else []
