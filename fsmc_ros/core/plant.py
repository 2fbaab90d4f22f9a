"""
The simulated robot: disturbed kinematics (eq. 3) and dynamics (eq. 40), integrated by RK4.

State (x, y, theta, v, omega, phi_r, phi_l): pose [m, m, rad], body velocities [m/s, rad/s]
and wheel angles [rad]. Input: wheel torques (tau_r, tau_l) [N*m], held over the step.

    x' = cos(theta) (v + dv),  y' = sin(theta) (v + dv),  theta' = omega + d_omega  (3)
    M V' = beta tau + R(t),    M = diag(m, I),  beta = (1/R_a) [[1, 1], [L, -L]]     (40)
    phi_r' = (v + L omega) / R_a,  phi_l' = (v - L omega) / R_a                       (1)-(2)

The true m and I may differ from the nominal ones (``plant.mass_scale``, ``inertia_scale``).
"""

from __future__ import annotations

import math
from typing import Any, Tuple

import numpy as np

from fsmc_ros.core.disturbance import Disturbance
from fsmc_ros.core.mathlib import ARRAY, SCALAR
from fsmc_ros.core.params import PlantParams, RobotParams

State = Tuple[Any, Any, Any, Any, Any, Any, Any]


def wheel_speeds(v: Any, omega: Any, robot: RobotParams) -> Tuple[Any, Any]:
    """Wheel angular speeds (right, left) [rad/s] from body velocities, eq. (1)-(2)."""
    return ((v + robot.half_track * omega) / robot.wheel_radius,
            (v - robot.half_track * omega) / robot.wheel_radius)


class Plant:
    """Disturbed differential-drive robot; ``step(t, dt, tau_r, tau_l)`` advances it by dt."""

    def __init__(self, robot: RobotParams = RobotParams(), params: PlantParams = PlantParams(),
                 disturbance: Disturbance = None, batch: bool = False,
                 mass: Any = None, inertia: Any = None) -> None:
        self.robot = robot
        self.params = params
        self.disturbance = disturbance if disturbance is not None else Disturbance()
        self.lib = ARRAY if batch else SCALAR
        # True model; arrays allowed in a batch (one value per run).
        self.mass = robot.mass * params.mass_scale if mass is None else mass
        self.inertia = robot.inertia * params.inertia_scale if inertia is None else inertia
        self.substeps = int(params.substeps)
        self.state: State = (0.0,) * 7

    def reset(self, x: Any, y: Any, theta: Any, v: Any = 0.0, omega: Any = 0.0) -> None:
        """Place the robot at a pose [m, m, rad] with body velocities [m/s, rad/s]."""
        zero = 0.0 * x
        self.state = (x, y, theta, v + zero, omega + zero, zero, zero)

    def derivative(self, t: Any, s: State, tau_r: Any, tau_l: Any) -> State:
        """Right-hand side f(t, state, tau) of eq. (3), (40) and (1)-(2)."""
        return self._rhs(t, s[2], s[3], s[4], (tau_r + tau_l) / self.robot.wheel_radius,
                         self.robot.half_track * (tau_r - tau_l) / self.robot.wheel_radius)

    def _rhs(self, t: Any, theta: Any, v: Any, omega: Any, force: Any,
             moment: Any) -> State:
        lib = self.lib
        dv, domega, r_v, r_omega = self.disturbance(t)
        ra, half = self.robot.wheel_radius, self.robot.half_track
        vd = v + dv
        return (lib.cos(theta) * vd, lib.sin(theta) * vd, omega + domega,
                (force + r_v) / self.mass, (moment + r_omega) / self.inertia,
                (v + half * omega) / ra, (v - half * omega) / ra)

    def _rhs_free(self, t: Any, theta: Any, v: Any, omega: Any, force: Any,
                  moment: Any) -> State:
        # _rhs where every disturbance is zero, without evaluating them.
        lib = self.lib
        ra, half = self.robot.wheel_radius, self.robot.half_track
        return (lib.cos(theta) * v, lib.sin(theta) * v, omega, force / self.mass,
                moment / self.inertia, (v + half * omega) / ra, (v - half * omega) / ra)

    def step(self, t: float, dt: float, tau_r: Any, tau_l: Any) -> State:
        """Integrate over [t, t + dt] with RK4 sub-steps, torques held; return the new state."""
        x, y, th, v, w, pr, pl = self.state
        ra = self.robot.wheel_radius
        force = (tau_r + tau_l) / ra                          # [N]
        moment = self.robot.half_track * (tau_r - tau_l) / ra  # [N*m]
        f = self._rhs
        if self.lib is SCALAR:
            # Outside the disturbance windows the terms are exactly zero: skip evaluating them.
            start = getattr(self.disturbance, 'start', -math.inf)
            end = getattr(self.disturbance, 'end', math.inf)
            if t + dt <= start or t >= end:
                f = self._rhs_free
        h = dt / self.substeps
        h2, h6 = 0.5 * h, h / 6.0
        for i in range(self.substeps):
            t0 = t + i * h
            a = f(t0, th, v, w, force, moment)
            b = f(t0 + h2, th + h2 * a[2], v + h2 * a[3], w + h2 * a[4], force, moment)
            c = f(t0 + h2, th + h2 * b[2], v + h2 * b[3], w + h2 * b[4], force, moment)
            d = f(t0 + h, th + h * c[2], v + h * c[3], w + h * c[4], force, moment)
            x = x + h6 * (a[0] + 2.0 * b[0] + 2.0 * c[0] + d[0])
            y = y + h6 * (a[1] + 2.0 * b[1] + 2.0 * c[1] + d[1])
            th = th + h6 * (a[2] + 2.0 * b[2] + 2.0 * c[2] + d[2])
            v = v + h6 * (a[3] + 2.0 * b[3] + 2.0 * c[3] + d[3])
            w = w + h6 * (a[4] + 2.0 * b[4] + 2.0 * c[4] + d[4])
            pr = pr + h6 * (a[5] + 2.0 * b[5] + 2.0 * c[5] + d[5])
            pl = pl + h6 * (a[6] + 2.0 * b[6] + 2.0 * c[6] + d[6])
        self.state = (x, y, th, v, w, pr, pl)
        return self.state

    def wheel_speeds(self) -> Tuple[Any, Any]:
        """Return the current wheel angular speeds (right, left) [rad/s]."""
        return wheel_speeds(self.state[3], self.state[4], self.robot)


class OdometryNoise:
    """Seeded Gaussian noise on the measured pose (x, y, theta), one draw per control step."""

    def __init__(self, params: PlantParams, size: Any = None) -> None:
        self.sigma_xy = float(params.odom_noise_xy)
        self.sigma_theta = float(params.odom_noise_theta)
        self.enabled = self.sigma_xy > 0.0 or self.sigma_theta > 0.0
        self._rng = np.random.default_rng(int(params.noise_seed))
        self._size = size

    def sample(self) -> Tuple[Any, Any, Any]:
        """Next (dx [m], dy [m], dtheta [rad])."""
        if not self.enabled:
            return 0.0, 0.0, 0.0
        n = self._rng.standard_normal((3,) if self._size is None else (3, self._size))
        if self._size is None:
            return (self.sigma_xy * float(n[0]), self.sigma_xy * float(n[1]),
                    self.sigma_theta * float(n[2]))
        return self.sigma_xy * n[0], self.sigma_xy * n[1], self.sigma_theta * n[2]
