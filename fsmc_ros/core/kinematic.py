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
``smc_sign``, ``offset_ism`` of :mod:`fsmc_ros.core.laws`, all on the same ``step``
interface. ``offset_ism`` (doc/offset_ism.md) carries integral states that remove
persistent disturbances; they are part of the controller state and of its outputs.

One step is :func:`kinematic_step`, the one source of the interpreted controller (the nodes)
and of the compiled loop (:mod:`fsmc_ros.core.kernel`).
"""

from __future__ import annotations

from typing import Any, NamedTuple

from fsmc_ros.core.fuzzy import FuzzyGain, surface_lookup
from fsmc_ros.core.laws import coupled_law, kanayama_law, offset_ism_law, smc_sign_law
from fsmc_ros.core.limits import CommandLimiter, limit_command, unlimited
from fsmc_ros.core.mathlib import jitable, SCALAR, sig
from fsmc_ros.core.params import (FuzzyParams, KinematicParams, LAWS, LimitParams,
                                  RobotParams)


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
    d_v_hat: Any      # offset_ism: integral action on v, K lambda z1 [m/s] (else 0)
    d_omega_hat: Any  # offset_ism: integral action on omega, K lambda z2 / b [rad/s]
    psi_hat: Any      # offset_ism: heading-offset estimate [rad]


@jitable
def error_posture(x: Any, y: Any, theta: Any, x_r: Any, y_r: Any, theta_r: Any,
                  lib: Any = SCALAR) -> tuple[Any, Any, Any]:
    """Tracking error in the robot frame (x_e [m], y_e [m], theta_e [rad]), eq. (8)."""
    c, s = lib.cos(theta), lib.sin(theta)
    dx, dy = x_r - x, y_r - y
    return c * dx + s * dy, -s * dx + c * dy, lib.wrap_angle(theta_r - theta)


@jitable
def terminal_term(theta_e: Any, params: KinematicParams, lib: Any = SCALAR) -> Any:
    """Return the terminal term beta sig(theta_e)^(q/p) of eq. (15) and (18) [rad/s]."""
    return params.beta * sig(theta_e, params.q / params.p, lib)


@jitable
def angular_law(theta_e: Any, omega_r: Any, params: KinematicParams,
                lib: Any = SCALAR) -> Any:
    """GFTSM angular velocity omega_c [rad/s], eq. (18)."""
    return omega_r + terminal_term(theta_e, params, lib) + params.alpha * theta_e


@jitable
def linear_law(x_e: Any, y_e: Any, v_r: Any, omega_r: Any, g_hat: Any,
               params: KinematicParams, lib: Any = SCALAR) -> Any:
    """Fuzzy exponential-reaching linear velocity v_c [m/s], eq. (36)."""
    s2 = x_e - y_e
    return (v_r + omega_r * x_e + omega_r * y_e + params.k * s2
            + g_hat * s2 / (lib.fabs(s2) + params.delta))


@jitable
def s2_derivative(x_e: Any, y_e: Any, theta_e: Any, v: Any, omega: Any, v_r: Any,
                  lib: Any = SCALAR) -> Any:
    """Model value of s2_dot = x_e' - y_e' [m/s] from eq. (10) and measured (v, omega)."""
    return ((y_e * omega + v_r * lib.cos(theta_e) - v)
            - (-x_e * omega + v_r * lib.sin(theta_e)))


# kinematic.law as an integer code, the form the compiled loop takes.
LAW_CODES = {law: i for i, law in enumerate(LAWS)}
PAPER, COUPLED, KANAYAMA, SMC_SIGN, OFFSET_ISM = (
    LAW_CODES[law] for law in ('paper', 'coupled', 'kanayama', 'smc_sign', 'offset_ism'))
# Indices of the controller state of kinematic_step (a list, or an array when compiled):
# Z1, Z2 the integrals of offset_ism's point error [m s], PSI_HAT its heading offset [rad];
# PREV_OMEGA, HAS_PREV_OMEGA, OMEGA_DOT the filtered derivative of the measured turn rate
# [rad/s^2] of its turn damping.
(G_HAT, PREV_V_R, HAS_PREV_V_R, V_R_DOT, Z1, Z2, PSI_HAT, PREV_OMEGA, HAS_PREV_OMEGA,
 OMEGA_DOT) = range(10)
STATE_SIZE = 10


@jitable
def kinematic_law(law: int, x_e: Any, y_e: Any, theta_e: Any, v: Any, omega: Any, v_r: Any,
                  omega_r: Any, v_r_dot: Any, g_hat: Any, params: Any,
                  lib: Any = SCALAR) -> tuple[Any, ...]:
    """
    Return (v_c, omega_c, s1, s2, s2_dot) of the law with code ``law`` (LAW_CODES).

    ``g_hat`` [m/s] is the switching gain of this step (``paper`` and ``coupled``).
    """
    if law == PAPER:
        # The power of the terminal term once for both (the interpreted step's pow; in the
        # compiled loop LLVM merged the two): omega_c is angular_law's, eq. (18), and s1 the
        # surface of eq. (15).
        terminal = terminal_term(theta_e, params, lib)
        omega_c = omega_r + terminal + params.alpha * theta_e
        s1 = ((omega_r - omega) + params.alpha * theta_e + terminal)
        s2 = x_e - y_e
        s2_dot = s2_derivative(x_e, y_e, theta_e, v, omega, v_r, lib)
        v_c = linear_law(x_e, y_e, v_r, omega_r, g_hat, params, lib)
        return v_c, omega_c, s1, s2, s2_dot
    if law == COUPLED:
        return coupled_law(x_e, y_e, theta_e, v, omega, v_r, omega_r, v_r_dot, g_hat, params,
                           lib)
    if law == SMC_SIGN:
        return smc_sign_law(x_e, y_e, theta_e, v, omega, v_r, omega_r, v_r_dot, params, lib)
    v_c, omega_c = kanayama_law(x_e, y_e, theta_e, v_r, omega_r, params, lib)
    # No sliding surfaces: s1 = theta_e' and s2 = x_e' - y_e' as in eq. (10), G = 0.
    s2 = x_e - y_e
    return (v_c, omega_c, omega_r - omega, s2,
            s2_derivative(x_e, y_e, theta_e, v, omega, v_r, lib))


@jitable
def kinematic_step(law: int, state: Any, limiter: Any, t: float, dt: float, x: Any, y: Any,
                   theta: Any, v: Any, omega: Any, x_r: Any, y_r: Any, theta_r: Any, v_r: Any,
                   omega_r: Any, has_v_r_dot: bool, v_r_dot_in: Any, params: Any,
                   limits: Any, robot: Any, rows: Any, grid: Any,
                   lib: Any = SCALAR) -> tuple[Any, ...]:
    """
    One step of the kinematic controller; update ``state`` and ``limiter`` in place.

    ``state`` holds (G_HAT, PREV_V_R, HAS_PREV_V_R, V_R_DOT), ``limiter`` the previous
    limited command (v, omega). v_r' is ``v_r_dot_in`` when ``has_v_r_dot``, else a
    backward difference of v_r (zero at the first step); only ``coupled`` and ``smc_sign``
    use it. Return the fields of :class:`KinematicOutput`, in order.
    """
    if law == COUPLED or law == SMC_SIGN:
        if has_v_r_dot:
            state[V_R_DOT] = v_r_dot_in
        elif state[HAS_PREV_V_R] == 0.0 or dt <= 0.0:
            state[V_R_DOT] = 0.0 * v_r
        else:
            state[V_R_DOT] = (v_r - state[PREV_V_R]) / dt
        state[PREV_V_R] = v_r
        state[HAS_PREV_V_R] = 1.0
    x_e, y_e, theta_e = error_posture(x, y, theta, x_r, y_r, theta_r, lib)
    g_hat = state[G_HAT]
    zero = 0.0 * x_e
    e1 = e2 = zero
    if law == OFFSET_ISM:
        if params.ism_turn_damping > 0.0:
            # omega' of the turn damping: the backward difference of the measured turn rate
            # through a first-order filter of time constant ism_turn_filter, exact for the
            # difference held over dt (zero at the first step).
            if state[HAS_PREV_OMEGA] != 0.0 and dt > 0.0:
                a = 1.0
                if params.ism_turn_filter > 0.0:
                    a = 1.0 - lib.exp(-dt / params.ism_turn_filter)
                rate = (omega - state[PREV_OMEGA]) / dt
                state[OMEGA_DOT] = state[OMEGA_DOT] + a * (rate - state[OMEGA_DOT])
            state[PREV_OMEGA] = omega
            state[HAS_PREV_OMEGA] = 1.0
        v_c, omega_c, e1, e2, s2, s1, s2_dot = offset_ism_law(
            x, y, theta, v, omega, x_r, y_r, theta_r, v_r, omega_r, state[Z1], state[Z2],
            state[PSI_HAT], g_hat, state[OMEGA_DOT], params, lib)
    else:
        v_c, omega_c, s1, s2, s2_dot = kinematic_law(law, x_e, y_e, theta_e, v, omega, v_r,
                                                     omega_r, state[V_R_DOT], g_hat, params,
                                                     lib)
    if law == PAPER or law == COUPLED or law == OFFSET_ISM:
        # G of the fuzzy system (Sec. 3.3) on the control surface ``rows``, ``grid``.
        g = surface_lookup(rows, grid, s2, s2_dot)
        state[G_HAT] = lib.minimum(g_hat + params.k1 * lib.fabs(g) * dt, params.g_hat_max)
    else:
        g = g_hat = 0.0 * s2
    prev_v, prev_omega = limiter[0], limiter[1]
    v_l, omega_l, saturated = limit_command(prev_v, prev_omega, v_c, omega_c, dt, limits,
                                            robot, lib)
    limiter[0], limiter[1] = v_l, omega_l
    cut = saturated and not unlimited(limits)
    if cut:
        # Anti-windup (conditional integration): while a limit cuts the command, the
        # error it leaves is not the law's to remove, so G_hat does not grow.
        state[G_HAT] = g_hat
    if law != OFFSET_ISM:
        return (v_l, omega_l, x_e, y_e, theta_e, s1, s2, s2_dot, g, g_hat, saturated, zero,
                zero, zero)
    gain = params.ism_k * params.ism_lambda
    d_v, d_w = gain * state[Z1], gain * state[Z2] / params.ism_offset
    psi = state[PSI_HAT]
    if gain > 0.0:
        # The integrals within |K lambda z| <= ism_d_max; an axis whose output is at a limit
        # integrates only where that lowers its command (clamping anti-windup). The other
        # axis, only scaled with it to keep the curvature, integrates on: its output still
        # grows with its command. The wheel-speed limit is counted against v.
        z_max = params.ism_d_max / gain
        cut_v, cut_w = cut, cut
        if cut:
            near = 1.0 - 1e-9
            wheels = lib.maximum(lib.fabs(v_l + robot.half_track * omega_l),
                                 lib.fabs(v_l - robot.half_track * omega_l))
            cut_v = (wheels >= near * limits.wheel_speed_max * robot.wheel_radius
                     or lib.fabs(v_l) >= near * limits.v_max
                     or lib.fabs(v_l - prev_v) >= near * limits.accel_v_max * dt)
            cut_w = (lib.fabs(omega_l) >= near * limits.omega_max
                     or lib.fabs(omega_l - prev_omega) >= near * limits.accel_omega_max * dt)
        if not cut_v or e1 * v_c < 0.0:
            state[Z1] = lib.minimum(lib.maximum(state[Z1] + e1 * dt, -z_max), z_max)
        if not cut_w or e2 * omega_c < 0.0:
            state[Z2] = lib.minimum(lib.maximum(state[Z2] + e2 * dt, -z_max), z_max)
    if params.ism_psi_tau > 0.0 and lib.fabs(v_r) > 0.0:
        # First-order filter of theta - theta_r, exact for a held input over dt; it learns
        # the slide's heading offset while the point tracks (|e| within about delta).
        w = params.delta * params.delta
        a = (1.0 - lib.exp(-dt / params.ism_psi_tau)) * w / (w + e1 * e1 + e2 * e2)
        p = psi - a * (theta_e + psi)
        state[PSI_HAT] = lib.minimum(lib.maximum(p, -params.ism_psi_max), params.ism_psi_max)
    return (v_l, omega_l, x_e, y_e, theta_e, s1, s2, s2_dot, g, g_hat, saturated, d_v, d_w,
            psi)


class KinematicController:
    """
    The kinematic controller of eq. (38); ``step`` gives the command from pose and reference.

    Floats in, floats out (the nodes); the compiled loop runs the same
    :func:`kinematic_step` over whole runs.
    """

    def __init__(self, params: KinematicParams = KinematicParams(),
                 fuzzy: FuzzyParams = FuzzyParams(), limits: LimitParams = LimitParams(),
                 robot: RobotParams = RobotParams()) -> None:
        self.params = params
        self.robot = robot
        self.lib = SCALAR
        self.fuzzy = FuzzyGain(fuzzy)
        self.limiter = CommandLimiter(limits, robot)
        self.law = LAW_CODES[params.law]
        self.reset_state()

    @property
    def g_hat(self) -> float:
        """Return the switching gain G_hat of the next step [m/s]."""
        return self._state[G_HAT]

    @g_hat.setter
    def g_hat(self, value: float) -> None:
        self._state[G_HAT] = value

    def reset_state(self) -> None:
        """Set the controller state to its start: G_hat = G_hat(0), everything else zero."""
        self._state = [float(self.params.g_hat_init)] + [0.0] * (STATE_SIZE - 1)

    def reset_integrals(self) -> None:
        """Zero the states of ``offset_ism``: integrals, psi_hat, omega' (watchdog, deactivate)."""
        for i in (Z1, Z2, PSI_HAT, PREV_OMEGA, HAS_PREV_OMEGA, OMEGA_DOT):
            self._state[i] = 0.0

    def take_integrals(self, other: KinematicController) -> None:
        """Continue from the ``offset_ism`` states of ``other`` (a reconfigured controller)."""
        for i in (Z1, Z2, PSI_HAT, PREV_OMEGA, HAS_PREV_OMEGA, OMEGA_DOT):
            self._state[i] = other._state[i]

    @property
    def v_r_dot(self) -> float:
        """Return the v_r' [m/s^2] used at the last step."""
        return self._state[V_R_DOT]

    def reset(self) -> None:
        """Restart the adaptation (G_hat = G_hat(0), integrals and psi_hat zero), the limiter."""
        self.reset_state()
        self.limiter.reset()

    def step(self, t: float, dt: float, x: Any, y: Any, theta: Any, v: Any, omega: Any,
             x_r: Any, y_r: Any, theta_r: Any, v_r: Any, omega_r: Any,
             v_r_dot: Any | None = None,
             omega_r_dot: Any | None = None) -> KinematicOutput:
        """
        Command for the measured pose (x, y, theta), velocities (v, omega) and reference.

        ``t`` [s] is the time of the measurement, ``dt`` [s] the time since the previous step
        (it integrates G_hat and bounds the acceleration). ``v_r_dot`` [m/s^2] feeds the
        ``coupled`` and ``smc_sign`` laws (a backward difference of v_r when None);
        ``omega_r_dot`` [rad/s^2] is accepted for interface symmetry and unused by the laws.
        """
        fz = self.fuzzy
        return KinematicOutput(*kinematic_step(
            self.law, self._state, self.limiter.state, t, dt, x, y, theta, v, omega, x_r, y_r,
            theta_r, v_r, omega_r, v_r_dot is not None, 0.0 if v_r_dot is None else v_r_dot,
            self.params, self.limiter.limits, self.robot, fz.rows, fz.lookup))
