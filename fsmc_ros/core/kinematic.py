"""
Kinematic controller: GFTSM angular law and fuzzy exponential-reaching linear law (Sec. 3).

Error posture, eq. (8), body frame:
    x_e = cos(theta) (x_r - x) + sin(theta) (y_r - y)
    y_e = -sin(theta) (x_r - x) + cos(theta) (y_r - y),   theta_e = wrap(theta_r - theta)
Angular law, eq. (18), with the sign-preserving power sig(.)^(q/p):
    omega_c = omega_r + beta sig(theta_e)^(q/p) + alpha theta_e
Linear law, eq. (36), on the surface s2 = x_e - y_e, eq. (25):
    v_c = v_r + omega_r x_e + omega_r y_e + k s2 + G_hat s2 / (|s2| + delta)
Switching gain, eq. (35), read as DESIGN.md §3 says: G_hat = k1 * integral |G| dt, clamped to
[0, G_hat_max], with G the fuzzy output at (s2, s2_dot).
s2_dot is the model value of eq. (10) with the measured body velocities (v, omega):
    s2_dot = x_e' - y_e' = (y_e omega + v_r cos theta_e - v) - (-x_e omega + v_r sin theta_e)

``kinematic.law`` selects the law: ``paper`` (above), or ``coupled``, ``kanayama``,
``smc_sign`` of :mod:`fsmc_ros.core.laws`, all on the same ``step`` interface.
"""

from __future__ import annotations

from typing import Any, NamedTuple, Optional, Tuple

from fsmc_ros.core.fuzzy import FuzzyGain
from fsmc_ros.core.laws import coupled_law, kanayama_law, smc_sign_law
from fsmc_ros.core.limits import CommandLimiter
from fsmc_ros.core.mathlib import ARRAY, SCALAR, sig, wrap_angle
from fsmc_ros.core.params import FuzzyParams, KinematicParams, LimitParams, RobotParams


class KinematicOutput(NamedTuple):
    """Everything the kinematic controller computed at one step."""

    v_c: Any          # commanded linear velocity, after limits [m/s]
    omega_c: Any      # commanded angular velocity, after limits [rad/s]
    x_e: Any          # longitudinal error [m]
    y_e: Any          # lateral error [m]
    theta_e: Any      # heading error [rad]
    s1: Any           # angular sliding surface, eq. (15) [rad/s]
    s2: Any           # linear sliding surface, eq. (25) [m]
    s2_dot: Any       # its derivative, eq. (10) [m/s]
    g: Any            # fuzzy output G [m/s]
    g_hat: Any        # switching gain G_hat used at this step [m/s]
    saturated: Any    # a velocity or acceleration limit was active


def error_posture(x: Any, y: Any, theta: Any, x_r: Any, y_r: Any, theta_r: Any,
                  lib: Any = SCALAR) -> Tuple[Any, Any, Any]:
    """Tracking error in the robot frame (x_e [m], y_e [m], theta_e [rad]), eq. (8)."""
    c, s = lib.cos(theta), lib.sin(theta)
    dx, dy = x_r - x, y_r - y
    return c * dx + s * dy, -s * dx + c * dy, wrap_angle(theta_r - theta)


def angular_law(theta_e: Any, omega_r: Any, params: KinematicParams,
                lib: Any = SCALAR) -> Any:
    """GFTSM angular velocity omega_c [rad/s], eq. (18)."""
    return omega_r + params.beta * sig(theta_e, params.q / params.p, lib) + params.alpha * theta_e


def linear_law(x_e: Any, y_e: Any, v_r: Any, omega_r: Any, g_hat: Any,
               params: KinematicParams, lib: Any = SCALAR) -> Any:
    """Fuzzy exponential-reaching linear velocity v_c [m/s], eq. (36)."""
    s2 = x_e - y_e
    return (v_r + omega_r * x_e + omega_r * y_e + params.k * s2
            + g_hat * s2 / (lib.fabs(s2) + params.delta))


def s2_derivative(x_e: Any, y_e: Any, theta_e: Any, v: Any, omega: Any, v_r: Any,
                  lib: Any = SCALAR) -> Any:
    """Model value of s2_dot = x_e' - y_e' [m/s] from eq. (10) and measured (v, omega)."""
    return ((y_e * omega + v_r * lib.cos(theta_e) - v)
            - (-x_e * omega + v_r * lib.sin(theta_e)))


class KinematicController:
    """
    The kinematic controller of eq. (38); ``step`` gives the command from pose and reference.

    With ``batch=True`` every input may be a numpy array (one entry per run) and G_hat is kept
    per run; the arithmetic is the same as on floats.
    """

    def __init__(self, params: KinematicParams = KinematicParams(),
                 fuzzy: FuzzyParams = FuzzyParams(), limits: LimitParams = LimitParams(),
                 robot: RobotParams = RobotParams(), batch: bool = False) -> None:
        self.params = params
        self.robot = robot
        self.lib = ARRAY if batch else SCALAR
        self.fuzzy = FuzzyGain(fuzzy)
        self._g = self.fuzzy.g_array if batch else self.fuzzy.g
        self.limiter = CommandLimiter(limits, robot, self.lib)
        self.g_hat: Any = params.g_hat_init
        self._prev_v_r: Any = None
        self._law = {'paper': self._paper_law, 'coupled': self._coupled_law,
                     'kanayama': self._kanayama_law, 'smc_sign': self._smc_sign_law}[params.law]
        self.v_r_dot: Any = 0.0

    def reset(self) -> None:
        """Restart the adaptation (G_hat = G_hat(0)) and the limiter (base at rest)."""
        self.g_hat = self.params.g_hat_init
        self._prev_v_r = None
        self.limiter.reset()

    def _paper_law(self, x_e: Any, y_e: Any, theta_e: Any, v: Any, omega: Any, v_r: Any,
                   omega_r: Any, dt: float) -> Tuple[Any, ...]:
        p, lib = self.params, self.lib
        omega_c = angular_law(theta_e, omega_r, p, lib)
        s1 = (omega_r - omega) + p.alpha * theta_e + p.beta * sig(theta_e, p.q / p.p, lib)
        s2 = x_e - y_e
        s2_dot = s2_derivative(x_e, y_e, theta_e, v, omega, v_r, lib)
        g = self._g(s2, s2_dot)
        g_hat = self.g_hat
        v_c = linear_law(x_e, y_e, v_r, omega_r, g_hat, p, lib)
        self.g_hat = lib.minimum(g_hat + p.k1 * lib.fabs(g) * dt, p.g_hat_max)
        return v_c, omega_c, s1, s2, s2_dot, g, g_hat

    def _coupled_law(self, x_e: Any, y_e: Any, theta_e: Any, v: Any, omega: Any, v_r: Any,
                     omega_r: Any, dt: float) -> Tuple[Any, ...]:
        p, lib = self.params, self.lib
        g_hat = self.g_hat
        v_c, omega_c, s1, s2, s2_dot = coupled_law(x_e, y_e, theta_e, v, omega, v_r, omega_r,
                                                   self.v_r_dot, g_hat, p, lib)
        g = self._g(s2, s2_dot)
        self.g_hat = lib.minimum(g_hat + p.k1 * lib.fabs(g) * dt, p.g_hat_max)
        return v_c, omega_c, s1, s2, s2_dot, g, g_hat

    def _smc_sign_law(self, x_e: Any, y_e: Any, theta_e: Any, v: Any, omega: Any, v_r: Any,
                      omega_r: Any, dt: float) -> Tuple[Any, ...]:
        v_c, omega_c, s1, s2, s2_dot = smc_sign_law(x_e, y_e, theta_e, v, omega, v_r, omega_r,
                                                    self.v_r_dot, self.params, self.lib)
        zero = 0.0 * s2
        return v_c, omega_c, s1, s2, s2_dot, zero, zero

    def _kanayama_law(self, x_e: Any, y_e: Any, theta_e: Any, v: Any, omega: Any, v_r: Any,
                      omega_r: Any, dt: float) -> Tuple[Any, ...]:
        v_c, omega_c = kanayama_law(x_e, y_e, theta_e, v_r, omega_r, self.params, self.lib)
        # No sliding surfaces: s1 = theta_e' and s2 = x_e' - y_e' as in eq. (10), G = 0.
        s2 = x_e - y_e
        zero = 0.0 * s2
        return (v_c, omega_c, omega_r - omega, s2,
                s2_derivative(x_e, y_e, theta_e, v, omega, v_r, self.lib), zero, zero)

    def _update_v_r_dot(self, dt: float, v_r: Any, v_r_dot: Optional[Any]) -> None:
        """Use the given v_r' or a backward difference of v_r (zero at the first step)."""
        if v_r_dot is not None:
            self.v_r_dot = v_r_dot
        elif self._prev_v_r is None or dt <= 0.0:
            self.v_r_dot = 0.0 * v_r
        else:
            self.v_r_dot = (v_r - self._prev_v_r) / dt
        self._prev_v_r = v_r

    def step(self, t: float, dt: float, x: Any, y: Any, theta: Any, v: Any, omega: Any,
             x_r: Any, y_r: Any, theta_r: Any, v_r: Any, omega_r: Any,
             v_r_dot: Optional[Any] = None,
             omega_r_dot: Optional[Any] = None) -> KinematicOutput:
        """
        Command for the measured pose (x, y, theta), velocities (v, omega) and reference.

        ``t`` [s] is the time of the measurement, ``dt`` [s] the time since the previous step
        (it integrates G_hat and bounds the acceleration). ``v_r_dot`` [m/s^2] feeds the
        ``coupled`` and ``smc_sign`` laws (a backward difference of v_r when None);
        ``omega_r_dot`` [rad/s^2] is accepted for interface symmetry and unused by the laws.
        """
        if self._law is not self._paper_law and self._law is not self._kanayama_law:
            self._update_v_r_dot(dt, v_r, v_r_dot)
        x_e, y_e, theta_e = error_posture(x, y, theta, x_r, y_r, theta_r, self.lib)
        v_c, omega_c, s1, s2, s2_dot, g, g_hat = self._law(x_e, y_e, theta_e, v, omega, v_r,
                                                           omega_r, dt)
        v_l, omega_l, saturated = self.limiter.apply(v_c, omega_c, dt)
        if not self.limiter.unlimited:
            # Anti-windup (conditional integration): while a limit cuts the command, the
            # error it leaves is not the law's to remove, so G_hat does not grow.
            self.g_hat = self.lib.where(saturated, g_hat, self.g_hat)
        return KinematicOutput(v_l, omega_l, x_e, y_e, theta_e, s1, s2, s2_dot, g, g_hat,
                               saturated)
