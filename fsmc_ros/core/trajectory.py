"""
Reference trajectories of Sec. 5 (eq. 57, 60, 61), a figure-eight and a straight line.

Each trajectory is a planar path r(t) = (x(t), y(t)) with its first three derivatives. The
reference sent to the controller is built from it in one of two forms (DESIGN.md §3):

``paper``
    literal: theta_r = omega_r t, constant v_r and omega_r as printed in Sec. 5;
``consistent``
    from the path: theta_r = atan2(y', x'), v_r = |r'|,
    omega_r = (x' y'' - y' x'') / v_r^2, and their time derivatives.

The figure-eight and the line are not in the paper; they always use the consistent form.

Re-timing (``time_scale`` s >= 1, :func:`auto_time_scale`): the same path driven slower,
r_s(t) = r(t / s). Every derivative of order n is scaled by 1/s^n, so v_r, omega_r scale by
1/s, v_r', omega_r' by 1/s^2 and theta_r, the path and the curvature stay the same.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple
from collections.abc import Callable

import numpy as np

from fsmc_ros.core.mathlib import ARRAY, SCALAR
from fsmc_ros.core.paper import PAPER_INITIAL_ERROR

PATHS = ('circle', 'sine', 'specific', 'figure8', 'line')
PAPER_PATHS = ('circle', 'sine', 'specific')
DEFAULT_INITIAL_ERROR = (2.0, 1.0, math.pi / 6)


def resolve_initial_error(trajectory: str, value: Any) -> tuple[float, float, float]:
    """``scenario.initial_error`` as three numbers: ``auto`` is the paper's for the path."""
    if isinstance(value, str):
        return PAPER_INITIAL_ERROR.get(trajectory, DEFAULT_INITIAL_ERROR)
    return (float(value[0]), float(value[1]), float(value[2]))


class Reference(NamedTuple):
    """Reference posture and feed-forward velocities (floats, or arrays for an array t)."""

    x_r: Any          # [m]
    y_r: Any          # [m]
    theta_r: Any      # [rad], not wrapped
    v_r: Any          # [m/s]
    omega_r: Any      # [rad/s]
    v_r_dot: Any      # [m/s^2]
    omega_r_dot: Any  # [rad/s^2]


# A path gives (x, x', x'', x''', y, y', y'', y''') at t.
PathFn = Callable[[Any, Any], tuple[Any, ...]]


def _circle(t: Any, lib: Any, v_r: float, omega_r: float) -> tuple[Any, ...]:
    """Eq. (57): radius v_r / |omega_r| (1 m for the paper), turning with omega_r."""
    r = v_r / abs(omega_r)
    c, s = lib.cos(omega_r * t), lib.sin(omega_r * t)
    w = omega_r
    return (r * c, -r * w * s, -r * w * w * c, r * w ** 3 * s,
            r * s, r * w * c, -r * w * w * s, -r * w ** 3 * c)


def _sine(t: Any, lib: Any, v_r: float, omega_r: float) -> tuple[Any, ...]:
    """Eq. (60): x_r = t, y_r = sin(2 t)."""
    c, s = lib.cos(2.0 * t), lib.sin(2.0 * t)
    one, zero = 1.0 + 0.0 * t, 0.0 * t
    return (t, one, zero, zero, s, 2.0 * c, -4.0 * s, -8.0 * c)


def _specific(t: Any, lib: Any, v_r: float, omega_r: float) -> tuple[Any, ...]:
    """Eq. (61): x_r = cos t, y_r = sin 2t."""
    c1, s1 = lib.cos(t), lib.sin(t)
    c2, s2 = lib.cos(2.0 * t), lib.sin(2.0 * t)
    return (c1, -s1, -c1, s1, s2, 2.0 * c2, -4.0 * s2, -8.0 * c2)


FIG8_SIZE = 3.0    # [m] half-width of the figure-eight
FIG8_RATE = 0.4    # [rad/s] angular rate of its parameter


def _figure8(t: Any, lib: Any, v_r: float, omega_r: float) -> tuple[Any, ...]:
    """Lemniscate of Gerono x = a sin(w t), y = (a/2) sin(2 w t), a = 3 m, w = 0.4 rad/s."""
    a, w = FIG8_SIZE, FIG8_RATE
    c1, s1 = lib.cos(w * t), lib.sin(w * t)
    c2, s2 = lib.cos(2 * w * t), lib.sin(2 * w * t)
    h = a / 2.0
    return (a * s1, a * w * c1, -a * w * w * s1, -a * w ** 3 * c1,
            h * s2, h * 2 * w * c2, -h * 4 * w * w * s2, -h * 8 * w ** 3 * c2)


def _line(t: Any, lib: Any, v_r: float, omega_r: float) -> tuple[Any, ...]:
    """Straight line along x at speed v_r."""
    zero = 0.0 * t
    return (v_r * t, v_r + zero, zero, zero, zero, zero, zero, zero)


_PATH_FNS: dict[str, PathFn] = {
    'circle': _circle, 'sine': _sine, 'specific': _specific, 'figure8': _figure8, 'line': _line,
}


class Trajectory:
    """
    A reference trajectory: ``evaluate(t)`` gives a :class:`Reference`.

    Parameters
    ----------
    name : one of ``circle, sine, specific, figure8, line``.
    form : ``paper`` or ``consistent`` (ignored by figure8 and line, always consistent).
    v_r, omega_r : the paper's constant reference velocities [m/s], [rad/s]; the circle's
        radius is v_r / |omega_r| and its direction the sign of omega_r; the line's speed v_r.
    time_scale : s > 0; the reference is r(t / s): the same path, s times slower.

    """

    def __init__(self, name: str = 'circle', form: str = 'paper', v_r: float = 2.0,
                 omega_r: float = 2.0, time_scale: float = 1.0) -> None:
        if name not in _PATH_FNS:
            raise ValueError(f'trajectory = {name!r}: expected one of {", ".join(PATHS)}')
        if form not in ('paper', 'consistent'):
            raise ValueError(f'reference = {form!r}: expected paper or consistent')
        if name == 'circle' and omega_r == 0.0:
            raise ValueError('scenario.omega_r = 0: a circle needs a non-zero omega_r')
        if name == 'line' and v_r <= 0.0:
            raise ValueError('scenario.v_r must be > 0 for the line')
        self.name = name
        self.form = form if name in PAPER_PATHS else 'consistent'
        self.v_r = float(v_r)
        self.omega_r = float(omega_r)
        if not (math.isfinite(time_scale) and time_scale > 0.0):
            raise ValueError(f'scenario.time_scale = {time_scale!r}: expected a number > 0')
        self.time_scale = float(time_scale)
        self._path = _PATH_FNS[name]

    def retimed(self, time_scale: float) -> Trajectory:
        """Return the same path at another time scale (s times slower than the unscaled one)."""
        return Trajectory(self.name, self.form, self.v_r, self.omega_r, time_scale)

    def _scaled_path(self, t: Any, lib: Any) -> tuple[Any, ...]:
        """Path of r(t / s): derivative n multiplied by 1/s^n."""
        s = self.time_scale
        if s == 1.0:
            return self._path(t, lib, self.v_r, self.omega_r)
        x, dx, ddx, dddx, y, dy, ddy, dddy = self._path(t / s, lib, self.v_r, self.omega_r)
        a, b, c = 1.0 / s, 1.0 / (s * s), 1.0 / (s * s * s)
        return (x, a * dx, b * ddx, c * dddx, y, a * dy, b * ddy, c * dddy)

    def path(self, t: Any) -> tuple[Any, ...]:
        """Path position and derivatives (x, x', x'', x''', y, y', y'', y''') at t."""
        lib = ARRAY if isinstance(t, np.ndarray) else SCALAR
        return self._scaled_path(t, lib)

    def evaluate(self, t: Any) -> Reference:
        """Evaluate the reference at time t [s] (float or array)."""
        is_array = isinstance(t, np.ndarray)
        lib = ARRAY if is_array else SCALAR
        x, dx, ddx, dddx, y, dy, ddy, dddy = self._scaled_path(t, lib)
        if self.form == 'paper':
            zero = 0.0 * t
            w_r, v_r = self.omega_r / self.time_scale, self.v_r / self.time_scale
            return Reference(x, y, w_r * t, v_r + zero, w_r + zero, zero, zero)
        v = lib.sqrt(dx * dx + dy * dy)
        if is_array:
            v_safe = np.where(v > 1e-12, v, 1e-12)
        else:
            v_safe = v if v > 1e-12 else 1e-12
        cross = dx * ddy - dy * ddx
        v_dot = (dx * ddx + dy * ddy) / v_safe
        omega = cross / (v_safe * v_safe)
        omega_dot = (dx * dddy - dy * dddx) / (v_safe * v_safe) - 2.0 * omega * v_dot / v_safe
        return Reference(x, y, lib.atan2(dy, dx), v, omega, v_dot, omega_dot)

    def initial_pose(self, offsets: Any) -> tuple[float, float, float]:
        """Robot pose at t = 0: reference pose minus the world-frame offsets (Sec. 5)."""
        offsets = resolve_initial_error(self.name, offsets)
        ref = self.evaluate(0.0)
        return (ref.x_r - offsets[0], ref.y_r - offsets[1], ref.theta_r - offsets[2])

    def describe(self) -> str:
        """One line naming the path and the reference form."""
        slow = f', {self.time_scale:.3g}x slower' if self.time_scale != 1.0 else ''
        return f'{self.name} ({self.form} reference{slow})'


class TimeScale(NamedTuple):
    """The time scale chosen for a reference and what required it."""

    scale: float     # s >= 1 (or the forced value)
    limit: str       # the limit that set it ('' when none was exceeded or s was forced)
    forced: bool     # s was given as a number rather than chosen


def advance_reference(x_r: float, y_r: float, theta_r: float, v_r: float, omega_r: float,
                      delta: float) -> tuple[float, float, float]:
    """
    Move a reference pose [m, m, rad] ``delta`` seconds along its own motion (v_r, omega_r).

    The exact arc of the reference unicycle of eq. (3): what a controller stepping on an
    odometry reading ``delta`` after (or before, delta < 0) the reference's stamp tracks.
    delta = 0 returns the pose unchanged.
    """
    if delta == 0.0:
        return x_r, y_r, theta_r
    dth = omega_r * delta
    if abs(dth) < 1e-9:
        # the chord of a nearly straight arc, to second order
        mid = theta_r + 0.5 * dth
        return (x_r + v_r * delta * math.cos(mid), y_r + v_r * delta * math.sin(mid),
                theta_r + dth)
    radius = v_r / omega_r
    th = theta_r + dth
    return (x_r + radius * (math.sin(th) - math.sin(theta_r)),
            y_r - radius * (math.cos(th) - math.cos(theta_r)), th)


def reference_peaks(traj: Trajectory, duration: float, half_track: float,
                    wheel_radius: float, samples: int = 4001) -> dict[str, float]:
    """
    Peaks over [0, duration] of the unscaled reference, sampled on ``samples`` points.

    Keys ``v`` [m/s], ``omega`` [rad/s], ``wheel`` (|v| + L |omega|) / R [rad/s], ``accel_v``
    [m/s^2], ``accel_omega`` [rad/s^2]. A reference slowed by s has the first three divided
    by s and the last two by s^2 (over a duration s times longer).
    """
    t = np.linspace(0.0, duration, samples)
    ref = traj.retimed(1.0).evaluate(t)
    v, w = np.abs(ref.v_r), np.abs(ref.omega_r)
    return {'v': float(v.max()), 'omega': float(w.max()),
            'wheel': float(((v + half_track * w) / wheel_radius).max()),
            'accel_v': float(np.abs(ref.v_r_dot).max()),
            'accel_omega': float(np.abs(ref.omega_r_dot).max())}


def auto_time_scale(traj: Trajectory, limits: dict[str, float], duration: float,
                    half_track: float, wheel_radius: float, margin: float = 0.8,
                    forced: float | None = None) -> TimeScale:
    """
    Return the smallest time scale s >= 1 that keeps the reference within ``margin`` of the limits.

    ``limits`` maps the keys of :func:`reference_peaks` to limits (inf: none). Velocity-like
    peaks need s >= peak / (margin limit), accelerations s >= sqrt(peak / (margin limit)).
    Only the part of the path a run of ``duration`` [s] covers at scale s is checked (the
    peaks over [0, duration / s] of the unscaled path, found by a fixed-point iteration).
    A number in ``forced`` is returned as it is.
    """
    if forced is not None:
        return TimeScale(float(forced), '', True)
    if not any(math.isfinite(v) for v in limits.values()):
        return TimeScale(1.0, '', False)  # nothing to re-time against (the paper's case)
    s, limit = 1.0, ''
    for _ in range(8):
        peaks = reference_peaks(traj, duration / s, half_track, wheel_radius)
        need, which = 1.0, ''
        for key, peak in peaks.items():
            lim = limits.get(key, math.inf)
            if not math.isfinite(lim) or peak <= 0.0:
                continue
            r = peak / (margin * lim)
            req = math.sqrt(r) if key.startswith('accel') else r
            if req > need:
                need, which = req, key
        if need <= s * (1.0 + 1e-9):
            break
        s, limit = need, which
    return TimeScale(s, limit, False)


def trajectory_from_scenario(scenario: Any, time_scale: float = 1.0) -> Trajectory:
    """Build the trajectory of a :class:`~fsmc_ros.core.params.ScenarioParams`."""
    return Trajectory(scenario.trajectory, scenario.reference, scenario.v_r, scenario.omega_r,
                      time_scale)


__all__ = ['PATHS', 'PAPER_PATHS', 'PAPER_INITIAL_ERROR', 'Reference', 'TimeScale',
           'config_time_scale',
           'Trajectory', 'auto_time_scale', 'reference_peaks', 'resolve_initial_error',
           'trajectory_from_scenario']


def config_time_scale(config: Any, traj: Trajectory | None = None) -> TimeScale:
    """
    Return the time scale of a :class:`~fsmc_ros.core.params.Config`'s reference.

    ``scenario.time_scale`` as a number is used as it is; ``auto`` re-times against the
    tightest of the controller's ``limits.*`` and (velocity model) the base's ``base.*``.
    """
    sc = config.scenario
    traj = traj if traj is not None else trajectory_from_scenario(sc)
    lim = config.limits
    limits = {'v': lim.v_max, 'omega': lim.omega_max, 'wheel': lim.wheel_speed_max,
              'accel_v': lim.accel_v_max, 'accel_omega': lim.accel_omega_max}
    if config.plant.commands_velocity:
        b = config.base
        for key, value in (('v', b.v_max), ('omega', b.omega_max), ('accel_v', b.accel_v_max),
                           ('accel_omega', b.accel_omega_max)):
            limits[key] = min(limits[key], value)
    forced = None if sc.time_scale == 'auto' else float(sc.time_scale)
    return auto_time_scale(traj, limits, sc.duration, config.robot.half_track,
                           config.robot.wheel_radius, sc.time_scale_margin, forced)
