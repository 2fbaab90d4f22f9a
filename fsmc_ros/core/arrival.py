"""
Arrival at the end of a route: the terminal phase that brings the robot to rest at the goal.

Why a phase of its own (doc/paths.md): once the reference has stopped (v_r = omega_r = 0),
the tracking laws lose their lateral correction. The paper's law drives s2 = x_e - y_e to 0,
which leaves any x_e = y_e; ``coupled`` steers on theta_e + arctan(k_phi v_r y_e), which is
theta_e alone at v_r = 0; ``kanayama``'s omega_c = omega_r + v_r (...) is 0. A lateral error
left at the end would stay. A unicycle cannot be brought to a point by smooth time-invariant
feedback in the error posture around a fixed pose (Brockett's condition), so the terminal
phase uses polar coordinates (Aicardi et al., 1995):

    rho = |goal - p|,   alpha = wrap(atan2(y_g - y, x_g - x) - theta)
    v_c = k_rho rho cos(alpha),   omega_c = k_alpha alpha + k_rho sin(alpha) cos(alpha)

which gives rho' = -k_rho rho cos^2(alpha), alpha' = -k_alpha alpha, so that
V = (rho^2 + alpha^2) / 2 has V' = -k_rho rho^2 cos^2(alpha) - k_alpha alpha^2 <= 0. When the
goal is behind (|alpha| > pi/2, chosen once when the phase starts) the same law runs on the
reversed robot (heading theta + pi, speed -v), so a small overshoot is taken back by backing
up a few centimetres rather than by turning round. Phases:

``track``     t < reference end: the tracking law (any of ``kinematic.law``);
``approach``  the point law above until rho < goal_tolerance / 2;
``align``     when the path gives a goal yaw: omega_c = k_yaw wrap(yaw_g - theta), v_c = 0,
              until within yaw_goal_tolerance / 2;
``hold``      zero command; back to ``approach`` if rho grows past goal_tolerance.

The halved inner tolerances are a hysteresis: the goal condition (metrics.at_goal) uses
the full ones. Every command goes through the tracking controller's limiter (velocity,
wheel speed, acceleration), and |v_c| <= the path's cruise speed, |omega_c| <= its turn rate.

A base that drifts at zero command (a slope, a pulling wheel) or does not turn below a
deadband cannot be held by the law alone. With ``path.observer_tau`` = tau > 0 a velocity
disturbance observer runs from the start of the terminal phase: d_hat tracks, through a
first-order filter of time constant tau, the measured body velocity (v, omega) minus the
command sent one step before, and the command sent is the law's minus d_hat. A base
v = g u + b gives d_hat' = ((g - 1) u + b - g d_hat) / tau: d_hat converges at the rate
g / tau to the offset that holds the goal; inside a deadband (g = 0) d_hat ramps until the
base moves. tau must exceed the base's delay and lag (a few times T + delay).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from fsmc_ros.core.kinematic import KinematicController, KinematicOutput, error_posture
from fsmc_ros.core.mathlib import wrap_angle
from fsmc_ros.core.metrics import at_goal
from fsmc_ros.core.params import PathParams

PHASES = ('track', 'approach', 'align', 'hold')


@dataclasses.dataclass
class ArrivalStatus:
    """Where the follower is: phase, and once reached, when and with which errors."""

    phase: str = 'track'
    reached_t: float | None = None        # [s] first time the goal condition held
    reached_position_error: float = math.nan  # [m] at that time
    reached_yaw_error: float | None = None  # [rad] at that time (None: no goal yaw)
    settled_since: float | None = None    # [s] since when the goal condition holds

    def message(self) -> str:
        """Return the one-line 'goal reached' text for /diagnostics (empty until reached)."""
        if self.reached_t is None:
            return ''
        yaw = ('' if self.reached_yaw_error is None
               else f', yaw error {self.reached_yaw_error:.3f} rad')
        return (f'goal reached at t = {self.reached_t:.3f} s, position error '
                f'{self.reached_position_error:.3f} m{yaw}')


class ArrivalLaw:
    """The terminal phase alone: ``command`` gives (v_c, omega_c) and the phase."""

    def __init__(self, goal: Any, goal_yaw: float | None, params: PathParams = PathParams(),
                 v_cap: float = math.inf, omega_cap: float = math.inf) -> None:
        self.goal = (float(goal[0]), float(goal[1]))
        self.goal_yaw = goal_yaw
        self.params = params
        self.v_cap = v_cap          # [m/s]
        self.omega_cap = omega_cap  # [rad/s]
        self.phase = 'approach'
        self.direction = 0.0        # +1 forward, -1 backward, 0 undecided

    def errors(self, x: float, y: float, theta: float) -> Any:
        """(rho [m], alpha [rad], yaw error [rad] or None) at the pose."""
        dx, dy = self.goal[0] - x, self.goal[1] - y
        rho = math.hypot(dx, dy)
        alpha = wrap_angle(math.atan2(dy, dx) - theta) if rho > 0.0 else 0.0
        yaw_e = None if self.goal_yaw is None else wrap_angle(self.goal_yaw - theta)
        return rho, alpha, yaw_e

    def command(self, x: float, y: float, theta: float) -> Any:
        """(v_c [m/s], omega_c [rad/s]) for the pose; updates the phase."""
        p = self.params
        rho, alpha, yaw_e = self.errors(x, y, theta)
        if self.phase != 'approach' and rho > p.goal_tolerance:
            self.phase, self.direction = 'approach', 0.0
        if self.phase == 'approach' and rho < 0.5 * p.goal_tolerance:
            self.phase = 'align' if yaw_e is not None else 'hold'
        if self.phase == 'align' and abs(yaw_e) < 0.5 * p.yaw_goal_tolerance:
            self.phase = 'hold'
        if self.phase == 'hold':
            return 0.0, 0.0
        if self.phase == 'align':
            w = p.k_yaw * yaw_e
            return 0.0, max(-self.omega_cap, min(self.omega_cap, w))
        if self.direction == 0.0:
            self.direction = 1.0 if abs(alpha) <= 0.5 * math.pi else -1.0
        a = alpha if self.direction > 0.0 else wrap_angle(alpha - math.pi)
        v = self.direction * p.k_rho * rho * math.cos(a)
        w = p.k_alpha * a + p.k_rho * math.sin(a) * math.cos(a)
        # one common factor keeps the path curvature of the law, as the limiter does
        scale = min(1.0, self.v_cap / max(abs(v), 1e-300), self.omega_cap / max(abs(w), 1e-300))
        return v * scale, w * scale


class GoalFollower:
    """
    A kinematic controller for a route: the tracking law, then the arrival phase.

    Same ``step`` as :class:`~fsmc_ros.core.kinematic.KinematicController` (so the closed
    loop of :mod:`fsmc_ros.core.simulation` and the nodes use it unchanged); ``status`` says
    the phase and, once reached, when and with which error.
    """

    def __init__(self, tracker: KinematicController, reference: Any,
                 params: PathParams = PathParams(), v_cap: float = math.inf,
                 omega_cap: float = math.inf) -> None:
        self.tracker = tracker
        self.reference = reference
        self.params = params
        self.arrival = ArrivalLaw(reference.goal, reference.goal_yaw, params, v_cap, omega_cap)
        self.status = ArrivalStatus()
        self.end_time = float(reference.duration)  # [s]
        # the arrival's disturbance observer: estimate and last command sent (v, omega)
        self.d_hat = [0.0, 0.0]      # [m/s, rad/s]
        self.sent = [0.0, 0.0]       # [m/s, rad/s]

    @property
    def limiter(self) -> Any:
        """Return the command limiter of the tracking controller (both phases use it)."""
        return self.tracker.limiter

    def reset(self) -> None:
        """Restart: tracking phase, not reached."""
        self.tracker.reset()
        self.arrival.phase, self.arrival.direction = 'approach', 0.0
        self.status = ArrivalStatus()
        self.d_hat, self.sent = [0.0, 0.0], [0.0, 0.0]

    def step(self, t: float, dt: float, x: Any, y: Any, theta: Any, v: Any, omega: Any,
             x_r: Any, y_r: Any, theta_r: Any, v_r: Any, omega_r: Any,
             v_r_dot: Any | None = None,
             omega_r_dot: Any | None = None) -> KinematicOutput:
        """Command for the measured state and the reference at t [s] (see the module doc)."""
        if t < self.end_time:
            self.status.phase = 'track'
            out = self.tracker.step(t, dt, x, y, theta, v, omega, x_r, y_r, theta_r, v_r,
                                    omega_r, v_r_dot, omega_r_dot)
            self.sent = [out.v_c, out.omega_c]
            return out
        p = self.params
        rho, _, yaw_e = self.arrival.errors(x, y, theta)
        ok = bool(at_goal(rho, v, yaw_e, p.goal_tolerance, p.goal_speed_tolerance,
                          p.yaw_goal_tolerance))
        if not ok:
            self.status.settled_since = None
        elif self.status.settled_since is None:
            self.status.settled_since = float(t)
        if ok and self.status.reached_t is None:
            self.status.reached_t = float(t)
            self.status.reached_position_error = rho
            self.status.reached_yaw_error = None if yaw_e is None else abs(yaw_e)
        v_c, omega_c = self.arrival.command(x, y, theta)
        self.status.phase = self.arrival.phase
        if p.observer_tau > 0.0:
            v_c, omega_c = self._observe(v_c, omega_c, v, omega, dt)
        v_l, omega_l, saturated = self.tracker.limiter.apply(v_c, omega_c, dt)
        self.sent = [v_l, omega_l]
        x_e, y_e, theta_e = error_posture(x, y, theta, x_r, y_r, theta_r)
        zero = 0.0
        return KinematicOutput(v_l, omega_l, x_e, y_e, theta_e, zero, x_e - y_e, zero, zero,
                               self.tracker.g_hat, saturated, -self.d_hat[0], -self.d_hat[1],
                               zero)

    def _observe(self, v_c: float, omega_c: float, v: float, omega: float,
                 dt: float) -> tuple[float, float]:
        """Update d_hat from the measured (v, omega) and return the command less d_hat."""
        a = 1.0 - math.exp(-dt / self.params.observer_tau)
        for i, measured in enumerate((v, omega)):
            self.d_hat[i] += a * (measured - self.sent[i] - self.d_hat[i])
        return v_c - self.d_hat[0], omega_c - self.d_hat[1]


__all__ = ['ArrivalLaw', 'ArrivalStatus', 'GoalFollower', 'PHASES']
