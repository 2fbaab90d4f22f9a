"""
Dynamic controller node: ``/cmd_vel`` + ``/odom`` -> ``/wheel_torques`` (exponential SMC).

Topics (names remappable):

- sub ``/cmd_vel`` (geometry_msgs/TwistStamped, or Twist with ``use_stamped_cmd_vel:
  false``; reliable, volatile; depth 10 000 in lockstep, 1 in realtime): commanded
  (v_c [m/s], omega_c [rad/s]);
- sub ``/odom`` (nav_msgs/Odometry; reliable, volatile; depth 10 000 in lockstep, 1 in
  realtime): measured (v, omega);
- pub ``/wheel_torques`` (std_msgs/Float64MultiArray, reliable, volatile, depth 10 000),
  labelled ``tau_r,tau_l@<stamp of the /odom used>``: wheel torques [N*m];
- pub ``~/state`` (std_msgs/Float64MultiArray, reliable, volatile, depth 10 000), labelled
  ``s3,s4,v_c_dot,omega_c_dot,tau_r,tau_l@<stamp of the /odom used>``;
- pub ``/diagnostics`` (diagnostic_msgs/DiagnosticArray, reliable, depth 10).

Realtime: one step per new command, with the latest odometry; t = the command stamp (the
receive time for an unstamped Twist), dt = the difference of successive stamps (the first
step uses ``scenario.dt``). A watchdog on both inputs (``cmd_vel_timeout``, ``odom_timeout``;
0 disables), checked every ``watchdog_period``, never holds the last torque:

- ``/cmd_vel`` stale, ``/odom`` fresh: *brake*. The torque law runs on every ``/odom`` (and
  on the tick that finds the command stale) with V_c = (0, 0) and V_c' = 0 (the derivative
  filter is reset), so the robot decelerates to rest; ``/diagnostics`` says
  ``/cmd_vel stale: braking to zero velocity`` (ERROR, ``watchdog: brake``).
- ``/odom`` stale (whatever ``/cmd_vel`` is): zero torques every ``watchdog_period``
  (``watchdog: zero torque``): without a measured velocity there is nothing to brake against.

A fresh command ends the braking; the derivative filter restarts from it.

Lockstep: one step when ``/cmd_vel`` and ``/odom`` of the same stamp t_k have arrived (an
unstamped command takes the stamp of the latest odometry); a repeated pair re-sends the same
torques.
"""

from __future__ import annotations

import math
import sys
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from fsmc_ros.core.dynamic import DynamicController
from fsmc_ros.core.params import Config
from fsmc_ros import topics as tp
from fsmc_ros.nodes.base import FsmcLifecycleNode, NodeParam
from fsmc_ros.nodes.messages import BadInput, ns_to_seconds
from fsmc_ros.nodes.process import run_node
from fsmc_ros.nodes.qos import DATA_QOS, STATE_QOS
from fsmc_ros.nodes.watchdog import inputs_status
from fsmc_ros.nodes.wire import ArrayWire, read_odometry, read_twist
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from std_msgs.msg import Float64MultiArray

TORQUE_FIELDS = ('tau_r', 'tau_l')
STATE_FIELDS = tp.DYNAMIC_STATE_FIELDS


def node_params() -> dict[str, NodeParam]:
    """Node-specific parameters of the dynamic controller."""
    return {
        'use_stamped_cmd_vel': NodeParam(True, 'subscribe to TwistStamped (true) or Twist on '
                                         '/cmd_vel', read_only=True),
        'cmd_vel_timeout': NodeParam(0.5, 'watchdog timeout of /cmd_vel (0 disables)', 's',
                                     0.0, 3600.0),
        'odom_timeout': NodeParam(0.5, 'watchdog timeout of /odom (0 disables)', 's', 0.0,
                                  3600.0),
        'watchdog_period': NodeParam(0.02, 'period of the watchdog check', 's', 0.0, 10.0,
                                     lo_open=True, read_only=True),
    }


class DynamicControllerNode(FsmcLifecycleNode):
    """Translate /cmd_vel and /odom to floats, call the core torque law, publish torques."""

    NODE_NAME = 'dynamic_controller'
    SECTIONS = ('robot', 'dynamic')
    EXTRA_KEYS = ('scenario.dt',)

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(node_params(), **kwargs)
        self.controller: DynamicController | None = None
        self.cmd_in = self.input_monitor(tp.CMD_VEL, 'cmd_vel_timeout')
        self.odom_in = self.input_monitor(tp.ODOM, 'odom_timeout')
        self.cmd: tuple[int, tuple[float, float]] | None = None
        self.odom: tuple[int, tuple[float, ...]] | None = None
        self.last_step_ns: int | None = None
        self.last_pair_ns: int | None = None
        self.last_torque: Float64MultiArray | None = None
        self.last_state: Float64MultiArray | None = None
        self.steps = 0
        self.saturated_steps = 0
        self.zero_commands = 0
        self.nan_outputs = 0
        self.watchdog_active = False
        self.braking = False         # /cmd_vel stale, /odom fresh: the law runs with V_c = 0
        self.brake_steps = 0
        self.stamped = bool(self.values['use_stamped_cmd_vel'])
        # the outputs as bytes, refilled in place (see fsmc_ros.nodes.wire)
        self._torque_wire = ArrayWire(TORQUE_FIELDS)
        self._state_wire = ArrayWire(STATE_FIELDS)
        self.torque_pub = self.create_publisher(Float64MultiArray, tp.relative(tp.WHEEL_TORQUES),
                                                DATA_QOS)
        self.state_pub = self.create_publisher(Float64MultiArray, '~/state', STATE_QOS)
        # raw: read at their CDR offsets (fsmc_ros.nodes.wire), not converted by rclpy
        self.create_subscription(TwistStamped if self.stamped else Twist, tp.relative(tp.CMD_VEL),
                                 self.on_cmd, self.input_qos, raw=True)
        self.create_subscription(Odometry, tp.relative(tp.ODOM), self.on_odom, self.input_qos,
                                 raw=True)
        self.finish_setup()
        if self.lockstep:
            self.time_from_odom()
        else:
            self.create_timer(float(self.values['watchdog_period']), self.watchdog)

    def validate(self, config: Config, values: dict[str, Any]) -> None:
        """Refuse what the core controller refuses."""
        DynamicController(config.dynamic, config.robot)

    def configure(self, config: Config, values: dict[str, Any], initial: bool) -> None:
        """Swap in the new gains; the V_c derivative filter keeps its state."""
        if self.controller is None:
            self.controller = DynamicController(config.dynamic, config.robot)
        else:
            self.controller.params = config.dynamic
            self.controller.robot = config.robot
        if not initial:
            self.cmd_in.timeout = float(values['cmd_vel_timeout'])
            self.odom_in.timeout = float(values['odom_timeout'])

    # -- inputs

    def on_cmd(self, data: bytes) -> None:
        """Store the command (a raw Twist[Stamped]); step (realtime) or try the lockstep pair."""
        try:
            stamp, values = read_twist(data, self.stamped)
            if stamp is None:   # a plain Twist: the pair's stamp (lockstep) or now
                stamp = ((self.odom[0] if self.odom is not None else 0) if self.lockstep
                         else self.now_ns())
            self.cmd_in.check_stamp(stamp, allow_equal=self.lockstep)
        except BadInput as exc:
            self.cmd_in.reject(exc)
            return
        self.cmd_in.accept(stamp, self.now_ns())
        self.cmd = (stamp, values)
        if self.braking:
            self._end_brake()
        if self.lockstep:
            self._lockstep_try()
        elif self.odom is not None and self.odom_in.state(self.now_ns()) != 'stale':
            self._step(stamp, self.odom[0])

    def on_odom(self, data: bytes) -> None:
        """Store the measured velocities of a raw Odometry (lockstep: try the pair)."""
        try:
            stamp, values = read_odometry(data)
            self.odom_in.check_stamp(stamp, allow_equal=self.lockstep)
        except BadInput as exc:
            self.odom_in.reject(exc)
            return
        self.odom_in.accept(stamp, self.now_ns())
        self.odom = (stamp, values)
        if self.lockstep:
            self.follow_odom_time(stamp)
            self._lockstep_try(resend=True)
        elif self.braking:
            self._brake_step()

    def _lockstep_try(self, resend: bool = False) -> None:
        """Step on a new matching pair; answer a repeated /odom (the plant re-sent t_k) again."""
        if not self.active:
            return
        if self.odom is None or self.cmd is None or self.odom[0] != self.cmd[0]:
            return
        stamp = self.odom[0]
        if stamp == self.last_pair_ns:
            if resend and self.last_torque is not None:
                self.torque_pub.publish(self.last_torque)
                self.state_pub.publish(self.last_state)
        elif self.last_pair_ns is None or stamp > self.last_pair_ns:
            self._step(stamp, stamp)

    # -- control

    def _step(self, stamp: int, odom_stamp: int,
              command: tuple[float, float] | None = None) -> None:
        """One torque-law step with ``command`` (default: the last /cmd_vel) and /odom."""
        if not self.active:
            return
        assert self.odom is not None and self.controller is not None
        if command is None:
            assert self.cmd is not None
            command = self.cmd[1]
        v_c, omega_c = command
        v, omega = self.odom[1][3], self.odom[1][4]
        dt = (ns_to_seconds(stamp - self.last_step_ns) if self.last_step_ns is not None
              else self.config.scenario.dt)
        if dt <= 0.0:
            return
        out = self.controller.step(ns_to_seconds(stamp), dt, v_c, omega_c, v, omega)
        state = (out.s3, out.s4, out.v_c_dot, out.omega_c_dot, out.tau_r, out.tau_l)
        self.last_step_ns = stamp
        self.last_pair_ns = odom_stamp
        if not all(map(math.isfinite, state)):
            self.nan_outputs += 1
            self.controller.reset()
            self.last_step_ns = None
            self._publish_zero_torques(odom_stamp)
            return
        self.steps += 1
        if not self.braking:
            self.watchdog_active = False
        if out.saturated:
            self.saturated_steps += 1
        self.last_torque = self._torque_wire.fill((out.tau_r, out.tau_l), odom_stamp)
        self.last_state = self._state_wire.fill(state, odom_stamp)
        self.torque_pub.publish(self.last_torque)
        self.state_pub.publish(self.last_state)

    def watchdog(self) -> None:
        """Brake (stale /cmd_vel, fresh /odom) or zero the torques (stale /odom)."""
        if not self.active:
            return
        now = self.now_ns()
        odom_stale = self.odom_in.state(now) == 'stale'
        cmd_stale = self.cmd_in.state(now) == 'stale'
        if not (odom_stale or cmd_stale):
            return
        assert self.controller is not None
        if odom_stale or self.odom is None:
            if not self.watchdog_active or self.braking:
                stale = [m.topic for m in (self.cmd_in, self.odom_in) if m.state(now) == 'stale']
                self.get_logger().warning(f'{", ".join(stale)} stale: zero torque demand')
                self.braking = False
                self.watchdog_active = True
                self.publish_diagnostics()
            self.controller.reset()
            self.last_step_ns = None
            self.zero_commands += 1
            stamp = self.odom[0] if self.odom is not None else now
            self._publish_zero_torques(stamp)
            return
        if not self.braking:
            self.get_logger().warning(f'{self.cmd_in.topic} stale: braking to zero velocity')
            self.braking = True
            self.watchdog_active = True
            self.controller.reset()   # V_c' = 0: the filter restarts from V_c = (0, 0)
            self.last_step_ns = None
            self._brake_step()
            self.publish_diagnostics()

    def _brake_step(self) -> None:
        """Run the torque law with V_c = (0, 0) on the latest /odom."""
        assert self.odom is not None
        stamp = self.odom[0]
        if self.last_step_ns is not None and stamp <= self.last_step_ns:
            return   # no new /odom since the last brake step
        self.brake_steps += 1
        self._step(stamp, stamp, (0.0, 0.0))

    def reset_control(self) -> None:
        """Forget the controller, the inputs' last values and the step state."""
        self.controller = None
        self.cmd = self.odom = None
        self.last_step_ns = self.last_pair_ns = None
        self.last_torque = self.last_state = None
        self.watchdog_active = self.braking = False

    def publish_zero(self) -> None:
        """Command zero torques once (on deactivation), stamped as the latest /odom."""
        self._publish_zero_torques(self.odom[0] if self.odom is not None else self.now_ns())

    def _publish_zero_torques(self, stamp: int) -> None:
        """Publish torques (0, 0) [N*m] labelled with ``stamp`` [ns]."""
        self.torque_pub.publish(self._torque_wire.fill((0.0, 0.0), stamp))

    def _end_brake(self) -> None:
        """Stop braking on a fresh /cmd_vel; the derivative filter restarts from it."""
        assert self.controller is not None
        self.braking = False
        self.controller.reset()
        self.last_step_ns = None
        self.get_logger().info(f'{self.cmd_in.topic} fresh again: braking ended')

    def diagnostic_status(self, now_ns: int) -> tuple[Any, str, list[KeyValue]]:
        """Report the inputs, the watchdog and the torque saturation."""
        level, problems, values = inputs_status((self.cmd_in, self.odom_in), now_ns,
                                                self.lockstep)
        values += self.lifecycle_key_values()
        if not self.active:
            return level, f'{self.lifecycle_state}: no torques', values
        cmd, odom = self.cmd_in.topic, self.odom_in.topic
        odom_stale = f'{odom} stale: zero command' in problems
        for i, text in enumerate(problems):
            if text == f'{cmd} stale: zero command':
                problems[i] = (f'{cmd} stale: zero torque' if odom_stale or self.odom is None
                               else f'{cmd} stale: braking to zero velocity')
            elif text == f'{odom} stale: zero command':
                problems[i] = f'{odom} stale: zero torque'
        if self.saturated_steps:
            level = max(level, DiagnosticStatus.WARN)
            problems.append(f'torque limited on {self.saturated_steps} steps')
        if self.nan_outputs:
            level = max(level, DiagnosticStatus.ERROR)
            problems.append(f'{self.nan_outputs} non-finite torques replaced by zero')
        watchdog = ('disabled' if self.lockstep else 'brake' if self.braking
                    else 'zero torque' if self.watchdog_active else 'armed')
        values += [KeyValue(key='watchdog', value=watchdog),
                   KeyValue(key='steps', value=str(self.steps)),
                   KeyValue(key='brake steps', value=str(self.brake_steps)),
                   KeyValue(key='saturated steps', value=str(self.saturated_steps)),
                   KeyValue(key='zero commands', value=str(self.zero_commands))]
        return level, '; '.join(problems) or 'tracking', values


def main(args: list[str] | None = None) -> int:
    """Run the dynamic controller node."""
    return run_node(DynamicControllerNode, args)


if __name__ == '__main__':
    sys.exit(main())
