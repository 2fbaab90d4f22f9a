"""
The simulated robot: disturbed kinematics (eq. 3) and dynamics (eq. 40), integrated by RK4.

State (x, y, theta, v, omega, phi_r, phi_l): pose [m, m, rad], body velocities [m/s, rad/s]
and wheel angles [rad]. Input: wheel torques (tau_r, tau_l) [N*m], held over the step.

    x' = cos(theta) (v + dv),  y' = sin(theta) (v + dv),  theta' = omega + d_omega  (3)
    M V' = beta tau + R(t),    M = diag(m, I),  beta = (1/R_a) [[1, 1], [L, -L]]     (40)
    phi_r' = (v + L omega) / R_a,  phi_l' = (v - L omega) / R_a                       (1)-(2)

The true m and I may differ from the nominal ones (``plant.mass_scale``, ``inertia_scale``).
One step is :func:`torque_plant_step`, shared by the interpreted plant and the compiled loop.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from fsmc_ros.core.disturbance import Disturbance, disturbance_value
from fsmc_ros.core.mathlib import jitable, SCALAR
from fsmc_ros.core.params import PlantParams, RobotParams

State = tuple[Any, Any, Any, Any, Any, Any, Any]
_ZERO = (0.0, 0.0, 0.0, 0.0)
# Disturbance modes of torque_plant_step: evaluate; evaluate and record; replay a record.
EVALUATE, RECORD, REPLAY = 0, 1, 2


@jitable
def trace_store(trace: Any, k: int, slot: int, d: Any) -> None:
    """Store the disturbance values ``d`` (4) in ``trace[k, slot]``."""
    trace[k, slot, 0], trace[k, slot, 1], trace[k, slot, 2], trace[k, slot, 3] = d


@jitable
def trace_load(trace: Any, k: int, slot: int) -> tuple[Any, Any, Any, Any]:
    """Return the disturbance values stored in ``trace[k, slot]``."""
    return trace[k, slot, 0], trace[k, slot, 1], trace[k, slot, 2], trace[k, slot, 3]


@jitable
def wheel_speeds(v: Any, omega: Any, robot: RobotParams) -> tuple[Any, Any]:
    """Wheel angular speeds (right, left) [rad/s] from body velocities, eq. (1)-(2)."""
    return ((v + robot.half_track * omega) / robot.wheel_radius,
            (v - robot.half_track * omega) / robot.wheel_radius)


@jitable
def torque_rhs(theta: Any, v: Any, omega: Any, force: Any, moment: Any, disturbed: bool,
               d: Any, robot: Any, mass: Any, inertia: Any, lib: Any = SCALAR) -> State:
    """
    Right-hand side of eq. (3), (40) and (1)-(2) for force [N] and moment [N*m].

    ``d`` = (dv, d_omega, R_v, R_omega) at the time of the evaluation
    (:func:`disturbance_value`); with ``disturbed`` False every disturbance is zero and
    left out.
    """
    ra, half = robot.wheel_radius, robot.half_track
    if not disturbed:
        return (lib.cos(theta) * v, lib.sin(theta) * v, omega, force / mass,
                moment / inertia, (v + half * omega) / ra, (v - half * omega) / ra)
    dv, domega, r_v, r_omega = d
    vd = v + dv
    return (lib.cos(theta) * vd, lib.sin(theta) * vd, omega + domega,
            (force + r_v) / mass, (moment + r_omega) / inertia,
            (v + half * omega) / ra, (v - half * omega) / ra)


@jitable
def torque_plant_step(state: State, t: float, dt: float, tau_r: Any, tau_l: Any, robot: Any,
                      mass: Any, inertia: Any, substeps: int, table: Any, omegas: Any,
                      phases: Any, start: float, end: float, t_known: float, d_known: Any,
                      trace: Any = None, k: int = 0, mode: int = EVALUATE,
                      wheel_angles: bool = True, lib: Any = SCALAR) -> tuple[State, float, Any]:
    """
    Integrate over [t, t + dt] with RK4 sub-steps, torques held.

    ``table`` .. ``end`` are the arguments of :func:`disturbance_value`; ``d_known`` is its
    value at ``t_known`` (not evaluated again; nan: none known). Return the new state and
    the last time the disturbance was evaluated at with its value (the next step's t, as a
    rule, so that the caller need not evaluate it again).

    ``mode`` (the compiled loop): RECORD also stores the values of sub-step i of step ``k``
    in ``trace[k, 3 i .. 3 i + 2]``, REPLAY reads them from there instead of evaluating
    them: the disturbance is a function of t alone, so a trace recorded by one run serves
    every run of the same disturbance (the laws of a study), bit for bit.

    ``wheel_angles`` False leaves phi_r, phi_l as they are (the compiled loop, when neither
    is recorded: nothing else reads them, and the other states are the same bit for bit).
    """
    x, y, th, v, w, pr, pl = state
    ra = robot.wheel_radius
    force = (tau_r + tau_l) / ra                     # [N]
    moment = robot.half_track * (tau_r - tau_l) / ra  # [N*m]
    # Outside the disturbance windows the terms are exactly zero: skip evaluating them.
    on = not (t + dt <= start or t >= end)
    h = dt / substeps
    h2, h6 = 0.5 * h, h / 6.0
    zero = (0.0, 0.0, 0.0, 0.0)
    d0, d1, d2 = zero, zero, zero
    t2 = t
    for i in range(substeps):
        t0 = t + i * h
        t2 = t0 + h
        if on and mode == REPLAY:
            d0, d1, d2 = (trace_load(trace, k, 3 * i), trace_load(trace, k, 3 * i + 1),
                          trace_load(trace, k, 3 * i + 2))
            t_known, d_known = t2, d2
        elif on:
            # RK4 asks for t0, t0 + h/2 (twice) and t0 + h: each evaluated once.
            if t0 == t_known:
                d0 = d_known
            else:
                d0 = disturbance_value(table, omegas, phases, start, end, t0, lib)
            d1 = disturbance_value(table, omegas, phases, start, end, t0 + h2, lib)
            d2 = disturbance_value(table, omegas, phases, start, end, t2, lib)
            t_known, d_known = t2, d2
            if mode == RECORD:
                trace_store(trace, k, 3 * i, d0)
                trace_store(trace, k, 3 * i + 1, d1)
                trace_store(trace, k, 3 * i + 2, d2)
        a = torque_rhs(th, v, w, force, moment, on, d0, robot, mass, inertia, lib)
        b = torque_rhs(th + h2 * a[2], v + h2 * a[3], w + h2 * a[4], force, moment, on, d1,
                       robot, mass, inertia, lib)
        c = torque_rhs(th + h2 * b[2], v + h2 * b[3], w + h2 * b[4], force, moment, on, d1,
                       robot, mass, inertia, lib)
        d = torque_rhs(th + h * c[2], v + h * c[3], w + h * c[4], force, moment, on, d2,
                       robot, mass, inertia, lib)
        x = x + h6 * (a[0] + 2.0 * b[0] + 2.0 * c[0] + d[0])
        y = y + h6 * (a[1] + 2.0 * b[1] + 2.0 * c[1] + d[1])
        th = th + h6 * (a[2] + 2.0 * b[2] + 2.0 * c[2] + d[2])
        v = v + h6 * (a[3] + 2.0 * b[3] + 2.0 * c[3] + d[3])
        w = w + h6 * (a[4] + 2.0 * b[4] + 2.0 * c[4] + d[4])
        if wheel_angles:
            pr = pr + h6 * (a[5] + 2.0 * b[5] + 2.0 * c[5] + d[5])
            pl = pl + h6 * (a[6] + 2.0 * b[6] + 2.0 * c[6] + d[6])
    # Outside the windows the value at the end is zero, as evaluated.
    return (x, y, th, v, w, pr, pl), t2, d2


class Plant:
    """Disturbed differential-drive robot; ``step(t, dt, tau_r, tau_l)`` advances it by dt."""

    def __init__(self, robot: RobotParams = RobotParams(), params: PlantParams = PlantParams(),
                 disturbance: Disturbance = None, mass: Any = None,
                 inertia: Any = None) -> None:
        self.robot = robot
        self.params = params
        self.disturbance = disturbance if disturbance is not None else Disturbance()
        self.lib = SCALAR
        # True model (may differ from the nominal one).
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
        ra = self.robot.wheel_radius
        return torque_rhs(s[2], s[3], s[4], (tau_r + tau_l) / ra,
                          self.robot.half_track * (tau_r - tau_l) / ra, True,
                          disturbance_value(*self.disturbance.tables, t), self.robot,
                          self.mass, self.inertia, self.lib)

    def step(self, t: float, dt: float, tau_r: Any, tau_l: Any) -> State:
        """Integrate over [t, t + dt] with RK4 sub-steps, torques held; return the new state."""
        self.state = torque_plant_step(self.state, t, dt, tau_r, tau_l, self.robot, self.mass,
                                       self.inertia, self.substeps, *self.disturbance.tables,
                                       math.nan, _ZERO, None, 0, EVALUATE, True,
                                       self.lib)[0]
        return self.state

    def wheel_speeds(self) -> tuple[Any, Any]:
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

    def sample(self) -> tuple[Any, Any, Any]:
        """Next (dx [m], dy [m], dtheta [rad])."""
        if not self.enabled:
            return 0.0, 0.0, 0.0
        n = self._rng.standard_normal((3,) if self._size is None else (3, self._size))
        if self._size is None:
            return (self.sigma_xy * float(n[0]), self.sigma_xy * float(n[1]),
                    self.sigma_theta * float(n[2]))
        return self.sigma_xy * n[0], self.sigma_xy * n[1], self.sigma_theta * n[2]
