"""Issue 28: arrival at the goal on the classes of a skid-steer base (doc/paths.md section 5)."""

import math

import numpy as np
import pytest

from fsmc_ros.core.arrival import ArrivalLaw, IcrEstimator, XY_INNER
from fsmc_ros.core.config import load_config, parse_overrides
from fsmc_ros.core.metrics import at_goal
from fsmc_ros.core.params import PathParams
from fsmc_ros.core.path import load_waypoints, path_reference_from_config
import fsmc_ros.core.path_sim as path_sim

# One class at a time at an end of its range (doc/real_bases.md), then two corners of all of
# them: the base sticks below omega_stiction and is pulled by the biases.
CLASSES = {
    'nominal skid_base.yaml': [],
    'omega_gain 0.5': ['base.omega_gain:=0.5'],
    'omega_gain 1.2': ['base.omega_gain:=1.2'],
    'icr_offset 0.15, omega_gain 1.2': ['base.icr_offset:=0.15', 'base.omega_gain:=1.2'],
    'v_bias +0.05': ['base.v_bias:=0.05'],
    'v_bias -0.05': ['base.v_bias:=-0.05'],
    'omega_bias +0.1': ['base.omega_bias:=0.1'],
    'omega_bias -0.1': ['base.omega_bias:=-0.1'],
    'stiction 0.1': ['base.omega_stiction:=0.1'],
    'corner +': ['base.omega_stiction:=0.1', 'base.omega_bias:=0.1', 'base.icr_offset:=0.15',
                 'base.omega_gain:=0.5', 'base.v_gain:=1.2', 'base.v_bias:=0.05'],
    'corner -': ['base.omega_stiction:=0.1', 'base.omega_bias:=-0.1', 'base.icr_offset:=0.15',
                 'base.omega_gain:=1.2', 'base.v_gain:=0.8', 'base.v_bias:=-0.05'],
}
ROUTES = ('config/routes/s_turns.csv', 'config/routes/l_route.csv')
HOLD_S = 15.0  # [s] the run goes on this long after the reference stops


def _arrive(extra, route):
    """Run the route past its end; return (follower, run, true distance, true yaw error)."""
    cfg = load_config('skid_base.yaml', parse_overrides(
        extra + ['disturbance.dv.amplitude:=0', 'disturbance.domega.amplitude:=0']))
    ref = path_reference_from_config(load_waypoints(route), cfg)
    built, original = [], path_sim.path_follower

    def follower(config, reference):
        built.append(original(config, reference))
        return built[-1]

    path_sim.path_follower = follower
    try:
        run = path_sim.simulate_path(cfg, ref, duration=ref.duration + HOLD_S)
    finally:
        path_sim.path_follower = original
    r = run.result
    dist = np.hypot(ref.goal[0] - r['x_true'], ref.goal[1] - r['y_true'])
    yaw_e = None
    if ref.goal_yaw is not None:
        yaw_e = np.abs(np.remainder(ref.goal_yaw - r['theta_true'] + math.pi, 2 * math.pi)
                       - math.pi)
    return built[0], run, dist, yaw_e


@pytest.mark.parametrize('route', ROUTES)
@pytest.mark.parametrize('name', list(CLASSES))
def test_the_arrival_comes_to_rest_at_the_goal_and_stays(name, route):
    follower, run, dist, yaw_e = _arrive(CLASSES[name], route)
    p = run.result.config.path
    st = follower.status
    assert st.reached_t is not None, name
    t = run.result['t']
    after = t >= st.reached_t
    # from "goal reached" to the end (15 s after the reference stopped), in the truth:
    # within the position and yaw tolerances and at rest (skid_base.yaml: odometry truth)
    ok = at_goal(dist, run.result['v'], yaw_e, p.goal_tolerance, p.goal_speed_tolerance,
                 p.yaw_goal_tolerance)
    assert ok[after].all(), (name, dist[after].max())
    assert st.phase == 'hold' and follower.arrival.xy_reached
    m = run.path_metrics()
    assert m['goal_reached_s'] == st.reached_t
    assert m['final_position_error'] < p.goal_tolerance and m['final_speed'] < 1e-3


def test_the_centre_of_rotation_is_learnt_while_tracking():
    # skid_base.yaml: x_icr = 0.2 m; the estimate after the S-turns, on the true pose
    follower, run, dist, _ = _arrive([], ROUTES[0])
    assert follower.arrival.icr == pytest.approx(0.2, abs=0.005)
    # a base without slide (the axle is its centre of rotation)
    follower, run, dist, _ = _arrive(['base.icr_offset:=0.0'], ROUTES[0])
    assert abs(follower.arrival.icr) < 1e-3


def test_icr_estimator_is_exact_on_arcs_and_zero_for_a_unicycle():
    # an axle that turns about a point x_icr = 0.12 m ahead: r = C - x_icr (cos, sin),
    # C on an arc of radius 1 m, heading = C's tangent
    x_icr, est, uni = 0.12, IcrEstimator(), IcrEstimator()
    for k in range(2001):
        t = 0.01 * k
        phi = 0.3 * t                        # [rad] along the arc, and the heading
        cx, cy = math.sin(phi), 1.0 - math.cos(phi)
        est.update(t, cx - x_icr * math.cos(phi), cy - x_icr * math.sin(phi), phi)
        uni.update(t, cx, cy, phi)          # the unicycle point itself
    assert est.value == pytest.approx(x_icr, rel=0.02)   # the ridge's shrinkage only
    assert abs(uni.value) < 1e-9
    assert IcrEstimator(limit=0.1).value == 0.0


def test_a_turn_about_the_centre_of_rotation_lands_the_axle_on_the_goal():
    # x_hat = x_icr = 0.2 m, goal yaw 0, robot heading 0.8 rad: the approach puts C_hat on
    # C_g = goal + x_hat (1, 0); the turn about C then brings the axle to the goal
    law = ArrivalLaw((0.0, 0.0), 0.0, PathParams())
    law.icr = 0.2
    th = 0.8
    x, y = 0.2 - 0.2 * math.cos(th), -0.2 * math.sin(th)  # C exactly on C_g
    assert law.centre_errors(x, y, th)[0] == pytest.approx(0.0, abs=1e-12)
    assert law.command(x, y, th)[0] == 0.0 and law.phase == 'align'
    dt = 0.01
    for _ in range(2000):  # the base: v_y = -x_icr omega, theta' = omega
        v, w = law.command(x, y, th)
        x += (v * math.cos(th) + 0.2 * w * math.sin(th)) * dt
        y += (v * math.sin(th) - 0.2 * w * math.cos(th)) * dt
        th += w * dt
    assert law.phase == 'hold' and abs(th) < 0.5 * PathParams().yaw_goal_tolerance
    # what is left is the swing of the unfinished turn, 2 x_icr sin(theta / 2) (Euler's
    # error of this loop below 1 mm)
    assert math.hypot(x, y) == pytest.approx(0.4 * math.sin(0.5 * abs(th)), abs=1e-3)


def _spin_base(law, x, y, th, q, omega_gain, steps, dt=0.02):
    """A base turning about the body point q (x_icr, y_icr): Q = r + R q moves as a unicycle."""
    for _ in range(steps):
        v, w = law.command(x, y, th)
        w *= omega_gain
        # the axle's body velocity: (v + y_icr w, -x_icr w)
        bx, by = v + q[1] * w, -q[0] * w
        x += (bx * math.cos(th) - by * math.sin(th)) * dt
        y += (bx * math.sin(th) + by * math.cos(th)) * dt
        th += w * dt
    return x, y, th


def test_without_a_goal_yaw_the_axle_drives_straight_onto_a_goal_on_its_line():
    # the L route's physics run that spun (doc/offset_ism.md, "The final approach"): the base
    # turns about (0.047, -0.046) m (an off-centre payload), the estimate is x_hat = 0.065 m,
    # y 0: turning in place keeps C_g, 4 mm from the true centre, at a fixed bearing.
    # With the goal on the axle's line (|e2| < XY_INNER goal_tolerance) the law drives there.
    p = PathParams()
    law = ArrivalLaw((2.0, 1.5), None, p, v_cap=0.3, omega_cap=1.0, offset=0.5)
    law.icr, law.park_yaw = 0.065, 1.745
    x, y, th = _spin_base(law, 1.917, 1.512, 1.956, (0.047, -0.046), 0.4, 1500)
    assert law.phase == 'hold' and law.finish == 'line' and law.xy_reached
    assert math.hypot(x - 2.0, y - 1.5) < XY_INNER * p.goal_tolerance + 1e-3
    v, w = law.command(x, y, th)
    assert abs(v) < 1e-3 and abs(w) < 1e-2   # at rest: P held where it is


def test_the_line_finish_keeps_its_heading_and_gives_up_when_pushed_sideways():
    p = PathParams()
    law = ArrivalLaw((1.0, 0.0), None, p, v_cap=0.3, omega_cap=1.0)
    v, w = law.command(0.0, 0.01, 0.0)      # 1 m behind, 1 cm off the line
    assert law.phase == 'line' and v == pytest.approx(0.3) and w == 0.0
    v, w = law.command(0.1, 0.01, 0.02)     # turned a little: the line's heading is kept
    e1 = law.body_errors(0.1, 0.01, 0.02)[0]  # (one factor caps both: the curvature stays)
    assert law.phase == 'line' and v == pytest.approx(0.3)
    assert w / v == pytest.approx(-p.k_yaw * 0.02 / (p.k_rho * e1))
    law.command(0.5, 0.2, 0.05)             # pushed 17 cm sideways: approach again
    assert law.phase == 'approach'
