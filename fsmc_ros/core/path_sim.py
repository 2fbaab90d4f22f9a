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
from typing import Any, Dict, Optional, Tuple

import numpy as np

from fsmc_ros.core.arrival import ArrivalStatus, GoalFollower
from fsmc_ros.core.disturbance import Disturbance
from fsmc_ros.core.dynamic import DynamicController
from fsmc_ros.core.kinematic import KinematicController
from fsmc_ros.core.metrics import PATH_DEFINITIONS, path_metrics
from fsmc_ros.core.params import Config
from fsmc_ros.core.path import PathReference
from fsmc_ros.core.plant import OdometryNoise, Plant
from fsmc_ros.core.simulation import closed_loop, SIGNALS, SimResult, step_count


@dataclasses.dataclass
class PathRun:
    """A closed-loop run on a route: the time series, the reference, the arrival status."""

    result: SimResult
    reference: PathReference
    status: ArrivalStatus

    def path_metrics(self) -> Dict[str, Any]:
        """Path metrics (keys of :data:`~fsmc_ros.core.metrics.PATH_DEFINITIONS`)."""
        p = self.result.config.path
        ref = self.reference
        return path_metrics(self.result.data, ref.polyline(), ref.goal, ref.goal_yaw,
                            ref.duration, ref.length, p.goal_tolerance,
                            p.goal_speed_tolerance, p.yaw_goal_tolerance)

    def metrics(self) -> Dict[str, Any]:
        """Table 1 metrics of the run and the path metrics, one flat dict."""
        out = self.result.metrics()
        out.update(self.path_metrics())
        return out


def path_follower(config: Config, reference: PathReference) -> GoalFollower:
    """Build the kinematic controller of ``config`` wrapped for the route (tracking + arrival)."""
    kin = KinematicController(config.kinematic, config.fuzzy, config.limits, config.robot)
    frac = config.path.limit_fraction
    v_cap = min(config.path.v_cruise or config.scenario.v_r, frac * config.limits.v_max)
    omega_cap = min(config.path.turn_rate_max, frac * config.limits.omega_max)
    return GoalFollower(kin, reference, config.path, v_cap, omega_cap)


def simulate_path(config: Config, reference: PathReference,
                  duration: Optional[float] = None,
                  initial_error: Tuple[float, float, float] = (0.0, 0.0, 0.0)) -> PathRun:
    """Run the closed loop of ``config`` on ``reference`` (see the module docstring)."""
    sc = config.scenario
    dt = sc.dt
    total = duration if duration is not None else reference.duration + config.path.goal_timeout
    n = step_count(total, dt)
    follower = path_follower(config, reference)
    dyn = DynamicController(config.dynamic, config.robot)
    dist = Disturbance(config.disturbance)
    plant = Plant(config.robot, config.plant, dist)
    noise = OdometryNoise(config.plant)
    plant.reset(*reference.initial_pose(initial_error))
    times = np.arange(n + 1) * dt
    rows = []
    settle = config.path.settle_time
    for row in closed_loop(follower, dyn, plant, dist, noise, reference.evaluate(times), n,
                           dt):
        rows.append(row)
        since = follower.status.settled_since
        if duration is None and since is not None and row[0] >= since + settle - 1e-12:
            break
    table = np.array(rows, dtype=float)
    data = {name: table[:, i].copy() for i, name in enumerate(SIGNALS)}
    result = SimResult(data, config, reference.name, reference.form)
    return PathRun(result, reference, follower.status)


__all__ = ['PATH_DEFINITIONS', 'PathRun', 'path_follower', 'simulate_path']
