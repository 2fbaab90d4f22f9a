"""
Trajectory generator node: ``/reference`` (nav_msgs/Odometry) and ``/reference_path``.

Topics (names remappable):

- pub ``/reference`` (nav_msgs/Odometry, reliable, volatile, depth 1000): reference pose
  (x_r [m], y_r [m], theta_r [rad] as a quaternion) in ``frame_id`` and the feed-forward
  v_r [m/s] (``twist.linear.x``) and omega_r [rad/s] (``twist.angular.z``);
- pub ``/reference_path`` (nav_msgs/Path, reliable, transient local, depth 1): the whole
  path over ``scenario.duration`` every ``path_step`` seconds, for RViz and Foxglove;
- sub ``/clock`` (rosgraph_msgs/Clock, reliable, volatile, depth 1000), lockstep only;
- pub ``/diagnostics`` (diagnostic_msgs/DiagnosticArray, reliable, depth 10).

The trajectory is ``scenario.trajectory`` in the ``scenario.reference`` form, with
``scenario.v_r`` and ``scenario.omega_r``. Realtime: a timer at ``rate`` publishes the
reference at t = now - ``start_time`` (0: when the node starts; -1: wait until it is set)
from t = 0 to ``scenario.duration`` (then it stops, and the controller's watchdog stops the
robot). Lockstep: the reference of each ``/clock`` tick, stamped with the tick, at t = the
tick; the reference of the predicted next tick is sent one tick ahead.
"""

from __future__ import annotations

import sys
from typing import Any, Dict, List, Optional, Tuple

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from fsmc_ros.core.params import Config
from fsmc_ros.core.simulation import step_count
from fsmc_ros.core.trajectory import Trajectory, trajectory_from_scenario
from fsmc_ros import topics as tp
from fsmc_ros.nodes.base import FsmcNode, NodeParam
from fsmc_ros.nodes.messages import (make_odometry, ns_to_seconds, ns_to_stamp, seconds_to_ns,
                                     stamp_to_ns, yaw_to_quaternion)
from fsmc_ros.nodes.process import run_node
from fsmc_ros.nodes.qos import CLOCK_QOS, DATA_QOS, LATCHED_QOS
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
from rosgraph_msgs.msg import Clock as ClockMsg

MAX_PATH_POSES = 20000


def node_params() -> Dict[str, NodeParam]:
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
    }


class TrajectoryGeneratorNode(FsmcNode):
    """Evaluate the core trajectory on a timer (realtime) or per /clock tick (lockstep)."""

    NODE_NAME = 'trajectory_generator'
    SECTIONS = ('scenario',)

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(node_params(), **kwargs)
        self.trajectory: Optional[Trajectory] = None
        self.start_ns: Optional[int] = None
        self.published = 0
        self.finished = False
        self.last_tick_ns: Optional[int] = None
        self.sent: Dict[int, Odometry] = {}   # lockstep: references of t_k and t_k+1
        self.ref_pub = self.create_publisher(Odometry, tp.relative(tp.REFERENCE), DATA_QOS)
        self.path_pub = self.create_publisher(Path, tp.relative(tp.REFERENCE_PATH), LATCHED_QOS)
        self.finish_setup()
        if self.lockstep:
            self.create_subscription(ClockMsg, tp.CLOCK, self.on_clock, CLOCK_QOS)
        else:
            self.create_timer(1.0 / float(self.values['rate']), self.tick)

    def validate(self, config: Config, values: Dict[str, Any]) -> None:
        """Refuse a scenario the core cannot build a trajectory of."""
        trajectory_from_scenario(config.scenario)

    def configure(self, config: Config, values: Dict[str, Any], initial: bool) -> None:
        """Build the trajectory and publish its path."""
        self.trajectory = trajectory_from_scenario(config.scenario)
        if not initial and values['start_time'] != self.values['start_time']:
            self.start_ns = None
            self.finished = False
        self.path_pub.publish(self._path(config, values))
        if not initial:
            self.get_logger().info(f'reference now {self.trajectory.describe()}')

    def _path(self, config: Config, values: Dict[str, Any]) -> Path:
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

    def _reference(self, stamp_ns: int, t: float) -> Odometry:
        assert self.trajectory is not None
        ref = self.trajectory.evaluate(t)
        return make_odometry(stamp_ns, self.values['frame_id'], self.values['child_frame_id'],
                             ref.x_r, ref.y_r, ref.theta_r, ref.v_r, ref.omega_r)

    def on_clock(self, msg: ClockMsg) -> None:
        """
        Lockstep: make sure the reference of the tick is out, and send the next one ahead.

        The next tick is predicted from the last step (t_k + (t_k - t_{k-1})); sending its
        reference now takes the generator off the critical path of the step. A wrong
        prediction costs nothing: the reference of every tick is sent when it arrives if it
        was not sent before. A repeated tick (the plant re-sent t_k) repeats both.
        """
        stamp = stamp_to_ns(msg.clock)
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
        t = (now - self.start_ns) / 1e9
        if t < 0.0 or self.finished:
            return
        if t > self.config.scenario.duration:
            self.finished = True
            self.get_logger().info('trajectory finished')
            return
        self.published += 1
        self.ref_pub.publish(self._reference(now, t))

    def diagnostic_status(self, now_ns: int) -> Tuple[Any, str, List[KeyValue]]:
        """Report the trajectory and the progress of the run."""
        assert self.trajectory is not None
        if self.lockstep:
            run = 'lockstep'
        elif self.finished:
            run = 'finished'
        elif self.start_ns is None or now_ns < self.start_ns:
            run = 'waiting for start'
        else:
            run = 'running'
        values = [KeyValue(key='trajectory', value=self.trajectory.describe()),
                  KeyValue(key='run', value=run),
                  KeyValue(key='published', value=str(self.published))]
        return DiagnosticStatus.OK, run, values


def main(args: Optional[List[str]] = None) -> int:
    """Run the trajectory generator node."""
    return run_node(TrajectoryGeneratorNode, args)


if __name__ == '__main__':
    sys.exit(main())
