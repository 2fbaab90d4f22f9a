"""
A velocity-controlled differential-drive base (``plant.model: velocity``, DESIGN.md §7).

What a base driver or diff_drive_controller does with ``/cmd_vel``, in order:

1. speed limiter of each axis (v, omega), once per control step of length dt, as
   diff_drive_controller's ``SpeedLimiter``: jerk, then acceleration, then velocity;
2. wheel-speed set points, eq. (1)-(2): w_r = (v + L omega) / R, w_l = (v - L omega) / R;
3. command delay D = delay_steps dt + delay, realized as a whole number of internal steps
   h = dt / plant.substeps (the set point at time t is the one commanded at t - D);
4. first-order wheel-speed lag, T w' = w_sp - w, solved exactly over each internal step:
   w(t + h) = w_sp + (w(t) - w_sp) e^(-h/T)  (T = 0: w = w_sp); or, per axis, a
   second-order response (a wheel-speed loop that overshoots, a chassis on soft tyres): on
   the common and differential modes a = (w_r + w_l) / 2 (v = R a) and b = (w_r - w_l) / 2
   (omega = R b / L), with natural frequency w_n and damping zeta of that axis
   (``base.v_natural_frequency``, ``v_damping``, ``omega_natural_frequency``,
   ``omega_damping``; w_n = 0 keeps the first-order lag on that axis):
   a'' + 2 zeta w_n a' + w_n^2 a = w_n^2 a_sp. With the set point held over an internal
   step, z = (a - a_sp, a') obeys z' = A z, A = [[0, 1], [-w_n^2, -2 zeta w_n]], solved
   exactly: z(s) = e^(A s) z(0), and the wheel angle gains a_sp h + [1 0] (int_0^h e^(A s) ds)
   z(0) = a_sp h + [1 0] A^-1 (e^(A h) - I) z(0); e^(A s) of the 2 x 2 matrix in closed form
   (:func:`exp2`). A skid steer speeds up more slowly while it turns (its tyres slide
   sideways, so a longitudinal slip buys less force): with ``base.v_lag_per_turn`` k > 0
   the v axis runs 1 + k |omega_w| times slower, omega_w = R (u_r - u_l) / (2 L) the turn
   rate the wheels are set to over the internal step (their set points u, after the
   delay; held over the step, so it stays exact): its lag is T (1 + k |omega_w|), or its
   natural frequency w_n / (1 + k |omega_w|) at the same damping; omega keeps its own
   response;
5. ground speeds with slip ratios s_r, s_l: v_w = R ((1 - s_r) w_r + (1 - s_l) w_l) / 2,
   omega_w = R ((1 - s_r) w_r - (1 - s_l) w_l) / (2 L); then what the wheels do not say
   (skid steer, floor, slope; doc/real_bases.md): v = g_v v_w + b_v,
   omega = g_omega F(dz(omega_w, omega_s)) + b_omega with the turn deadband
   dz(u, s) = sign(u) max(|u| - s, 0) and F the turn's stick-slip (``base.omega_breakaway``
   s_b, ``omega_kinetic`` s_k <= s_b; F(u) = u when s_b = 0): a Coulomb friction moment
   with stiction above its kinetic level, with memory m of the state (0 stuck, +-1 slipping
   that way). Stuck, F = 0 until |u| > s_b, then m = sign(u); slipping,
   F(u) = m max(m u - s, 0) until m u <= s, then m = 0, where the resistance s is s_k, or
   with a slip time tau_s (``base.omega_slip_time``: a chassis that breaks loose gradually)
   falls from s_b towards s_k: s = s_k + (s_b - s_k) e^(-j h / tau_s) on the j-th internal
   step of the slip (j = 1, 2, ...). The state and s are those of the command at the start
   of each internal step (held over it), so with tau_s = 0 the base breaks loose with a jump
   of s_b - s_k, and sticks again continuously. Then the paper's kinematic disturbances of
   eq. (3) as velocity disturbances (v + dv, omega + d_omega). A skid steer turns about a
   centre of rotation displaced by x_icr along its x axis, so it also slides sideways at
   v_y = -x_icr omega (Kozlowski and Pazderski, 2004):
   x' = cos(theta) v - sin(theta) v_y + c_x, y' = sin(theta) v + cos(theta) v_y + c_y,
   theta' = omega (RK4 on h), with (c_x, c_y) a world-frame drift (``base.drift_x``,
   ``drift_y``: a slope pushes the base downhill whatever its heading; in the body frame it is
   c_x cos(theta) + c_y sin(theta) forward and -c_x sin(theta) + c_y cos(theta) sideways, a
   disturbance that turns with the base, unlike the body-frame biases);
6. odometry at each control step from the encoder readings floor(phi / q) q, q = 2 pi / N
   (N ticks per revolution; N = 0: exact angles), integrated as diff_drive_controller does
   (second-order Runge-Kutta on the heading): ds = R (dphi_r + dphi_l) / 2,
   dtheta = R (dphi_r - dphi_l) / (2 L), x += ds cos(theta + dtheta / 2), ...; its velocities
   are ds / dt and dtheta / dt. Slip moves the base less than the wheels turn, so the
   odometry drifts from the truth. With ``base.odometry: truth`` the base reports its true
   pose and body velocities (v + c_x cos(theta) + c_y sin(theta), omega) instead (a
   localisation, or a simulator's ground truth).

The dynamic disturbances R(t) of eq. (40) act on torques and have no meaning here.

A step is :func:`velocity_base_step` and a reading :func:`velocity_base_odometry`, shared by
the interpreted base (the nodes) and the compiled loop (:mod:`fsmc_ros.core.kernel`), where
every run of a batch has its own lag, delay, slip and encoder resolution.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np

from fsmc_ros.core.disturbance import disturbance_value
from fsmc_ros.core.mathlib import jitable, SCALAR, table2d
from fsmc_ros.core.params import BaseParams, PlantParams, RobotParams

_INF = math.inf
TWO_PI = 2.0 * math.pi


# Indices of the base's memory (a list, or an array when compiled) besides its state.
# RATE_A, RATE_B: the rates a', b' [rad/s^2] of the second-order axes; SLIDE: the turn's
# stick-slip state (0 stuck, +-1 slipping in that direction); LEVEL: its resistance while
# slipping [rad/s] (falling from the breakaway level to the kinetic one).
(K, V_H0, V_H1, W_H0, W_H1, LIM_V, LIM_W, ODOM_X, ODOM_Y, ODOM_THETA, ENC_R, ENC_L, TRUE_V,
 TRUE_W, RATE_A, RATE_B, SLIDE, LEVEL) = range(18)
MEMORY = 18
# Fields of the coefficient tuple of velocity_base_step (base_coefficients); ``skid`` is 1.0
# when a field of SKID_FIELDS differs from its default (else the step is the plain one).
# ``axes`` is 1.0 when an axis is second order (the step then runs per axis, with the
# coefficients AXIS_COEFFICIENTS of each, prefixed v_ and w_); ``stick`` when the turn has a
# breakaway; ``drift`` when the world-frame drift is not zero; ``pose`` 0.0 integrates only
# the heading (the open-loop replays of fsmc identify compare velocities).
AXIS_COEFFICIENTS = ('c0', 'p00', 'p01', 'p10', 'p11', 'm00', 'm01', 'g0', 'g1')
COEFFICIENTS = ('substeps', 'h', 'delay', 'depth', 'decay', 'decay_half', 'angle_gain', 'cont',
                'slip_right', 'slip_left', 'ticks', 'v_gain', 'omega_gain', 'icr_offset',
                'omega_stiction', 'v_bias', 'omega_bias', 'skid', 'truth', 'axes',
                *(f'v_{n}' for n in AXIS_COEFFICIENTS), *(f'w_{n}' for n in AXIS_COEFFICIENTS),
                'omega_breakaway', 'omega_kinetic', 'stick', 'drift_x', 'drift_y', 'drift',
                'pose', 'v_lag_per_turn', 'v_wn', 'v_zeta', 'slip_decay')
# The base's parameters that the wheels do not see, with their neutral values.
SKID_FIELDS = {'v_gain': 1.0, 'omega_gain': 1.0, 'icr_offset': 0.0, 'omega_stiction': 0.0,
               'v_bias': 0.0, 'omega_bias': 0.0}
# The richer structures' parameters with their neutral values (off).
STRUCTURE_FIELDS = {'v_natural_frequency': 0.0, 'v_damping': 1.0,
                    'omega_natural_frequency': 0.0, 'omega_damping': 1.0,
                    'omega_breakaway': 0.0, 'omega_kinetic': 0.0, 'drift_x': 0.0,
                    'drift_y': 0.0, 'v_lag_per_turn': 0.0, 'omega_slip_time': 0.0}
# Indices of the coefficients the step reads by name (numba needs each as a constant).
(C_AXES, C_BREAK, C_KINETIC, C_STICK, C_DRIFT_X, C_DRIFT_Y, C_DRIFT, C_POSE, C_TURN_LAG,
 C_V_WN, C_V_ZETA, C_SLIP_DECAY) = (
    COEFFICIENTS.index(n) for n in ('axes', 'omega_breakaway', 'omega_kinetic', 'stick',
                                    'drift_x', 'drift_y', 'drift', 'pose', 'v_lag_per_turn',
                                    'v_wn', 'v_zeta', 'slip_decay'))
(CV0, CV1, CV2, CV3, CV4, CV5, CV6, CV7, CV8) = (
    COEFFICIENTS.index(f'v_{n}') for n in AXIS_COEFFICIENTS)
(CW0, CW1, CW2, CW3, CW4, CW5, CW6, CW7, CW8) = (
    COEFFICIENTS.index(f'w_{n}') for n in AXIS_COEFFICIENTS)


@jitable
def speed_limit(u: Any, u0: Any, u1: Any, dt: float, max_velocity: float,
                max_acceleration: float, max_jerk: float, lib: Any = SCALAR) -> Any:
    """
    Limit the new value u given the two previous outputs u0 (at t - dt) and u1 (t - 2 dt).

    Jerk: the acceleration (u - u0) / dt differs from (u0 - u1) / dt by at most
    max_jerk dt; acceleration: |u - u0| <= max_acceleration dt; velocity: |u| <= max.
    """
    if max_jerk != _INF:
        a0 = (u0 - u1) / dt
        da = max_jerk * dt
        a = a0 + lib.minimum(lib.maximum((u - u0) / dt - a0, -da), da)
        u = u0 + a * dt
    if max_acceleration != _INF:
        du = max_acceleration * dt
        u = u0 + lib.minimum(lib.maximum(u - u0, -du), du)
    if max_velocity != _INF:
        u = lib.minimum(lib.maximum(u, -max_velocity), max_velocity)
    return u


class SpeedLimiter:
    """One axis of diff_drive_controller's speed limiter: jerk, acceleration, velocity."""

    def __init__(self, max_velocity: float = _INF, max_acceleration: float = _INF,
                 max_jerk: float = _INF, lib: Any = SCALAR) -> None:
        self.max_velocity = float(max_velocity)      # [unit/s^0] e.g. m/s
        self.max_acceleration = float(max_acceleration)  # [unit/s]
        self.max_jerk = float(max_jerk)              # [unit/s^2]
        self.lib = lib

    def limit(self, u: Any, u0: Any, u1: Any, dt: float) -> Any:
        """Limit u given the previous outputs u0 (t - dt) and u1 (t - 2 dt): speed_limit."""
        return speed_limit(u, u0, u1, dt, self.max_velocity, self.max_acceleration,
                           self.max_jerk, self.lib)


def delay_substeps(base: BaseParams, plant: PlantParams, dt: float) -> int:
    """Command delay D = delay_steps dt + delay in internal steps h = dt / substeps."""
    s = int(plant.substeps)
    return int(base.delay_steps) * s + int(round(base.delay * s / dt))


@jitable
def encoder_reading(phi: float, ticks: float, lib: Any = SCALAR) -> float:
    """Angle [rad] an encoder of ``ticks`` per revolution reads for the wheel angle phi."""
    if ticks <= 0:
        return phi
    q = TWO_PI / ticks
    return lib.floor(phi / q) * q


def encoder_angle(phi: Any, ticks: Any, lib: Any = SCALAR) -> Any:
    """Angle [rad] an encoder of ``ticks`` per revolution reads (floats or arrays)."""
    if lib is SCALAR:
        return encoder_reading(phi, ticks)
    ticks = np.asarray(ticks, dtype=float)
    q = TWO_PI / np.where(ticks > 0, ticks, 1.0)
    return np.where(ticks > 0, np.floor(phi / q) * q, phi)


def exp2(a: Any, t: float) -> np.ndarray:
    """
    Return e^(A t) of a real 2 x 2 matrix A in closed form (Cayley-Hamilton).

    With tau = tr A, mu^2 = tau^2 / 4 - det A and B = A - (tau / 2) I:
    e^(A t) = e^(tau t / 2) (cosh(mu t) I + t sinh(mu t) / (mu t) B); mu is imaginary for an
    underdamped A (cos, sin), and sinh(x) / x its series near x = 0 (critical damping).
    """
    return np.array(_exp2(float(a[0][0]), float(a[0][1]), float(a[1][0]), float(a[1][1]), t))


@jitable
def _exp2(a00: float, a01: float, a10: float, a11: float,
          t: float) -> tuple[tuple[float, float], tuple[float, float]]:
    """Return e^(A t) of A = [[a00, a01], [a10, a11]] as nested tuples (:func:`exp2`)."""
    tau = a00 + a11
    x2 = (0.25 * tau * tau - (a00 * a11 - a01 * a10)) * t * t   # (mu t)^2, real
    if abs(x2) < 1e-6:
        ch = 1.0 + x2 / 2.0 + x2 * x2 / 24.0
        sh = 1.0 + x2 / 6.0 + x2 * x2 / 120.0   # sinh(x) / x
    elif x2 > 0.0:
        x = math.sqrt(x2)
        ch, sh = math.cosh(x), math.sinh(x) / x
    else:
        x = math.sqrt(-x2)
        ch, sh = math.cos(x), math.sin(x) / x
    g = math.exp(0.5 * tau * t)
    d = 0.5 * (a00 - a11)
    return ((g * (ch + t * sh * d), g * t * sh * a01),
            (g * t * sh * a10, g * (ch - t * sh * d)))


@functools.lru_cache(maxsize=4096)
def second_order_coefficients(frequency: float, damping: float, h: float) -> tuple[float, ...]:
    """Return one axis's :data:`AXIS_COEFFICIENTS` (:func:`second_order_axis`), cached."""
    return second_order_axis(frequency, damping, h)


@jitable
def second_order_axis(frequency: float, damping: float, h: float) -> tuple[float, ...]:
    """
    Return one axis's :data:`AXIS_COEFFICIENTS` for w_n = ``frequency``, zeta, step h.

    z = (a - a_sp, a') with the set point held: z(s) = e^(A s) z(0),
    A = [[0, 1], [-w_n^2, -2 zeta w_n]]. c0 = 1 (the value at s = 0 is continuous),
    p = e^(A h) (value and rate at h), m = the first row of e^(A h/2) (the value at h/2),
    g = the first row of int_0^h e^(A s) ds = A^-1 (e^(A h) - I) (the wheel angle), with
    A^-1 = [[-2 zeta / w_n, -1 / w_n^2], [1, 0]].
    """
    a10, a11 = -frequency * frequency, -2.0 * damping * frequency
    (p00, p01), (p10, p11) = _exp2(0.0, 1.0, a10, a11, h)
    (m00, m01), _ = _exp2(0.0, 1.0, a10, a11, 0.5 * h)
    i00, i01 = -2.0 * damping / frequency, -1.0 / (frequency * frequency)
    g0 = i00 * (p00 - 1.0) + i01 * p10
    g1 = i00 * p01 + i01 * (p11 - 1.0)
    return (1.0, p00, p01, p10, p11, m00, m01, g0, g1)


@jitable
def first_order_coefficients(decay: float, decay_half: float, angle_gain: float,
                             cont: float) -> tuple[float, ...]:
    """Return one axis's :data:`AXIS_COEFFICIENTS` for the first-order lag (rate unused)."""
    return (cont, decay, 0.0, 0.0, 0.0, decay_half, 0.0, angle_gain, 0.0)


@jitable
def first_order_axis(time_constant: float, h: float) -> tuple[float, ...]:
    """
    Return one axis's :data:`AXIS_COEFFICIENTS` for the lag T = ``time_constant`` over h.

    Exact: decay e^(-h/T), e^(-h/(2T)) and the angle gain T (1 - e^(-h/T)), the integral of
    e^(-s/T) over [0, h]; T = 0: no lag (the value is the set point's, cont 0).
    """
    if time_constant <= 0.0:
        return first_order_coefficients(0.0, 0.0, 0.0, 0.0)
    decay = math.exp(-h / time_constant)
    return first_order_coefficients(decay, math.exp(-0.5 * h / time_constant),
                                    time_constant * (1.0 - decay), 1.0)


def base_coefficients(base: BaseParams, plant: PlantParams, dt: float,
                      time_constant: float | None = None, delay: int | None = None,
                      slip_right: float | None = None, slip_left: float | None = None,
                      ticks: float | None = None) -> tuple[Any, ...]:
    """
    Return the coefficients of :func:`velocity_base_step`, in :data:`COEFFICIENTS` order.

    ``delay`` is in internal steps; a value given overrides the one of ``base`` (a run of a
    batch). The lag over an internal step h is exact (:func:`first_order_axis`), and so is
    a second-order axis (:func:`second_order_coefficients`). The fields of :data:`SKID_FIELDS`,
    :data:`STRUCTURE_FIELDS` and ``odometry`` come from ``base``.
    """
    substeps = int(plant.substeps)
    h = float(dt) / substeps
    tc = float(base.wheel_time_constant if time_constant is None else time_constant)
    d = int(delay_substeps(base, plant, dt) if delay is None else delay)
    first = first_order_axis(tc, h)
    values = {name: float(getattr(base, name)) for name in STRUCTURE_FIELDS}
    return (substeps, h, d, d // substeps + 2, first[1], first[5], first[7], first[0],
            float(base.slip_right if slip_right is None else slip_right),
            float(base.slip_left if slip_left is None else slip_left),
            float(base.encoder_ticks_per_rev if ticks is None else ticks),
            *(float(getattr(base, name)) for name in SKID_FIELDS),
            1.0 if values['omega_breakaway'] > 0.0 or any(
                getattr(base, n) != v for n, v in SKID_FIELDS.items()) else 0.0,
            1.0 if base.odometry == 'truth' else 0.0, *structure_coefficients(values, h, first))


def structure_coefficients(values: dict[str, float], h: float,
                           first: tuple[float, ...]) -> tuple[float, ...]:
    """
    Return the coefficients from ``axes`` on for the :data:`STRUCTURE_FIELDS` values.

    ``first`` is the first-order axis (:func:`first_order_coefficients`) an axis without a
    natural frequency keeps; ``pose`` is 1.0. A turn lag (``v_lag_per_turn`` > 0) runs the
    step per axis, with v's natural frequency and damping (``v_wn`` 0: first order).
    """
    axes = []
    for axis in ('v', 'omega'):
        wn = values[f'{axis}_natural_frequency']
        axes.append(second_order_coefficients(wn, values[f'{axis}_damping'], h)
                    if wn > 0.0 else first)
    turn = values['v_lag_per_turn']
    v_wn = values['v_natural_frequency']
    stick = values['omega_breakaway'] > 0.0
    slip = values['omega_slip_time']
    drift = values['drift_x'] != 0.0 or values['drift_y'] != 0.0
    per_axis = axes[0] is not first or axes[1] is not first or turn > 0.0
    return (1.0 if per_axis else 0.0, *axes[0], *axes[1],
            values['omega_breakaway'], values['omega_kinetic'], 1.0 if stick else 0.0,
            values['drift_x'], values['drift_y'], 1.0 if drift else 0.0, 1.0, turn,
            v_wn if v_wn > 0.0 else 0.0, values['v_damping'],
            math.exp(-h / slip) if slip > 0.0 else 0.0)


@jitable
def turn_deadband(u: float, stiction: float) -> float:
    """dz(u, s) = sign(u) max(|u| - s, 0): the turn rate [rad/s] a differential u leaves."""
    if u > stiction:
        return u - stiction
    if u < -stiction:
        return u + stiction
    return 0.0 * u


@jitable
def stick_slip(u: float, slide: float, level: float) -> float:
    """F(u) = m max(m u - s, 0) slipping (m = ``slide`` = +-1, s its level), 0 stuck [rad/s]."""
    if slide > 0.0:
        return max(u - level, 0.0)
    if slide < 0.0:
        return min(u + level, 0.0)
    return 0.0 * u


@jitable
def slide_state(u: float, slide: float, breakaway: float, level: float) -> float:
    """Return the stick-slip state after a turn command u [rad/s]: breakaway, re-stick."""
    if slide == 0.0:
        if u > breakaway:
            return 1.0
        if u < -breakaway:
            return -1.0
        return 0.0
    if slide * u <= level:
        return 0.0
    return slide


@jitable
def ground_speed(a: float, b: float, c_v: float, c_w: float, gr: float, gl: float,
                 disturbed: bool, d: Any, skid: bool, coef: Any,
                 slide: float = 0.0, level: float = 0.0) -> tuple[float, float]:
    """
    Ground speeds (v [m/s], omega [rad/s]) of wheel speeds (a, b) [rad/s] with slip.

    ``d`` = (dv, d_omega, ...) at the time of the evaluation when ``disturbed``; with
    ``skid`` the gains, deadband and biases of ``coef`` (:data:`COEFFICIENTS` 11-16) apply,
    and the turn's stick-slip in the state ``slide`` (resistance ``level`` [rad/s] while
    slipping) when ``coef`` has one.
    """
    v = c_v * (gr * a + gl * b)
    w = c_w * (gr * a - gl * b)
    if skid:
        v = coef[11] * v + coef[15]
        u = turn_deadband(w, coef[14])
        if coef[C_STICK] != 0.0:
            u = stick_slip(u, slide, level)
        w = coef[12] * u + coef[16]
    if disturbed:
        v, w = v + d[0], w + d[1]
    return v, w


@jitable
def axis_response(e: float, r: float, c0: float, p00: float, p01: float, p10: float,
                  p11: float, m00: float, m01: float, g0: float,
                  g1: float) -> tuple[float, float, float, float, float]:
    """
    One axis over an internal step from its error e = a - a_sp and rate r = a'.

    Return the errors at s = 0, h/2 and h, the rate at h and the integral of the error over
    [0, h] (:data:`AXIS_COEFFICIENTS`; first order: r stays 0).
    """
    return (c0 * e, m00 * e + m01 * r, p00 * e + p01 * r, p10 * e + p11 * r, g0 * e + g1 * r)


@jitable
def velocity_base_step(state: Any, memory: Any, set_points: Any, t: float, dt: float,
                       v_cmd: float, omega_cmd: float, robot: Any, params: Any, coef: Any,
                       disturbed: bool, table: Any, omegas: Any, phases: Any, start: float,
                       end: float, t_known: float, d_known: Any,
                       lib: Any = SCALAR) -> tuple[float, Any]:
    """
    Apply (v_cmd [m/s], omega_cmd [rad/s]) over [t, t + dt]; update the base in place.

    ``state`` is the truth (x, y, theta, w_r, w_l, phi_r, phi_l), ``memory`` the step count,
    limiter history and odometry (K..ENC_L), ``set_points[m % depth, 0 | 1]`` the wheel set
    points (right, left) [rad/s] of control step m; ``coef`` from :func:`base_coefficients`;
    ``table`` .. ``end`` the disturbance (:func:`disturbance_value`), known to be
    ``d_known`` at ``t_known`` (nan: none). Return the last time the disturbance was
    evaluated at and its value there.
    """
    substeps, h, delay, depth = coef[0], coef[1], coef[2], coef[3]
    e, e2, ag, cont, slip_r, slip_l = coef[4], coef[5], coef[6], coef[7], coef[8], coef[9]
    skid, icr = coef[17] != 0.0, coef[13]
    axes, stick, drift = coef[C_AXES] != 0.0, coef[C_STICK] != 0.0, coef[C_DRIFT] != 0.0
    pose = coef[C_POSE] != 0.0
    turn_lag = coef[C_TURN_LAG]
    # the first-order lag T [s] of the coefficients: angle gain T (1 - e^(-h/T))
    lag = ag / (1.0 - e) if turn_lag > 0.0 and e < 1.0 else 0.0
    slide, level = memory[SLIDE], memory[LEVEL]
    rate_a, rate_b = memory[RATE_A], memory[RATE_B]
    ra, half = robot.wheel_radius, robot.half_track
    v_l = speed_limit(v_cmd, memory[V_H0], memory[V_H1], dt, params.v_max, params.accel_v_max,
                      params.jerk_v_max, lib)
    w_l = speed_limit(omega_cmd, memory[W_H0], memory[W_H1], dt, params.omega_max,
                      params.accel_omega_max, params.jerk_omega_max, lib)
    memory[V_H1], memory[V_H0] = memory[V_H0], v_l
    memory[W_H1], memory[W_H0] = memory[W_H0], w_l
    memory[LIM_V], memory[LIM_W] = v_l, w_l
    k = int(memory[K])
    slot = k % depth
    set_points[slot, 0] = (v_l + half * w_l) / ra
    set_points[slot, 1] = (v_l - half * w_l) / ra
    gr, gl = 1.0 - slip_r, 1.0 - slip_l
    c_v, c_w = 0.5 * ra, 0.5 * ra / half
    x, y, th, wr, wl, pr, pl = (state[0], state[1], state[2], state[3], state[4], state[5],
                                state[6])
    zero = (0.0, 0.0, 0.0, 0.0)
    d2 = zero
    vd, wd = 0.0 * x, 0.0 * x
    for i in range(substeps):
        t0 = t + i * h
        m = (k * substeps + i - delay) // substeps  # control step whose command acts now
        if m < 0 or k - m >= depth:
            ur, ul = 0.0, 0.0
        else:
            ur, ul = set_points[m % depth, 0], set_points[m % depth, 1]
        if axes:
            # Per axis (common mode a, differential b), each first or second order.
            ua, ub = 0.5 * (ur + ul), 0.5 * (ur - ul)
            if turn_lag > 0.0:
                # v runs 1 + k |omega_w| times slower, omega_w the turn the wheels are set to
                slow = 1.0 + turn_lag * abs(c_w * (ur - ul))
                if coef[C_V_WN] > 0.0:
                    cv = second_order_axis(coef[C_V_WN] / slow, coef[C_V_ZETA], h)
                else:
                    cv = first_order_axis(lag * slow, h)
                a0, am, ae, rate_a, ia = axis_response(
                    0.5 * (wr + wl) - ua, rate_a, cv[0], cv[1], cv[2], cv[3], cv[4], cv[5],
                    cv[6], cv[7], cv[8])
            else:
                a0, am, ae, rate_a, ia = axis_response(
                    0.5 * (wr + wl) - ua, rate_a, coef[CV0], coef[CV1], coef[CV2], coef[CV3],
                    coef[CV4], coef[CV5], coef[CV6], coef[CV7], coef[CV8])
            b0, bm, be, rate_b, ib = axis_response(
                0.5 * (wr - wl) - ub, rate_b, coef[CW0], coef[CW1], coef[CW2], coef[CW3],
                coef[CW4], coef[CW5], coef[CW6], coef[CW7], coef[CW8])
            wr_0, wl_0 = ur + a0 + b0, ul + a0 - b0
            wr_m, wl_m = ur + am + bm, ul + am - bm
            wr_e, wl_e = ur + ae + be, ul + ae - be
        else:
            # Exact wheel speeds at s = 0, h/2, h of the lag, then the ground speeds.
            wr_m, wl_m = ur + (wr - ur) * e2, ul + (wl - ul) * e2
            wr_e, wl_e = ur + (wr - ur) * e, ul + (wl - ul) * e
            wr_0, wl_0 = ur + (wr - ur) * cont, ul + (wl - ul) * cont
        d0, d1, d2 = zero, zero, zero
        if disturbed:
            if t0 == t_known:
                d0 = d_known
            else:
                d0 = disturbance_value(table, omegas, phases, start, end, t0, lib)
            d1 = disturbance_value(table, omegas, phases, start, end, t0 + 0.5 * h, lib)
            t_known = t0 + h
            d2 = disturbance_value(table, omegas, phases, start, end, t_known, lib)
            d_known = d2
        if stick:
            # The stick-slip state of the step, from the turn the wheels command at s = 0;
            # slipping, the resistance falls from the breakaway level towards the kinetic
            # one by e^(-h / tau_s) a step (0: at once), held over the step.
            new = slide_state(turn_deadband(c_w * (gr * wr_0 - gl * wl_0), coef[14]), slide,
                              coef[C_BREAK], level)
            if new != 0.0:
                if slide == 0.0:
                    level = coef[C_BREAK]
                level = coef[C_KINETIC] + (level - coef[C_KINETIC]) * coef[C_SLIP_DECAY]
            slide = new
        va, wa = ground_speed(wr_0, wl_0, c_v, c_w, gr, gl, disturbed, d0, skid, coef, slide,
                              level)
        vb, wb = ground_speed(wr_m, wl_m, c_v, c_w, gr, gl, disturbed, d1, skid, coef, slide,
                              level)
        vd, wd = ground_speed(wr_e, wl_e, c_v, c_w, gr, gl, disturbed, d2, skid, coef, slide,
                              level)
        # RK4 of the pose with the speeds known in closed form over the step.
        k1t, k2t, k3t, k4t = wa, wb, wb, wd
        if pose:
            th2 = th + 0.5 * h * k1t
            th3 = th + 0.5 * h * k2t
            th4 = th + h * k3t
            k1x, k1y = lib.cos(th) * va, lib.sin(th) * va
            k2x, k2y = lib.cos(th2) * vb, lib.sin(th2) * vb
            k3x, k3y = lib.cos(th3) * vb, lib.sin(th3) * vb
            k4x, k4y = lib.cos(th4) * vd, lib.sin(th4) * vd
            if skid and icr != 0.0:
                # The sideways slide v_y = -x_icr omega, in the world frame.
                k1x, k1y = k1x + lib.sin(th) * icr * wa, k1y - lib.cos(th) * icr * wa
                k2x, k2y = k2x + lib.sin(th2) * icr * wb, k2y - lib.cos(th2) * icr * wb
                k3x, k3y = k3x + lib.sin(th3) * icr * wb, k3y - lib.cos(th3) * icr * wb
                k4x, k4y = k4x + lib.sin(th4) * icr * wd, k4y - lib.cos(th4) * icr * wd
            x = x + h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x)
            y = y + h / 6.0 * (k1y + 2.0 * k2y + 2.0 * k3y + k4y)
        th = th + h / 6.0 * (k1t + 2.0 * k2t + 2.0 * k3t + k4t)
        if drift:
            # The world-frame drift: a constant velocity, exact over the step.
            x = x + h * coef[C_DRIFT_X]
            y = y + h * coef[C_DRIFT_Y]
        if axes:
            pr = pr + ur * h + ia + ib
            pl = pl + ul * h + ia - ib
        else:
            # Exact wheel angles: integral of u + (w - u) e^(-s/T) over [0, h].
            pr = pr + ur * h + (wr - ur) * ag
            pl = pl + ul * h + (wl - ul) * ag
        wr, wl = wr_e, wl_e
    state[0], state[1], state[2], state[3], state[4], state[5], state[6] = (
        x, y, th, wr, wl, pr, pl)
    if drift:
        vd = vd + coef[C_DRIFT_X] * lib.cos(th) + coef[C_DRIFT_Y] * lib.sin(th)
    memory[TRUE_V], memory[TRUE_W] = vd, wd
    memory[RATE_A], memory[RATE_B], memory[SLIDE], memory[LEVEL] = rate_a, rate_b, slide, level
    memory[K] = k + 1
    return t_known, d_known


@jitable
def velocity_base_odometry(state: Any, memory: Any, dt: float, has_dt: bool, ticks: float,
                           truth: bool, robot: Any, lib: Any = SCALAR) -> tuple[Any, ...]:
    """
    Read the encoders and integrate the odometry: (x, y, theta, v, omega).

    ``dt`` [s] is the time since the previous reading (``has_dt`` False at the first:
    v = omega = 0). With ``truth`` the reading is the true pose and body velocities (the
    encoders are read all the same).
    """
    er = encoder_reading(state[5], ticks, lib)
    el = encoder_reading(state[6], ticks, lib)
    dr, dl = er - memory[ENC_R], el - memory[ENC_L]
    memory[ENC_R], memory[ENC_L] = er, el
    ds = 0.5 * robot.wheel_radius * (dr + dl)                       # [m]
    dth = 0.5 * robot.wheel_radius * (dr - dl) / robot.half_track    # [rad]
    x, y, th = memory[ODOM_X], memory[ODOM_Y], memory[ODOM_THETA]
    mid = th + 0.5 * dth
    x, y, th = x + ds * lib.cos(mid), y + ds * lib.sin(mid), th + dth
    memory[ODOM_X], memory[ODOM_Y], memory[ODOM_THETA] = x, y, th
    if truth:
        if not has_dt or dt <= 0.0:
            return state[0], state[1], state[2], 0.0 * ds, 0.0 * dth
        return state[0], state[1], state[2], memory[TRUE_V], memory[TRUE_W]
    if not has_dt or dt <= 0.0:
        return x, y, th, 0.0 * ds, 0.0 * dth
    return x, y, th, ds / dt, dth / dt


_NO_DISTURBANCE = (table2d([[0.0] * 7] * 4), table2d([[0.0] * 32] * 4),
                   table2d([[0.0] * 32] * 4), _INF, -_INF)


class VelocityBase:
    """
    The velocity-controlled base; ``step(t, dt, v_cmd, omega_cmd)`` advances it by dt.

    ``state`` holds the truth (x, y, theta [m, m, rad], w_r, w_l [rad/s], phi_r, phi_l
    [rad]); :meth:`odometry` reads the encoders and returns what the base reports.
    ``time_constant``, ``delay`` (internal steps), ``slip_right``, ``slip_left`` and
    ``ticks`` override the values of ``base``.
    """

    def __init__(self, robot: RobotParams = RobotParams(), base: BaseParams = BaseParams(),
                 plant: PlantParams = PlantParams(), disturbance: Any = None,
                 dt: float = 0.02, time_constant: Any = None, delay: Any = None,
                 slip_right: Any = None, slip_left: Any = None, ticks: Any = None) -> None:
        self.robot = robot
        self.params = base
        self.lib = SCALAR
        self.disturbance = disturbance
        self.dt = float(dt)
        self.coef = base_coefficients(base, plant, dt, time_constant, delay, slip_right,
                                      slip_left, ticks)
        self.substeps, self.h, self.delay = self.coef[0], self.coef[1], self.coef[2]
        self.ticks, self.truth = self.coef[10], self.coef[18] != 0.0
        self._dist = disturbance.tables if disturbance is not None else _NO_DISTURBANCE
        self.reset(0.0, 0.0, 0.0)

    def reset(self, x: Any, y: Any, theta: Any) -> None:
        """Place the base at rest at a pose [m, m, rad]; odometry starts there."""
        zero = 0.0 * x
        self._state = [x, y, theta, zero, zero, zero, zero]
        self.memory = [0.0] * MEMORY
        for i in (V_H0, V_H1, W_H0, W_H1, LIM_V, LIM_W, ENC_R, ENC_L, TRUE_V, TRUE_W, RATE_A,
                  RATE_B, SLIDE, LEVEL):
            self.memory[i] = zero
        self.memory[ODOM_X], self.memory[ODOM_Y], self.memory[ODOM_THETA] = x, y, theta
        self.set_points = table2d([0.0, 0.0] for _ in range(self.coef[3]))

    def continue_from(self, other: VelocityBase) -> None:
        """
        Take over the truth, the odometry, the encoders and the limiter of ``other``.

        What a base rebuilt with new parameters at runtime keeps (its command-delay line
        restarts empty: the new delay may have another length).
        """
        self._state = list(other._state)
        self.memory = list(other.memory)

    @property
    def state(self) -> tuple[Any, ...]:
        """Return the truth (x, y, theta, w_r, w_l, phi_r, phi_l)."""
        return tuple(self._state)

    @property
    def limited(self) -> tuple[Any, Any]:
        """Return the last output of the base's speed limiter (v [m/s], omega [rad/s])."""
        return self.memory[LIM_V], self.memory[LIM_W]

    def step(self, t: float, dt: float, v_cmd: Any, omega_cmd: Any) -> tuple[Any, ...]:
        """Apply the command over [t, t + dt] (dt must be the constructor's); return state."""
        velocity_base_step(self._state, self.memory, self.set_points, t, dt, v_cmd, omega_cmd,
                           self.robot, self.params, self.coef, self.disturbance is not None,
                           *self._dist, math.nan, (0.0, 0.0, 0.0, 0.0), self.lib)
        return self.state

    def odometry(self, dt: float | None) -> tuple[Any, Any, Any, Any, Any]:
        """
        Read the encoders and integrate the odometry: (x, y, theta, v, omega).

        ``dt`` [s] is the time since the previous reading (None at the first: v = omega = 0).
        """
        return velocity_base_odometry(self._state, self.memory, 0.0 if dt is None else dt,
                                      dt is not None, self.ticks, self.truth, self.robot,
                                      self.lib)

    def wheel_speeds(self) -> tuple[Any, Any]:
        """Return the current true wheel angular speeds (right, left) [rad/s]."""
        return self._state[3], self._state[4]
