"""
Offline closed loop on a route, with the arrival phase.

The loop of :mod:`fsmc_ros.core.simulation` with the kinematic controller wrapped in
:class:`~fsmc_ros.core.arrival.GoalFollower`.

The run starts with the robot on the start of the route (plus an optional initial error)
and lasts until the robot has been at rest at the goal for ``path.settle_time``, or until
``path.goal_timeout`` after the reference has stopped, unless a duration is given.
"""

from __future__ import annotations

import dataclasses
from typing import Any
from collections.abc import Mapping

import numpy as np

from fsmc_ros.core.arrival import ArrivalStatus, GoalFollower
from fsmc_ros.core.disturbance import Disturbance
from fsmc_ros.core.kinematic import KinematicController
from fsmc_ros.core.limits import controller_limits
from fsmc_ros.core.mathlib import wrap_angle
from fsmc_ros.core.metrics import at_goal, first_settled, PATH_DEFINITIONS, path_metrics
from fsmc_ros.core.params import Config, PathParams
from fsmc_ros.core.path import PathReference
from fsmc_ros.core.plant import OdometryNoise
from fsmc_ros.core.simulation import (model_loop, SIGNALS, SimResult, step_count,
                                      TRUTH_SIGNALS)


@dataclasses.dataclass
class PathRun:
    """A closed-loop run on a route: the time series, the reference, the arrival status."""

    result: SimResult
    reference: PathReference
    status: ArrivalStatus

    def path_metrics(self) -> dict[str, Any]:
        """Path metrics (keys of :data:`~fsmc_ros.core.metrics.PATH_DEFINITIONS`)."""
        p = self.result.config.path
        ref = self.reference
        return path_metrics(self.result.data, ref.polyline(), ref.goal, ref.goal_yaw,
                            ref.duration, ref.length, p.goal_tolerance,
                            p.goal_speed_tolerance, p.yaw_goal_tolerance, p.settle_time,
                            p.goal_omega_tolerance)

    def metrics(self) -> dict[str, Any]:
        """Table 1 metrics of the run and the path metrics, one flat dict."""
        out = self.result.metrics()
        out.update(self.path_metrics())
        return out


def arrival_caps(config: Config) -> tuple[float, float]:
    """Speed [m/s] and turn rate [rad/s] caps of the arrival phase: the path's, in the limits."""
    frac = config.path.limit_fraction
    lim = controller_limits(config)
    v_cap = min(config.path.v_cruise or config.scenario.v_r, frac * lim.v_max)
    omega_cap = min(config.path.turn_rate_max, frac * lim.omega_max)
    return v_cap, omega_cap


def path_follower(config: Config, reference: PathReference) -> GoalFollower:
    """Build the kinematic controller of ``config`` wrapped for the route (tracking + arrival)."""
    kin = KinematicController(config.kinematic, config.fuzzy, controller_limits(config),
                              config.robot)
    return GoalFollower(kin, reference, config.path, *arrival_caps(config))


def settled_index(series: Mapping[str, np.ndarray], goal: tuple[float, float],
                  goal_yaw: float | None, end_time: float, path: PathParams) -> int | None:
    """
    Index of the sample at which a path run ends, as :func:`simulate_path` ends it.

    That is the first sample at t >= since + ``path.settle_time``, where ``since`` is the
    start of the run of samples (at t >= ``end_time`` [s], when the reference has stopped)
    over which :func:`~fsmc_ros.core.metrics.at_goal` holds for the measured ``t, x, y,
    theta, v`` (and ``omega``) of ``series``; None if the run never settles. A graph run on
    a route uses it to end where the offline run ends.
    """
    t = np.asarray(series['t'], dtype=float)
    dist = np.hypot(np.asarray(series['x']) - goal[0], np.asarray(series['y']) - goal[1])
    yaw_e = None
    if goal_yaw is not None:
        yaw_e = np.abs(wrap_angle(goal_yaw - np.asarray(series['theta'], dtype=float)))
    ok = at_goal(dist, series['v'], yaw_e, path.goal_tolerance, path.goal_speed_tolerance,
                 path.yaw_goal_tolerance, series.get('omega'),
                 path.goal_omega_tolerance) & (t >= end_time)
    settled = first_settled(t, ok, path.settle_time)
    return None if settled is None else settled[1]


def simulate_path(config: Config, reference: PathReference,
                  duration: float | None = None,
                  initial_error: tuple[float, float, float] = (0.0, 0.0, 0.0),
                  plant: Any = None) -> PathRun:
    """
    Run the closed loop of ``config`` on ``reference`` (see the module docstring).

    ``plant``: a MuJoCo plant for ``plant.model: mujoco`` (:func:`fsmc_ros.physics.
    simulate_path` passes it).
    """
    sc = config.scenario
    dt = sc.dt
    total = duration if duration is not None else reference.duration + config.path.goal_timeout
    n = step_count(total, dt)
    follower = path_follower(config, reference)
    dist = Disturbance(config.disturbance)
    noise = OdometryNoise(config.plant)
    refs = reference.evaluate(np.arange(n + 1) * dt)
    names = SIGNALS + TRUTH_SIGNALS if config.plant.has_truth else SIGNALS
    loop = model_loop(config, follower, dist, noise, refs, n, dt,
                      reference.initial_pose(initial_error), plant)
    rows = []
    for row in loop:
        rows.append(row)
        if duration is None and follower.status.reached_t is not None:
            break
    table = np.array(rows, dtype=float)
    data = {name: table[:, i].copy() for i, name in enumerate(names)}
    result = SimResult(data, config, reference.name, reference.form,
                       engine='interpreted' if plant is None else 'physics')
    return PathRun(result, reference, follower.status)


__all__ = ['arrival_caps', 'PATH_DEFINITIONS', 'PathRun', 'path_follower', 'settled_index',
           'simulate_path']
