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
"""

from __future__ import annotations

from typing import Any, Callable, Dict, NamedTuple, Tuple

import numpy as np

from fsmc_ros.core.mathlib import ARRAY, SCALAR

PATHS = ('circle', 'sine', 'specific', 'figure8', 'line')
PAPER_PATHS = ('circle', 'sine', 'specific')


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
PathFn = Callable[[Any, Any], Tuple[Any, ...]]


def _circle(t: Any, lib: Any, v_r: float, omega_r: float) -> Tuple[Any, ...]:
    """Eq. (57): radius v_r / |omega_r| (1 m for the paper), turning with omega_r."""
    r = v_r / abs(omega_r)
    c, s = lib.cos(omega_r * t), lib.sin(omega_r * t)
    w = omega_r
    return (r * c, -r * w * s, -r * w * w * c, r * w ** 3 * s,
            r * s, r * w * c, -r * w * w * s, -r * w ** 3 * c)


def _sine(t: Any, lib: Any, v_r: float, omega_r: float) -> Tuple[Any, ...]:
    """Eq. (60): x_r = t, y_r = sin(2 t)."""
    c, s = lib.cos(2.0 * t), lib.sin(2.0 * t)
    one, zero = 1.0 + 0.0 * t, 0.0 * t
    return (t, one, zero, zero, s, 2.0 * c, -4.0 * s, -8.0 * c)


def _specific(t: Any, lib: Any, v_r: float, omega_r: float) -> Tuple[Any, ...]:
    """Eq. (61): x_r = cos t, y_r = sin 2t."""
    c1, s1 = lib.cos(t), lib.sin(t)
    c2, s2 = lib.cos(2.0 * t), lib.sin(2.0 * t)
    return (c1, -s1, -c1, s1, s2, 2.0 * c2, -4.0 * s2, -8.0 * c2)


FIG8_SIZE = 3.0    # [m] half-width of the figure-eight
FIG8_RATE = 0.4    # [rad/s] angular rate of its parameter


def _figure8(t: Any, lib: Any, v_r: float, omega_r: float) -> Tuple[Any, ...]:
    """Lemniscate of Gerono x = a sin(w t), y = (a/2) sin(2 w t), a = 3 m, w = 0.4 rad/s."""
    a, w = FIG8_SIZE, FIG8_RATE
    c1, s1 = lib.cos(w * t), lib.sin(w * t)
    c2, s2 = lib.cos(2 * w * t), lib.sin(2 * w * t)
    h = a / 2.0
    return (a * s1, a * w * c1, -a * w * w * s1, -a * w ** 3 * c1,
            h * s2, h * 2 * w * c2, -h * 4 * w * w * s2, -h * 8 * w ** 3 * c2)


def _line(t: Any, lib: Any, v_r: float, omega_r: float) -> Tuple[Any, ...]:
    """Straight line along x at speed v_r."""
    zero = 0.0 * t
    return (v_r * t, v_r + zero, zero, zero, zero, zero, zero, zero)


_PATH_FNS: Dict[str, PathFn] = {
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

    """

    def __init__(self, name: str = 'circle', form: str = 'paper', v_r: float = 2.0,
                 omega_r: float = 2.0) -> None:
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
        self._path = _PATH_FNS[name]

    def path(self, t: Any) -> Tuple[Any, ...]:
        """Path position and derivatives (x, x', x'', x''', y, y', y'', y''') at t."""
        lib = ARRAY if isinstance(t, np.ndarray) else SCALAR
        return self._path(t, lib, self.v_r, self.omega_r)

    def evaluate(self, t: Any) -> Reference:
        """Evaluate the reference at time t [s] (float or array)."""
        is_array = isinstance(t, np.ndarray)
        lib = ARRAY if is_array else SCALAR
        x, dx, ddx, dddx, y, dy, ddy, dddy = self._path(t, lib, self.v_r, self.omega_r)
        if self.form == 'paper':
            zero = 0.0 * t
            return Reference(x, y, self.omega_r * t, self.v_r + zero, self.omega_r + zero,
                             zero, zero)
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

    def initial_pose(self, offsets: Tuple[float, float, float]) -> Tuple[float, float, float]:
        """Robot pose at t = 0: reference pose minus the world-frame offsets (Sec. 5)."""
        ref = self.evaluate(0.0)
        return (ref.x_r - offsets[0], ref.y_r - offsets[1], ref.theta_r - offsets[2])

    def describe(self) -> str:
        """One line naming the path and the reference form."""
        return f'{self.name} ({self.form} reference)'


def trajectory_from_scenario(scenario: Any) -> Trajectory:
    """Build the trajectory of a :class:`~fsmc_ros.core.params.ScenarioParams`."""
    return Trajectory(scenario.trajectory, scenario.reference, scenario.v_r, scenario.omega_r)


__all__ = ['PATHS', 'PAPER_PATHS', 'Reference', 'Trajectory', 'trajectory_from_scenario']
