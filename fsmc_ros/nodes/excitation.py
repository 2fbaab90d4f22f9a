"""
Excitation node: a seeded, safe identification sequence on ``/cmd_vel`` for ``fsmc identify``.

Publishes :class:`fsmc_ros.core.excitation.Excitation` (steps, then a chirp, in v and
omega within ``v_max``, ``omega_max``) at ``rate`` once the first ``/odom`` arrives, and
stops with a zero command and the end of the process when the sequence ends, when
``/odom`` is older than ``odom_timeout``, or when the base leaves the circle of ``radius``
around where it started. Record ``/odom`` and ``/cmd_vel`` meanwhile (``recorder``), then
``fsmc identify BAG``.

ROS parameters: v_max [m/s], omega_max [rad/s], duration [s], seed, step [s], radius [m],
odom_timeout [s], rate [Hz], use_stamped_cmd_vel, frame_id (all read-only).
"""

from __future__ import annotations

import math
import sys
from typing import Any

from fsmc_ros import topics as tp
from fsmc_ros.core.excitation import Excitation
from fsmc_ros.nodes.base import FsmcNode, NodeParam
from fsmc_ros.nodes.messages import BadInput, ns_to_stamp, odometry_to_floats
from fsmc_ros.nodes.process import run_node
from fsmc_ros.nodes.qos import DATA_QOS, LATEST_QOS
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry


def node_params() -> dict[str, NodeParam]:
    """Parameters of the excitation node."""
    return {
        'v_max': NodeParam(0.2, 'largest |v| of the sequence', 'm/s', 0.0, 5.0, lo_open=True,
                           read_only=True),
        'omega_max': NodeParam(0.8, 'largest |omega| of the sequence', 'rad/s', 0.0, 10.0,
                               lo_open=True, read_only=True),
        'duration': NodeParam(60.0, 'length of the sequence', 's', 1.0, 3600.0,
                              read_only=True),
        'seed': NodeParam(0, 'seed of the step levels', '', 0, 2 ** 31 - 1, read_only=True),
        'step': NodeParam(2.0, 'length of each step', 's', 0.1, 60.0, read_only=True),
        'radius': NodeParam(1.5, 'stop when the base leaves this circle around its start',
                            'm', 0.0, 100.0, lo_open=True, read_only=True),
        'odom_timeout': NodeParam(0.25, 'stop when /odom is older than this', 's', 0.0, 10.0,
                                  lo_open=True, read_only=True),
        'rate': NodeParam(50.0, 'command rate', 'Hz', 1.0, 1000.0, read_only=True),
        'use_stamped_cmd_vel': NodeParam(True, 'publish TwistStamped (true) or Twist',
                                         read_only=True),
        'frame_id': NodeParam('base_link', 'frame_id of the TwistStamped command',
                              read_only=True),
    }


class ExcitationNode(FsmcNode):
    """Publish the identification sequence, with watchdogs on /odom (age, radius)."""

    NODE_NAME = 'excitation'
    GRAPH_NODE = False

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(node_params(), **kwargs)
        v = self.values
        self.sequence = Excitation(v_max=float(v['v_max']), omega_max=float(v['omega_max']),
                                   duration=float(v['duration']), seed=int(v['seed']),
                                   step_s=float(v['step']))
        self.stamped = bool(v['use_stamped_cmd_vel'])
        self.cmd_pub = self.create_publisher(TwistStamped if self.stamped else Twist,
                                             tp.relative(tp.CMD_VEL), DATA_QOS)
        self.create_subscription(Odometry, tp.relative(tp.ODOM), self.on_odom, LATEST_QOS)
        self.start_ns: int | None = None
        self.origin: tuple[float, float] | None = None
        self.last_odom_ns: int | None = None
        self.position = (0.0, 0.0)
        self.stop_reason = ''
        self.create_timer(1.0 / float(v['rate']), self.on_timer, clock=self.steady_clock)
        self.finish_setup()

    def configure(self, config: Any, values: dict[str, Any], initial: bool) -> None:
        """Nothing to rebuild: every parameter is read-only."""

    def on_odom(self, msg: Odometry) -> None:
        """Record the latest position; the first one is the centre of the radius."""
        try:
            x, y, _, _, _ = odometry_to_floats(msg)
        except BadInput:
            return
        self.position = (x, y)
        self.last_odom_ns = self.steady_clock.now().nanoseconds
        if self.origin is None:
            self.origin = (x, y)

    def _publish(self, v: float, omega: float, now_ns: int) -> None:
        if self.stamped:
            msg = TwistStamped()
            msg.header.stamp = ns_to_stamp(self.get_clock().now().nanoseconds)
            msg.header.frame_id = str(self.values['frame_id'])
            twist = msg.twist
        else:
            msg = twist = Twist()
        twist.linear.x, twist.angular.z = float(v), float(omega)
        self.cmd_pub.publish(msg)

    def _stop(self, reason: str, now_ns: int) -> None:
        self._publish(0.0, 0.0, now_ns)
        self.stop_reason = reason
        self.exit_requested = True

    def on_timer(self) -> None:
        """Publish the command due now, or stop (zero) when a watchdog trips."""
        now = self.steady_clock.now().nanoseconds
        if self.exit_requested:
            return
        if self.last_odom_ns is None:
            self._publish(0.0, 0.0, now)   # waiting for /odom: hold the base
            return
        if now - self.last_odom_ns > float(self.values['odom_timeout']) * 1e9:
            self._stop('/odom is stale', now)
            return
        ox, oy = self.origin or self.position
        if math.hypot(self.position[0] - ox, self.position[1] - oy) > float(
                self.values['radius']):
            self._stop(f'the base left the {self.values["radius"]:g} m radius', now)
            return
        if self.start_ns is None:
            self.start_ns = now
        t = (now - self.start_ns) * 1e-9
        if t >= self.sequence.duration:
            self._stop('', now)
            return
        self._publish(*self.sequence.command(t), now)

    def finish(self) -> int:
        """Send a last zero command; report a watchdog stop (exit 1)."""
        self._publish(0.0, 0.0, 0)
        if self.stop_reason:
            print(f'excitation: stopped: {self.stop_reason}', file=sys.stderr)
            return 1
        return 0


def main(args: list[str] | None = None) -> int:
    """Console entry point: ``excitation --ros-args -p v_max:=0.2 -p radius:=1.5 ...``."""
    return run_node(ExcitationNode, args=args, prog='excitation')


if __name__ == '__main__':
    sys.exit(main())
