"""
A velocity-controlled differential-drive base (``plant.model: velocity``, DESIGN.md §7).

What a base driver or diff_drive_controller does with ``/cmd_vel``, in order:

1. speed limiter of each axis (v, omega), once per control step of length dt, as
   diff_drive_controller's ``SpeedLimiter``: jerk, then acceleration, then velocity;
2. wheel-speed set points, eq. (1)-(2): w_r = (v + L omega) / R, w_l = (v - L omega) / R;
3. command delay D = delay_steps dt + delay, realized as a whole number of internal steps
   h = dt / plant.substeps (the set point at time t is the one commanded at t - D);
4. first-order wheel-speed lag, T w' = w_sp - w, solved exactly over each internal step:
   w(t + h) = w_sp + (w(t) - w_sp) e^(-h/T)  (T = 0: w = w_sp);
5. ground speeds with slip ratios s_r, s_l: v = R ((1 - s_r) w_r + (1 - s_l) w_l) / 2,
   omega = R ((1 - s_r) w_r - (1 - s_l) w_l) / (2 L), and the paper's kinematic
   disturbances of eq. (3) as velocity disturbances:
   x' = cos(theta) (v + dv), y' = sin(theta) (v + dv), theta' = omega + d_omega (RK4 on h);
6. odometry at each control step from the encoder readings floor(phi / q) q, q = 2 pi / N
   (N ticks per revolution; N = 0: exact angles), integrated as diff_drive_controller does
   (second-order Runge-Kutta on the heading): ds = R (dphi_r + dphi_l) / 2,
   dtheta = R (dphi_r - dphi_l) / (2 L), x += ds cos(theta + dtheta / 2), ...; its velocities
   are ds / dt and dtheta / dt. Slip moves the base less than the wheels turn, so the
   odometry drifts from the truth.

The dynamic disturbances R(t) of eq. (40) act on torques and have no meaning here. Every
per-run quantity (lag, delay, slip, encoder resolution) may be an array in a batch.
"""

from __future__ import annotations

import math
from typing import Any, Optional, Tuple

import numpy as np

from fsmc_ros.core.mathlib import ARRAY, SCALAR
from fsmc_ros.core.params import BaseParams, PlantParams, RobotParams

_INF = math.inf
TWO_PI = 2.0 * math.pi


class SpeedLimiter:
    """One axis of diff_drive_controller's speed limiter: jerk, acceleration, velocity."""

    def __init__(self, max_velocity: float = _INF, max_acceleration: float = _INF,
                 max_jerk: float = _INF, lib: Any = SCALAR) -> None:
        self.max_velocity = float(max_velocity)      # [unit/s^0] e.g. m/s
        self.max_acceleration = float(max_acceleration)  # [unit/s]
        self.max_jerk = float(max_jerk)              # [unit/s^2]
        self.lib = lib

    def limit(self, u: Any, u0: Any, u1: Any, dt: float) -> Any:
        """
        Limit the new value u given the two previous outputs u0 (at t - dt) and u1 (t - 2 dt).

        Jerk: the acceleration (u - u0) / dt differs from (u0 - u1) / dt by at most
        max_jerk dt; acceleration: |u - u0| <= max_acceleration dt; velocity: |u| <= max.
        """
        lib = self.lib
        if self.max_jerk != _INF:
            a0 = (u0 - u1) / dt
            da = self.max_jerk * dt
            a = a0 + lib.minimum(lib.maximum((u - u0) / dt - a0, -da), da)
            u = u0 + a * dt
        if self.max_acceleration != _INF:
            du = self.max_acceleration * dt
            u = u0 + lib.minimum(lib.maximum(u - u0, -du), du)
        if self.max_velocity != _INF:
            u = lib.minimum(lib.maximum(u, -self.max_velocity), self.max_velocity)
        return u


def delay_substeps(base: BaseParams, plant: PlantParams, dt: float) -> int:
    """Command delay D = delay_steps dt + delay in internal steps h = dt / substeps."""
    s = int(plant.substeps)
    return int(base.delay_steps) * s + int(round(base.delay * s / dt))


def encoder_angle(phi: Any, ticks: Any, lib: Any = SCALAR) -> Any:
    """Angle [rad] an encoder of ``ticks`` per revolution reads for the wheel angle phi."""
    if lib is SCALAR:
        if ticks <= 0:
            return phi
        q = TWO_PI / ticks
        return math.floor(phi / q) * q
    ticks = np.asarray(ticks, dtype=float)
    q = TWO_PI / np.where(ticks > 0, ticks, 1.0)
    return np.where(ticks > 0, np.floor(phi / q) * q, phi)


class VelocityBase:
    """
    The velocity-controlled base; ``step(t, dt, v_cmd, omega_cmd)`` advances it by dt.

    ``state`` holds the truth (x, y, theta [m, m, rad], w_r, w_l [rad/s], phi_r, phi_l
    [rad]); :meth:`odometry` reads the encoders and returns what the base reports. In a batch
    (``batch=True``) ``time_constant``, ``delay`` (internal steps), ``slip_right``,
    ``slip_left`` and ``ticks`` may be arrays, one entry per run.
    """

    def __init__(self, robot: RobotParams = RobotParams(), base: BaseParams = BaseParams(),
                 plant: PlantParams = PlantParams(), disturbance: Any = None,
                 dt: float = 0.02, batch: bool = False, time_constant: Any = None,
                 delay: Any = None, slip_right: Any = None, slip_left: Any = None,
                 ticks: Any = None) -> None:
        self.robot = robot
        self.params = base
        self.lib = ARRAY if batch else SCALAR
        self.disturbance = disturbance
        self.dt = float(dt)
        self.substeps = int(plant.substeps)
        self.h = self.dt / self.substeps  # [s] internal step
        self.time_constant = base.wheel_time_constant if time_constant is None \
            else time_constant
        self.delay = delay_substeps(base, plant, dt) if delay is None else delay
        self.slip_right = base.slip_right if slip_right is None else slip_right
        self.slip_left = base.slip_left if slip_left is None else slip_left
        self.ticks = base.encoder_ticks_per_rev if ticks is None else ticks
        lib = self.lib
        tc = self.time_constant
        if lib is SCALAR:
            self._decay = math.exp(-self.h / tc) if tc > 0.0 else 0.0
            self._decay_half = math.exp(-0.5 * self.h / tc) if tc > 0.0 else 0.0
            self._angle_gain = tc * (1.0 - self._decay)  # integral of e^(-s/T) over [0, h]
            self._cont = 1.0 if tc > 0.0 else 0.0  # 0: the speed jumps to the set point
            max_delay = int(self.delay)
        else:
            tc = np.asarray(tc, dtype=float)
            pos = tc > 0.0
            safe = np.where(pos, tc, 1.0)
            self._decay = np.where(pos, np.exp(-self.h / safe), 0.0)
            self._decay_half = np.where(pos, np.exp(-0.5 * self.h / safe), 0.0)
            self._angle_gain = np.where(pos, tc * (1.0 - self._decay), 0.0)
            self._cont = np.where(pos, 1.0, 0.0)
            self.delay = np.asarray(self.delay, dtype=np.int64)
            max_delay = int(np.max(self.delay))
        # Set points of the last `depth` control steps (index k mod depth).
        self._depth = max_delay // self.substeps + 2
        self.linear = SpeedLimiter(base.v_max, base.accel_v_max, base.jerk_v_max, lib)
        self.angular = SpeedLimiter(base.omega_max, base.accel_omega_max, base.jerk_omega_max,
                                    lib)
        self.reset(0.0, 0.0, 0.0)

    def reset(self, x: Any, y: Any, theta: Any) -> None:
        """Place the base at rest at a pose [m, m, rad]; odometry starts there."""
        zero = 0.0 * x
        self.state = (x, y, theta, zero, zero, zero, zero)
        self.odom = (x, y, theta)
        self._enc = (zero, zero)
        self._k = 0
        self._v_hist = (zero, zero)      # limiter outputs at k - 1, k - 2 [m/s]
        self._w_hist = (zero, zero)      # [rad/s]
        if self.lib is SCALAR:
            self._sp = [(0.0, 0.0)] * self._depth
        else:
            n = np.shape(x)
            self._sp_r = np.zeros((self._depth,) + n)
            self._sp_l = np.zeros((self._depth,) + n)
        self.limited = (zero, zero)

    def limit(self, v_cmd: Any, omega_cmd: Any, dt: float) -> Tuple[Any, Any]:
        """Apply the base's speed limiter to (v [m/s], omega [rad/s]); keep the history."""
        v = self.linear.limit(v_cmd, self._v_hist[0], self._v_hist[1], dt)
        w = self.angular.limit(omega_cmd, self._w_hist[0], self._w_hist[1], dt)
        self._v_hist = (v, self._v_hist[0])
        self._w_hist = (w, self._w_hist[0])
        self.limited = (v, w)
        return v, w

    def _set_point(self, j: int) -> Tuple[Any, Any]:
        """Wheel set points (right, left) [rad/s] in force during internal step j."""
        s, k = self.substeps, self._k
        if self.lib is SCALAR:
            m = (j - self.delay) // s  # control step whose command acts now
            if m < 0 or k - m >= self._depth:
                return 0.0, 0.0
            return self._sp[m % self._depth]
        m = (j - self.delay) // s
        idx = np.mod(m, self._depth)
        cols = np.arange(idx.shape[0])
        on = m >= 0
        return (np.where(on, self._sp_r[idx, cols], 0.0),
                np.where(on, self._sp_l[idx, cols], 0.0))

    def step(self, t: float, dt: float, v_cmd: Any, omega_cmd: Any) -> Tuple[Any, ...]:
        """Apply the command over [t, t + dt] (dt must be the constructor's); return state."""
        lib, rb = self.lib, self.robot
        ra, half = rb.wheel_radius, rb.half_track
        v_l, w_l = self.limit(v_cmd, omega_cmd, dt)
        sp_r, sp_l = (v_l + half * w_l) / ra, (v_l - half * w_l) / ra
        slot = self._k % self._depth
        if lib is SCALAR:
            self._sp[slot] = (sp_r, sp_l)
        else:
            self._sp_r[slot] = sp_r
            self._sp_l[slot] = sp_l
        gr, gl = 1.0 - self.slip_right, 1.0 - self.slip_left
        c_v, c_w = 0.5 * ra, 0.5 * ra / half
        e, e2, ag = self._decay, self._decay_half, self._angle_gain
        dist = self.disturbance
        x, y, th, wr, wl, pr, pl = self.state
        h = self.h
        for i in range(self.substeps):
            t0 = t + i * h
            ur, ul = self._set_point(self._k * self.substeps + i)
            # Exact wheel speeds at s = 0, h/2, h of the lag, then the ground speeds.
            wr_m, wl_m = ur + (wr - ur) * e2, ul + (wl - ul) * e2
            wr_e, wl_e = ur + (wr - ur) * e, ul + (wl - ul) * e
            wr_0, wl_0 = ur + (wr - ur) * self._cont, ul + (wl - ul) * self._cont
            speeds = []
            for (a, b), tt in (((wr_0, wl_0), t0), ((wr_m, wl_m), t0 + 0.5 * h),
                               ((wr_e, wl_e), t0 + h)):
                v = c_v * (gr * a + gl * b)
                w = c_w * (gr * a - gl * b)
                if dist is not None:
                    d = dist(tt)
                    v, w = v + d[0], w + d[1]
                speeds.append((v, w))
            (va, wa), (vb, wb), (vd, wd) = speeds
            # RK4 of the pose with the speeds known in closed form over the step.
            k1 = (lib.cos(th) * va, lib.sin(th) * va, wa)
            th2 = th + 0.5 * h * k1[2]
            k2 = (lib.cos(th2) * vb, lib.sin(th2) * vb, wb)
            th3 = th + 0.5 * h * k2[2]
            k3 = (lib.cos(th3) * vb, lib.sin(th3) * vb, wb)
            th4 = th + h * k3[2]
            k4 = (lib.cos(th4) * vd, lib.sin(th4) * vd, wd)
            x = x + h / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
            y = y + h / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
            th = th + h / 6.0 * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])
            # Exact wheel angles: integral of u + (w - u) e^(-s/T) over [0, h].
            pr = pr + ur * h + (wr - ur) * ag
            pl = pl + ul * h + (wl - ul) * ag
            wr, wl = wr_e, wl_e
        self.state = (x, y, th, wr, wl, pr, pl)
        self._k += 1
        return self.state

    def odometry(self, dt: Optional[float]) -> Tuple[Any, Any, Any, Any, Any]:
        """
        Read the encoders and integrate the odometry: (x, y, theta, v, omega).

        ``dt`` [s] is the time since the previous reading (None at the first: v = omega = 0).
        """
        lib, rb = self.lib, self.robot
        er = encoder_angle(self.state[5], self.ticks, lib)
        el = encoder_angle(self.state[6], self.ticks, lib)
        dr, dl = er - self._enc[0], el - self._enc[1]
        self._enc = (er, el)
        ds = 0.5 * rb.wheel_radius * (dr + dl)                       # [m]
        dth = 0.5 * rb.wheel_radius * (dr - dl) / rb.half_track       # [rad]
        x, y, th = self.odom
        mid = th + 0.5 * dth
        x, y, th = x + ds * lib.cos(mid), y + ds * lib.sin(mid), th + dth
        self.odom = (x, y, th)
        if dt is None or dt <= 0.0:
            return x, y, th, 0.0 * ds, 0.0 * dth
        return x, y, th, ds / dt, dth / dt

    def wheel_speeds(self) -> Tuple[Any, Any]:
        """Return the current true wheel angular speeds (right, left) [rad/s]."""
        return self.state[3], self.state[4]
