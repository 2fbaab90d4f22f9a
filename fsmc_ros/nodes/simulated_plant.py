"""
Simulated plant node: ``/wheel_torques`` (or ``/cmd_vel``) -> ``/odom``, ``/joint_states``.

Three models (``plant.model``, read-only): ``torque``, the paper's robot driven by wheel
torques, ``velocity``, a velocity-controlled base (:mod:`fsmc_ros.core.base`: its own
speed limiter, command delay, wheel-speed lag, slip, encoder odometry) driven by
``/cmd_vel`` as a base driver or diff_drive_controller is, and ``mujoco``, a robot on
MuJoCo physics (:mod:`fsmc_ros.physics`) driven by either (``plant.actuation``); the
MuJoCo plant is built at start (``plant.*``, ``physics.*``, ``base.*`` and ``robot.*`` do not
change at runtime) and publishes its odometry and ``~/ground_truth`` as the velocity
model does.

Topics (names remappable):

- sub ``/wheel_torques`` (torque model; std_msgs/Float64MultiArray [tau_r, tau_l] N*m,
  reliable, volatile; depth 10 000 in lockstep, 1 in realtime); exactly two finite values,
  else ignored and counted on /diagnostics;
- sub ``/cmd_vel`` (velocity model; geometry_msgs/TwistStamped, or Twist with
  ``use_stamped_cmd_vel: false``; reliable, volatile; depth 10 000 in lockstep, 1 in
  realtime): (v [m/s], omega [rad/s]); NaN/inf ignored and counted;
- pub ``/odom`` (nav_msgs/Odometry, reliable, volatile, depth 10 000): pose in ``frame_id``
  (``odom``), body twist of ``child_frame_id`` (``base_link``);
- pub ``/joint_states`` (sensor_msgs/JointState, reliable, volatile, depth 10 000):
  ``right_wheel_joint``, ``left_wheel_joint``: angle [rad], speed [rad/s], applied torque
  [N*m] (velocity model: true wheel angles and speeds, no effort);
- pub ``~/ground_truth`` (velocity model; geometry_msgs/PoseStamped, reliable, volatile,
  depth 10 000): the true pose, stamped like ``/odom`` (the odometry drifts from it);
- pub ``/disturbance`` (std_msgs/Float64MultiArray, reliable, volatile, depth 10 000), labelled
  ``dv,domega,r_v,r_omega@<stamp>``: the injected disturbance [m/s, rad/s, N, N*m];
- pub ``/clock`` (rosgraph_msgs/Clock, reliable, volatile, depth 10 000): in lockstep, or in
  realtime with ``publish_clock: true``;
- pub ``/diagnostics`` (diagnostic_msgs/DiagnosticArray, reliable, depth 10).

Realtime: a timer at ``rate`` integrates the elapsed time in fixed RK4 steps of
``scenario.dt`` with the latest torques held (zero once they are older than
``torque_timeout``), then publishes the state stamped with its time on the node clock. Simulated
time t = 0 is ``start_time`` (0: when the node starts; -1: wait until it is set). A period is
*missed* when the torques computed from the published state have not arrived by the next tick.
The velocity model publishes at the odometry rate 1 / ``scenario.dt`` instead (``rate`` is
not used; it ticks every half step): each tick integrates the steps due with the latest
``/cmd_vel`` (zero velocity set point once it is older than ``cmd_vel_timeout``), reading
the encoders once per step as the core does, and publishes the odometry of the last step
stamped with its time.

Lockstep: the plant is the clock. It publishes the state at t_k = k dt, then ``/clock`` = t_k
(the graph's other nodes take their sim time from the stamps of ``/odom``), and advances one
step only when torques labelled with stamp t_k arrive (unlabelled torques are taken for t_k);
the velocity model likewise on a ``/cmd_vel`` stamped t_k (a Twist is taken for t_k). Until
then it re-sends t_k every ``lockstep_retry_period`` (the other nodes answer a repeat with
the same values), so start-up and discovery order do not matter. With ``start_subscribers``
(/odom), ``start_clock_subscribers`` (/clock), ``start_state_subscribers`` (/joint_states,
/disturbance) and ``start_truth_subscribers`` (``~/ground_truth``, velocity model) it
publishes t_0 only once its publishers have matched that many readers
(``fsmc bringup``: a recorder gets t_0 too, which a re-send would duplicate). It stops after
``scenario.duration`` (the state at t_n is published, like ``simulate``).
"""

from __future__ import annotations

import collections
import math
import sys
from typing import Any, Deque

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from fsmc_ros.core.base import VelocityBase
from fsmc_ros.core.config import ConfigError
from fsmc_ros.core.disturbance import Disturbance
from fsmc_ros.core.params import Config
from fsmc_ros.core.plant import OdometryNoise, Plant, wheel_speeds
from fsmc_ros.core.simulation import build_trajectory, step_count
from fsmc_ros.core.trajectory import trajectory_from_scenario
from fsmc_ros import topics as tp
from fsmc_ros.nodes.base import FsmcNode, NodeParam
from fsmc_ros.nodes.messages import (BadInput, require_finite, seconds_to_ns,
                                     yaw_to_quaternion)
from fsmc_ros.nodes.process import run_node
from fsmc_ros.nodes.qos import CLOCK_QOS, DATA_QOS
from fsmc_ros.topics import NS_PER_S, parse_label
from fsmc_ros.nodes.watchdog import inputs_status
from fsmc_ros.nodes.wire import (ArrayWire, clock_wire, joint_wire, odometry_wire, pose_wire,
                                 read_array, read_twist)
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

DISTURBANCE_FIELDS = ('dv', 'domega', 'r_v', 'r_omega')
JOINT_NAMES = ['right_wheel_joint', 'left_wheel_joint']
WAIT = -1.0  # start_time value: hold until a start time is set


def node_params() -> dict[str, NodeParam]:
    """Node-specific parameters of the simulated plant."""
    return {
        'rate': NodeParam(200.0, 'realtime: publishing rate of /odom', 'Hz', 0.0, 10000.0,
                          lo_open=True, read_only=True),
        'start_time': NodeParam(0.0, 'ROS time of simulated t = 0 (0: node start; -1: wait)',
                                's', -1.0, 1e10),
        'torque_timeout': NodeParam(0.5, 'realtime: torques older than this are zeroed '
                                    '(0 disables)', 's', 0.0, 3600.0),
        'publish_clock': NodeParam(False, 'realtime: also publish /clock (always in '
                                   'lockstep)', read_only=True),
        'lockstep_retry_period': NodeParam(0.25, 'lockstep: re-send t_k after this wall time '
                                           'without torques', 's', 0.0, 60.0, lo_open=True,
                                           read_only=True),
        'start_subscribers': NodeParam(0, 'lockstep: before t_0, wait until /odom has this '
                                       'many matched subscriptions', '', 0, 1000,
                                       read_only=True),
        'start_clock_subscribers': NodeParam(0, 'lockstep: before t_0, wait until /clock has '
                                             'this many matched subscriptions', '', 0, 1000,
                                             read_only=True),
        'start_state_subscribers': NodeParam(0, 'lockstep: before t_0, wait until '
                                             '/joint_states and /disturbance each have this '
                                             'many matched subscriptions', '', 0, 1000,
                                             read_only=True),
        'start_truth_subscribers': NodeParam(0, 'lockstep, velocity model: before t_0, wait '
                                             'until ~/ground_truth has this many matched '
                                             'subscriptions', '', 0, 1000, read_only=True),
        'use_stamped_cmd_vel': NodeParam(True, 'velocity model: subscribe to TwistStamped '
                                         '(true) or Twist on /cmd_vel', read_only=True),
        'cmd_vel_timeout': NodeParam(0.5, 'realtime, velocity model: a /cmd_vel older than '
                                     'this is replaced by a zero velocity set point (0 '
                                     'disables)', 's', 0.0, 3600.0),
        'frame_id': NodeParam('odom', 'frame of the pose', read_only=True),
        'child_frame_id': NodeParam('base_link', 'frame of the twist', read_only=True),
        'path_file': NodeParam('', "start on the start of this route (a waypoint file, as "
                               "fsmc sim --path) instead of the trajectory's ('': none)",
                               read_only=True),
    }


class SimulatedPlantNode(FsmcNode):
    """Hold the core plant; integrate it on a timer (realtime) or per command (lockstep)."""

    NODE_NAME = 'simulated_plant'
    # path and limits: the start pose of a route (path_file) is that of its reference
    SECTIONS = ('robot', 'plant', 'base', 'physics', 'disturbance', 'scenario', 'path',
                'limits')
    # the node's input topic depends on them
    READ_ONLY = ('plant.model', 'plant.actuation')
    # what the MuJoCo plant is built from, once (validate refuses a change)
    PHYSICS_SECTIONS = ('robot', 'plant', 'base', 'physics')

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(node_params(), **kwargs)
        # /cmd_vel in (a velocity base, or the MuJoCo plant on velocity servos)
        self.velocity = self.config.plant.commands_velocity
        self.physics = self.config.plant.model == 'mujoco'
        # a plant with an odometry of its own: the velocity base or the MuJoCo plant
        self.odometric = self.velocity or self.physics
        self.plant: Plant | None = None
        self.base: Any = None   # VelocityBase or MujocoPlant
        self.noise: OdometryNoise | None = None
        # the input watchdog: /wheel_torques (torque model) or /cmd_vel (velocity model)
        self.torque_in = (self.input_monitor(tp.CMD_VEL, 'cmd_vel_timeout') if self.velocity
                          else self.input_monitor(tp.WHEEL_TORQUES, 'torque_timeout'))
        self.k = 0                       # step index: simulated t = k dt
        self.tau = (0.0, 0.0)            # held torques [N*m] (velocity model: (v, omega))
        self._odometry: tuple[float, ...] = (0.0,) * 5  # velocity model: last reading
        self.started = False
        self.finished = False
        self.published_ns: int | None = None  # stamp of the last published state
        self.answered = True             # torques for published_ns arrived (realtime)
        self.periods = 0
        self.missed_periods = 0
        self.resends = 0
        self.diverged = False
        self.latencies: Deque[int] = collections.deque(maxlen=1000)  # /odom -> torques [ns]
        self.published_wall_ns: int | None = None
        self.start_ns: int | None = None
        self._cached: list[tuple[Any, Any]] = []
        self._last_progress_ns = 0
        # the outputs as bytes, refilled in place (see fsmc_ros.nodes.wire)
        self._odom_wire = odometry_wire(self.values['frame_id'], self.values['child_frame_id'])
        self._joint_wire = joint_wire(JOINT_NAMES, effort=not self.velocity)
        self._clock_wire = clock_wire()
        self._dist_wire = ArrayWire(DISTURBANCE_FIELDS)
        self.odom_pub = self.create_publisher(Odometry, tp.relative(tp.ODOM), DATA_QOS)
        self.joint_pub = self.create_publisher(JointState, tp.relative(tp.JOINT_STATES), DATA_QOS)
        self.dist_pub = self.create_publisher(Float64MultiArray, tp.relative(tp.DISTURBANCE),
                                              DATA_QOS)
        self.clock_pub = (self.create_publisher(ClockMsg, tp.CLOCK, CLOCK_QOS)
                          if self.lockstep or self.values['publish_clock'] else None)
        self.truth_pub = None
        if self.odometric:
            self._truth_wire = pose_wire(self.values['frame_id'])
            self.truth_pub = self.create_publisher(PoseStamped, '~/ground_truth', DATA_QOS)
        if self.velocity:
            self.stamped = bool(self.values['use_stamped_cmd_vel'])
            self.create_subscription(TwistStamped if self.stamped else Twist,
                                     tp.relative(tp.CMD_VEL), self.on_cmd_vel, self.input_qos,
                                     raw=True)
        else:
            # raw: read at their CDR offsets (fsmc_ros.nodes.wire), not converted by rclpy
            self.create_subscription(Float64MultiArray, tp.relative(tp.WHEEL_TORQUES),
                                     self.on_torques, self.input_qos, raw=True)
        self.finish_setup()
        if self.lockstep:
            self.create_timer(min(0.05, float(self.values['lockstep_retry_period'])),
                              self.lockstep_tick, clock=self.steady_clock)
        else:
            # the velocity base publishes at its odometry rate: a tick every half step, so
            # that a step boundary close to a tick does not skip a reading under jitter
            period = (0.5 * self.config.scenario.dt if self.velocity
                      else 1.0 / float(self.values['rate']))
            self.create_timer(period, self.realtime_tick)

    def validate(self, config: Config, values: dict[str, Any]) -> None:
        """Refuse a new step in lockstep (or for the velocity base) and what the core refuses."""
        if (self.lockstep or self.velocity) and config.scenario.dt != self.config.scenario.dt:
            raise ValueError('scenario.dt cannot change during a lockstep run' if self.lockstep
                             else 'scenario.dt (the odometry period) cannot change at runtime')
        trajectory_from_scenario(config.scenario)
        if self.physics:
            changed = [s for s in self.PHYSICS_SECTIONS
                       if getattr(config, s) != getattr(self.config, s)]
            if changed:
                raise ValueError(f'the MuJoCo plant is built at start: {", ".join(changed)}.* '
                                 'cannot change at runtime')
        elif self.velocity:
            VelocityBase(config.robot, config.base, config.plant,
                         Disturbance(config.disturbance), config.scenario.dt)
        else:
            Plant(config.robot, config.plant, Disturbance(config.disturbance))

    def configure(self, config: Config, values: dict[str, Any], initial: bool) -> None:
        """Build the plant; at runtime keep its state (and the noise sequence)."""
        if not initial:
            self.torque_in.timeout = float(values['cmd_vel_timeout' if self.velocity
                                                  else 'torque_timeout'])
            if values['start_time'] != self.values['start_time'] and not self.started:
                self.start_ns = None  # re-read on the next tick
        if self.odometric:
            self._configure_base(config, initial, values)
            return
        traj = trajectory_from_scenario(config.scenario)
        plant = Plant(config.robot, config.plant, Disturbance(config.disturbance))
        if initial or self.plant is None:
            plant.reset(*self._initial_pose(config, values, traj))
            self.noise = OdometryNoise(config.plant)
        else:
            plant.state = self.plant.state
            if config.plant != self.config.plant:
                self.noise = OdometryNoise(config.plant)
        self.plant = plant

    def _configure_base(self, config: Config, initial: bool, values: dict[str, Any]) -> None:
        """
        Build the velocity base at the start pose of the (re-timed) reference, as simulate().

        At runtime a new base keeps the true state, the odometry and the step count (its
        command history restarts: a parameter change is not a lockstep-exact event).
        """
        traj, _ = build_trajectory(config)
        dist = Disturbance(config.disturbance)
        self.plant = None
        if self.physics:
            self._disturbance = dist
            if initial or self.base is None:
                self.base = _mujoco_plant(config, dist)
                self.base.reset(*self._initial_pose(config, values, traj))
                self.noise = OdometryNoise(config.plant)
                self._read_odometry(self.base, first=True)
            return   # built once: validate() refuses a change of what it is built from
        base = VelocityBase(config.robot, config.base, config.plant, dist, config.scenario.dt)
        if initial or self.base is None:
            base.reset(*self._initial_pose(config, values, traj))
            self.noise = OdometryNoise(config.plant)
            self._read_odometry(base, first=True)
        else:
            old = self.base
            base.continue_from(old)
            if config.plant != self.config.plant:
                self.noise = OdometryNoise(config.plant)
        self.base = base
        self._disturbance = dist

    def _read_odometry(self, base: Any, first: bool = False) -> None:
        """Read the encoders once for the step just reached, as closed_loop_velocity does."""
        assert self.noise is not None
        x, y, theta, v, omega = base.odometry(None if first else self.config.scenario.dt)
        if self.noise.enabled:
            nx, ny, nth = self.noise.sample()
            x, y, theta = x + nx, y + ny, theta + nth
        self._odometry = (x, y, theta, v, omega)

    def _initial_pose(self, config: Config, values: dict[str, Any],
                      traj: Any) -> tuple[float, float, float]:
        """Start pose: the route's start (no initial error, as fsmc sim --path), else Sec. 5."""
        if values['path_file']:
            from fsmc_ros.core.path import load_waypoints, path_reference_from_config
            route = path_reference_from_config(
                load_waypoints(values['path_file'], values['frame_id']), config)
            return route.initial_pose((0.0, 0.0, 0.0))
        return traj.initial_pose(config.scenario.initial_error)

    # -- time

    def _start_reached(self, now_ns: int) -> bool:
        if self.started:
            return True
        start = float(self.get_parameter('start_time').value)
        if start == WAIT:
            return False
        if self.start_ns is None:
            self.start_ns = now_ns if start == 0.0 else seconds_to_ns(start)
        if now_ns < self.start_ns:
            return False
        self.started = True
        return True

    def t_k(self) -> float:
        """Return the simulated time of the current state [s], computed as ``simulate`` does."""
        return self.k * self.config.scenario.dt

    # -- publishing

    def _state_finite(self) -> bool:
        state = self.base.state if self.base is not None else self.plant.state
        return all(math.isfinite(s) for s in state)

    def _build_state(self, stamp_ns: int, t: float) -> list[tuple[Any, Any]]:
        if self.odometric:
            return self._build_base_state(stamp_ns, t)
        assert self.plant is not None and self.noise is not None
        x, y, theta, v, omega, phi_r, phi_l = self.plant.state
        if self.noise.enabled:
            nx, ny, nth = self.noise.sample()
            x, y, theta = x + nx, y + ny, theta + nth
        # The messages are bytes refilled in place (building them costs more than an RK4
        # step); a lockstep re-send is of the current state.
        odom = self._fill_odom(stamp_ns, x, y, theta, v, omega)
        w_r, w_l = wheel_speeds(v, omega, self.config.robot)
        joints = self._joint_wire.fill(stamp_ns, float(phi_r), float(phi_l), float(w_r),
                                       float(w_l), float(self.tau[0]), float(self.tau[1]))
        out: list[tuple[Any, Any]] = [(self.odom_pub, odom)]
        self._add_clock(out, stamp_ns)
        out += [(self.joint_pub, joints),
                (self.dist_pub, self._dist_wire.fill(self.plant.disturbance(t), stamp_ns))]
        return out

    def _add_clock(self, out: list[tuple[Any, Any]], stamp_ns: int) -> None:
        """
        Add /clock at t_k after /odom: the controllers' next step waits for /odom only.

        In lockstep the graph's own nodes follow the stamps of /odom (no /clock reader);
        /clock is for the recorder and any other node on sim time.
        """
        if self.clock_pub is not None:
            out.append((self.clock_pub, self._clock_wire.fill(stamp_ns)))

    def _fill_odom(self, stamp_ns: int, x: float, y: float, theta: float, v: float,
                   omega: float) -> Any:
        """Return /odom (bytes): pose [m, m, rad], body twist [m/s, rad/s]."""
        return self._odom_wire.fill(stamp_ns, float(x), float(y),
                                    *yaw_to_quaternion(float(theta)), float(v), float(omega))

    def _build_base_state(self, stamp_ns: int, t: float) -> list[tuple[Any, Any]]:
        """Velocity or MuJoCo model: the last odometry, the true wheels and pose, at t_k."""
        assert self.base is not None
        x, y, theta, v, omega = self._odometry
        odom = self._fill_odom(stamp_ns, x, y, theta, v, omega)
        xt, yt, tht, w_r, w_l, phi_r, phi_l = self.base.state
        # no effort on a velocity base: its driver closes the wheel loops
        effort = () if self.velocity else (float(self.tau[0]), float(self.tau[1]))
        joints = self._joint_wire.fill(stamp_ns, float(phi_r), float(phi_l), float(w_r),
                                       float(w_l), *effort)
        truth = self._truth_wire.fill(stamp_ns, float(xt), float(yt),
                                      *yaw_to_quaternion(float(tht)))
        out: list[tuple[Any, Any]] = [(self.odom_pub, odom)]
        self._add_clock(out, stamp_ns)
        out += [(self.truth_pub, truth), (self.joint_pub, joints),
                (self.dist_pub, self._dist_wire.fill(self._disturbance(t), stamp_ns))]
        return out

    def _step_model(self, dt: float) -> None:
        """Advance the plant one step of dt [s] from t_k with the held command."""
        if self.base is not None:
            self.base.step(self.t_k(), dt, self.tau[0], self.tau[1])
            self.k += 1
            self._read_odometry(self.base)
            return
        assert self.plant is not None
        self.plant.step(self.t_k(), dt, self.tau[0], self.tau[1])
        self.k += 1

    def _publish(self, messages: list[tuple[Any, Any]]) -> None:
        if not self._state_finite():
            if not self.diverged:
                self.diverged = True
                self.get_logger().error('the simulated state is no longer finite: not '
                                        'publishing it')
                self.publish_diagnostics()
            return  # never a NaN on /odom
        for pub, msg in messages:
            pub.publish(msg)

    # -- lockstep

    def _lockstep_publish(self) -> None:
        stamp = seconds_to_ns(self.t_k())
        self._cached = self._build_state(stamp, self.t_k())
        self.published_ns = stamp
        self._last_progress_ns = self.steady_clock.now().nanoseconds
        self._publish(self._cached)

    def _subscribers_matched(self) -> bool:
        """Return whether every reader of the state is matched (``start_subscribers``)."""
        need = int(self.values['start_subscribers'])
        state = int(self.values['start_state_subscribers'])
        assert self.clock_pub is not None
        truth = int(self.values['start_truth_subscribers'])
        clock = int(self.values['start_clock_subscribers'])
        return (self.odom_pub.get_subscription_count() >= need
                and self.clock_pub.get_subscription_count() >= clock
                and self.joint_pub.get_subscription_count() >= state
                and self.dist_pub.get_subscription_count() >= state
                and (self.truth_pub is None
                     or self.truth_pub.get_subscription_count() >= truth))

    def lockstep_tick(self) -> None:
        """Start when due; re-send t_k while its torques have not arrived."""
        if self.finished:
            return
        if not self.started:
            if self._subscribers_matched() and \
                    self._start_reached(self.get_clock().now().nanoseconds):
                self._lockstep_publish()
            return
        now = self.steady_clock.now().nanoseconds
        if now - self._last_progress_ns >= self.values['lockstep_retry_period'] * NS_PER_S:
            self.resends += 1
            self._last_progress_ns = now
            self._publish(self._cached)

    def _lockstep_torques(self, stamp: int | None, tau: tuple[float, float]) -> None:
        if not self.started or self.finished or (stamp is not None
                                                 and stamp != self.published_ns):
            return  # an answer to an earlier re-send, or before the start
        n = step_count(self.config.scenario.duration, self.config.scenario.dt)
        self.tau = tau
        if self.k >= n:
            self.finished = True
            self.get_logger().info(f'lockstep run finished at t = {self.t_k():g} s')
            self.publish_diagnostics()
            return
        self._step_model(self.config.scenario.dt)
        self._lockstep_publish()

    # -- realtime

    def realtime_tick(self) -> None:
        """Integrate up to now, then publish the state."""
        now = self.now_ns()
        if not self._start_reached(now):
            self._publish(self._build_state(now, 0.0))
            return
        if self.torque_in.state(now) == 'stale':
            self.tau = (0.0, 0.0)   # zero torques, or a zero velocity set point
        k = self.k
        self._advance_to(now)
        if self.velocity and k == self.k and self.published_ns is not None:
            return   # a tick before the next odometry step: nothing new to report
        if self.published_ns is not None and self.torque_in.accepted:
            self.periods += 1
            if not self.answered:
                self.missed_periods += 1
        stamp = self.start_ns + seconds_to_ns(self.t_k())
        self.published_ns = stamp
        self.answered = False
        self._publish(self._build_state(stamp, self.t_k()))
        self.published_wall_ns = self.now_ns()

    def _advance_to(self, now_ns: int) -> None:
        """Integrate whole steps of ``scenario.dt`` up to ``now_ns``, torques held."""
        assert self.start_ns is not None
        dt = self.config.scenario.dt
        target = (now_ns - self.start_ns) / NS_PER_S
        while (self.k + 1) * dt <= target + 1e-12:
            self._step_model(dt)

    # -- input

    def on_torques(self, data: bytes) -> None:
        """Accept exactly two finite torques [N*m] (a raw array); report anything else."""
        try:
            label, values = read_array(data)
            if len(values) == 0:
                raise BadInput('empty', 'no torques')
            if len(values) != 2:
                raise BadInput('wrong_size', f'{len(values)} values, expected 2')
            tau = (values[0], values[1])
            require_finite(tau, 'torques')
        except BadInput as exc:
            self.torque_in.reject(exc)
            return
        stamp = parse_label(label)[1]
        now = self.now_ns()
        self._accept_input(stamp, now)
        if self.lockstep:
            self._lockstep_torques(stamp, tau)
            return
        if self.started:
            # New torques act from their arrival (to within dt), not from the next tick:
            # a control period of extra delay would destabilise the paper's gains.
            self._advance_to(now)
        self.tau = tau
        if stamp is None or stamp == self.published_ns:
            self.answered = True
            if stamp is not None and self.published_wall_ns is not None:
                self.latencies.append(now - self.published_wall_ns)

    def _accept_input(self, stamp: int | None, now: int) -> None:
        """Record an accepted command (torques or velocities); unstamped keeps the last."""
        self.torque_in.last_receive_ns = now
        self.torque_in.accepted += 1
        if stamp is not None:
            self.torque_in.last_stamp_ns = stamp

    def on_cmd_vel(self, data: bytes) -> None:
        """Velocity model: accept a finite (v [m/s], omega [rad/s]); hold it for the next step."""
        try:
            stamp, cmd = read_twist(data, self.stamped)
        except BadInput as exc:
            self.torque_in.reject(exc)
            return
        now = self.now_ns()
        self._accept_input(stamp, now)
        if self.lockstep:
            self._lockstep_torques(stamp, cmd)
            return
        # Realtime: the base applies it from the step after the one it was computed on, as
        # simulate() does (the step [t_k, t_k + dt] is integrated at the tick of t_k + dt).
        self.tau = cmd
        # realtime commands are stamped with the controller's clock: newer than the state
        if stamp is None or (self.published_ns is not None and stamp >= self.published_ns):
            self.answered = True
            if self.published_wall_ns is not None:
                self.latencies.append(now - self.published_wall_ns)

    def diagnostic_status(self, now_ns: int) -> tuple[Any, str, list[KeyValue]]:
        """Input, run state, missed periods."""
        level, problems, values = inputs_status((self.torque_in,), now_ns, self.lockstep)
        topic = self.torque_in.topic
        if self.torque_in.state(now_ns) == 'stale' and not self.lockstep:
            problems[problems.index(f'{topic} stale: zero command')] = (
                f'{topic} stale: zero velocity set point' if self.velocity
                else f'{topic} stale: zero torque applied')
        share = self.missed_periods / self.periods if self.periods else 0.0
        state = ('finished' if self.finished else 'running' if self.started else 'waiting '
                 'for start')
        if self.finished:
            problems.append('finished')
        values += [KeyValue(key='run', value=state),
                   KeyValue(key='t [s]', value=f'{self.t_k():.9g}'),
                   KeyValue(key='steps', value=str(self.k)),
                   KeyValue(key='periods', value=str(self.periods)),
                   KeyValue(key='missed periods', value=str(self.missed_periods)),
                   KeyValue(key='missed period share', value=f'{share:.6g}'),
                   KeyValue(key='re-sends', value=str(self.resends)),
                   KeyValue(key='plant model', value=self.config.plant.model)]
        if self.latencies:
            lat = sorted(self.latencies)
            what = 'cmd_vel' if self.velocity else 'torques'
            values += [KeyValue(key=f'odom to {what} latency p50 [ms]',
                                value=f'{lat[len(lat) // 2] / 1e6:.3f}'),
                       KeyValue(key=f'odom to {what} latency max [ms]',
                                value=f'{lat[-1] / 1e6:.3f}')]
        if self.diverged:
            level = max(level, DiagnosticStatus.ERROR)
            problems.append('simulated state not finite: /odom stopped')
        return level, '; '.join(problems) or state, values


def _mujoco_plant(config: Config, dist: Disturbance) -> Any:
    """Build the MuJoCo plant (its model errors are ConfigError: a one-line refusal)."""
    from fsmc_ros.physics.plant import MujocoPlant
    try:
        return MujocoPlant(config, dist)
    except ConfigError:
        raise
    except (ValueError, RuntimeError) as exc:   # the engine's own
        raise ConfigError(f'the MuJoCo plant cannot be built: {exc}') from None


def main(args: list[str] | None = None) -> int:
    """Run the simulated plant node."""
    return run_node(SimulatedPlantNode, args)


if __name__ == '__main__':
    sys.exit(main())
