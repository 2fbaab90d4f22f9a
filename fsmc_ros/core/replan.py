"""
A new route while the reference moves: taking a planner's path over, holding a pose, anchoring.

The trajectory generator node receives routes at any time (a planner's nav_msgs/Path on
``plan``, doc/paths.md). Each one replaces the current reference from the reference's
present state, so the commanded velocity stays continuous and within the acceleration
limits:

- standing (v_r = 0): the route starts at the reference position, with a turn in place
  from theta_r to the curve's tangent;
- moving (v_r > 0): the route starts at the reference position with speed v_r, leaves it
  along theta_r (a clamped spline end), and first passes a *lead point* straight ahead at
  the braking distance max(v_r^2 / (2 a_max), ``MIN_LEAD``): there is room to stop before
  a turn in place if the route lies behind.

The planner's first poses start where the robot stands, which is near but not on the
reference: the poses up to the one nearest the start (or the lead point) are dropped, so the
route does not double back to them.

An empty route stops the robot: :class:`HeldPose` holds the reference's present pose with
v_r = omega_r = 0. :class:`AnchoredTrajectory` moves an analytic trajectory so that it starts
at a given pose (``scenario.anchor: start_pose``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from fsmc_ros.core.params import Config
from fsmc_ros.core.path import (MERGE_DISTANCE, PathError, PathReference,
                                path_reference_from_config, Waypoints, waypoints_from_arrays)
from fsmc_ros.core.trajectory import Reference

MIN_LEAD = 0.05    # [m] shortest lead point distance of a route taken over while moving
MOVING = 1e-6      # [m/s] a reference slower than this is standing


class HeldPose:
    """A reference that holds one pose at rest; the interface of a :class:`PathReference`."""

    name = 'hold'
    form = 'consistent'

    def __init__(self, x: float, y: float, theta: float) -> None:
        self.goal = (float(x), float(y))
        self.goal_yaw: float | None = None
        self.theta = float(theta)  # [rad]
        self.duration = 0.0        # [s] at rest from the start
        self.length = 0.0          # [m]

    def evaluate(self, t: Any) -> Reference:
        """Hold the pose at any t [s] (float or array)."""
        if isinstance(t, np.ndarray):
            zero = np.zeros_like(t, dtype=float)
            return Reference(zero + self.goal[0], zero + self.goal[1], zero + self.theta,
                             zero, zero, zero, zero)
        return Reference(self.goal[0], self.goal[1], self.theta, 0.0, 0.0, 0.0, 0.0)

    def polyline(self) -> np.ndarray:
        """Return the held point as a one-vertex curve (1, 2) [m]."""
        return np.array([self.goal])

    def initial_pose(self, offsets: tuple[float, float, float]) -> tuple[float, float, float]:
        """Robot pose at t = 0: the held pose minus the world-frame offsets."""
        return (self.goal[0] - offsets[0], self.goal[1] - offsets[1], self.theta - offsets[2])

    def describe(self) -> str:
        """One line naming the held pose."""
        return f'hold ({self.goal[0]:.3f}, {self.goal[1]:.3f}) at rest'


Route = PathReference | HeldPose


def _nearest(xy: np.ndarray, point: np.ndarray) -> int:
    return int(np.argmin(np.hypot(xy[:, 0] - point[0], xy[:, 1] - point[1])))


def takeover_waypoints(plan: Waypoints, current: Reference, accel_max: float) -> Waypoints:
    """
    Waypoints of ``plan`` as followed from the reference state ``current``.

    ``accel_max`` [m/s^2] sets the lead distance while moving (module docstring). Raises
    :class:`PathError` when nothing of the plan is left beyond the start.
    """
    start = np.array([float(current.x_r), float(current.y_r)])
    v = float(current.v_r)
    head = [start]
    anchor = start
    if v > MOVING:
        lead = max(v * v / (2.0 * accel_max), MIN_LEAD)
        th = float(current.theta_r)
        anchor = start + lead * np.array([math.cos(th), math.sin(th)])
        head.append(anchor)
    xy = plan.xy
    keep = min(_nearest(xy, anchor) + 1, len(xy) - 1)  # the goal always stays
    rest = xy[keep:]
    if math.hypot(*(rest[-1] - anchor)) < MERGE_DISTANCE and len(head) > 1:
        rest = rest[:0]  # the goal is the lead point: stop there
    pts = np.vstack(head + [rest])
    n_head = len(head)
    yaw = np.concatenate((np.full(n_head, np.nan), plan.yaw[keep:keep + len(rest)]))
    v_col = np.concatenate((np.full(n_head, np.nan), plan.v[keep:keep + len(rest)]))
    return waypoints_from_arrays(pts, yaw, v_col, plan.frame_id, plan.frame_id, plan.source)


def route_from_plan(plan: Waypoints | None, current: Reference, config: Config) -> Route:
    """
    Build the reference that replaces ``current`` [its state at the switch] for ``plan``.

    ``plan`` None (an empty path) gives a :class:`HeldPose` at the present reference pose.
    A plan whose remaining part collapses onto the start also holds that pose when standing.
    Raises :class:`PathError` for a route that cannot be parameterized.
    """
    x_r, y_r, theta_r = float(current.x_r), float(current.y_r), float(current.theta_r)
    if plan is None:
        return HeldPose(x_r, y_r, theta_r)
    v = float(current.v_r)
    a_max = min(config.path.accel_max, config.path.limit_fraction * config.limits.accel_v_max)
    try:
        wps = takeover_waypoints(plan, current, a_max)
    except PathError:
        if v <= MOVING:
            return HeldPose(x_r, y_r, theta_r)
        raise
    return path_reference_from_config(wps, config, start_yaw=theta_r,
                                      start_speed=v if v > MOVING else 0.0)


class AnchoredTrajectory:
    """
    A trajectory moved rigidly so that its pose at t = 0 is ``pose`` (x [m], y [m], theta [rad]).

    Positions are rotated about the curve's start by theta - theta_r(0) and translated;
    headings shift by the same angle; velocities and their derivatives are unchanged.
    """

    def __init__(self, trajectory: Any, pose: tuple[float, float, float]) -> None:
        self.trajectory = trajectory
        self.name = trajectory.name
        self.form = trajectory.form
        start = trajectory.evaluate(0.0)
        self.origin = (float(start.x_r), float(start.y_r))
        self.pose = tuple(float(p) for p in pose)
        self.rotation = self.pose[2] - float(start.theta_r)  # [rad]

    def evaluate(self, t: Any) -> Reference:
        """Evaluate the moved reference at time t [s] (float or array)."""
        ref = self.trajectory.evaluate(t)
        c, s = math.cos(self.rotation), math.sin(self.rotation)
        dx, dy = ref.x_r - self.origin[0], ref.y_r - self.origin[1]
        return Reference(self.pose[0] + c * dx - s * dy, self.pose[1] + s * dx + c * dy,
                         ref.theta_r + self.rotation, ref.v_r, ref.omega_r, ref.v_r_dot,
                         ref.omega_r_dot)

    def initial_pose(self, offsets: tuple[float, float, float]) -> tuple[float, float, float]:
        """Robot pose at t = 0: reference pose minus the world-frame offsets."""
        ref = self.evaluate(0.0)
        return (ref.x_r - offsets[0], ref.y_r - offsets[1], ref.theta_r - offsets[2])

    def describe(self) -> str:
        """One line naming the trajectory and its anchor."""
        x, y, th = self.pose
        return f'{self.trajectory.describe()} from ({x:.3f}, {y:.3f}, {th:.3f} rad)'


__all__ = ['AnchoredTrajectory', 'HeldPose', 'MIN_LEAD', 'Route', 'route_from_plan',
           'takeover_waypoints']
