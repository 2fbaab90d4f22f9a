"""
Command limits for a real base (Assumption 1: |v| <= v_max, |omega| <= omega_max).

Velocity and wheel-speed limits scale v and omega by one common factor, so the commanded
curvature omega / v is kept; acceleration limits then bound the change per step of each.
With every limit infinite (the paper's scenario) the command passes through bit for bit.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Tuple

from fsmc_ros.core.mathlib import SCALAR
from fsmc_ros.core.params import LimitParams, RobotParams

_TINY = 1e-300
_INF = float('inf')


class CommandLimiter:
    """Apply :class:`LimitParams` to (v, omega) commands; owns the previous command."""

    def __init__(self, limits: LimitParams = LimitParams(), robot: RobotParams = RobotParams(),
                 lib: Any = SCALAR) -> None:
        self.limits = limits
        self.robot = robot
        self.lib = lib
        self.prev_v: Any = 0.0
        self.prev_omega: Any = 0.0
        self.unlimited = all(getattr(limits, n) == _INF for n in (
            'v_max', 'omega_max', 'accel_v_max', 'accel_omega_max', 'wheel_speed_max'))

    def reset(self, v: Any = 0.0, omega: Any = 0.0) -> None:
        """Forget the previous command (the base is at (v, omega), at rest by default)."""
        self.prev_v, self.prev_omega = v, omega

    def scale_factor(self, v: Any, omega: Any) -> Any:
        """Return the common factor in (0, 1] that brings |v|, |omega|, wheel speeds in limits."""
        lib, lim, rb = self.lib, self.limits, self.robot
        s = lib.minimum(lim.v_max / lib.maximum(lib.fabs(v), _TINY),
                        lim.omega_max / lib.maximum(lib.fabs(omega), _TINY))
        wheel = lib.maximum(lib.fabs(v + rb.half_track * omega),
                            lib.fabs(v - rb.half_track * omega)) / rb.wheel_radius
        s = lib.minimum(s, lim.wheel_speed_max / lib.maximum(wheel, _TINY))
        return lib.minimum(s, 1.0)

    def apply(self, v: Any, omega: Any, dt: float) -> Tuple[Any, Any, Any]:
        """Limited (v [m/s], omega [rad/s]) and whether any limit was active."""
        if self.unlimited:
            self.prev_v, self.prev_omega = v, omega
            return v, omega, False
        lib, lim = self.lib, self.limits
        s = self.scale_factor(v, omega)
        v_l, omega_l = v * s, omega * s
        # An infinite limit is skipped rather than applied, so the command stays bit-exact.
        if lim.accel_v_max != _INF:
            dv_max = lim.accel_v_max * dt
            v_l = self.prev_v + lib.minimum(lib.maximum(v_l - self.prev_v, -dv_max), dv_max)
        if lim.accel_omega_max != _INF:
            dw_max = lim.accel_omega_max * dt
            omega_l = self.prev_omega + lib.minimum(lib.maximum(omega_l - self.prev_omega,
                                                                -dw_max), dw_max)
        # The last word is the velocity limit: v * (v_max / |v|) can round above v_max.
        if lim.v_max != _INF:
            v_l = lib.minimum(lib.maximum(v_l, -lim.v_max), lim.v_max)
        if lim.omega_max != _INF:
            omega_l = lib.minimum(lib.maximum(omega_l, -lim.omega_max), lim.omega_max)
        self.prev_v, self.prev_omega = v_l, omega_l
        saturated = (v_l != v) | (omega_l != omega)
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
    if config.plant.model != 'velocity':
        return lim
    b = config.base
    return dataclasses.replace(lim, v_max=min(lim.v_max, b.v_max),
                               omega_max=min(lim.omega_max, b.omega_max),
                               accel_v_max=min(lim.accel_v_max, b.accel_v_max),
                               accel_omega_max=min(lim.accel_omega_max, b.accel_omega_max))
