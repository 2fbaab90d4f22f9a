"""Routes: waypoint files, the time parameterization within the limits, arrival, metrics."""

import math

import numpy as np
import pytest

from fsmc_ros.core.arrival import ArrivalLaw
from fsmc_ros.core.config import load_config
from fsmc_ros.core.laws import kanayama_law
from fsmc_ros.core.metrics import cross_track_errors, path_metrics
from fsmc_ros.core.params import KinematicParams, LimitParams, PathParams, RobotParams
from fsmc_ros.core.path import (load_waypoints, parameterize, path_reference_from_config,
                                PathError, waypoints_from_arrays)
from fsmc_ros.core.path_sim import simulate_path

# A small indoor base (config/real_base.yaml's limits).
BASE = LimitParams(v_max=0.5, omega_max=1.5, accel_v_max=1.0, accel_omega_max=3.0,
                   wheel_speed_max=20.0)
ROUTES = {
    'left_right': [[0, 0], [2, 0], [3, 1], [4, 0], [5, -1], [7, -1]],
    'u_turn': [[0, 0], [3, 0], [4, 0.5], [4, 1.5], [3, 2], [0, 2]],
    'cusp': [[0, 0], [3, 0], [1.5, 1.5]],
}


def _circle(radius=2.0, n=200):
    th = np.linspace(0.0, 2.0 * math.pi, n)[:-1]
    return waypoints_from_arrays(np.column_stack([radius * np.cos(th), radius * np.sin(th)]))


# ---------------------------------------------------------------- the profile


def test_straight_line_is_the_trapezoid():
    # 5 m at v_cruise 1 m/s, accel_max 0.5 m/s^2: 2 s ramps over 1 m each, 3 m cruise in 3 s.
    ref = parameterize(waypoints_from_arrays([[0, 0], [5, 0]]), v_cruise=1.0)
    assert ref.duration == pytest.approx(7.0, abs=1e-9)
    t = np.linspace(0.0, 7.0, 701)
    r = ref.evaluate(t)
    v_expected = np.minimum(np.minimum(0.5 * t, 1.0), 0.5 * (7.0 - t))
    np.testing.assert_allclose(r.v_r, v_expected, atol=1e-9)
    x_expected = np.where(t < 2, 0.25 * t * t,
                          np.where(t < 5, 1.0 + (t - 2.0), 5.0 - 0.25 * (7.0 - t) ** 2))
    np.testing.assert_allclose(r.x_r, x_expected, atol=1e-9)
    np.testing.assert_allclose(r.y_r, 0.0, atol=1e-12)
    np.testing.assert_allclose(r.omega_r, 0.0, atol=1e-9)
    inside = (t > 0.01) & (t < 1.99)
    np.testing.assert_allclose(r.v_r_dot[inside], 0.5, atol=1e-9)


# (limits, v_cruise, expected speed on a 2 m circle [m/s], derived by hand)
CIRCLE_CASES = {
    # lateral acceleration 1 m/s^2 binds: v = sqrt(a_lat R) = sqrt(2)
    'lateral': (LimitParams(), 3.0, math.sqrt(2.0)),
    # omega_max 0.5 rad/s, 0.9 of it: v = 0.9 * 0.5 * 2 = 0.9
    'omega_max': (LimitParams(omega_max=0.5), 3.0, 0.9),
    # wheel 20 rad/s, 0.9 of it: v (1 + L/R) / R_a = 18 -> v = 18 * 0.03 / 1.075
    'wheel': (LimitParams(wheel_speed_max=20.0), 3.0, 18.0 * 0.03 / 1.075),
    # the cruise speed itself
    'cruise': (LimitParams(), 0.7, 0.7),
    # v_max 0.5, 0.9 of it
    'v_max': (LimitParams(v_max=0.5), 3.0, 0.45),
}


@pytest.mark.parametrize('case', sorted(CIRCLE_CASES))
def test_circle_has_the_known_constant_speed(case):
    limits, v_cruise, v_expected = CIRCLE_CASES[case]
    ref = parameterize(_circle(2.0), limits=limits, v_cruise=v_cruise)
    t = np.linspace(0.35 * ref.duration, 0.65 * ref.duration, 200)
    r = ref.evaluate(t)
    # 1e-3 relative: the spline through 199 samples of the circle has |kappa - 1/R| < 1e-4/m
    np.testing.assert_allclose(r.v_r, v_expected, rtol=1e-3)
    np.testing.assert_allclose(r.omega_r, v_expected / 2.0, rtol=2e-3)
    np.testing.assert_allclose(np.hypot(r.x_r, r.y_r), 2.0, atol=1e-4)


def _fine(ref, n=40001):
    t = np.linspace(0.0, ref.duration, n)
    return t, ref.evaluate(t)


@pytest.mark.parametrize('route', sorted(ROUTES))
def test_limits_are_never_exceeded_and_it_starts_and_ends_at_rest(route):
    path = PathParams()
    robot = RobotParams()
    ref = parameterize(waypoints_from_arrays(ROUTES[route]), path, BASE, robot, v_cruise=0.8)
    t, r = _fine(ref)
    f = path.limit_fraction
    v, w = np.abs(r.v_r), np.abs(r.omega_r)
    assert v.max() <= f * BASE.v_max + 1e-9
    # curvature-based caps hold at the samples of the curve; between them 1e-3 relative
    assert w.max() <= f * BASE.omega_max * (1 + 1e-3)
    wheel = (v + robot.half_track * w) / robot.wheel_radius
    assert wheel.max() <= f * BASE.wheel_speed_max * (1 + 1e-3)
    assert (v * w).max() <= path.lateral_accel_max * (1 + 1e-3)  # v^2 |kappa|
    assert np.abs(r.v_r_dot).max() <= min(path.accel_max, f * BASE.accel_v_max) + 1e-9
    assert np.abs(r.omega_r_dot).max() <= min(path.angular_accel_max,
                                              f * BASE.accel_omega_max) * (1 + 1e-2)
    assert r.v_r[0] == 0.0 and r.omega_r[0] == 0.0
    assert abs(r.v_r[-1]) < 1e-9 and abs(r.omega_r[-1]) < 1e-9
    assert v.max() > 0.3  # it does move
    after = ref.evaluate(np.array([ref.duration + 1.0, ref.duration + 100.0]))
    np.testing.assert_allclose(after.x_r, ref.goal[0], atol=1e-12)
    np.testing.assert_allclose(after.y_r, ref.goal[1], atol=1e-12)
    np.testing.assert_array_equal(after.v_r, 0.0)
    np.testing.assert_array_equal(after.omega_r, 0.0)
    np.testing.assert_allclose(ref.goal, ROUTES[route][-1], atol=1e-9)


@pytest.mark.parametrize('route', sorted(ROUTES))
def test_derivatives_are_consistent_with_the_curve(route):
    ref = parameterize(waypoints_from_arrays(ROUTES[route]), limits=BASE, v_cruise=0.8)
    t, r = _fine(ref, 200001)
    h = t[1] - t[0]
    # Position and heading are C1 in t: central differences match v_r, omega_r to 1e-3.
    dx, dy, dth = (np.gradient(a, h) for a in (r.x_r, r.y_r, r.theta_r))
    np.testing.assert_allclose(dx, r.v_r * np.cos(r.theta_r), atol=1e-3)
    np.testing.assert_allclose(dy, r.v_r * np.sin(r.theta_r), atol=1e-3)
    np.testing.assert_allclose(dth, r.omega_r, atol=1e-3)
    # v_r_dot and omega_r_dot are piecewise continuous (constant acceleration between curve
    # samples): their integrals give back v_r and omega_r to 1e-3.
    from scipy.integrate import cumulative_trapezoid
    np.testing.assert_allclose(cumulative_trapezoid(r.v_r_dot, t, initial=0.0), r.v_r,
                               atol=1e-3)
    np.testing.assert_allclose(cumulative_trapezoid(r.omega_r_dot, t, initial=0.0),
                               r.omega_r, atol=1e-3)


def test_scalar_and_array_evaluation_agree():
    ref = parameterize(waypoints_from_arrays(ROUTES['cusp']), v_cruise=1.0)
    t = np.linspace(-1.0, ref.duration + 1.0, 37)
    arr = ref.evaluate(t)
    for k, tk in enumerate(t):
        one = ref.evaluate(float(tk))
        assert isinstance(one.x_r, float)
        np.testing.assert_allclose(one, [a[k] for a in arr], atol=1e-12)


def test_file_v_column_caps_the_speed(tmp_path):
    f = tmp_path / 'route.csv'
    f.write_text('x,y,v\n0,0,0.3\n2,0,0.3\n4,0,\n')
    ref = parameterize(load_waypoints(f), v_cruise=1.0, path=PathParams(accel_max=5.0))
    t, r = _fine(ref, 4001)
    # 0.3 m/s up to x = 2 m, then the cap rises linearly in u towards the cruise 1 m/s
    assert r.v_r[r.x_r < 2.0].max() <= 0.3 + 1e-9
    assert r.v_r.max() > 0.6


def test_start_speed_and_start_yaw():
    wp = waypoints_from_arrays([[0, 0], [4, 0]])
    moving = parameterize(wp, v_cruise=1.0, start_speed=0.8)
    assert moving.evaluate(0.0).v_r == pytest.approx(0.8)
    turning = parameterize(wp, v_cruise=1.0, start_yaw=math.pi / 2)
    r0 = turning.evaluate(0.0)
    assert r0.theta_r == pytest.approx(math.pi / 2) and r0.v_r == 0.0
    # turn of -pi/2 at 1 rad/s, 2 rad/s^2: 0.5 s ramps (0.25 rad each), 1.0708 rad at 1 rad/s
    t_turn = 1.0 + (math.pi / 2 - 0.5) / 1.0
    r1 = turning.evaluate(t_turn)
    assert r1.theta_r == pytest.approx(0.0, abs=1e-9) and r1.v_r == pytest.approx(0.0)
    assert turning.duration == pytest.approx(t_turn + parameterize(wp, v_cruise=1.0).duration)


def test_goal_yaw_adds_a_final_turn():
    wp = waypoints_from_arrays([[0, 0], [3, 0]], yaw=[math.nan, -1.0])
    ref = parameterize(wp, v_cruise=1.0)
    end = ref.evaluate(ref.duration)
    assert end.theta_r == pytest.approx(-1.0) and (end.x_r, end.y_r) == pytest.approx((3, 0))
    assert ref.goal_yaw == -1.0


# ---------------------------------------------------------------- input checks


def test_repeated_points_are_merged():
    wp = waypoints_from_arrays([[0, 0], [0, 0], [1, 0], [1, 0.0001], [2, 0], [2, 0]],
                               v=[1, 1, 0.5, 0.4, 1, 1])
    np.testing.assert_array_equal(wp.xy, [[0, 0], [1, 0], [2, 0]])
    np.testing.assert_array_equal(wp.v, [1, 0.4, 1])  # a merged point keeps the lower v


def test_cusp_is_split_with_a_stop_and_a_turn_in_place():
    ref = parameterize(waypoints_from_arrays(ROUTES['cusp']), v_cruise=1.0)
    kinds = [type(p).__name__ for p in ref.pieces]
    assert kinds == ['_Drive', '_Turn', '_Drive']
    turn = ref.pieces[1]
    # from heading 0 to the direction of (-1.5, 1.5): +3 pi / 4, a left turn
    assert turn.delta == pytest.approx(3 * math.pi / 4, abs=1e-3)
    t = np.linspace(turn.t0, turn.t0 + turn.duration, 50)
    r = ref.evaluate(t)
    np.testing.assert_allclose(r.v_r, 0.0, atol=1e-12)
    np.testing.assert_allclose(r.x_r, 3.0, atol=1e-9)
    assert np.abs(r.omega_r).max() == pytest.approx(1.0)  # path.turn_rate_max
    with pytest.raises(PathError, match=r'reverses at waypoint 1 .*path.cusp = refuse'):
        parameterize(waypoints_from_arrays(ROUTES['cusp']), PathParams(cusp='refuse'),
                     v_cruise=1.0)
    # a U-turn over several waypoints is no cusp
    ref = parameterize(waypoints_from_arrays(ROUTES['u_turn']), PathParams(cusp='refuse'),
                       v_cruise=1.0)
    assert len(ref.pieces) == 1


@pytest.mark.parametrize('name,text,message', [
    ('one.csv', 'x,y\n1,2\n', 'fewer than two distinct points'),
    ('dup.csv', 'x,y\n1,2\n1,2\n1.0001,2\n', 'fewer than two distinct points'),
    ('empty.csv', '', 'empty file'),
    ('nan.csv', 'x,y\n0,0\nnan,1\n', r'row 3: x = .nan. is not finite'),
    ('inf.csv', 'x,y\n0,0\n1,inf\n', r'row 3: y = .inf. is not finite'),
    ('text.csv', 'x,y\n0,0\n1,abc\n', r"row 3: y = 'abc' is not a number"),
    ('cols.csv', 'x,z\n0,0\n', r"unknown column 'z'"),
    ('noy.csv', 'x,yaw\n0,0\n', 'must name the columns x and y'),
    ('short.csv', 'x,y\n0,0\n1\n', 'row 3: 1 fields, the header has 2'),
    ('v0.csv', 'x,y,v\n0,0,0\n1,0,1\n', 'v of waypoint 0 is 0.0: must be > 0'),
    ('frame.yaml', 'frame_id: map\nwaypoints: [[0, 0], [1, 0]]\n',
     r"frame 'map' is not the odometry frame 'odom'"),
    ('bad.yaml', 'waypoints: [[0, 0], [1, 0\n', 'malformed YAML'),
    ('list.yaml', '- 1\n- 2\n', 'expected a mapping with frame_id and waypoints'),
    ('pt.yaml', 'waypoints: [[0, 0], [1]]\n', r'waypoint 1: expected \[x, y\]'),
    ('nan.yaml', 'waypoints: [[0, 0], [.nan, 1]]\n', 'waypoint 1: x = nan is not finite'),
    ('str.yaml', 'waypoints: [[0, 0], [a, 1]]\n', "waypoint 1: x = 'a' is not a number"),
    ('route.txt', 'x,y\n0,0\n1,0\n', "unknown waypoint file type '.txt'"),
])
def test_bad_files_give_a_named_error(tmp_path, name, text, message):
    f = tmp_path / name
    f.write_text(text)
    with pytest.raises(PathError, match=message) as err:
        load_waypoints(f)
    assert str(f) in str(err.value) and '\n' not in str(err.value)
    assert isinstance(err.value, ValueError)


def test_unreadable_files(tmp_path):
    with pytest.raises(PathError, match='no such waypoint file'):
        load_waypoints(tmp_path / 'missing.csv')
    f = tmp_path / 'bin.csv'
    f.write_bytes(b'\xff\xfe\x00x,y')
    with pytest.raises(PathError, match='not UTF-8'):
        load_waypoints(f)


def test_good_files(tmp_path):
    f = tmp_path / 'r.yaml'
    f.write_text('frame_id: /odom\nwaypoints:\n  - [0, 0]\n  - [1, 0, 0.5]\n'
                 '  - {x: 2, y: 1, yaw: 1.0, v: 0.4}\n')
    wp = load_waypoints(f)
    np.testing.assert_array_equal(wp.xy, [[0, 0], [1, 0], [2, 1]])
    assert wp.goal_yaw == 1.0 and wp.v[2] == 0.4 and math.isnan(wp.yaw[0])
    c = tmp_path / 'r.csv'
    c.write_text('# a comment\nX, Y ,yaw\n0,0,\n1,0,\n2,1,1.0\n')
    wc = load_waypoints(c)
    np.testing.assert_array_equal(wc.xy, wp.xy)
    assert wc.goal_yaw == 1.0 and wc.frame_id == 'odom'
    with pytest.raises(PathError, match="frame 'base_link' is not the odometry frame 'odom'"):
        waypoints_from_arrays([[0, 0], [1, 0]], frame_id='base_link')
    assert waypoints_from_arrays([[0, 0], [1, 0]], frame_id='').frame_id == 'odom'


def test_zero_cruise_speed_is_refused():
    with pytest.raises(PathError, match='path.v_cruise'):
        parameterize(waypoints_from_arrays([[0, 0], [1, 0]]), v_cruise=0.0)


# ---------------------------------------------------------------- arrival and metrics


def test_tracking_laws_lose_the_lateral_correction_at_rest_and_arrival_does_not():
    # Robot 0.2 m to the left of a stopped reference, same heading: x_e = 0, y_e = -0.2.
    kin = KinematicParams()
    v_c, omega_c = kanayama_law(0.0, -0.2, 0.0, 0.0, 0.0, kin)
    assert (v_c, omega_c) == (0.0, 0.0)  # stuck 0.2 m from the goal
    law = ArrivalLaw((0.0, 0.0), None, PathParams(), v_cap=0.5, omega_cap=1.0)
    x, y, th, dt = 0.0, 0.2, 0.0, 0.01
    for _ in range(3000):  # 30 s of the unicycle, eq. (3) without disturbance
        v, w = law.command(x, y, th)
        x, y, th = x + v * math.cos(th) * dt, y + v * math.sin(th) * dt, th + w * dt
    assert math.hypot(x, y) < 0.5 * PathParams().goal_tolerance
    assert law.phase == 'hold' and law.command(x, y, th) == (0.0, 0.0)


def test_arrival_backs_up_to_a_goal_just_behind():
    law = ArrivalLaw((0.0, 0.0), None, PathParams())
    v, w = law.command(0.04 + 0.03, 0.0, 0.0)  # 7 cm past the goal, facing away from it
    assert v < 0.0 and w == pytest.approx(0.0, abs=1e-12)


def test_cross_track_error_is_the_distance_to_the_polyline():
    poly = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    d = cross_track_errors(poly, [0.5, 1.5, 2.0, -1.0, 0.9], [0.3, 0.5, 2.0, 0.0, 0.5])
    np.testing.assert_allclose(d, [0.3, 0.5, math.sqrt(2.0), 1.0, 0.1], atol=1e-12)


def test_path_metrics_of_a_synthetic_run():
    t = np.linspace(0.0, 10.0, 11)
    x = np.minimum(t, 5.0) + np.where(t >= 8, 0.0, 0.03)
    series = {'t': t, 'x': x, 'y': np.where(t >= 8, 0.0, 0.1), 'theta': np.zeros(11),
              'v': np.where(t >= 7, 0.0, 1.0)}
    m = path_metrics(series, np.array([[0.0, 0.0], [5.0, 0.0]]), (5.0, 0.0), None, 6.0, 5.0)
    # first sample at t >= 6 s with distance < 0.05 m and |v| < 0.02 m/s: t = 8 s
    assert m['goal_reached_s'] == 8.0
    assert m['final_position_error'] == 0.0
    assert m['final_speed'] == 0.0 and m['final_yaw_error'] is None
    assert m['max_cross_track_error'] == pytest.approx(math.hypot(0.03, 0.1))
    assert (m['path_length_m'], m['path_duration_s']) == (5.0, 6.0)
    m = path_metrics(series, np.array([[0.0, 0.0], [5.0, 0.0]]), (5.0, 0.0), 1.0, 6.0, 5.0)
    assert m['goal_reached_s'] is None and m['final_yaw_error'] == pytest.approx(1.0)


@pytest.mark.parametrize('law', ['coupled', 'kanayama'])
@pytest.mark.parametrize('route', sorted(ROUTES))
def test_closed_loop_torque_robot_reaches_the_goal(law, route):
    config = load_config(None, {'kinematic.law': law})  # paper.yaml, disturbances on
    ref = path_reference_from_config(waypoints_from_arrays(ROUTES[route]), config)
    run = simulate_path(config, ref, initial_error=(0.3, -0.2, 0.3))
    m = run.path_metrics()
    assert m['goal_reached_s'] is not None and m['goal_reached_s'] >= ref.duration
    assert m['final_position_error'] < 0.05
    assert m['final_speed'] < 0.02
    assert run.status.reached_t == m['goal_reached_s']
    assert 'goal reached at t = ' in run.status.message()
    # on the route, not only at its end: the initial 0.36 m error is taken out within 2 s;
    # the disturbance of eq. (58) on 4 < t < 5 s pushes it off by up to 0.14 m
    t = run.result.t
    cte = cross_track_errors(ref.polyline(), run.result.x, run.result.y)
    assert cte[(t >= 2.0) & (t < 4.0)].max() < 0.02
    assert cte[t >= 2.0].max() < 0.15


def test_closed_loop_reaches_a_goal_yaw():
    config = load_config(None, {'kinematic.law': 'coupled'})
    wp = waypoints_from_arrays([[0, 0], [2, 1], [4, 0]], yaw=[math.nan, math.nan, 1.5])
    run = simulate_path(config, path_reference_from_config(wp, config))
    m = run.path_metrics()
    assert m['goal_reached_s'] is not None
    assert m['final_yaw_error'] < config.path.yaw_goal_tolerance
    assert m['final_position_error'] < 0.05


def test_fsmc_sim_path_reaches_the_goal_and_bad_files_exit_2(tmp_path, capsys):
    import json
    from fsmc_ros.cli import main
    f = tmp_path / 'turns.csv'
    f.write_text('x,y\n' + '\n'.join(f'{x},{y}' for x, y in ROUTES['left_right']) + '\n')
    assert main(['sim', '--path', str(f), '--controller', 'coupled', '--json']) == 0
    m = json.loads(capsys.readouterr().out)
    assert m['goal_reached_s'] is not None
    assert m['final_position_error'] < 0.05 and m['final_speed'] < 0.02
    assert m['trajectory'] == 'path' and m['path_length_m'] > 7.0
    bad = tmp_path / 'map.yaml'
    bad.write_text('frame_id: map\nwaypoints: [[0, 0], [1, 0]]\n')
    assert main(['sim', '--path', str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.startswith('fsmc: error: ') and "'map'" in err and "'odom'" in err
    assert err.count('\n') == 1


@pytest.mark.parametrize('law', ['coupled', 'kanayama'])
def test_arrival_takes_out_a_disturbance_at_the_end(law):
    # eq. (58)-(59) disturbances moved to [T - 0.7 s, T + 0.3 s]: the robot is pushed off
    # while the reference stops, and the terminal phase has to bring it back.
    c0 = load_config(None, {'kinematic.law': law})
    ref = path_reference_from_config(waypoints_from_arrays(ROUTES['left_right']), c0)
    end = ref.duration
    over = {f'disturbance.{ch}.{k}': v for ch in ('dv', 'domega', 'r_v', 'r_omega')
            for k, v in (('start', end - 0.7), ('end', end + 0.3))}
    config = load_config(None, dict(over, **{'kinematic.law': law}))
    run = simulate_path(config, ref)
    m = run.path_metrics()
    assert m['goal_reached_s'] is not None
    assert m['final_position_error'] < 0.05 and m['final_speed'] < 0.02
    assert run.result.t[-1] >= end + 0.3  # the run outlasts the disturbance
