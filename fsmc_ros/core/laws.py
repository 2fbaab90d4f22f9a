"""
Kinematic laws beyond the paper: ``coupled`` and the baselines ``kanayama`` and ``smc_sign``.

Each law is one function written once against the ``lib`` namespace of
:mod:`fsmc_ros.core.mathlib`, so the same code runs on floats (nodes, single simulation) and
on numpy arrays (batch study). Error dynamics with the measured body velocities (v, omega),
eq. (10):

    x_e' = omega y_e + v_r cos(theta_e) - v
    y_e' = -omega x_e + v_r sin(theta_e)
    theta_e' = omega_r - omega

``coupled`` (derivation and Lyapunov argument in ``doc/coupled_law.md``)
    longitudinal surface s2 = x_e with the paper's fuzzy exponential reaching law
    (eq. 26-27, 35): v_c = omega_r y_e + v_r cos(theta_e) + k s2 + G_hat s2 / (|s2| + delta),
    so s2' = -k s2 - G_hat s2 / (|s2| + delta) + (omega - omega_r) y_e - dv;
    angular surface s_theta = theta_e + phi(v_r, y_e), phi = arctan(k_phi v_r y_e)
    (Yang and Kim, 1999) with the GFTSM reaching law of eq. (16):
    s_theta' = -alpha s_theta - beta sig(s_theta)^(q/p).
``kanayama`` (Kanayama et al., 1990)
    v = v_r cos(theta_e) + K_x x_e,  omega = omega_r + v_r (K_y y_e + K_theta sin(theta_e)).
``smc_sign`` (classical first-order sliding mode, Yang and Kim 1999 form)
    the surfaces of ``coupled`` with the constant-plus-proportional reaching law
    s' = -Q s - P sign(s), sign() without a boundary layer: it chatters by design.
"""

from __future__ import annotations

from typing import Any

from fsmc_ros.core.mathlib import jitable, SCALAR, sig
from fsmc_ros.core.params import KinematicParams


@jitable
def sign(x: Any) -> Any:
    """Return the sign of x, in {-1, 0, 1}, on floats and arrays alike."""
    return 1.0 * (x > 0.0) - 1.0 * (x < 0.0)


@jitable
def lateral_coupling(y_e: Any, v_r: Any, params: KinematicParams,
                     lib: Any = SCALAR) -> tuple[Any, Any, Any]:
    """
    Return phi = arctan(k_phi v_r y_e) [rad] and its partials d phi/d y_e, d phi/d v_r.

    The partials are k_phi v_r / D [rad/m] and k_phi y_e / D [rad s/m], D = 1 + (k_phi v_r
    y_e)^2 (Yang and Kim, 1999).
    """
    a = params.k_phi * v_r * y_e
    d = 1.0 + a * a
    return lib.atan(a), params.k_phi * v_r / d, params.k_phi * y_e / d


@jitable
def coupled_surfaces(x_e: Any, y_e: Any, theta_e: Any, v: Any, omega: Any, v_r: Any,
                     omega_r: Any, v_r_dot: Any, params: KinematicParams,
                     lib: Any = SCALAR) -> tuple[Any, ...]:
    """
    Surfaces of ``coupled`` and ``smc_sign`` and their model derivatives from (v, omega).

    Return (s2 [m], s2_dot [m/s], s_theta [rad], s_theta_dot [rad/s], phi_y [rad/m],
    phi_v [rad s/m]); s2 = x_e and s_theta = theta_e + arctan(k_phi v_r y_e).
    """
    phi, phi_y, phi_v = lateral_coupling(y_e, v_r, params, lib)
    s2 = x_e
    s2_dot = omega * y_e + v_r * lib.cos(theta_e) - v
    y_e_dot = -omega * x_e + v_r * lib.sin(theta_e)
    s_theta = theta_e + phi
    s_theta_dot = omega_r - omega + phi_y * y_e_dot + phi_v * v_r_dot
    return s2, s2_dot, s_theta, s_theta_dot, phi_y, phi_v


@jitable
def coupled_angular(x_e: Any, y_e: Any, theta_e: Any, s_theta: Any, reach: Any, v_r: Any,
                    omega_r: Any, v_r_dot: Any, phi_y: Any, phi_v: Any,
                    params: KinematicParams, lib: Any = SCALAR) -> Any:
    """
    Angular velocity omega_c [rad/s] that gives s_theta' = -reach.

    From s_theta' = omega_r - omega d + phi_y v_r sin(theta_e) + phi_v v_r', d = 1 + phi_y x_e:
        omega_c = (omega_r + phi_y v_r sin(theta_e) + phi_v v_r' + reach) h(d),
    h(d) = 1/d for d >= den_min (exact; d = 1 once x_e = 0), and below it
    h(d) = max(d, -den_min) / den_min^2: continuous, bounded by 1/den_min, and of the sign
    of d, so that a negative d (robot well ahead of the reference) still turns the robot
    the way that decreases |s_theta|.
    """
    d = 1.0 + phi_y * x_e
    d_min = params.den_min
    h = lib.minimum(1.0 / lib.maximum(d, d_min), lib.maximum(d, -d_min) / (d_min * d_min))
    return (omega_r + phi_y * v_r * lib.sin(theta_e) + phi_v * v_r_dot + reach) * h


@jitable
def coupled_law(x_e: Any, y_e: Any, theta_e: Any, v: Any, omega: Any, v_r: Any,
                omega_r: Any, v_r_dot: Any, g_hat: Any, params: KinematicParams,
                lib: Any = SCALAR) -> tuple[Any, ...]:
    """
    Compute the ``coupled`` law: GFTSM on theta_e + arctan(k_phi v_r y_e), fuzzy ERL on x_e.

    Return (v_c [m/s], omega_c [rad/s], s1 [rad/s], s2 [m], s2_dot [m/s]); s1 is the GFTSM
    surface of eq. (15) on s_theta: s_theta' + alpha s_theta + beta sig(s_theta)^(q/p).
    """
    s2, s2_dot, s_th, s_th_dot, phi_y, phi_v = coupled_surfaces(
        x_e, y_e, theta_e, v, omega, v_r, omega_r, v_r_dot, params, lib)
    reach = params.alpha * s_th + params.beta * sig(s_th, params.q / params.p, lib)
    omega_c = coupled_angular(x_e, y_e, theta_e, s_th, reach, v_r, omega_r, v_r_dot, phi_y,
                              phi_v, params, lib)
    v_c = (omega_r * y_e + v_r * lib.cos(theta_e) + params.k * s2
           + g_hat * s2 / (lib.fabs(s2) + params.delta))
    return v_c, omega_c, s_th_dot + reach, s2, s2_dot


@jitable
def smc_sign_law(x_e: Any, y_e: Any, theta_e: Any, v: Any, omega: Any, v_r: Any,
                 omega_r: Any, v_r_dot: Any, params: KinematicParams,
                 lib: Any = SCALAR) -> tuple[Any, ...]:
    """
    Classical first-order sliding mode: s' = -Q s - P sign(s) on the ``coupled`` surfaces.

    Q = (k, alpha), P = (smc_gain_v, smc_gain_omega). Return (v_c [m/s], omega_c [rad/s],
    s1 = s_theta' + alpha s_theta + P sign(s_theta) [rad/s], s2 [m], s2_dot [m/s]).
    """
    s2, s2_dot, s_th, s_th_dot, phi_y, phi_v = coupled_surfaces(
        x_e, y_e, theta_e, v, omega, v_r, omega_r, v_r_dot, params, lib)
    reach = params.alpha * s_th + params.smc_gain_omega * sign(s_th)
    omega_c = coupled_angular(x_e, y_e, theta_e, s_th, reach, v_r, omega_r, v_r_dot, phi_y,
                              phi_v, params, lib)
    v_c = (omega_r * y_e + v_r * lib.cos(theta_e) + params.k * s2
           + params.smc_gain_v * sign(s2))
    return v_c, omega_c, s_th_dot + reach, s2, s2_dot


@jitable
def kanayama_law(x_e: Any, y_e: Any, theta_e: Any, v_r: Any, omega_r: Any,
                 params: KinematicParams, lib: Any = SCALAR) -> tuple[Any, Any]:
    """
    Kanayama et al. (1990) tracking law: (v_c [m/s], omega_c [rad/s]).

    v_c = v_r cos(theta_e) + K_x x_e,  omega_c = omega_r + v_r (K_y y_e + K_theta sin(theta_e)).
    """
    v_c = v_r * lib.cos(theta_e) + params.k_x * x_e
    omega_c = omega_r + v_r * (params.k_y * y_e + params.k_theta * lib.sin(theta_e))
    return v_c, omega_c


@jitable
def offset_point_error(x: Any, y: Any, theta: Any, x_r: Any, y_r: Any, theta_r: Any,
                       psi_hat: Any, params: KinematicParams,
                       lib: Any = SCALAR) -> tuple[Any, Any]:
    """
    Error (e1, e2) [m] of the point P ahead of the axle, in the body frame (doc/offset_ism.md).

    P = (x, y) + b (cos theta, sin theta), its target P* = (x_r, y_r) + b (cos theta*,
    sin theta*) with theta* = theta_r + psi_hat (the heading offset a sliding base keeps);
    e = R(theta)^T (P* - P), b = ``ism_offset``.
    """
    b = params.ism_offset
    th_s = theta_r + psi_hat
    ex = x_r + b * lib.cos(th_s) - x - b * lib.cos(theta)
    ey = y_r + b * lib.sin(th_s) - y - b * lib.sin(theta)
    c, s = lib.cos(theta), lib.sin(theta)
    return c * ex + s * ey, -s * ex + c * ey


@jitable
def offset_ism_law(x: Any, y: Any, theta: Any, v: Any, omega: Any, x_r: Any, y_r: Any,
                   theta_r: Any, v_r: Any, omega_r: Any, z1: Any, z2: Any, psi_hat: Any,
                   g_hat: Any, omega_dot: Any, params: KinematicParams,
                   lib: Any = SCALAR) -> tuple[Any, ...]:
    """
    Compute the ``offset_ism`` law: integral sliding mode on the offset point P.

    Surfaces sigma = e + lambda z (z the body-frame integral of e, a state of the
    controller), the exponential reaching law sigma' = -K sigma - G_hat sigma / (|sigma| +
    delta) on each axis, and the nominal kinematics of P, P' = R(theta) (v, b omega):
        u = f - omega J e + lambda e + K sigma + G_hat sigma / (|sigma| + delta),
        v_c = u1, omega_c = u2 / b - tau_a omega_dot,
    f = R(theta)^T P*' the reference's velocity at P* (psi_hat held), J e = (-e2, e1);
    ``omega_dot`` [rad/s^2] is the filtered derivative of the measured turn rate and
    tau_a = ``ism_turn_damping`` damps a base whose turn sticks and slips (doc/offset_ism.md).
    Return (v_c [m/s], omega_c [rad/s], e1 [m], e2 [m], sigma1 [m], sigma2 [m],
    sigma1' [m/s] from the measured (v, omega)).
    """
    b, k, lam = params.ism_offset, params.ism_k, params.ism_lambda
    e1, e2 = offset_point_error(x, y, theta, x_r, y_r, theta_r, psi_hat, params, lib)
    th_s = theta_r + psi_hat
    px = v_r * lib.cos(theta_r) - b * omega_r * lib.sin(th_s)
    py = v_r * lib.sin(theta_r) + b * omega_r * lib.cos(th_s)
    c, s = lib.cos(theta), lib.sin(theta)
    f1, f2 = c * px + s * py, -s * px + c * py
    sg1, sg2 = e1 + lam * z1, e2 + lam * z2
    sw1 = g_hat * sg1 / (lib.fabs(sg1) + params.delta)
    sw2 = g_hat * sg2 / (lib.fabs(sg2) + params.delta)
    u1 = f1 + omega * e2 + lam * e1 + k * sg1 + sw1
    u2 = f2 - omega * e1 + lam * e2 + k * sg2 + sw2
    sg1_dot = omega * e2 + f1 - v + lam * e1
    omega_c = u2 / b - params.ism_turn_damping * omega_dot
    return u1, omega_c, e1, e2, sg1, sg2, sg1_dot
