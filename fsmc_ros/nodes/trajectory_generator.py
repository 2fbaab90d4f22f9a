"""
Trajectory generator node: ``/reference`` (nav_msgs/Odometry) and ``/reference_path``.

Topics (names remappable):

- pub ``/reference`` (nav_msgs/Odometry, reliable, volatile, depth 10 000): reference pose
  (x_r [m], y_r [m], theta_r [rad] as a quaternion) in ``frame_id`` and the feed-forward
  v_r [m/s] (``twist.linear.x``) and omega_r [rad/s] (``twist.angular.z``);
- pub ``/reference_path`` (nav_msgs/Path, reliable, transient local, depth 1): the whole
  path over ``scenario.duration`` every ``path_step`` seconds, for RViz and Foxglove;
- pub ``/diagnostics`` (diagnostic_msgs/DiagnosticArray, reliable, depth 10).

- sub ``plan`` (nav_msgs/Path, reliable, volatile, depth 5): a route to follow, e.g. from
  Nav2's planner (``-r plan:=/plan``);
- sub ``odom`` (nav_msgs/Odometry; reliable, volatile; depth 10 000 in lockstep, 1 in
  realtime): the robot's pose, for ``scenario.anchor: start_pose`` and for a plan that
  arrives before any reference; in lockstep its stamps are the ticks of the run and the
  node's sim time (no ``/clock`` reader);
- pub ``goal`` (geometry_msgs/PoseStamped, reliable, transient local, depth 1): the goal of
  the route being followed (below);
- pub ``route_waypoints`` (nav_msgs/Path, reliable, transient local, depth 1): that route's
  waypoints (repeated points merged; the first is where the reference took over).

The trajectory is ``scenario.trajectory`` in the ``scenario.reference`` form, with
``scenario.v_r`` and ``scenario.omega_r``; with ``scenario.anchor: start_pose`` it is moved
rigidly to start at the robot's pose of the first ``odom`` (nothing is published before).
Realtime: a timer at ``rate`` publishes the reference at t = now - ``start_time`` (0: when
the node starts; -1: wait until it is set) from t = 0 to ``scenario.duration`` (then it
stops, and the controller's watchdog stops the robot). Lockstep: the reference of each
tick (the stamp t_k of each ``odom``; the plant's ``/clock`` says the same), stamped with the
tick, at t = the tick; the reference of the predicted next tick is sent one tick ahead.

A reference faster or more curved than the limits allow is re-timed as ``fsmc sim`` does
(``scenario.time_scale``: ``auto`` against the tighter of ``limits.*`` and, with
``plant.model: velocity``, the base's ``base.*``; a number forces a scale): the same path,
s times slower. The node says so once in its log and on /diagnostics (WARN when the scale
was chosen for the limits, OK when forced).

Routes (doc/paths.md). With ``path_file`` (a CSV or YAML waypoint file) the reference is
that route, from t = 0 of the run, instead of the trajectory. A nav_msgs/Path on ``plan``
replaces the present reference from its state at the time of arrival (position, heading,
speed: the commanded velocity stays within the acceleration limits;
:mod:`fsmc_ros.core.replan`); an empty path holds the present reference pose at rest. A
path with fewer than two distinct points, a NaN or inf, or a frame other than ``frame_id``
(the odometry frame; both named) is refused: ERROR on /diagnostics, the previous reference
kept. A route's reference never ends: after its duration it holds the goal at rest.

The goal convention with the kinematic controller: whenever a route starts, ``goal`` is
published (latched) with ``header.stamp`` = the time at which the reference stops at the
goal (the start of the arrival phase), the goal position, and as orientation the goal yaw,
or the all-zero quaternion when the route requires none (``use_plan_goal_yaw: false``, or a
zero quaternion on the last pose, or a file without a last yaw). The controller follows the
reference until that time, then brings the robot to rest at the goal. The reference itself
has the usual meaning throughout (v_r = omega_r = 0 while it holds the goal).
"""

from __future__ import annotations

import math
import sys
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from fsmc_ros.core.params import Config
from fsmc_ros.core.path import (load_waypoints, path_reference_from_config, PathError,
                                waypoints_from_arrays)
from fsmc_ros.core.replan import AnchoredTrajectory, Route, route_from_plan
from fsmc_ros.core.simulation import build_trajectory, step_count, time_scale_note
from fsmc_ros.core.trajectory import (Reference, TimeScale, Trajectory,
                                      trajectory_from_scenario)
from fsmc_ros import topics as tp
from fsmc_ros.nodes.base import FsmcNode, NodeParam, PLANT_KIND_KEYS
from fsmc_ros.nodes.messages import (BadInput, ns_to_seconds, ns_to_stamp, quaternion_to_yaw,
                                     seconds_to_ns, yaw_to_quaternion)
from fsmc_ros.nodes.process import run_node
from fsmc_ros.nodes.wire import MessageWire, odometry_wire, read_odometry
from fsmc_ros.nodes.qos import DATA_QOS, LATCHED_QOS, reliable_qos
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path

MAX_PATH_POSES = 20000
PLAN_QOS = reliable_qos(5)   # what Nav2's planner server offers: reliable, volatile


def node_params() -> dict[str, NodeParam]:
    """Node-specific parameters of the trajectory generator."""
    return {
        'rate': NodeParam(200.0, 'realtime: publishing rate of /reference', 'Hz', 0.0,
                          10000.0, lo_open=True, read_only=True),
        'start_time': NodeParam(0.0, 'ROS time of trajectory t = 0 (0: node start; -1: '
                                'wait)', 's', -1.0, 1e10),
        'path_step': NodeParam(0.02, 'time between the poses of /reference_path', 's', 0.0,
                               10.0, lo_open=True),
        'frame_id': NodeParam('odom', 'frame of the reference pose', read_only=True),
        'child_frame_id': NodeParam('reference', 'frame of the reference twist',
                                    read_only=True),
        'path_file': NodeParam('', 'waypoint file (CSV x,y[,yaw][,v] or YAML) to follow '
                               "instead of scenario.trajectory ('': none)"),
        'use_plan_goal_yaw': NodeParam(True, 'a path on plan: reach the heading of its last '
                                       'pose too (a zero quaternion there: no goal heading)'),
    }


class TrajectoryGeneratorNode(FsmcNode):
    """Evaluate the core trajectory on a timer (realtime) or per /odom tick (lockstep)."""

    NODE_NAME = 'trajectory_generator'
    # robot, limits, base: the re-timing, and a route's profile within the limits
    SECTIONS = ('scenario', 'robot', 'limits', 'base', 'path')
    EXTRA_KEYS = PLANT_KIND_KEYS

    def __init__(self, **kwargs: Any) -> None:
        self._ref_wire: tuple[tuple[str, str], MessageWire] | None = None  # by frame ids
        super().__init__(node_params(), **kwargs)
        self.trajectory: Trajectory | None = None
        self.time_scale = TimeScale(1.0, '', False)
        self.retiming = ''   # the one line that says the reference was re-timed
        self.start_ns: int | None = None
        self.published = 0
        self.finished = False
        self.last_tick_ns: int | None = None
        self.sent: dict[int, Odometry] = {}   # lockstep: references of t_k and t_k+1
        self._init_routes()
        self.ref_pub = self.create_publisher(Odometry, tp.relative(tp.REFERENCE), DATA_QOS)
        self.path_pub = self.create_publisher(Path, tp.relative(tp.REFERENCE_PATH), LATCHED_QOS)
        self.goal_pub = self.create_publisher(PoseStamped, tp.relative(tp.GOAL), LATCHED_QOS)
        self.waypoints_pub = self.create_publisher(Path, tp.relative(tp.WAYPOINTS),
                                                   LATCHED_QOS)
        self.create_subscription(Path, tp.relative(tp.PLAN), self.on_plan, PLAN_QOS)
        # only the robot's latest pose matters here (an anchor, a plan before any reference)
        # raw: read at its CDR offsets (fsmc_ros.nodes.wire), not converted by rclpy
        # (lockstep: every /odom, whose stamps are the ticks of the run)
        self.create_subscription(Odometry, tp.relative(tp.ODOM), self.on_odom, self.input_qos,
                                 raw=True)
        self.finish_setup()
        if self.lockstep:
            self.time_from_odom()
        else:
            self.create_timer(1.0 / float(self.values['rate']), self.tick)

    def validate(self, config: Config, values: dict[str, Any]) -> None:
        """Refuse a scenario the core cannot build a trajectory of, or a bad path_file."""
        trajectory_from_scenario(config.scenario)
        self._validate_route(config, values)

    def configure(self, config: Config, values: dict[str, Any], initial: bool) -> None:
        """Build the trajectory (re-timed as fsmc sim does), or the route of ``path_file``."""
        self._retime(config)
        if not initial and values['start_time'] != self.values['start_time']:
            self.start_ns = None
            self.finished = False
        if self._configure_route(config, values, initial):
            return
        if config.scenario.anchor == 'start_pose':
            if self.anchor_pose is None:
                self._anchor_pending = True
                return  # the reference and its path wait for the first /odom
            self.trajectory = AnchoredTrajectory(self.trajectory, self.anchor_pose)
        else:
            self._anchor_pending = False
        self.path_pub.publish(self._path(config, values))
        if not initial:
            self.get_logger().info(f'reference now {self.trajectory.describe()}')

    def _retime(self, config: Config) -> None:
        """Build the scenario's trajectory at the time scale of ``scenario.time_scale``."""
        self.trajectory, self.time_scale = build_trajectory(config)
        note = time_scale_note(self.time_scale, self.trajectory) or ''
        if note and note != self.retiming:
            if self.time_scale.forced:
                self.get_logger().info(note)
            else:
                self.get_logger().warning(note)
        self.retiming = note

    def _path(self, config: Config, values: dict[str, Any]) -> Path:
        assert self.trajectory is not None
        step = float(values['path_step'])
        n = min(step_count(config.scenario.duration, step), MAX_PATH_POSES)
        stamp = ns_to_stamp(self.now_ns())
        path = Path()
        path.header.stamp = stamp
        path.header.frame_id = values['frame_id']
        for i in range(n + 1):
            ref = self.trajectory.evaluate(i * step)
            pose = PoseStamped()
            pose.header.stamp = stamp
            pose.header.frame_id = values['frame_id']
            pose.pose.position.x = float(ref.x_r)
            pose.pose.position.y = float(ref.y_r)
            o = pose.pose.orientation
            o.x, o.y, o.z, o.w = yaw_to_quaternion(float(ref.theta_r))
            path.poses.append(pose)
        return path

    def _reference(self, stamp_ns: int, t: float) -> bytes | None:
        """Return the reference Odometry (bytes) at ``stamp_ns`` (t [s]), None if not finite."""
        assert self.trajectory is not None
        if self.route is not None:
            ref = self.route.evaluate(self._route_time(stamp_ns, t))
        else:
            ref = self.trajectory.evaluate(t)
        if not all(math.isfinite(float(v)) for v in ref[:5]):
            self.nonfinite_references += 1  # never NaN on a topic
            return None
        frames = (self.values['frame_id'], self.values['child_frame_id'])
        if self._ref_wire is None or self._ref_wire[0] != frames:
            self._ref_wire = (frames, odometry_wire(*frames))
        return self._ref_wire[1].fill(stamp_ns, float(ref.x_r), float(ref.y_r),
                                      *yaw_to_quaternion(float(ref.theta_r)), float(ref.v_r),
                                      float(ref.omega_r))

    def on_tick(self, stamp: int) -> None:
        """
        Lockstep: make sure the reference of the tick is out, and send the next one ahead.

        The tick is the stamp t_k [ns] of an /odom.

        The next tick is predicted from the last step (t_k + (t_k - t_{k-1})); sending its
        reference now takes the generator off the critical path of the step. A wrong
        prediction costs nothing: the reference of every tick is sent when it arrives if it
        was not sent before. A repeated tick (the plant re-sent t_k) repeats both.
        """
        if self._anchor_pending:
            return
        if stamp == self.last_tick_ns:
            for ref in self.sent.values():
                self.ref_pub.publish(ref)
            return
        if self.last_tick_ns is not None and stamp < self.last_tick_ns:
            return
        step = stamp - self.last_tick_ns if self.last_tick_ns is not None else None
        self.last_tick_ns = stamp
        sent = {}
        for when in (stamp, stamp + step if step else None):
            if when is None:
                continue
            ref = self.sent.get(when)
            if ref is None:
                ref = self._reference(when, ns_to_seconds(when))
                if ref is None:
                    continue
                self.published += 1
                self.ref_pub.publish(ref)
            sent[when] = ref
        self.sent = sent

    def tick(self) -> None:
        """Realtime: publish the reference at t = now - start_time."""
        now = self.now_ns()
        if self.start_ns is None:
            start = float(self.values['start_time'])
            if start == -1.0:
                return
            self.start_ns = now if start == 0.0 else seconds_to_ns(start)
            if self.route is not None and self.route_t0_ns is None:
                # path_file: the route's start and goal time are known now; its curve goes
                # out again stamped with the start, for a recorded bag
                self._publish_route(self.route, self.start_ns)
                self._route_started(self.start_ns)
        t = (now - self.start_ns) / 1e9
        if t < 0.0 or self.finished or self._anchor_pending:
            return
        if t > self.config.scenario.duration and self.route is None:
            self.finished = True
            self.get_logger().info('trajectory finished')
            return
        ref = self._reference(now, t)
        if ref is not None:
            self.published += 1
            self.ref_pub.publish(ref)

    def diagnostic_status(self, now_ns: int) -> tuple[Any, str, list[KeyValue]]:
        """Report the trajectory and the progress of the run."""
        assert self.trajectory is not None
        if self.lockstep:
            run = 'lockstep'
        elif self._anchor_pending:
            run = 'waiting for /odom (scenario.anchor: start_pose)'
        elif self.finished:
            run = 'finished'
        elif self.start_ns is None or now_ns < self.start_ns:
            run = 'waiting for start'
        else:
            run = 'running'
        values = [KeyValue(key='trajectory', value=self.trajectory.describe()),
                  KeyValue(key='run', value=run),
                  KeyValue(key='published', value=str(self.published)),
                  KeyValue(key='time scale', value=f'{self.time_scale.scale:.6g}')]
        level, message = self._route_status(values)
        if message:
            return level, message, values
        if self.retiming:   # chosen for the limits: WARN; forced by the user: OK
            level = DiagnosticStatus.OK if self.time_scale.forced else DiagnosticStatus.WARN
            return level, f'{run}; {self.retiming}', values
        return DiagnosticStatus.OK, run, values

    # -- routes: path_file, plan, anchor (doc/paths.md)

    def _init_routes(self) -> None:
        self.route: Route | None = None
        self.route_t0_ns: int | None = None   # ROS time of route t = 0 (None: run start)
        self.route_source = ''
        self.robot_pose: tuple[float, float, float] | None = None
        self.anchor_pose: tuple[float, float, float] | None = None
        self._anchor_pending = False
        self.plans_received = 0
        self.odom_received = 0
        self._pending_plan: Path | None = None
        self.plans_refused = 0
        self.plan_error = ''          # reason of the last refusal, until a plan is accepted
        self.nonfinite_references = 0

    def _configure_route(self, config: Config, values: dict[str, Any], initial: bool) -> bool:
        """Follow ``path_file`` when set; return whether a route is the reference."""
        file = str(values['path_file'])
        if not file:
            if self.route is not None and self.route_source.startswith('plan'):
                return True  # a parameter change keeps the planner's route
            self.route = None
            return False
        if initial or file != self.values.get('path_file'):
            wps = load_waypoints(file, odom_frame=values['frame_id'])  # PathError: refused
            if initial:
                route = path_reference_from_config(wps, config)
                self._set_route(route, None, f'path_file {file}')
            else:
                now = self._now_for_route()
                try:
                    route = route_from_plan(wps, self._current_reference(now), config)
                except PathError as exc:  # validated from rest; taken over while moving
                    self.plans_refused += 1
                    self.plan_error = str(exc).splitlines()[0]
                    self.get_logger().error(f'path_file refused: {self.plan_error}')
                    return self.route is not None
                self._set_route(route, now, f'path_file {file}')
        return True

    def _validate_route(self, config: Config, values: dict[str, Any]) -> None:
        """Refuse a new ``path_file`` that cannot be read or parameterized (PathError)."""
        file = str(values['path_file'])
        if file and file != self.values.get('path_file'):
            path_reference_from_config(load_waypoints(file, odom_frame=values['frame_id']),
                                       config)

    def _now_for_route(self) -> int:
        """Time of a route switch [ns]: the last tick in lockstep, the node clock else."""
        if self.lockstep:
            return self.last_tick_ns or 0
        return self.now_ns()

    def _route_time(self, stamp_ns: int, t: float) -> float:
        """Time on the route [s] at ``stamp_ns`` (t: time of the run)."""
        if self.route_t0_ns is None:
            return t
        return (stamp_ns - self.route_t0_ns) / 1e9

    def _current_reference(self, now_ns: int) -> Reference:
        """
        State of the reference at ``now_ns``, from which a new route starts.

        When no reference is running (not started, finished, waiting for its anchor): the
        robot's pose at rest (the origin before any /odom).
        """
        if self._running():
            if self.lockstep:
                t = ns_to_seconds(now_ns)
            else:
                t = (now_ns - (self.start_ns if self.start_ns is not None else now_ns)) / 1e9
            if self.route is not None:
                ref = self.route.evaluate(self._route_time(now_ns, t))
            else:
                assert self.trajectory is not None
                ref = self.trajectory.evaluate(t)
            return Reference(*(float(v) for v in ref))
        x, y, theta = self.robot_pose if self.robot_pose is not None else (0.0, 0.0, 0.0)
        return Reference(x, y, theta, 0.0, 0.0, 0.0, 0.0)

    def _set_route(self, route: Route, t0_ns: int | None, source: str) -> None:
        """Make ``route`` the reference from ``t0_ns`` (None: from t = 0 of the run)."""
        self.route = route
        self.route_t0_ns = t0_ns
        self.route_source = source
        self.finished = False
        self._anchor_pending = False
        self.sent = {}  # lockstep: the reference sent ahead belongs to the old route
        # stamped with the route's t = 0 when known (a recorded bag holds when it started)
        known = t0_ns if t0_ns is not None else (0 if self.lockstep else None)
        self._publish_route(route, known if known is not None else self.now_ns())
        if t0_ns is not None:
            self._route_started(t0_ns)
        elif self.lockstep:
            self._route_started(0)
        self.get_logger().info(f'following {source}: {route.describe()}')

    def _route_started(self, t0_ns: int) -> None:
        """Publish the goal of a route whose t = 0 is ``t0_ns`` (see the module docstring)."""
        if self.route is None:
            return
        route = self.route
        goal = PoseStamped()
        goal.header.stamp = ns_to_stamp(t0_ns + seconds_to_ns(route.duration))
        goal.header.frame_id = self.values['frame_id']
        goal.pose.position.x, goal.pose.position.y = route.goal
        o = goal.pose.orientation
        if route.goal_yaw is not None:
            o.x, o.y, o.z, o.w = yaw_to_quaternion(float(route.goal_yaw))
        else:
            o.x, o.y, o.z, o.w = 0.0, 0.0, 0.0, 0.0
        self.goal_pub.publish(goal)

    def _publish_route(self, route: Route, stamp_ns: int) -> None:
        """Publish the route's curve on reference_path and its waypoints, stamped."""
        self.path_pub.publish(self._route_path(route, stamp_ns))
        wps = getattr(route, 'waypoints', None)   # a HeldPose has none: its one point
        self.waypoints_pub.publish(self._poses_path(
            wps.xy if wps is not None else route.polyline(), stamp_ns))

    def _route_path(self, route: Route, stamp_ns: int) -> Path:
        """Build the route's curve as a nav_msgs/Path (at most MAX_PATH_POSES poses)."""
        pts = route.polyline()
        if len(pts) > MAX_PATH_POSES:
            pts = pts[::-(-len(pts) // MAX_PATH_POSES)]
        return self._poses_path(pts, stamp_ns)

    def _poses_path(self, pts: Any, stamp_ns: int) -> Path:
        """Build a nav_msgs/Path through the points (N, 2) [m], headed along the polyline."""
        stamp = ns_to_stamp(stamp_ns)
        frame = self.values['frame_id']
        path = Path()
        path.header.stamp = stamp
        path.header.frame_id = frame
        heading = [math.atan2(b[1] - a[1], b[0] - a[0]) for a, b in zip(pts[:-1], pts[1:])]
        heading.append(heading[-1] if heading else 0.0)
        for (x, y), th in zip(pts.tolist(), heading):
            pose = PoseStamped()
            pose.header.stamp = stamp
            pose.header.frame_id = frame
            pose.pose.position.x, pose.pose.position.y = float(x), float(y)
            o = pose.pose.orientation
            o.x, o.y, o.z, o.w = yaw_to_quaternion(th)
            path.poses.append(pose)
        return path

    def on_odom(self, data: bytes) -> None:
        """Keep the robot's pose (a raw Odometry); anchor a start_pose trajectory on the first."""
        try:
            stamp, (x, y, theta, _, _) = read_odometry(data)
        except BadInput:
            return
        if self.lockstep and self.last_tick_ns is not None and stamp < self.last_tick_ns:
            return   # an /odom older than the run's tick: neither a pose nor a tick
        self.robot_pose = (x, y, theta)
        self.odom_received += 1
        if self._pending_plan is not None:
            plan, self._pending_plan = self._pending_plan, None
            self._apply_plan(plan)
        if self._anchor_pending and self.route is None:
            self._anchor(self.robot_pose)
            self.path_pub.publish(self._path(self.config, self.values))
            self.get_logger().info(f'reference now {self.trajectory.describe()}')
        if self.lockstep:
            self.follow_odom_time(stamp)
            self.on_tick(stamp)

    def _anchor(self, pose: tuple[float, float, float]) -> None:
        """Move the trajectory to start at ``pose`` (scenario.anchor: start_pose)."""
        self.anchor_pose = pose
        self.trajectory = AnchoredTrajectory(build_trajectory(self.config)[0], pose)
        self._anchor_pending = False

    def _running(self) -> bool:
        """Whether a reference is running (a new route starts from its state)."""
        return (self.route is not None or (
            self.trajectory is not None and not self.finished and not self._anchor_pending
            and (self.lockstep or self.start_ns is not None)))

    def on_plan(self, msg: Path) -> None:
        """Replace the reference by the planner's route (empty: hold the present pose)."""
        self.plans_received += 1
        if not self._running() and self.robot_pose is None:
            # nothing to start from yet: the route starts at the robot, on its first /odom
            self._pending_plan = msg
            self.get_logger().info('plan received: waiting for /odom to start it')
            return
        self._apply_plan(msg)

    def _apply_plan(self, msg: Path) -> None:
        """Check the plan and make it the reference, or refuse it (ERROR on /diagnostics)."""
        now = self._now_for_route()
        frame = self.values['frame_id']
        try:
            waypoints = None
            if msg.poses:
                frames = [msg.header.frame_id] + [p.header.frame_id for p in msg.poses]
                other = next((f for f in frames if f and f.lstrip('/') != frame.lstrip('/')),
                             '')
                xy = [(p.pose.position.x, p.pose.position.y) for p in msg.poses]
                q = msg.poses[-1].pose.orientation
                quat = (q.x, q.y, q.z, q.w)
                if not all(math.isfinite(c) for c in quat):
                    raise PathError('plan: the orientation of the last pose is not finite')
                yaw = [math.nan] * len(xy)
                if self.values['use_plan_goal_yaw'] and sum(c * c for c in quat) > 1e-12:
                    yaw[-1] = quaternion_to_yaw(*quat)
                waypoints = waypoints_from_arrays(xy, yaw, None, other, frame, 'plan')
            route = route_from_plan(waypoints, self._current_reference(now), self.config)
        except PathError as exc:
            self.plans_refused += 1
            self.plan_error = str(exc).splitlines()[0]
            self.get_logger().error(f'plan refused, keeping the present reference: '
                                    f'{self.plan_error}')
            self.publish_diagnostics()
            return
        self.plan_error = ''
        if self.start_ns is None and not self.lockstep:
            self.start_ns = now   # a plan starts a run that waited for its start time
        self._set_route(route, now, 'plan' if waypoints is not None else 'plan (empty: stop)')
        self.publish_diagnostics()

    def _route_status(self, values: list[KeyValue]) -> tuple[Any, str]:
        """Level and message of the route part of the diagnostics; add its key/values."""
        if self.route is not None:
            values.append(KeyValue(key='route', value=f'{self.route_source}: '
                                   f'{self.route.describe()}'))
        values += [KeyValue(key='odom received', value=str(self.odom_received)),
                   KeyValue(key='plans received', value=str(self.plans_received)),
                   KeyValue(key='plans refused', value=str(self.plans_refused))]
        if self.nonfinite_references:
            values.append(KeyValue(key='non-finite references dropped',
                                   value=str(self.nonfinite_references)))
        if self.plan_error:
            values.append(KeyValue(key='last plan error', value=self.plan_error))
            return DiagnosticStatus.ERROR, f'plan refused: {self.plan_error}'
        if self.nonfinite_references:
            return DiagnosticStatus.ERROR, 'non-finite reference dropped'
        if self.route is not None:
            return DiagnosticStatus.OK, f'following {self.route_source}'
        return DiagnosticStatus.OK, ''


def main(args: list[str] | None = None) -> int:
    """Run the trajectory generator node."""
    return run_node(TrajectoryGeneratorNode, args)


if __name__ == '__main__':
    sys.exit(main())
