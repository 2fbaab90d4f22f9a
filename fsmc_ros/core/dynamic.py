"""
Dynamic controller: exponential sliding mode torque law (Sec. 4, eq. 41-53).

Surfaces S = (s3, s4) = V_c - V, eq. (43). Torques, eq. (50) with the boundary layer of
eq. (52) (eq. 53 prints '+' where the boundary-layer term multiplies epsilon):

    tau = Q_hat^-1 (V_c' + epsilon S / (|S| + delta) + mu S),   Q_hat = M_hat^-1 beta

With beta = (1/R_a) [[1, 1], [L, -L]], Q_hat^-1 = beta^-1 M_hat gives, for an acceleration
demand (a_v, a_omega):  tau_r = R_a/2 (m a_v + I a_omega / L),
                        tau_l = R_a/2 (m a_v - I a_omega / L).
V_c' is not available analytically (omega_c contains |theta_e|^(q/p) whose derivative is
unbounded at 0), so it is a low-pass filtered difference of V_c, zero at the first step.

One step is :func:`dynamic_step`, shared by the interpreted controller and the compiled loop.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

from fsmc_ros.core.mathlib import jitable, SCALAR
from fsmc_ros.core.params import DynamicParams, RobotParams


class DynamicOutput(NamedTuple):
    """Everything the dynamic controller computed at one step."""

    tau_r: Any        # right wheel torque [N*m]
    tau_l: Any        # left wheel torque [N*m]
    s3: Any           # v_c - v [m/s]
    s4: Any           # omega_c - omega [rad/s]
    v_c_dot: Any      # filtered derivative of v_c [m/s^2]
    omega_c_dot: Any  # filtered derivative of omega_c [rad/s^2]
    saturated: Any    # the torque limit was active


# Indices of the controller state of dynamic_step (a list, or an array when compiled).
HAS_PREV, PREV_V_C, PREV_OMEGA_C, V_C_DOT, OMEGA_C_DOT = range(5)


@jitable
def torque_law(v_c_dot: Any, omega_c_dot: Any, s3: Any, s4: Any, params: DynamicParams,
               robot: RobotParams, lib: Any = SCALAR) -> tuple[Any, Any]:
    """Wheel torques (tau_r, tau_l) [N*m] of eq. (50) with the boundary layer of eq. (52)."""
    a_v = v_c_dot + params.epsilon_v * s3 / (lib.fabs(s3) + params.delta_v) + params.mu_v * s3
    a_w = (omega_c_dot + params.epsilon_omega * s4 / (lib.fabs(s4) + params.delta_omega)
           + params.mu_omega * s4)
    f = robot.mass * a_v                         # [N]
    m_z = robot.inertia * a_w / robot.half_track  # [N]
    half_r = 0.5 * robot.wheel_radius
    return half_r * (f + m_z), half_r * (f - m_z)


@jitable
def dynamic_step(state: Any, dt: float, v_c: Any, omega_c: Any, v: Any, omega: Any,
                 params: Any, robot: Any, lib: Any = SCALAR) -> tuple[Any, ...]:
    """
    Torques for command (v_c, omega_c) and measured (v, omega); update ``state`` in place.

    ``state`` holds (HAS_PREV, PREV_V_C, PREV_OMEGA_C, V_C_DOT, OMEGA_C_DOT): the previous
    command and the filtered derivative of V_c. Return the fields of :class:`DynamicOutput`.
    """
    if state[HAS_PREV] == 0.0 or dt <= 0.0:
        if state[HAS_PREV] == 0.0:
            state[V_C_DOT], state[OMEGA_C_DOT] = 0.0 * v_c, 0.0 * omega_c
    else:
        lam = dt / (params.derivative_time_constant + dt)
        state[V_C_DOT] = state[V_C_DOT] + lam * ((v_c - state[PREV_V_C]) / dt - state[V_C_DOT])
        state[OMEGA_C_DOT] = state[OMEGA_C_DOT] + lam * ((omega_c - state[PREV_OMEGA_C]) / dt
                                                         - state[OMEGA_C_DOT])
    state[HAS_PREV], state[PREV_V_C], state[PREV_OMEGA_C] = 1.0, v_c, omega_c
    v_c_dot, omega_c_dot = state[V_C_DOT], state[OMEGA_C_DOT]
    s3, s4 = v_c - v, omega_c - omega
    tau_r, tau_l = torque_law(v_c_dot, omega_c_dot, s3, s4, params, robot, lib)
    tau_max = params.tau_max
    saturated = False
    if tau_max != math.inf:
        # One common factor keeps the ratio tau_r / tau_l.
        peak = lib.maximum(lib.fabs(tau_r), lib.fabs(tau_l))
        scale = lib.minimum(1.0, tau_max / lib.maximum(peak, 1e-300))
        saturated = scale < 1.0
        tau_r, tau_l = tau_r * scale, tau_l * scale
    return tau_r, tau_l, s3, s4, v_c_dot, omega_c_dot, saturated


class DynamicController:
    """Torque law with its V_c derivative filter; ``step`` gives torques from V_c and V."""

    def __init__(self, params: DynamicParams = DynamicParams(),
                 robot: RobotParams = RobotParams()) -> None:
        self.params = params
        self.robot = robot
        self.lib = SCALAR
        self.reset()

    def reset(self) -> None:
        """Forget the previous command: the next derivative estimate is zero."""
        self.state = [0.0, 0.0, 0.0, 0.0, 0.0]

    @property
    def v_c_dot(self) -> float:
        """Return the filtered v_c' of the last step [m/s^2]."""
        return self.state[V_C_DOT]

    @property
    def omega_c_dot(self) -> float:
        """Return the filtered omega_c' of the last step [rad/s^2]."""
        return self.state[OMEGA_C_DOT]

    def step(self, t: float, dt: float, v_c: Any, omega_c: Any, v: Any,
             omega: Any) -> DynamicOutput:
        """Torques for command (v_c, omega_c) and measured (v, omega) at time t [s]."""
        return DynamicOutput(*dynamic_step(self.state, dt, v_c, omega_c, v, omega, self.params,
                                           self.robot, self.lib))
