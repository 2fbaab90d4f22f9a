"""
Kinematic controller node: ``/reference`` + ``/odom`` -> ``/cmd_vel`` (GFTSM + fuzzy ERL).

Topics (names remappable):

- sub ``/odom`` (nav_msgs/Odometry; reliable, volatile; depth 10 000 in lockstep, 1 in
  realtime): measured pose and body twist;
- sub ``/reference`` (nav_msgs/Odometry; reliable, volatile; depth 10 000 in lockstep, 1 in
  realtime): reference pose and feed-forward (v_r, omega_r) in ``twist``;
- pub ``/cmd_vel`` (geometry_msgs/TwistStamped, or Twist with ``use_stamped_cmd_vel:
  false``; reliable, volatile, depth 10 000): (v_c [m/s], omega_c [rad/s]) after the limits;
- pub ``~/state`` (std_msgs/Float64MultiArray, reliable, volatile, depth 10 000), labelled
  ``x_e,y_e,theta_e,s1,s2,s2_dot,g,g_hat,v_c,omega_c,d_v_hat,d_omega_hat,psi_hat@<stamp of
  the /odom used>`` (the last three: the integral action and heading-offset estimate of
  ``offset_ism``, zero for the other laws);
- pub ``/diagnostics`` (diagnostic_msgs/DiagnosticArray, reliable, depth 10).

Realtime: one step per new ``/odom`` with the latest reference, moved to the odom stamp
along its own (v_r, omega_r) (``extrapolate_reference``; the control rate is the
odometry rate); t = the odom stamp, dt = the difference of successive stamps (the first step
uses ``scenario.dt``). With ``max_rate`` > 0 an /odom stamped less than 1/``max_rate`` after
the last step only updates the state (a flood of /odom cannot flood /cmd_vel; set it above
the odometry rate). A watchdog on both inputs (``odom_timeout``, ``reference_timeout``;
0 disables) publishes a zero command every ``watchdog_period`` while an input is stale.
``/cmd_vel`` is stamped with the node clock.

Lockstep: one step when ``/odom`` and ``/reference`` of the same stamp t_k have arrived (the
last few references are kept by stamp, since the generator sends one tick ahead);
``/cmd_vel`` is stamped t_k; a repeated pair (the plant re-sent t_k) re-sends the same command.

NaN/inf, zero quaternions and out-of-order stamps are ignored and counted on /diagnostics.

On a velocity base (``plant.model: velocity``) the command limits are the tighter of
``limits.*`` and the base's ``base.*`` (:func:`fsmc_ros.core.limits.controller_limits`, as
``fsmc sim``). A gain whose rate times ``scenario.dt`` is past its discrete stability bound
(:func:`fsmc_ros.core.discrete.stability_warnings`, with the base's delay and lag and the
largest |v_r| received so far) is logged once and reported WARN on /diagnostics.

Routes (doc/paths.md): sub ``goal`` (geometry_msgs/PoseStamped, reliable, transient local,
depth 1), published by the trajectory generator whenever a route starts. Its
``header.stamp`` is the time at which the reference stops at the goal, its position the
goal, its orientation the goal yaw (the all-zero quaternion: no goal heading). From the
first goal on, the law is wrapped in :class:`~fsmc_ros.core.arrival.GoalFollower`: the
tracking law until that time, then the arrival phase (approach, align, hold) with the
``path.*`` gains and tolerances; once the robot is at rest within ``path.goal_tolerance``
the command is zero and /diagnostics says "goal reached at t = ... s, position error ... m"
(level OK; t is the odom stamp [s]). A new goal replaces the previous one.
"""

from __future__ import annotations

import math
import sys
from types import SimpleNamespace
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from fsmc_ros.core.arrival import GoalFollower
from fsmc_ros.core.discrete import gain_checks
from fsmc_ros.core.kinematic import KinematicController
from fsmc_ros.core.limits import controller_limits
from fsmc_ros.core.path_sim import arrival_caps
from fsmc_ros.core.params import Config
from fsmc_ros.core.trajectory import advance_reference
from fsmc_ros import topics as tp
from fsmc_ros.nodes.base import FsmcLifecycleNode, NodeParam, PLANT_KIND_KEYS
from fsmc_ros.nodes.messages import (BadInput, make_array, ns_to_seconds, quaternion_to_yaw,
                                     stamp_to_ns)
from fsmc_ros.nodes.process import run_node
from fsmc_ros.nodes.qos import DATA_QOS, LATCHED_QOS, STATE_QOS
from fsmc_ros.topics import NS_PER_S
from fsmc_ros.nodes.watchdog import InputMonitor, inputs_status
from fsmc_ros.nodes.wire import ArrayWire, read_odometry, stamp_of, twist_wire
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry

REFERENCE_BUFFER = 8  # lockstep: references kept by stamp (the generator sends ahead)
STATE_FIELDS = tp.KINEMATIC_STATE_FIELDS


def node_params() -> dict[str, NodeParam]:
    """Node-specific parameters of the kinematic controller."""
    return {
        'use_stamped_cmd_vel': NodeParam(True, 'publish TwistStamped (true) or Twist on '
                                         '/cmd_vel', read_only=True),
        'odom_timeout': NodeParam(0.5, 'watchdog timeout of /odom (0 disables)', 's', 0.0,
                                  3600.0),
        'reference_timeout': NodeParam(0.5, 'watchdog timeout of /reference (0 disables)',
                                       's', 0.0, 3600.0),
        'max_rate': NodeParam(0.0, 'realtime: most control steps per second (0: one per '
                              '/odom)', 'Hz', 0.0, 10000.0),
        'extrapolate_reference': NodeParam(True, 'realtime: move the latest /reference to the '
                                           "/odom stamp along its own (v_r, omega_r): the "
                                           "two nodes' timers are not in phase"),
        'watchdog_period': NodeParam(0.02, 'period of the watchdog check', 's', 0.0, 10.0,
                                     lo_open=True, read_only=True),
        'frame_id': NodeParam('base_link', 'frame_id of the TwistStamped command',
                              read_only=True),
    }


class KinematicControllerNode(FsmcLifecycleNode):
    """Translate /odom and /reference to floats, call the core controller, publish /cmd_vel."""

    NODE_NAME = 'kinematic_controller'
    SECTIONS = ('robot', 'kinematic', 'fuzzy', 'limits', 'base', 'path')
    # v_r: the arrival speed cap of a route
    EXTRA_KEYS = ('scenario.dt', *PLANT_KIND_KEYS, 'scenario.v_r')
    # The fuzzy control surface is precomputed at start (about a second): not at runtime.
    READ_ONLY = ('fuzzy.s2_range', 'fuzzy.s2_dot_range', 'fuzzy.g_range',
                 'fuzzy.universe_points', 'fuzzy.surface_points')

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(node_params(), **kwargs)
        self.controller: KinematicController | None = None
        self._init_goal()
        self.odom_in = self.input_monitor(tp.ODOM, 'odom_timeout')
        self.ref_in = self.input_monitor(tp.REFERENCE, 'reference_timeout')
        self.odom: tuple[int, tuple[float, ...]] | None = None
        self.ref: tuple[int, tuple[float, ...]] | None = None
        self.refs: dict[int, tuple[int, tuple[float, ...]]] = {}  # lockstep, by stamp
        self.last_step_ns: int | None = None
        self.last_cmd: Any | None = None
        self.last_state: Any | None = None
        self.steps = 0
        self.saturated_steps = 0
        self.zero_commands = 0
        self.nan_outputs = 0
        self.watchdog_active = False
        self.peak_v_r = 0.0                     # largest |v_r| received [m/s]
        self.stability: list[str] = []          # gains past their discrete bound
        self._stability_logged: set = set()
        self.stamped = bool(self.values['use_stamped_cmd_vel'])
        # the outputs as bytes, refilled in place (see fsmc_ros.nodes.wire)
        self._cmd_wire = twist_wire(self.stamped, self.values['frame_id'])
        self._state_wire = ArrayWire(STATE_FIELDS)
        self.cmd_pub = self.create_publisher(TwistStamped if self.stamped else Twist,
                                             tp.relative(tp.CMD_VEL), DATA_QOS)
        self.state_pub = self.create_publisher(type(make_array((), ())), '~/state', STATE_QOS)
        # raw: read at their CDR offsets (fsmc_ros.nodes.wire), not converted by rclpy
        self.create_subscription(Odometry, tp.relative(tp.ODOM), self.on_odom, self.input_qos,
                                 raw=True)
        self.create_subscription(Odometry, tp.relative(tp.REFERENCE), self.on_reference,
                                 self.input_qos, raw=True)
        self.create_subscription(PoseStamped, tp.relative(tp.GOAL), self.on_goal, LATCHED_QOS)
        self.finish_setup()
        if self.lockstep:
            self.time_from_odom()
        else:
            self.create_timer(float(self.values['watchdog_period']), self.watchdog)

    def validate(self, config: Config, values: dict[str, Any]) -> None:
        """Build the candidate controller (what the core refuses is refused); kept to apply."""
        self._candidate_controller = (config, KinematicController(
            config.kinematic, config.fuzzy, controller_limits(config), config.robot))

    def configure(self, config: Config, values: dict[str, Any], initial: bool) -> None:
        """Build the controller; keep G_hat (clamped) and the limiter's last command."""
        built = getattr(self, '_candidate_controller', None)
        self._candidate_controller = None
        if built is not None and built[0] == config:
            new = built[1]
        else:
            new = KinematicController(config.kinematic, config.fuzzy,
                                      controller_limits(config), config.robot)
        # the step's lookup table of the fuzzy surface (~20 MB for the default grid), built
        # here rather than by the first /odom: no allocation while the robot is controlled
        new.fuzzy.rows
        old = self.controller
        if old is not None:
            new.g_hat = min(old.g_hat, new.params.g_hat_max)
            new.limiter.reset(old.limiter.prev_v, old.limiter.prev_omega)
            if new.params.law == old.params.law:
                new.take_integrals(old)
        self.controller = new
        self.check_stability(config)
        self._configure_goal(config)
        if not initial:
            self.odom_in.timeout = float(values['odom_timeout'])
            self.ref_in.timeout = float(values['reference_timeout'])

    # -- inputs

    def _receive(self, data: bytes, monitor: InputMonitor,
                 now: int) -> tuple[int, Any] | None:
        try:
            stamp, values = read_odometry(data)
            monitor.check_stamp(stamp, allow_equal=self.lockstep)
        except BadInput as exc:
            monitor.reject(exc)
            return None
        monitor.accept(stamp, now)
        return stamp, values

    def on_odom(self, data: bytes) -> None:
        """Store the measured state (a raw Odometry); step (realtime) or try the lockstep pair."""
        now = self.now_ns()
        got = self._receive(data, self.odom_in, now)
        if got is None:
            return
        self.odom = got
        if self.lockstep:
            self.follow_odom_time(got[0])
            self._lockstep_try(resend=True)
        elif self.ref is not None and self.ref_in.state(now) != 'stale' \
                and not self._too_soon(got[0]):
            self._step(got[0], now)

    def _too_soon(self, stamp: int) -> bool:
        """Realtime: whether a step at ``stamp`` would exceed ``max_rate``."""
        rate = float(self.values['max_rate'])
        return (rate > 0.0 and self.last_step_ns is not None
                and stamp - self.last_step_ns < NS_PER_S / rate)

    def on_reference(self, data: bytes) -> None:
        """Store the reference (lockstep: keep the last few by stamp and try the pair)."""
        if self.lockstep and stamp_of(data) in self.refs:
            return  # a repeat of one we have (the generator sends one tick ahead)
        got = self._receive(data, self.ref_in, self.now_ns())
        if got is None:
            return
        self.ref = got
        if abs(got[1][3]) > self.peak_v_r:
            self.peak_v_r = abs(got[1][3])
            self.check_stability(self.config)
        if self.lockstep:
            self.refs[got[0]] = got
            while len(self.refs) > REFERENCE_BUFFER:
                del self.refs[min(self.refs)]
            self._lockstep_try()

    def _lockstep_try(self, resend: bool = False) -> None:
        """Step on a new matching pair; answer a repeated /odom (the plant re-sent t_k) again."""
        if not self.active:
            return
        if self.odom is None or self.odom[0] not in self.refs:
            return
        stamp = self.odom[0]
        self.ref = self.refs[stamp]
        if stamp == self.last_step_ns:
            if resend and self.last_cmd is not None:  # the plant re-sent t_k: same answer
                self.cmd_pub.publish(self.last_cmd)
                self.state_pub.publish(self.last_state)
        elif self.last_step_ns is None or stamp > self.last_step_ns:
            self._step(stamp, stamp)

    def check_stability(self, config: Config) -> None:
        """
        Check each gain times ``scenario.dt`` against its discrete stability bound.

        The kinematic law's loops only (the dynamic controller checks its own), with the
        largest |v_r| received so far; each new line is logged once.
        """
        dt = config.scenario.dt
        self.stability = [c.message(dt) for c in gain_checks(config, self.peak_v_r)
                          if not c.stable and not c.name.startswith('dynamic.')]
        for line in self.stability:
            if line not in self._stability_logged:
                self._stability_logged.add(line)
                self.get_logger().warning(line)

    # -- control

    def _step(self, stamp: int, now: int) -> None:
        if not self.active:
            return
        assert self.odom is not None and self.ref is not None and self.controller is not None
        x, y, theta, v, omega = self.odom[1]
        x_r, y_r, theta_r, v_r, omega_r = self.ref[1]
        if not self.lockstep and self.values['extrapolate_reference']:
            # the reference at the odometry's time, not at the generator's last tick (up to
            # a period apart); bounded by the watchdog's timeout when it has one
            delta = ns_to_seconds(stamp - self.ref[0])
            bound = float(self.values['reference_timeout']) or 1.0
            delta = max(-bound, min(bound, delta))
            x_r, y_r, theta_r = advance_reference(x_r, y_r, theta_r, v_r, omega_r, delta)
        dt = (ns_to_seconds(stamp - self.last_step_ns) if self.last_step_ns is not None
              else self.config.scenario.dt)
        if dt <= 0.0:
            return
        law = self.follower if self.follower is not None else self.controller
        out = law.step(ns_to_seconds(stamp), dt, x, y, theta, v, omega,
                       x_r, y_r, theta_r, v_r, omega_r)
        state = (out.x_e, out.y_e, out.theta_e, out.s1, out.s2, out.s2_dot, out.g, out.g_hat,
                 out.v_c, out.omega_c, out.d_v_hat, out.d_omega_hat, out.psi_hat)
        if not all(map(math.isfinite, state)):
            self.nan_outputs += 1
            self.controller.reset()
            self.last_step_ns = None
            self._publish_cmd(0.0, 0.0, stamp, now)
            return
        self.last_step_ns = stamp
        self.steps += 1
        self.watchdog_active = False
        if out.saturated:
            self.saturated_steps += 1
        self._publish_cmd(out.v_c, out.omega_c, stamp, now)
        self.last_state = self._state_wire.fill(state, stamp)
        self.state_pub.publish(self.last_state)
        self._check_arrival()

    def reset_control(self) -> None:
        """Forget the controller, the inputs' last values and the step state."""
        self.controller = None
        self.odom = self.ref = None
        self.refs = {}
        self.last_step_ns = None
        self.last_cmd = self.last_state = None
        self.watchdog_active = False

    def publish_zero(self) -> None:
        """Command zero velocity once (on deactivation)."""
        now = self.now_ns()
        self._publish_cmd(0.0, 0.0, now, now)

    def _publish_cmd(self, v: float, omega: float, stamp: int, now: int) -> None:
        """Publish (v [m/s], omega [rad/s]); stamped t_k in lockstep, ``now`` in realtime."""
        msg = self._cmd_wire.fill(stamp if self.lockstep else now, float(v), float(omega))
        self.last_cmd = msg
        self.cmd_pub.publish(msg)

    def watchdog(self) -> None:
        """Publish a zero command while an input that was received has gone stale."""
        if not self.active:
            return
        now = self.now_ns()
        stale = [m.topic for m in (self.odom_in, self.ref_in) if m.state(now) == 'stale']
        if not stale:
            return
        if not self.watchdog_active:
            self.get_logger().warning(f'{", ".join(stale)} stale: commanding zero velocity')
            self.watchdog_active = True
            self.publish_diagnostics()
        assert self.controller is not None
        self.controller.limiter.reset()
        # integral states restart: what they learnt belongs to the motion that stopped
        self.controller.reset_integrals()
        self.last_step_ns = None  # the next step starts afresh with dt = scenario.dt
        self.zero_commands += 1
        self._publish_cmd(0.0, 0.0, now, now)

    def diagnostic_status(self, now_ns: int) -> tuple[Any, str, list[KeyValue]]:
        """Report the inputs, the watchdog and the command saturation."""
        level, problems, values = inputs_status((self.odom_in, self.ref_in), now_ns,
                                                self.lockstep)
        values += self.lifecycle_key_values()
        if not self.active:
            return level, f'{self.lifecycle_state}: no commands', values
        reached = self._goal_values(values)
        if self.saturated_steps and not reached:
            level = max(level, DiagnosticStatus.WARN)
            problems.append(f'command limited on {self.saturated_steps} steps')
        if self.stability:
            level = max(level, DiagnosticStatus.WARN)
            problems.extend(self.stability)
        if reached:
            problems.insert(0, reached)  # OK unless an input or the output is at fault
        if self.nan_outputs:
            level = max(level, DiagnosticStatus.ERROR)
            problems.append(f'{self.nan_outputs} non-finite commands replaced by zero')
        assert self.controller is not None
        values += [KeyValue(key='watchdog', value='zero command' if self.watchdog_active
                            else ('disabled' if self.lockstep else 'armed')),
                   KeyValue(key='steps', value=str(self.steps)),
                   KeyValue(key='saturated steps', value=str(self.saturated_steps)),
                   KeyValue(key='zero commands', value=str(self.zero_commands)),
                   KeyValue(key='g_hat [m/s]', value=f'{self.controller.g_hat:.6g}'),
                   KeyValue(key='law', value=self.config.kinematic.law)]
        return level, '; '.join(problems) or 'tracking', values

    # -- routes: the goal and the arrival phase (doc/paths.md)

    def _init_goal(self) -> None:
        self.follower: GoalFollower | None = None
        self.goal: SimpleNamespace | None = None   # goal, goal_yaw, duration (end time)
        self.goals_received = 0
        self.goals_refused = 0
        self._announced: float | None = None     # reached_t already on /diagnostics

    def _configure_goal(self, config: Config) -> None:
        """Wrap the (new) controller for the present goal, if any."""
        if self.goal is None or self.controller is None:
            return
        old = self.follower
        self.follower = GoalFollower(self.controller, self.goal, config.path,
                                     *arrival_caps(config))
        if old is not None:  # a parameter change: keep the phase and the status
            self.follower.continue_from(old)

    def on_goal(self, msg: PoseStamped) -> None:
        """Follow a new route: track until its stamp, then the arrival phase."""
        p, q = msg.pose.position, msg.pose.orientation
        values = (p.x, p.y, q.x, q.y, q.z, q.w)
        if not all(math.isfinite(v) for v in values):
            self.goals_refused += 1
            self.get_logger().error('goal refused: a non-finite value')
            return
        norm = q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w
        yaw = quaternion_to_yaw(q.x, q.y, q.z, q.w) if norm > 1e-12 else None
        end = ns_to_seconds(stamp_to_ns(msg.header.stamp))
        self.goal = SimpleNamespace(goal=(p.x, p.y), goal_yaw=yaw, duration=end)
        self.goals_received += 1
        self.follower = None
        self._announced = None
        self._configure_goal(self.config)
        where = '' if yaw is None else f', yaw {yaw:.3f} rad'
        self.get_logger().info(f'goal ({p.x:.3f}, {p.y:.3f}){where}: arrival from t = '
                               f'{end:.3f} s')

    def _check_arrival(self) -> None:
        """Say "goal reached" on /diagnostics as soon as it is (once per goal)."""
        if self.follower is None:
            return
        reached = self.follower.status.reached_t
        if reached is not None and reached != self._announced:
            self._announced = reached
            self.get_logger().info(self.follower.status.message())
            self.publish_diagnostics()

    def _goal_values(self, values: list[KeyValue]) -> str:
        """Add the goal's key/values; return the "goal reached" message once reached."""
        if self.follower is None or self.goal is None:
            return ''
        st = self.follower.status
        values += [KeyValue(key='goal', value=f'({self.goal.goal[0]:.3f}, '
                            f'{self.goal.goal[1]:.3f})'),
                   KeyValue(key='arrival from [s]', value=f'{self.goal.duration:.3f}'),
                   KeyValue(key='phase', value=st.phase)]
        if st.reached_t is None:
            return ''
        values += [KeyValue(key='goal reached [s]', value=f'{st.reached_t:.6f}'),
                   KeyValue(key='final position error [m]',
                            value=f'{st.reached_position_error:.6f}')]
        if st.reached_yaw_error is not None:
            values.append(KeyValue(key='final yaw error [rad]',
                                   value=f'{st.reached_yaw_error:.6f}'))
        if st.settled_since is not None:
            values.append(KeyValue(key='at goal since [s]', value=f'{st.settled_since:.6f}'))
        return st.message()


def main(args: list[str] | None = None) -> int:
    """Run the kinematic controller node."""
    return run_node(KinematicControllerNode, args)


if __name__ == '__main__':
    sys.exit(main())
