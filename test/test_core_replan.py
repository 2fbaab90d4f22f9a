"""A new route from the reference's present state, holding a pose, anchoring; path runs end."""

import math

import numpy as np
import pytest

from fsmc_ros.core.config import find_config, load_config
from fsmc_ros.core.path import load_waypoints, path_reference_from_config, waypoints_from_arrays
from fsmc_ros.core.path_sim import settled_index, simulate_path
from fsmc_ros.core.replan import (AnchoredTrajectory, HeldPose, MIN_LEAD, route_from_plan,
                                  takeover_waypoints)
from fsmc_ros.core.trajectory import Reference, Trajectory

CONFIG = load_config(None, {'path.v_cruise': 1.0})
A_MAX = min(CONFIG.path.accel_max, CONFIG.path.limit_fraction * CONFIG.limits.accel_v_max)


def _plan(points):
    return waypoints_from_arrays(np.asarray(points, dtype=float))


def test_standing_takeover_starts_at_the_reference_with_a_turn_in_place():
    # robot-side plan starting 3 cm off the reference, going +y; the reference faces +x
    current = Reference(1.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    plan = _plan([(1.03, 2.0), (1.03, 3.0), (1.03, 4.0)])
    route = route_from_plan(plan, current, CONFIG)
    start = route.evaluate(0.0)
    assert (start.x_r, start.y_r, start.theta_r) == pytest.approx((1.0, 2.0, 0.0), abs=1e-12)
    assert start.v_r == 0.0
    # the plan's first pose, nearest the start, is dropped: no doubling back to it
    assert route.waypoints.xy[:, 1].tolist() == [2.0, 3.0, 4.0]
    assert route.goal == pytest.approx((1.03, 4.0), abs=1e-12)
    later = route.evaluate(1.0)   # still turning in place towards +y
    assert later.v_r == 0.0 and later.omega_r > 0.0


def test_moving_takeover_keeps_position_heading_and_speed():
    th = 0.3
    current = Reference(0.5, -0.2, th, 0.8, 0.1, 0.0, 0.0)
    plan = _plan([(0.5, -0.2), (2.0, 0.5), (3.0, 2.0), (3.0, 3.0)])
    route = route_from_plan(plan, current, CONFIG)
    start = route.evaluate(0.0)
    assert (start.x_r, start.y_r) == pytest.approx((0.5, -0.2), abs=1e-12)
    assert math.remainder(start.theta_r - th, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
    assert start.v_r == pytest.approx(0.8, abs=1e-9)
    # the lead point at the braking distance lies straight ahead
    lead = max(0.8 ** 2 / (2 * A_MAX), MIN_LEAD)
    assert route.waypoints.xy[1] == pytest.approx(
        (0.5 + lead * math.cos(th), -0.2 + lead * math.sin(th)), abs=1e-12)
    t = np.linspace(0.0, route.duration, 4001)
    ref = route.evaluate(t)
    assert np.all(np.isfinite(ref.v_r)) and np.all(np.isfinite(ref.theta_r))
    # no jump anywhere: heading and speed continuous, deceleration within the limit
    assert np.max(np.abs(np.diff(ref.theta_r))) < 0.05
    assert np.max(np.abs(np.diff(ref.v_r) / np.diff(t))) < A_MAX * (1 + 1e-3)
    assert ref.v_r[-1] == 0.0


def test_moving_takeover_of_a_route_behind_stops_ahead_then_turns():
    current = Reference(0.0, 0.0, 0.0, 0.6, 0.0, 0.0, 0.0)
    plan = _plan([(0.0, 0.0), (-1.0, 0.0), (-2.0, 0.0)])
    wps = takeover_waypoints(plan, current, A_MAX)
    lead = max(0.36 / (2 * A_MAX), MIN_LEAD)
    np.testing.assert_allclose(wps.xy, [[0.0, 0.0], [lead, 0.0], [-1.0, 0.0], [-2.0, 0.0]],
                               atol=1e-12)
    route = route_from_plan(plan, current, CONFIG)
    ref = route.evaluate(np.linspace(0.0, route.duration, 2001))
    assert np.max(ref.x_r) == pytest.approx(lead, abs=1e-6)   # stops at the lead point
    assert route.goal == pytest.approx((-2.0, 0.0))


def test_an_empty_plan_holds_the_present_pose_at_rest():
    held = route_from_plan(None, Reference(1.0, 2.0, 0.5, 0.7, 0.2, 0.0, 0.0), CONFIG)
    assert isinstance(held, HeldPose)
    ref = held.evaluate(np.array([0.0, 3.0]))
    assert ref.x_r.tolist() == [1.0, 1.0] and ref.y_r.tolist() == [2.0, 2.0]
    assert ref.theta_r.tolist() == [0.5, 0.5]
    assert ref.v_r.tolist() == [0.0, 0.0] and ref.omega_r.tolist() == [0.0, 0.0]
    assert held.duration == 0.0 and held.goal == (1.0, 2.0) and held.goal_yaw is None


def test_a_plan_that_ends_where_the_reference_stands_holds_it():
    current = Reference(1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    held = route_from_plan(_plan([(0.9, 1.0), (1.0, 1.0)]), current, CONFIG)
    assert isinstance(held, HeldPose) and held.goal == (1.0, 1.0)


def test_anchored_trajectory_starts_at_the_pose_and_keeps_its_shape():
    traj = Trajectory('sine', 'consistent', 0.5, 0.5)
    pose = (3.0, -1.0, 1.2)
    moved = AnchoredTrajectory(traj, pose)
    start = moved.evaluate(0.0)
    assert (start.x_r, start.y_r, start.theta_r) == pytest.approx(pose, abs=1e-12)
    t = np.linspace(0.0, 10.0, 501)
    a, b = traj.evaluate(t), moved.evaluate(t)
    np.testing.assert_allclose(b.v_r, a.v_r, atol=1e-12)
    np.testing.assert_allclose(b.omega_r, a.omega_r, atol=1e-12)
    np.testing.assert_allclose(b.theta_r - a.theta_r, moved.rotation, atol=1e-12)
    # a rigid motion: distances between samples are kept
    da = np.hypot(np.diff(a.x_r), np.diff(a.y_r))
    db = np.hypot(np.diff(b.x_r), np.diff(b.y_r))
    np.testing.assert_allclose(db, da, atol=1e-12)


def test_settled_index_ends_where_simulate_path_ends():
    config = load_config(None, {'scenario.dt': 0.01, 'kinematic.law': 'kanayama'})
    route = path_reference_from_config(_plan([(0, 0), (1, 0), (2, 1)]), config)
    run = simulate_path(config, route)
    data = run.result.data
    assert settled_index(data, route.goal, route.goal_yaw, route.duration,
                         config.path) == len(data['t']) - 1
    # cut earlier: not settled yet
    short = {k: v[:-5] for k, v in data.items()}
    assert settled_index(short, route.goal, route.goal_yaw, route.duration,
                         config.path) is None


@pytest.mark.parametrize('points', [
    [(0, 0), (1, 0), (2, 0.6), (2.6, 1.6), (3.2, 2.6), (4.2, 3.0)],   # left, then right
    [(0, 0), (1, 0), (1.8, -0.8), (1.8, -2.0)],                        # right turn
])
def test_the_velocity_base_of_real_base_yaml_reaches_the_goal_within_its_limits(points):
    config = load_config(str(find_config('real_base.yaml')), {'kinematic.law': 'coupled'})
    route = path_reference_from_config(_plan(points), config)
    run = simulate_path(config, route)
    m = run.metrics()
    assert m['goal_reached_s'] is not None
    assert m['final_position_error'] < config.path.goal_tolerance
    assert m['final_speed'] < config.path.goal_speed_tolerance
    assert np.max(np.abs(run.result.data['v_c'])) <= config.base.v_max + 1e-12
    # the robot itself (not only its odometry) is at the goal
    assert math.hypot(run.result.data['x_true'][-1] - route.goal[0],
                      run.result.data['y_true'][-1] - route.goal[1]) < 0.05


def test_a_waypoint_file_runs_on_the_velocity_base(tmp_path):
    f = tmp_path / 'r.csv'
    f.write_text('x,y\n0,0\n1,0\n1.5,0.5\n')
    config = load_config(str(find_config('real_base.yaml')))
    run = simulate_path(config, path_reference_from_config(load_waypoints(f), config))
    assert run.status.reached_t is not None
