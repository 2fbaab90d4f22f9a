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
up a few centimetres rather than by turning round.

A skid steer turns about a centre of rotation C = r + x_icr (cos theta, sin theta) ahead of
the axle r (doc/real_bases.md): C, not the axle, is the base's unicycle point (its lateral
velocity v_y + x_icr omega is zero), and a turn in place swings the axle round C at the
radius x_icr. The law above applied to the axle orbits the goal at about that radius. So it
steers the estimated C_hat = r + x_hat (cos theta, sin theta) (x_hat of
:class:`IcrEstimator`, learnt while tracking) to C_g = goal + x_hat (cos theta_g,
sin theta_g), theta_g the goal yaw (or the reference's final heading): the final turn about
C then ends with the axle on the goal, whatever the heading the approach ended with. Phases:

``track``     t < reference end: the tracking law (any of ``kinematic.law``);
``approach``  the point law on C_hat until |C_g - C_hat| < XY_INNER goal_tolerance; from
              then "xy reached" holds (stateful, as Nav2's goal checker) unless C_hat is
              pushed farther than goal_tolerance;
``line``      without a goal yaw, once the goal is on the axle's line (its lateral error
              |e2| < LINE_START goal_tolerance in the body frame): v_c = k_rho e1,
              omega_c = k_yaw wrap(theta_line - theta), the heading held, until |e1| <
              LINE_END XY_INNER goal_tolerance; the axle then lies within the tolerance
              whatever the centre of rotation (doc/offset_ism.md, "The final approach
              without a goal yaw"); back to ``approach`` if |e2| grows past the tolerance;
``align``     when the path gives a goal yaw (or x_hat != 0): v_c = 0,
              omega_c = k_yaw wrap(theta_g - theta), a turn about C, until within
              yaw_goal_tolerance / 2;
``hold``      the point P = r + b (cos theta, sin theta) (b = ``kinematic.ism_offset`` >
              x_icr, fully actuated, as ``offset_ism``'s) is kept where the hold found it:
              position and yaw held (P still means the base still) against drift and push.

The inner tolerances are a hysteresis: "goal reached" (metrics.at_goal) uses the full ones,
held for ``path.settle_time``. Every command goes through the tracking controller's limiter
(velocity, wheel speed, acceleration), and |v_c| <= the path's cruise speed, |omega_c| <= its
turn rate.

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

PHASES = ('track', 'approach', 'line', 'align', 'hold')
ICR_SHARE = 0.8  # |x_hat| <= this share of the held point's offset b (b > x_icr)
LINE_END = 0.25  # the line ends within this share of the inner tolerance ahead
LINE_START = 0.2  # the line starts with the goal within this share of the tolerance aside
XY_INNER = 0.5  # the approach ends within this share of path.goal_tolerance (hysteresis)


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


class IcrEstimator:
    """
    Least-squares estimate of the centre of rotation's offset x_icr [m] ahead of the axle.

    A base turning about a point C = r + x_icr (cos theta, sin theta) slides sideways at
    v_y = -x_icr omega, so C moves along its heading (its lateral velocity is zero). Over a
    step, with n the normal at the mid heading, the axle's displacement dr obeys
    dr . n = -x_icr 2 sin(dtheta / 2) (exact on an arc). The sums over a window of
    ``window`` seconds, L = sum dr . n and S = sum 2 sin(dtheta / 2), keep the signal and
    cancel most of the pose noise (the differences telescope); the estimate over windows
    w is x_hat = -sum L_w S_w / (sum S_w^2 + ridge), bounded by ``limit``. Wheel odometry
    integrates the pose as a unicycle: it sees no slide and x_hat stays 0.
    """

    WINDOW = 1.0    # [s]
    RIDGE = 0.005   # [rad^2] shrinks the estimate to 0 before about 0.1 rad of turning

    def __init__(self, limit: float = math.inf) -> None:
        self.limit = limit  # [m]
        self.reset()

    def reset(self) -> None:
        """Forget everything: x_hat = 0."""
        self.prev: tuple[float, float, float] | None = None
        self.window_start = 0.0          # [s]
        self.lat = self.turn = 0.0       # [m], [rad]: sums of the present window
        self.sum_ls = self.sum_ss = 0.0  # [m rad], [rad^2]

    def update(self, t: float, x: float, y: float, theta: float) -> None:
        """Add the measured pose at t [s]."""
        if self.prev is None:
            self.prev, self.window_start = (x, y, theta), t
            return
        x0, y0, th0 = self.prev
        dth = wrap_angle(theta - th0)
        mid = th0 + 0.5 * dth
        self.lat += -math.sin(mid) * (x - x0) + math.cos(mid) * (y - y0)
        self.turn += 2.0 * math.sin(0.5 * dth)
        self.prev = (x, y, theta)
        if t - self.window_start >= self.WINDOW - 1e-9:
            self.sum_ls -= self.lat * self.turn
            self.sum_ss += self.turn * self.turn
            self.lat = self.turn = 0.0
            self.window_start = t

    @property
    def value(self) -> float:
        """Return x_hat [m]."""
        x_hat = self.sum_ls / (self.sum_ss + self.RIDGE)
        return max(-self.limit, min(self.limit, x_hat))


class ArrivalLaw:
    """
    The terminal phase alone: ``command`` gives (v_c, omega_c) and the phase.

    ``icr`` [m] is the estimated centre-of-rotation offset x_hat: the point law steers
    C_hat = r + x_hat (cos theta, sin theta) to C_g = goal + x_hat (cos theta_g,
    sin theta_g), theta_g the goal yaw (or ``park_yaw``), so that the final turn about the
    centre of rotation ends with the axle on the goal. ``offset`` [m] is the distance b of
    the point P the hold keeps still (b > x_icr: P is fully actuated).
    """

    def __init__(self, goal: Any, goal_yaw: float | None, params: PathParams = PathParams(),
                 v_cap: float = math.inf, omega_cap: float = math.inf,
                 offset: float = 0.3) -> None:
        self.goal = (float(goal[0]), float(goal[1]))
        self.goal_yaw = goal_yaw
        self.params = params
        self.v_cap = v_cap          # [m/s]
        self.omega_cap = omega_cap  # [rad/s]
        self.offset = offset        # [m] b of the held point
        self.icr = 0.0              # [m] x_hat
        self.park_yaw: float | None = goal_yaw  # [rad] theta_g (None: chosen at the start)
        self.phase = 'approach'
        self.direction = 0.0        # +1 forward, -1 backward, 0 undecided
        self.xy_reached = False     # stateful: once within the tolerance, only turn
        self.held: tuple[float, float] | None = None  # [m] P kept still by ``hold``
        self.line_yaw = 0.0         # [rad] heading kept by ``line``
        self.finish = ''            # how xy was reached: 'line' (the axle) or 'centre' (C_hat)

    def errors(self, x: float, y: float, theta: float) -> Any:
        """(rho [m], alpha [rad], yaw error [rad] or None) of the axle at the pose."""
        dx, dy = self.goal[0] - x, self.goal[1] - y
        rho = math.hypot(dx, dy)
        alpha = wrap_angle(math.atan2(dy, dx) - theta) if rho > 0.0 else 0.0
        yaw_e = None if self.goal_yaw is None else wrap_angle(self.goal_yaw - theta)
        return rho, alpha, yaw_e

    def body_errors(self, x: float, y: float, theta: float) -> tuple[float, float]:
        """(e1, e2) [m]: the goal from the axle in the body frame (ahead, to the left)."""
        dx, dy = self.goal[0] - x, self.goal[1] - y
        c, s = math.cos(theta), math.sin(theta)
        return c * dx + s * dy, -s * dx + c * dy

    def centre_errors(self, x: float, y: float, theta: float) -> tuple[float, float]:
        """(rho_c [m], alpha_c [rad]) of C_hat to C_g (see the class doc)."""
        th_g = theta if self.park_yaw is None else self.park_yaw
        c = self.icr
        dx = self.goal[0] + c * math.cos(th_g) - x - c * math.cos(theta)
        dy = self.goal[1] + c * math.sin(th_g) - y - c * math.sin(theta)
        rho = math.hypot(dx, dy)
        return rho, (wrap_angle(math.atan2(dy, dx) - theta) if rho > 0.0 else 0.0)

    def _capped(self, v: float, w: float) -> tuple[float, float]:
        # one common factor keeps the path curvature of the law, as the limiter does
        scale = min(1.0, self.v_cap / max(abs(v), 1e-300), self.omega_cap / max(abs(w), 1e-300))
        return v * scale, w * scale

    def command(self, x: float, y: float, theta: float) -> Any:
        """(v_c [m/s], omega_c [rad/s]) for the pose; updates the phase."""
        p = self.params
        if self.park_yaw is None and self.icr != 0.0:
            self.park_yaw = theta
        rho, alpha = self.centre_errors(x, y, theta)
        turn = self.park_yaw is not None and (self.goal_yaw is not None or self.icr != 0.0)
        yaw_e = wrap_angle(self.park_yaw - theta) if turn else 0.0
        e1, e2 = self.body_errors(x, y, theta)
        if self.xy_reached and (math.hypot(e1, e2) if self.finish == 'line'
                                else rho) > p.goal_tolerance:
            # pushed away (the turn about the centre of rotation does not move C_hat)
            self.phase, self.direction, self.xy_reached = 'approach', 0.0, False
        if (self.phase == 'approach' and self.goal_yaw is None
                and abs(e2) < LINE_START * p.goal_tolerance):
            # the goal is on the axle's line: drive straight onto it (no yaw to reach)
            self.phase, self.line_yaw = 'line', theta
        if self.phase == 'line' and abs(e2) > p.goal_tolerance:
            self.phase, self.direction = 'approach', 0.0
        if (self.phase == 'line' and math.hypot(e1, e2) < XY_INNER * p.goal_tolerance
                and abs(e1) < LINE_END * XY_INNER * p.goal_tolerance):
            self.phase, self.finish, self.xy_reached = 'hold', 'line', True
        if self.phase == 'approach' and rho < XY_INNER * p.goal_tolerance:
            self.xy_reached, self.finish = True, 'centre'
            self.phase = 'align' if turn else 'hold'
        if self.phase == 'align' and abs(yaw_e) < 0.5 * p.yaw_goal_tolerance:
            self.phase = 'hold'
        if self.phase == 'hold':
            return self._hold(x, y, theta)
        self.held = None
        if self.phase == 'align':
            w = p.k_yaw * yaw_e
            return 0.0, max(-self.omega_cap, min(self.omega_cap, w))
        if self.phase == 'line':
            return self._capped(p.k_rho * e1, p.k_yaw * wrap_angle(self.line_yaw - theta))
        if self.direction == 0.0:
            self.direction = 1.0 if abs(alpha) <= 0.5 * math.pi else -1.0
        a = alpha if self.direction > 0.0 else wrap_angle(alpha - math.pi)
        v = self.direction * p.k_rho * rho * math.cos(a)
        w = p.k_alpha * a + p.k_rho * math.sin(a) * math.cos(a)
        return self._capped(v, w)

    def _hold(self, x: float, y: float, theta: float) -> tuple[float, float]:
        """
        Keep the point P = r + b (cos theta, sin theta) where it was when the hold began.

        P is fully actuated (P'_body = (v, (b - x_icr) omega)), and P still means the base
        still: e = R(theta)^T (P_held - P), u = k_rho e, v_c = u1, omega_c = u2 / b. Then
        V = |e|^2 / 2 has V' = -k_rho e^T G e < 0 for any positive base gains
        G = diag(g_v, g_omega (b - x_icr) / b) (the rotation of the frame does not change
        |e|); the observer removes the biases.
        """
        b = self.offset
        c, s = math.cos(theta), math.sin(theta)
        px, py = x + b * c, y + b * s
        if self.held is None:
            self.held = (px, py)
        dx, dy = self.held[0] - px, self.held[1] - py
        k = self.params.k_rho
        return self._capped(k * (c * dx + s * dy), k * (-s * dx + c * dy) / b)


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
        b = float(tracker.params.ism_offset)
        self.arrival = ArrivalLaw(reference.goal, reference.goal_yaw, params, v_cap, omega_cap,
                                  b)
        self.icr = IcrEstimator(limit=ICR_SHARE * b)
        self.status = ArrivalStatus()
        self._at_since: tuple[float, float | None] = (math.nan, None)  # errors then
        self.end_time = float(reference.duration)  # [s]
        # the arrival's disturbance observer: estimate and last command sent (v, omega)
        self.d_hat = [0.0, 0.0]      # [m/s, rad/s]
        self.sent = [0.0, 0.0]       # [m/s, rad/s]

    @property
    def limiter(self) -> Any:
        """Return the command limiter of the tracking controller (both phases use it)."""
        return self.tracker.limiter

    def continue_from(self, other: GoalFollower) -> None:
        """Take over the arrival's state and status of ``other`` (a parameter change)."""
        new, old = self.arrival, other.arrival
        for name in ('phase', 'direction', 'icr', 'park_yaw', 'xy_reached', 'held', 'line_yaw',
                     'finish'):
            setattr(new, name, getattr(old, name))
        self.icr, self.status, self._at_since = other.icr, other.status, other._at_since
        self.d_hat, self.sent = list(other.d_hat), list(other.sent)

    def reset(self) -> None:
        """Restart: tracking phase, not reached."""
        self.tracker.reset()
        self.arrival = ArrivalLaw(self.arrival.goal, self.arrival.goal_yaw, self.params,
                                  self.arrival.v_cap, self.arrival.omega_cap,
                                  self.arrival.offset)
        self.icr.reset()
        self.status = ArrivalStatus()
        self.d_hat, self.sent = [0.0, 0.0], [0.0, 0.0]

    def step(self, t: float, dt: float, x: Any, y: Any, theta: Any, v: Any, omega: Any,
             x_r: Any, y_r: Any, theta_r: Any, v_r: Any, omega_r: Any,
             v_r_dot: Any | None = None,
             omega_r_dot: Any | None = None) -> KinematicOutput:
        """Command for the measured state and the reference at t [s] (see the module doc)."""
        if t < self.end_time:
            self.status.phase = 'track'
            self.icr.update(float(t), float(x), float(y), float(theta))
            out = self.tracker.step(t, dt, x, y, theta, v, omega, x_r, y_r, theta_r, v_r,
                                    omega_r, v_r_dot, omega_r_dot)
            self.sent = [out.v_c, out.omega_c]
            return out
        p = self.params
        rho, _, yaw_e = self.arrival.errors(x, y, theta)
        ok = bool(at_goal(rho, v, yaw_e, p.goal_tolerance, p.goal_speed_tolerance,
                          p.yaw_goal_tolerance, omega, p.goal_omega_tolerance))
        st = self.status
        if not ok:
            st.settled_since = None
        elif st.settled_since is None:
            st.settled_since = float(t)
            self._at_since = (rho, None if yaw_e is None else abs(yaw_e))
        if (ok and st.reached_t is None
                and t >= st.settled_since + p.settle_time - 1e-12):
            # reached: at rest within the tolerances for path.settle_time (since then)
            st.reached_t = st.settled_since
            st.reached_position_error, st.reached_yaw_error = self._at_since
            # stateful, as Nav2's goal checker: reached is done; the base is held there
            self.arrival.phase, self.arrival.xy_reached = 'hold', True
        if self.status.phase == 'track':
            # the terminal phase begins: the centre of rotation as learnt while tracking,
            # and the heading to park at when the route gives no goal yaw
            self.arrival.icr = self.icr.value
            if self.arrival.park_yaw is None:
                self.arrival.park_yaw = float(theta_r)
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


__all__ = ['ArrivalLaw', 'ArrivalStatus', 'GoalFollower', 'IcrEstimator', 'PHASES']
