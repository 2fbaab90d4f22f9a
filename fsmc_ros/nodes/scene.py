"""
The live view's scene: reference path, robot trail and footprint, error vector, goal.

:class:`Scene` takes the raw (CDR) messages of ``/odom``, ``/reference``,
``/reference_path`` and ``/goal`` as they arrive (the fields it needs read in place,
:mod:`fsmc_ros.nodes.wire`; the latched paths deserialized, they come once) and renders the
same picture two ways: Foxglove's ``SceneUpdate`` and ``FrameTransform`` (the ``odom ->
base_link`` transform) for the WebSocket server, and a ``visualization_msgs/MarkerArray``
for RViz. Everything is in the ``odom`` frame (REP 105; paths in another frame are drawn as
given). The goal is ``/goal`` when the graph follows a route, else the last pose of the
reference path.
"""

from __future__ import annotations

from collections import deque
import math
from typing import Any

from foxglove.messages import (ArrowPrimitive, Color, CubePrimitive, FrameTransform,
                               LinePrimitive, Point3, Pose, Quaternion, SceneEntity,
                               SceneUpdate, SpherePrimitive, Timestamp, Vector3)
from fsmc_ros.nodes.messages import BadInput
from fsmc_ros.nodes.wire import read_odometry
from fsmc_ros.topics import NS_PER_S
from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import Path
from rclpy.serialization import deserialize_message
from visualization_msgs.msg import Marker, MarkerArray

FRAME = 'odom'
CHILD_FRAME = 'base_link'
TRAIL_SPACING = 0.01      # [m] a trail point at least this far from the previous one
LINE_WIDTH = 0.02         # [m]
# RGBA of each element
COLORS = {'reference_path': (0.2, 0.5, 1.0, 1.0), 'trail': (1.0, 0.55, 0.0, 1.0),
          'footprint': (0.3, 0.3, 0.3, 0.8), 'error': (0.9, 0.1, 0.1, 1.0),
          'goal': (0.1, 0.8, 0.2, 0.9)}
# the marker ids of the MarkerArray (one namespace per element)
MARKER_IDS = {name: i for i, name in enumerate(COLORS)}


def _yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation by ``yaw`` [rad] about z."""
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)


def _path_points(data: bytes) -> list[tuple[float, float]]:
    msg = deserialize_message(data, Path)
    return [(p.pose.position.x, p.pose.position.y) for p in msg.poses]


class Scene:
    """
    The state of the picture, updated from raw messages (:meth:`take`).

    ``trail_length``: the trail keeps the newest this many points; ``footprint``: (length,
    width) of the robot's box [m].
    """

    KINDS = ('odom', 'reference', 'reference_path', 'goal')

    def __init__(self, trail_length: int = 5000, footprint: tuple[float, float] = (0.4, 0.3)
                 ) -> None:
        self.trail: deque[tuple[float, float]] = deque(maxlen=int(trail_length))
        self.footprint = (float(footprint[0]), float(footprint[1]))
        self.pose: tuple[int, float, float, float] | None = None    # stamp [ns], x, y, theta
        self.reference: tuple[float, float] | None = None           # x_r, y_r [m]
        self.path: list[tuple[float, float]] = []
        self.goal: tuple[float, float] | None = None                # /goal [m]
        self.rejected = 0   # messages that could not be read

    def take(self, kind: str, data: bytes) -> None:
        """Update from one raw message of ``kind`` (one of :attr:`KINDS`)."""
        try:
            if kind == 'odom':
                stamp, (x, y, theta, _, _) = read_odometry(data)
                self.pose = (stamp, x, y, theta)
                if not self.trail or math.hypot(x - self.trail[-1][0],
                                                y - self.trail[-1][1]) >= TRAIL_SPACING:
                    self.trail.append((x, y))
            elif kind == 'reference':
                _, (x, y, _, _, _) = read_odometry(data)
                self.reference = (x, y)
            elif kind == 'reference_path':
                self.path = _path_points(data)
            elif kind == 'goal':
                p = deserialize_message(data, PoseStamped).pose.position
                self.goal = (p.x, p.y)
        except (BadInput, RuntimeError, ValueError):
            self.rejected += 1

    def goal_point(self) -> tuple[float, float] | None:
        """Return the goal: ``/goal``, else the end of the reference path, else None."""
        if self.goal is not None:
            return self.goal
        return self.path[-1] if self.path else None

    def error_vector(self) -> tuple[float, float, float, float] | None:
        """Return (x, y, x_r, y_r): from the robot to the reference point, or None."""
        if self.pose is None or self.reference is None:
            return None
        return self.pose[1], self.pose[2], self.reference[0], self.reference[1]

    # -- Foxglove

    def transform(self) -> FrameTransform | None:
        """Return the ``odom -> base_link`` transform of the newest pose, or None."""
        if self.pose is None:
            return None
        stamp, x, y, theta = self.pose
        qx, qy, qz, qw = _yaw_quaternion(theta)
        return FrameTransform(timestamp=_timestamp(stamp), parent_frame_id=FRAME,
                              child_frame_id=CHILD_FRAME, translation=Vector3(x=x, y=y, z=0.0),
                              rotation=Quaternion(x=qx, y=qy, z=qz, w=qw))

    def scene_update(self, stamp_ns: int) -> SceneUpdate:
        """Return the whole scene as one Foxglove ``SceneUpdate`` (entities replaced by id)."""
        ts = _timestamp(stamp_ns)
        entities = []

        def entity(name: str, **primitives: Any) -> None:
            entities.append(SceneEntity(timestamp=ts, frame_id=FRAME, id=name, **primitives))

        for name, points in (('reference_path', self.path), ('trail', list(self.trail))):
            if len(points) >= 2:
                entity(name, lines=[LinePrimitive(
                    thickness=LINE_WIDTH, color=_color(name),
                    points=[Point3(x=x, y=y, z=0.0) for x, y in points])])
        if self.pose is not None:
            _, x, y, theta = self.pose
            qx, qy, qz, qw = _yaw_quaternion(theta)
            length, width = self.footprint
            entity('footprint', cubes=[CubePrimitive(
                pose=Pose(position=Vector3(x=x, y=y, z=0.05),
                          orientation=Quaternion(x=qx, y=qy, z=qz, w=qw)),
                size=Vector3(x=length, y=width, z=0.1), color=_color('footprint'))])
        error = self.error_vector()
        if error is not None:
            x, y, x_r, y_r = error
            norm = math.hypot(x_r - x, y_r - y)
            qx, qy, qz, qw = _yaw_quaternion(math.atan2(y_r - y, x_r - x))
            head = min(0.05, 0.5 * norm)
            entity('error', arrows=[ArrowPrimitive(
                pose=Pose(position=Vector3(x=x, y=y, z=0.12),
                          orientation=Quaternion(x=qx, y=qy, z=qz, w=qw)),
                shaft_length=max(norm - head, 0.0), shaft_diameter=0.01, head_length=head,
                head_diameter=0.03, color=_color('error'))])
        goal = self.goal_point()
        if goal is not None:
            entity('goal', spheres=[SpherePrimitive(
                pose=Pose(position=Vector3(x=goal[0], y=goal[1], z=0.0),
                          orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)),
                size=Vector3(x=0.1, y=0.1, z=0.1), color=_color('goal'))])
        return SceneUpdate(entities=entities)

    # -- RViz

    def markers(self, stamp: Any) -> MarkerArray:
        """Return the scene as a ``MarkerArray`` in ``odom`` stamped ``stamp`` (a Time msg)."""
        out = MarkerArray()

        def marker(name: str, kind: int) -> Marker:
            m = Marker(ns=name, id=MARKER_IDS[name], type=kind, action=Marker.ADD)
            m.header.frame_id = FRAME
            m.header.stamp = stamp
            m.pose.orientation.w = 1.0
            m.color.r, m.color.g, m.color.b, m.color.a = COLORS[name]
            out.markers.append(m)
            return m

        for name, points in (('reference_path', self.path), ('trail', list(self.trail))):
            m = marker(name, Marker.LINE_STRIP)
            m.scale.x = LINE_WIDTH
            m.points = [Point(x=x, y=y, z=0.0) for x, y in points]
            if len(points) < 2:
                m.action = Marker.DELETE
        if self.pose is not None:
            _, x, y, theta = self.pose
            m = marker('footprint', Marker.CUBE)
            m.pose.position.x, m.pose.position.y, m.pose.position.z = x, y, 0.05
            o = m.pose.orientation
            o.x, o.y, o.z, o.w = _yaw_quaternion(theta)
            m.scale.x, m.scale.y, m.scale.z = self.footprint[0], self.footprint[1], 0.1
        error = self.error_vector()
        if error is not None:
            x, y, x_r, y_r = error
            m = marker('error', Marker.ARROW)   # an arrow by its start and end points
            m.points = [Point(x=x, y=y, z=0.12), Point(x=x_r, y=y_r, z=0.12)]
            m.scale.x, m.scale.y, m.scale.z = 0.01, 0.03, 0.05
        goal = self.goal_point()
        if goal is not None:
            m = marker('goal', Marker.SPHERE)
            m.pose.position.x, m.pose.position.y = goal
            m.scale.x = m.scale.y = m.scale.z = 0.1
        return out


def _timestamp(stamp_ns: int) -> Timestamp:
    sec, nsec = divmod(int(stamp_ns), NS_PER_S)
    return Timestamp(sec=sec, nsec=nsec)


def _color(name: str) -> Color:
    r, g, b, a = COLORS[name]
    return Color(r=r, g=g, b=b, a=a)


__all__ = ['CHILD_FRAME', 'COLORS', 'FRAME', 'MARKER_IDS', 'Scene']
