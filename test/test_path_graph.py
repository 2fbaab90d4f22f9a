"""
Routes through the node graph: lockstep equals ``simulate_path``; a live graph follows plans.

- Lockstep with ``path_file``, on the torque robot: every step of the graph equals the
  offline closed loop of :func:`fsmc_ros.core.path_sim.simulate_path`, and the run ends on
  the same step.
- The trajectory generator alone (in-process): an empty path holds the reference pose at
  rest and publishes that goal; a path with a NaN is refused with an ERROR, the previous
  reference kept.
- Realtime, each node in its own process: the probe publishes a nav_msgs/Path on ``/plan``,
  then a refused one (another frame), then a second route mid-run; the robot reaches the
  second goal and stops, the controller says "goal reached" on /diagnostics and no topic
  carries a NaN.
"""

import math
import time

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from diagnostic_msgs.msg import DiagnosticStatus  # noqa: E402
from fsmc_ros.core.config import load_config  # noqa: E402
from fsmc_ros.core.path import load_waypoints, path_reference_from_config  # noqa: E402
from fsmc_ros.core.path_sim import simulate_path  # noqa: E402
from fsmc_ros.graph import run_graph  # noqa: E402
from fsmc_ros.nodes.messages import yaw_to_quaternion  # noqa: E402
from fsmc_ros.nodes.qos import reliable_qos  # noqa: E402
from test_reliability_nodes import LiveGraph  # noqa: E402

pytestmark = pytest.mark.graph

DOMAIN_ID = 205  # this module: 205 (lockstep), 206 and 208 (realtime), 207 (in-process)
ROUTE = """x,y,yaw
0.0,0.0,
1.0,0.0,
2.0,0.6,
2.6,1.6,
3.2,2.6,
4.2,3.0,0.0
"""


# The velocity base (config/real_base.yaml) gives the same equality (measured 8e-16), but its
# lockstep graph loses ~/ground_truth samples in the collector on a loaded machine (also
# without a route: fsmc bringup --config config/real_base.yaml --duration 40), so it is not
# parametrized here until that is fixed.
@pytest.mark.parametrize('config_file, overrides', [
    (None, {'scenario.dt': 0.01}),   # torque robot, the paper's law, disturbances on
])
def test_lockstep_route_graph_equals_simulate_path(tmp_path, config_file, overrides):
    from fsmc_ros.core.config import find_config
    route_file = tmp_path / 'route.csv'
    route_file.write_text(ROUTE)
    config = load_config(config_file and str(find_config(config_file)), overrides)
    route = path_reference_from_config(load_waypoints(route_file), config)
    offline = simulate_path(config, route)
    graph_config = config.with_values(scenario__duration=route.duration
                                      + config.path.goal_timeout)
    result = run_graph(graph_config, 'lockstep', domain_id=DOMAIN_ID,
                       path_file=str(route_file))
    off = offline.result.data
    # the graph run ends on the step where the offline run ends (settled at the goal)
    assert offline.status.reached_t is not None
    assert len(result.series['t']) == len(off['t'])
    assert result.series['t'][-1] == pytest.approx(off['t'][-1], abs=1e-12)
    assert result.series['t'][-1] < graph_config.scenario.duration - 1.0
    for name in ('x', 'y', 'v', 'omega', 'x_e', 'y_e', 'v_c', 'omega_c'):
        np.testing.assert_allclose(result.series[name], off[name], rtol=0, atol=1e-9,
                                   err_msg=name)
    expected = offline.metrics()
    for key in ('goal_reached_s', 'final_position_error', 'final_speed', 'final_yaw_error',
                'mean_cross_track_error', 'max_cross_track_error', 'path_length_m',
                'path_duration_s', 'mean_abs_xe', 'mean_abs_ye', 'mean_abs_theta_e'):
        assert result.metrics[key] == pytest.approx(expected[key], abs=1e-9), key
    assert result.metrics['final_position_error'] < config.path.goal_tolerance
    assert all(code == 0 for code in result.exit_codes.values()), result.exit_codes


def _path_msg(points, frame='odom', goal_yaw=None):
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path
    msg = Path()
    msg.header.frame_id = frame
    for i, (x, y) in enumerate(points):
        pose = PoseStamped()
        pose.header.frame_id = frame
        pose.pose.position.x, pose.pose.position.y = float(x), float(y)
        o = pose.pose.orientation
        if i == len(points) - 1 and goal_yaw is not None:
            o.x, o.y, o.z, o.w = yaw_to_quaternion(goal_yaw)
        else:
            o.x, o.y, o.z, o.w = 0.0, 0.0, 0.0, 0.0   # no heading (only the goal's is used)
        msg.poses.append(pose)
    return msg


def _planner_path(start, goal, n=20):
    """A straight planner-like path of n poses from ``start`` to ``goal`` [m]."""
    return [(start[0] + (goal[0] - start[0]) * k / (n - 1),
             start[1] + (goal[1] - start[1]) * k / (n - 1)) for k in range(n)]


def test_realtime_graph_follows_a_new_plan_and_stops_at_its_goal():
    from geometry_msgs.msg import PoseStamped, TwistStamped
    from nav_msgs.msg import Odometry, Path
    overrides = {'dynamic.tau_max': 10.0, 'limits.v_max': 4.0, 'limits.omega_max': 8.0,
                 'kinematic.law': 'coupled', 'path.v_cruise': 0.6, 'scenario.duration': 600.0}
    for d in ('dv', 'domega', 'r_v', 'r_omega'):
        overrides[f'disturbance.{d}.shape'] = 'none'
    config = load_config(None, overrides)
    # the plant starts at once; the generator waits (start_time -1) for the first plan
    lg = LiveGraph(DOMAIN_ID + 1, config, {'simulated_plant': {'start_time': 0.0}})
    g = lg.g
    poses, refs, goals, nonfinite = [], [], [], []

    def on_odom(m):
        p = m.pose.pose.position
        poses.append((time.monotonic(), p.x, p.y, m.twist.twist.linear.x))

    def on_ref(m):
        p = m.pose.pose.position
        vals = (p.x, p.y, m.twist.twist.linear.x, m.twist.twist.angular.z)
        refs.append(vals)
        if not all(math.isfinite(v) for v in vals):
            nonfinite.append(('reference', vals))

    def on_cmd(m):
        if not (math.isfinite(m.twist.linear.x) and math.isfinite(m.twist.angular.z)):
            nonfinite.append(('cmd_vel', m.twist.linear.x, m.twist.angular.z))

    g.probe.create_subscription(Odometry, '/odom', on_odom, reliable_qos(100))
    g.probe.create_subscription(Odometry, '/reference', on_ref, reliable_qos(100))
    g.probe.create_subscription(TwistStamped, '/cmd_vel', on_cmd, reliable_qos(100))
    g.probe.create_subscription(PoseStamped, '/goal', goals.append,
                                reliable_qos(1, latched=True))
    plan_pub = g.probe.create_publisher(Path, '/plan', reliable_qos(5))
    try:
        for name in ('simulated_plant', 'trajectory_generator', 'kinematic_controller',
                     'dynamic_controller'):
            lg.start(name)
        assert g.connected(plan_pub), 'trajectory_generator never subscribed to /plan'
        t_up = time.monotonic()
        assert lg.spin_until(lambda: len(poses) > 10 and lg.diag(
            'trajectory_generator', t_up, lambda lv, msg, v: int(v['odom received']) > 0)
            and lg.diag('kinematic_controller', t_up, lambda lv, msg, v: True), 30.0), \
            f'graph never came up (logs in {lg.logs})'
        lg.alive()
        _, x0, y0, _ = poses[-1]
        # route 1: 2 m ahead then bending left (the plant starts heading about +x)
        plan_pub.publish(_path_msg([(x0, y0), (x0 + 1.0, y0), (x0 + 2.0, y0 + 0.5),
                                    (x0 + 2.5, y0 + 1.5)]))
        assert lg.spin_until(lambda: len(goals) >= 1, 10.0), 'no goal for route 1'
        t_plan1 = time.monotonic()
        lg.spin_until(lambda: False, 2.5)   # drive on route 1 for a while
        lg.alive()
        # progress, not one sample of v: on a loaded machine the torques are held over late
        # steps and v swings about the command (CI once read v = -0.337 m/s mid-route)
        window = [p for p in poses if p[0] >= t_plan1]
        ahead = poses[-1][1] - x0   # [m] along route 1's first leg (+x)
        speeds = [p[3] for p in window]
        assert window and ahead > 0.5, (
            f'the robot does not follow route 1: {ahead:.3f} m ahead after 2.5 s (the reference '
            f'about 1.1 m); v in [{min(speeds, default=math.nan):.3f}, '
            f'{max(speeds, default=math.nan):.3f}] m/s over {len(window)} odom '
            f'(logs in {lg.logs})')
        # a path in another frame: refused, ERROR naming both frames, route 1 kept
        t_bad = time.monotonic()
        plan_pub.publish(_path_msg([(0.0, 0.0), (1.0, 1.0)], frame='map'))
        assert lg.spin_until(lambda: lg.diag(
            'trajectory_generator', t_bad, lambda lv, msg, v: lv == DiagnosticStatus.ERROR
            and "'map'" in msg and "'odom'" in msg) is not None, 5.0), \
            'no ERROR on /diagnostics for a plan in frame map'
        assert len(goals) == 1, 'a refused plan replaced the route'
        # route 2, planned from where the robot is now: to the right of its way
        _, x1, y1, _ = poses[-1]
        goal2 = (x1 + 1.2, y1 - 1.0)
        t_plan2 = time.monotonic()
        plan_pub.publish(_path_msg(_planner_path((x1, y1), goal2), goal_yaw=-0.5))
        assert lg.spin_until(lambda: len(goals) >= 2, 5.0), 'no goal for route 2'
        g2 = goals[-1].pose.position
        assert (g2.x, g2.y) == pytest.approx(goal2, abs=1e-9)

        def reached():
            return lg.diag('kinematic_controller', t_plan2, lambda lv, msg, v:
                           msg.startswith('goal reached')) is not None
        ok = lg.spin_until(reached, 30.0)
        lg.alive()
        assert ok, (f'no "goal reached" within 30 s; last pose {poses[-1]} goal {goal2} '
                    f'(logs in {lg.logs})')
        _, level, message, values = lg.diag('kinematic_controller', t_plan2, lambda lv, msg, v:
                                            msg.startswith('goal reached'))
        # OK, unless an input fault of a loaded machine (a late /odom) is reported with it
        others = message.split('; ')[1:]
        assert level == DiagnosticStatus.OK or all(
            part.startswith(('/odom', '/reference')) for part in others), (message, values)
        assert 'position error' in message and float(values['goal reached [s]']) > 0.0
        lg.spin_until(lambda: False, 1.0)   # at rest: it stays there
        _, x, y, v = poses[-1]
        assert math.hypot(x - goal2[0], y - goal2[1]) < config.path.goal_tolerance
        assert abs(v) < config.path.goal_speed_tolerance
        assert refs and not nonfinite, nonfinite[:3]
        assert t_plan1 < t_plan2
    finally:
        lg.close()


def test_generator_empty_path_holds_and_a_nan_path_is_refused():
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry, Path
    from fsmc_ros.nodes.messages import make_odometry, odometry_to_floats, stamp_to_ns
    from fsmc_ros.nodes.qos import DIAGNOSTICS_QOS
    from fsmc_ros.nodes.trajectory_generator import TrajectoryGeneratorNode
    from test_nodes_units import Graph
    g = Graph(DOMAIN_ID + 2)
    try:
        refs = g.collect(Odometry, '/reference')
        goals = g.collect(PoseStamped, '/goal', reliable_qos(1, latched=True))
        diags = g.collect(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
        odom = g.publisher(Odometry, '/odom')
        plan = g.publisher(Path, '/plan', reliable_qos(5))
        node = g.add(TrajectoryGeneratorNode, mode='realtime', rate=100.0, start_time=-1.0,
                     **{'path.v_cruise': 0.5})
        assert g.connected(odom) and g.connected(plan)
        odom.publish(make_odometry(0, 'odom', 'base_link', 1.0, 2.0, 0.3, 0.0, 0.0))
        assert g.spin_until(lambda: node.robot_pose is not None)
        plan.publish(_path_msg([(1.0, 2.0), (2.0, 2.0), (3.0, 2.5)]))
        # a turn in place first (0.3 rad to the curve), then driving
        assert g.spin_until(lambda: len(goals) >= 1 and len(refs) >= 150)
        moving = odometry_to_floats(refs[-1])
        assert moving[3] > 0.0   # driving on the first route
        # an empty path: the reference stops where it is, at rest, and that is the goal
        plan.publish(Path())
        assert g.spin_until(lambda: len(goals) >= 2)
        held = goals[-1].pose.position
        n = len(refs)
        assert g.spin_until(lambda: len(refs) >= n + 20)
        for msg in refs[n + 2:]:
            x, y, _, v, w = odometry_to_floats(msg)
            assert (x, y, v, w) == (held.x, held.y, 0.0, 0.0)
        assert math.hypot(held.x - moving[0], held.y - moving[1]) < 0.1
        assert stamp_to_ns(goals[-1].header.stamp) <= stamp_to_ns(refs[n + 2].header.stamp)
        q = goals[-1].pose.orientation
        assert (q.x, q.y, q.z, q.w) == (0.0, 0.0, 0.0, 0.0)   # no goal heading
        # a NaN: refused, ERROR on /diagnostics, the held reference kept, nothing non-finite
        plan.publish(_path_msg([(1.0, 2.0), (math.nan, 3.0), (2.0, 4.0)]))

        def refused():
            return any(s.name == 'trajectory_generator' and s.level == DiagnosticStatus.ERROR
                       and 'not finite' in s.message for d in diags for s in d.status)
        assert g.spin_until(refused)
        n = len(refs)
        assert g.spin_until(lambda: len(refs) >= n + 20)
        assert len(goals) == 2
        for msg in refs:
            assert all(math.isfinite(v) for v in odometry_to_floats(msg))
        x, y, _, v, _ = odometry_to_floats(refs[-1])
        assert (x, y, v) == (held.x, held.y, 0.0)
    finally:
        g.close()


def test_realtime_skid_base_follows_a_plan_to_its_goal():
    # issue 22: the skid-steer base (offset_ism, every base class, true-pose odometry) with
    # a planner's nav_msgs/Path on /plan: "goal reached" on /diagnostics, at rest there
    from fsmc_ros.core.config import find_config
    from nav_msgs.msg import Odometry, Path
    config = load_config(str(find_config('skid_base.yaml')), {'scenario.duration': 600.0})
    lg = LiveGraph(DOMAIN_ID + 3, config, {'simulated_plant': {'start_time': 0.0},
                                           'trajectory_generator': {'start_time': -1.0}})
    g = lg.g
    poses = []
    g.probe.create_subscription(Odometry, '/odom', lambda m: poses.append(
        (m.pose.pose.position.x, m.pose.pose.position.y, m.twist.twist.linear.x)),
        reliable_qos(100))
    plan_pub = g.probe.create_publisher(Path, '/plan', reliable_qos(5))
    try:
        for name in ('simulated_plant', 'trajectory_generator', 'kinematic_controller'):
            lg.start(name)
        assert g.connected(plan_pub), 'trajectory_generator never subscribed to /plan'
        t_up = time.monotonic()
        assert lg.spin_until(lambda: len(poses) > 10 and lg.diag(
            'kinematic_controller', t_up, lambda lv, msg, v: True), 30.0), \
            f'graph never came up (logs in {lg.logs})'
        x0, y0, _ = poses[-1]
        goal = (x0 + 2.0, y0 + 1.0)   # an L-like route, turning left then straight
        t_plan = time.monotonic()
        plan_pub.publish(_path_msg([(x0, y0), (x0 + 1.0, y0), (x0 + 1.5, y0 + 0.5),
                                    (x0 + 1.7, y0 + 1.0), goal]))

        def reached():
            return lg.diag('kinematic_controller', t_plan, lambda lv, msg, v:
                           msg.startswith('goal reached')) is not None
        ok = lg.spin_until(reached, 60.0)
        lg.alive()
        assert ok, f'no "goal reached" within 60 s; last pose {poses[-1]} (logs in {lg.logs})'
        lg.spin_until(lambda: False, 1.0)   # at rest: it stays there
        x, y, v = poses[-1]
        assert math.hypot(x - goal[0], y - goal[1]) < config.path.goal_tolerance
        assert abs(v) < config.path.goal_speed_tolerance
    finally:
        lg.close()
