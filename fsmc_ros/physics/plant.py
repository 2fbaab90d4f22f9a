"""
The MuJoCo plant: a robot on contact and friction, driven as the package's plants are.

:class:`MujocoPlant` stands where :class:`fsmc_ros.core.plant.Plant` (torques) or
:class:`fsmc_ros.core.base.VelocityBase` (``/cmd_vel``) stands, with both interfaces:

- torque actuation, ``step(t, dt, tau_r, tau_l)``: each side's torque [N*m] split evenly
  over its wheel joints' motors, held over the control step;
- velocity actuation, ``step(t, dt, v_cmd, omega_cmd)``: the base's speed limiter
  (``base.*``, diff_drive_controller's, once per control step), the command delay
  (``base.delay_steps`` control steps plus ``base.delay`` rounded to physics steps), then
  wheel-speed set points w = (v +- L omega) / R from the driver's geometry (``robot.*``) to
  each side's velocity servos.

Physics advances at ``physics.timestep`` inside the engine (``mj_step(m, d, n)``), so a
control step costs one or two calls however many physics steps it holds.

Disturbances (``disturbance.*``, eq. 58-59): the dynamic ones R(t) = (R_v [N], R_omega
[N*m]) act on base_link as a wrench (a force along its heading and a moment about the
vertical) under torque actuation; the kinematic ones (dv [m/s], d_omega [rad/s]) add to the
limited command under velocity actuation, as on the velocity base. A physics plant has no
place for the other kind in each case: they are not applied (and recorded as zero).

Odometry (``base.odometry``): ``encoders`` integrates the wheel joints' angles (each side's
mean, quantized to ``base.encoder_ticks_per_rev``) as diff_drive_controller does
(:func:`fsmc_ros.core.base.velocity_base_odometry`), ``truth`` reports base_link's pose
and body velocities.
"""

from __future__ import annotations

import math
from typing import Any

import mujoco

from fsmc_ros.core import base as vbase
from fsmc_ros.core.base import speed_limit, velocity_base_odometry
from fsmc_ros.core.disturbance import Disturbance, disturbance_value
from fsmc_ros.core.params import Config, ConfigError
from fsmc_ros.physics.model import build_model, steps_per_control

_ZERO4 = (0.0, 0.0, 0.0, 0.0)
_NAN5 = (math.nan,) * 5
_BADQACC = int(mujoco.mjtWarning.mjWARN_BADQACC)


def yaw_of(quat: Any) -> float:
    """Heading [rad] of a unit quaternion (w, x, y, z) about the vertical axis."""
    w, x, y, z = quat
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


class MujocoPlant:
    """A MuJoCo robot behind the interface of the torque plant and of the velocity base."""

    def __init__(self, config: Config, disturbance: Disturbance | None = None) -> None:
        self.config = config
        self.robot = config.robot
        self.physics = build_model(config)
        self.model = self.physics.model
        self.data = mujoco.MjData(self.model)
        self.dt = float(config.scenario.dt)
        self.substeps = steps_per_control(config)
        self.velocity = self.physics.velocity
        b = config.base
        self.truth = b.odometry == 'truth'
        self.ticks = float(b.encoder_ticks_per_rev)
        self._limits = ((b.v_max, b.accel_v_max, b.jerk_v_max),
                        (b.omega_max, b.accel_omega_max, b.jerk_omega_max))
        # command delay in physics steps: whole control steps, then a remainder
        delay = int(b.delay_steps) * self.substeps + int(round(b.delay / config.physics.timestep))
        self._delay_steps, self._delay_split = divmod(delay, self.substeps)
        self.disturbance = disturbance
        self._tables = disturbance.tables if disturbance is not None else None
        self.applied = _ZERO4
        self.unstable_at: float | None = None  # [s] when the engine's state blew up
        p = self.physics
        self._sides = tuple([int(i) for i in idx] for idx in (
            p.right_qvel, p.left_qvel, p.right_qpos, p.left_qpos))
        self._snapshot: tuple[tuple[float, ...], tuple[float, ...]] | None = None
        self._acts = ([int(i) for i in p.right_act], [int(i) for i in p.left_act])
        self._pushed = False   # a wrench is on base_link (xfrc_applied) from the last step
        self.reset(0.0, 0.0, 0.0)

    # -- state -------------------------------------------------------------------------

    def reset(self, x: float, y: float, theta: float, v: float = 0.0,
              omega: float = 0.0) -> None:
        """Place the robot at rest at a pose [m, m, rad] (odometry starts there)."""
        m, d, p = self.model, self.data, self.physics
        mujoco.mj_resetData(m, d)
        a = p.root_qpos
        d.qpos[a:a + 3] = (x, y, p.height)
        d.qpos[a + 3:a + 7] = (math.cos(theta / 2.0), 0.0, 0.0, math.sin(theta / 2.0))
        mujoco.mj_forward(m, d)
        self.unstable_at = None
        self._snapshot = None
        self.memory = [0.0] * vbase.MEMORY
        self.memory[vbase.ODOM_X], self.memory[vbase.ODOM_Y] = x, y
        self.memory[vbase.ODOM_THETA] = theta
        _, _, _, pr, pl = self._wheels()
        self.memory[vbase.ENC_R] = vbase.encoder_reading(pr, self.ticks)
        self.memory[vbase.ENC_L] = vbase.encoder_reading(pl, self.ticks)
        self._history = [(0.0, 0.0), (0.0, 0.0)]   # limiter outputs at t - dt, t - 2 dt
        self._queue = [(0.0, 0.0)] * (self._delay_steps + 1)
        self.applied = _ZERO4
        self._pushed = False

    def _read(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """
        Return (pose, wheels) of the engine's current state, read once per state.

        pose: base_link's (x, y, theta, v, omega) [m, m, rad, m/s, rad/s]; wheels: (w_r,
        w_l [rad/s], phi_r, phi_l [rad]), each side's mean joint.
        """
        if self._snapshot is not None:
            return self._snapshot
        p = self.physics
        qpos, qvel = self.data.qpos.tolist(), self.data.qvel.tolist()
        a, b = p.root_qpos, p.root_qvel
        theta = yaw_of(qpos[a + 3:a + 7])
        vx, vy = qvel[b], qvel[b + 1]            # world frame [m/s]
        v = math.cos(theta) * vx + math.sin(theta) * vy
        # the free joint's angular velocity is in the body frame: its yaw rate when upright
        pose = (qpos[a], qpos[a + 1], theta, v, qvel[b + 5])
        if self.unstable_at is not None:
            pose = _NAN5
        r_v, l_v, r_q, l_q = self._sides
        wheels = (sum(qvel[i] for i in r_v) / len(r_v), sum(qvel[i] for i in l_v) / len(l_v),
                  sum(qpos[i] for i in r_q) / len(r_q), sum(qpos[i] for i in l_q) / len(l_q))
        self._snapshot = (pose, wheels)
        return self._snapshot

    def _wheels(self) -> tuple[float, float, float, float, float]:
        """(unused, w_r, w_l [rad/s], phi_r, phi_l [rad]): each side's mean joint."""
        return (0.0,) + self._read()[1]

    def true_pose(self) -> tuple[float, float, float, float, float]:
        """Return base_link's (x, y, theta, v, omega): pose [m, m, rad], body velocities."""
        return self._read()[0]

    @property
    def state(self) -> tuple[float, ...]:
        """Return the truth (x, y, theta, w_r, w_l, phi_r, phi_l), as the velocity base."""
        x, y, theta, _, _ = self.true_pose()
        _, wr, wl, pr, pl = self._wheels()
        return x, y, theta, wr, wl, pr, pl

    def odometry(self, dt: float | None) -> tuple[float, float, float, float, float]:
        """
        Read what /odom reports (``base.odometry``): x, y, theta, v, omega.

        ``dt`` [s] is the time since the previous reading (None at the first: v = omega =
        0 for the encoders).
        """
        x, y, theta, v, omega = self.true_pose()
        _, wr, wl, pr, pl = self._wheels()
        self.memory[vbase.TRUE_V], self.memory[vbase.TRUE_W] = v, omega
        return velocity_base_odometry([x, y, theta, wr, wl, pr, pl], self.memory,
                                      0.0 if dt is None else dt, dt is not None, self.ticks,
                                      self.truth, self.robot)

    # -- stepping ----------------------------------------------------------------------

    def _disturbance(self, t: float) -> tuple[float, float, float, float]:
        if self._tables is None:
            return _ZERO4
        return disturbance_value(*self._tables, t)

    def step(self, t: float, dt: float, a: float, b: float) -> tuple[float, ...]:
        """
        Apply a command over [t, t + dt] (dt must be scenario.dt); return the truth.

        Torque actuation: ``a``, ``b`` = tau_r, tau_l [N*m]; velocity actuation: v_cmd
        [m/s], omega_cmd [rad/s].
        """
        if abs(dt - self.dt) > 1e-12 * max(1.0, self.dt):
            raise ConfigError(f'MujocoPlant.step: dt = {dt:g} s, built for {self.dt:g} s')
        if not (math.isfinite(a) and math.isfinite(b)):
            a, b = 0.0, 0.0   # a non-finite command stops the wheels, never reaches physics
        if self.unstable_at is not None:
            return self.state
        m, d, p = self.model, self.data, self.physics
        dv, domega, r_v, r_omega = self._disturbance(t)
        if self.velocity:
            self.applied = (dv, domega, 0.0, 0.0)
            (u0v, u0w), (u1v, u1w) = self._history
            (vmax, amax, jmax), (wmax, awmax, jwmax) = self._limits
            v = speed_limit(a, u0v, u1v, dt, vmax, amax, jmax)
            w = speed_limit(b, u0w, u1w, dt, wmax, awmax, jwmax)
            self._history = [(v, w), (u0v, u0w)]
            self._queue.append((v + dv, w + domega))
            old, new = self._queue[0], self._queue[1]
            self._queue.pop(0)
            split = self._delay_split
            if split:
                self._set_points(*old)
                mujoco.mj_step(m, d, split)
            self._set_points(*new)
            mujoco.mj_step(m, d, self.substeps - split)
        else:
            self.applied = (0.0, 0.0, r_v, r_omega)
            if r_v != 0.0 or r_omega != 0.0 or self._pushed:
                theta = self.true_pose()[2]
                d.xfrc_applied[p.root_body] = (r_v * math.cos(theta), r_v * math.sin(theta),
                                               0.0, 0.0, 0.0, r_omega)
                self._pushed = r_v != 0.0 or r_omega != 0.0
            ctrl = d.ctrl
            right, left = self._acts
            for i in right:
                ctrl[i] = a / len(right)
            for i in left:
                ctrl[i] = b / len(left)
            mujoco.mj_step(m, d, self.substeps)
        self._snapshot = None
        if d.warning[_BADQACC].number:
            # MuJoCo has reset its state: the run cannot go on (its pose reads NaN from now)
            self.unstable_at = t + dt
        return self.state

    def _set_points(self, v: float, omega: float) -> None:
        """Wheel-speed set points [rad/s] of eq. (1)-(2) with the driver's R and L."""
        r, half = self.robot.wheel_radius, self.robot.half_track
        ctrl = self.data.ctrl
        right, left = self._acts
        for i in right:
            ctrl[i] = (v + half * omega) / r
        for i in left:
            ctrl[i] = (v - half * omega) / r

    @property
    def limited(self) -> tuple[float, float]:
        """Return the last output of the base's speed limiter (v [m/s], omega [rad/s])."""
        return self._history[0]

    def wheel_speeds(self) -> tuple[float, float]:
        """Return the current wheel angular speeds (right, left) [rad/s]."""
        _, wr, wl, _, _ = self._wheels()
        return wr, wl
