"""
Command limits for a real base (Assumption 1: |v| <= v_max, |omega| <= omega_max).

Velocity and wheel-speed limits scale v and omega by one common factor, so the commanded
curvature omega / v is kept; acceleration limits then bound the change per step of each.
With every limit infinite (the paper's scenario) the command passes through bit for bit.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from fsmc_ros.core.mathlib import jitable, SCALAR
from fsmc_ros.core.params import LimitParams, RobotParams

_TINY = 1e-300
_INF = float('inf')


@jitable
def unlimited(limits: Any) -> bool:
    """Whether every limit is infinite (the command then passes through bit for bit)."""
    return (limits.v_max == _INF and limits.omega_max == _INF and limits.accel_v_max == _INF
            and limits.accel_omega_max == _INF and limits.wheel_speed_max == _INF)


@jitable
def scale_factor(v: Any, omega: Any, limits: Any, robot: Any, lib: Any = SCALAR) -> Any:
    """Return the common factor in (0, 1] that brings |v|, |omega|, wheel speeds in limits."""
    s = lib.minimum(limits.v_max / lib.maximum(lib.fabs(v), _TINY),
                    limits.omega_max / lib.maximum(lib.fabs(omega), _TINY))
    wheel = lib.maximum(lib.fabs(v + robot.half_track * omega),
                        lib.fabs(v - robot.half_track * omega)) / robot.wheel_radius
    s = lib.minimum(s, limits.wheel_speed_max / lib.maximum(wheel, _TINY))
    return lib.minimum(s, 1.0)


@jitable
def limit_command(prev_v: Any, prev_omega: Any, v: Any, omega: Any, dt: float, limits: Any,
                  robot: Any, lib: Any = SCALAR) -> tuple[Any, Any, Any]:
    """
    Limited (v [m/s], omega [rad/s]) and whether any limit was active.

    (prev_v, prev_omega) is the previous limited command; the caller keeps the result as
    the next one.
    """
    if unlimited(limits):
        return v, omega, False
    s = scale_factor(v, omega, limits, robot, lib)
    v_l, omega_l = v * s, omega * s
    # An infinite limit is skipped rather than applied, so the command stays bit-exact.
    if limits.accel_v_max != _INF:
        dv_max = limits.accel_v_max * dt
        v_l = prev_v + lib.minimum(lib.maximum(v_l - prev_v, -dv_max), dv_max)
    if limits.accel_omega_max != _INF:
        dw_max = limits.accel_omega_max * dt
        omega_l = prev_omega + lib.minimum(lib.maximum(omega_l - prev_omega, -dw_max), dw_max)
    # The last word is the velocity limit: v * (v_max / |v|) can round above v_max.
    if limits.v_max != _INF:
        v_l = lib.minimum(lib.maximum(v_l, -limits.v_max), limits.v_max)
    if limits.omega_max != _INF:
        omega_l = lib.minimum(lib.maximum(omega_l, -limits.omega_max), limits.omega_max)
    saturated = (v_l != v) | (omega_l != omega)
    return v_l, omega_l, saturated


class CommandLimiter:
    """Apply :class:`LimitParams` to (v, omega) commands; owns the previous command."""

    def __init__(self, limits: LimitParams = LimitParams(), robot: RobotParams = RobotParams(),
                 lib: Any = SCALAR) -> None:
        self.limits = limits
        self.robot = robot
        self.lib = lib
        self.state = [0.0, 0.0]  # previous limited command (v [m/s], omega [rad/s])

    @property
    def unlimited(self) -> bool:
        """Whether every limit is infinite."""
        return unlimited(self.limits)

    @property
    def prev_v(self) -> Any:
        """Return the previous limited v [m/s]."""
        return self.state[0]

    @property
    def prev_omega(self) -> Any:
        """Return the previous limited omega [rad/s]."""
        return self.state[1]

    def reset(self, v: Any = 0.0, omega: Any = 0.0) -> None:
        """Forget the previous command (the base is at (v, omega), at rest by default)."""
        self.state = [v, omega]

    def scale_factor(self, v: Any, omega: Any) -> Any:
        """Return the common factor in (0, 1] that brings |v|, |omega|, wheel speeds in limits."""
        return scale_factor(v, omega, self.limits, self.robot, self.lib)

    def apply(self, v: Any, omega: Any, dt: float) -> tuple[Any, Any, Any]:
        """Limited (v [m/s], omega [rad/s]) and whether any limit was active."""
        v_l, omega_l, saturated = limit_command(self.state[0], self.state[1], v, omega, dt,
                                                self.limits, self.robot, self.lib)
        self.state[0], self.state[1] = v_l, omega_l
        return v_l, omega_l, saturated


def controller_limits(config: Any) -> LimitParams:
    """
    Return the limits the kinematic controller applies: ``limits.*`` and the base's.

    With ``plant.model: velocity`` the base's own speed limiter (``base.v_max``,
    ``omega_max``, ``accel_*``) cuts what it is sent; the controller applies the tighter of
    the two so that it knows when its command is cut (anti-windup) instead of the base
    silently cutting it.
    """
    lim = config.limits
    if not config.plant.commands_velocity:
        return lim
    b = config.base
    return dataclasses.replace(lim, v_max=min(lim.v_max, b.v_max),
                               omega_max=min(lim.omega_max, b.omega_max),
                               accel_v_max=min(lim.accel_v_max, b.accel_v_max),
                               accel_omega_max=min(lim.accel_omega_max, b.accel_omega_max))
