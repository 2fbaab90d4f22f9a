"""
A robot's graph as a supervised calibration sees it: a link node and helper processes.

:class:`RobotLink` is an in-process node on the robot's odometry and command topics (any
names: ``/odom``, ``/cmd_vel`` or a driver's): the latest odometry and its age, whether the
base is at rest, commands (TwistStamped or Twist), a zero command, a drive to a pose at low
speed, and parameters of other nodes through their services. :func:`node_process` starts
one of the package's nodes (recorder, trajectory_generator, kinematic_controller) as its
own OS process on the same domain, :func:`run_plant_only` the simulated plant alone as a
stand-in robot (``fsmc bringup --plant-only``).
"""

from __future__ import annotations

import contextlib
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any
from collections.abc import Callable, Iterator, Sequence

from fsmc_ros.graph.plan import GraphError, SIGINT_TIMEOUT
from fsmc_ros.graph.processes import check_alive, stop_processes

REST_V = 0.02       # [m/s] |v| below this is at rest
REST_OMEGA = 0.05   # [rad/s] |omega| below this is at rest
CONTROL_PERIOD = 0.02   # [s] command period of the link's own loops (drive_to, hold)


def domain_id() -> int:
    """Return the ROS domain of this process's environment (0 when unset)."""
    value = os.environ.get('ROS_DOMAIN_ID', '').strip()
    return int(value) if value.isdigit() else 0


def wrap(angle: float) -> float:
    """Wrap an angle [rad] into (-pi, pi]."""
    return math.atan2(math.sin(angle), math.cos(angle))


class RobotLink:
    """An in-process node on the robot's odometry and command topics."""

    def __init__(self, odom_topic: str = '/odom', cmd_topic: str = '/cmd_vel',
                 stamped: bool = True, name: str = 'fsmc_calibrate') -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rclpy.signals import SignalHandlerOptions
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import Twist, TwistStamped
        from nav_msgs.msg import Odometry
        from fsmc_ros import topics as tp
        from rclpy.executors import SingleThreadedExecutor
        from fsmc_ros.nodes.process import keep_discovery_local
        from fsmc_ros.nodes.qos import DATA_QOS
        keep_discovery_local()
        self.context = Context()
        # args=[]: not this process's command line (its -p, --remap are not ROS arguments)
        rclpy.init(args=[], context=self.context, domain_id=domain_id(),
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(name, context=self.context)
        # (not the events executor: 50 messages a second need no speed, and it wants a
        # stderr with a file descriptor)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.odom_topic, self.cmd_topic, self.stamped = odom_topic, cmd_topic, stamped
        # best effort matches a reliable and a best-effort odometry publisher alike
        self.node.create_subscription(Odometry, odom_topic, self._on_odom, QoSProfile(
            depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
        self._twist_type = TwistStamped if stamped else Twist
        self.cmd_pub = self.node.create_publisher(self._twist_type, cmd_topic, DATA_QOS)
        self.recorder_counts: dict[str, int] = {}
        self.node.create_subscription(DiagnosticArray, tp.RECORDER_COUNTS, self._on_counts, 10)
        self.pose: tuple[float, float, float] | None = None
        self.velocity = (0.0, 0.0)
        self.odom_count = 0
        self.stamp_ns = 0             # [ns] header stamp of the last /odom
        self.last_odom = -math.inf    # [s] time.monotonic() of the last /odom
        self._motion: list[tuple[float, float, float]] = []   # (monotonic, |v|, |omega|)

    # -- input

    def _on_odom(self, msg: Any) -> None:
        from fsmc_ros.nodes.messages import BadInput, odometry_to_floats
        try:
            x, y, theta, v, omega = odometry_to_floats(msg)
        except BadInput:
            return
        self.pose, self.velocity = (x, y, theta), (v, omega)
        self.stamp_ns = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
        self.odom_count += 1
        self.last_odom = time.monotonic()
        self._motion.append((self.last_odom, abs(v), abs(omega)))
        if len(self._motion) > 1000:
            del self._motion[:500]

    def _on_counts(self, msg: Any) -> None:
        for status in msg.status:
            if status.name == 'recorder':
                self.recorder_counts = {kv.key[:-len(' messages')]: int(kv.value)
                                        for kv in status.values
                                        if kv.key.endswith(' messages')}

    def spin(self, seconds: float) -> None:
        """Process callbacks for ``seconds`` [s]."""
        from fsmc_ros.nodes.process import spin_for
        spin_for(self.executor, seconds, 0.01)

    def odom_age(self) -> float:
        """Seconds since the last odometry message (inf before the first)."""
        return time.monotonic() - self.last_odom

    def wait_for_odom(self, timeout: float) -> bool:
        """Spin until a first odometry message arrives; return whether one did."""
        deadline = time.monotonic() + timeout
        while self.odom_count == 0:
            if time.monotonic() > deadline:
                return False
            self.spin(0.05)
        return True

    def peak_motion(self, seconds: float) -> tuple[float, float]:
        """Spin ``seconds`` [s]; return the peak |v| [m/s], |omega| [rad/s] seen meanwhile."""
        start = time.monotonic()
        self.spin(seconds)
        seen = [(v, w) for t, v, w in self._motion if t >= start] or [(
            abs(self.velocity[0]), abs(self.velocity[1]))]
        return max(v for v, _ in seen), max(w for _, w in seen)

    def distance_from(self, xy: tuple[float, float]) -> float:
        """Distance [m] of the latest odometry position from ``xy``."""
        assert self.pose is not None
        return math.hypot(self.pose[0] - xy[0], self.pose[1] - xy[1])

    # -- output

    def wait_for_new_odom(self, count: int, timeout: float) -> bool:
        """Spin until more than ``count`` odometry messages have arrived (False on timeout)."""
        deadline = time.monotonic() + timeout
        while self.odom_count <= count:
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            self.executor.spin_once(timeout_sec=min(left, 0.005))
        return True

    def send(self, v: float, omega: float, stamp_ns: int | None = None) -> None:
        """
        Publish one command (v [m/s], omega [rad/s]), stamped now or ``stamp_ns``.

        A command computed from an odometry message carries its stamp, as the lockstep
        controller's do: a log then says which state each command answers.
        """
        from fsmc_ros.nodes.messages import ns_to_stamp
        msg = self._twist_type()
        twist = msg
        if self.stamped:
            msg.header.stamp = (self.node.get_clock().now().to_msg() if stamp_ns is None
                                else ns_to_stamp(stamp_ns))
            msg.header.frame_id = 'base_link'
            twist = msg.twist
        twist.linear.x, twist.angular.z = float(v), float(omega)
        self.cmd_pub.publish(msg)

    def hold(self, seconds: float) -> None:
        """Publish a zero command every control period for ``seconds`` [s]."""
        deadline = time.monotonic() + seconds
        while True:
            self.send(0.0, 0.0)
            if time.monotonic() >= deadline:
                return
            self.spin(CONTROL_PERIOD)

    def command_subscribers(self) -> int:
        """Return the subscriptions the command publisher has matched."""
        return int(self.cmd_pub.get_subscription_count())

    def drive_to(self, goal: tuple[float, float, float], v_max: float, omega_max: float,
                 guard: Callable[[], str | None], tolerance: tuple[float, float] = (0.02, 0.03),
                 timeout: float = 120.0, icr_offset: float = 0.0) -> tuple[float, float]:
        """
        Drive at low speed to the pose ``goal`` (x, y, theta) and stop; return the errors left.

        Turn towards the goal point (or away from it, driving backwards, when it is behind),
        drive there with the heading held on it, then turn to ``theta``: proportional laws
        within ``v_max``, ``omega_max``, with a minimum turn rate so that a base that sticks
        at small rates still turns. The point driven is the centre of rotation,
        ``icr_offset`` [m] ahead of the axle (a skid steer's, ``base.icr_offset``), which a
        turn in place does not move. ``guard()`` is asked every period and returns a reason
        to stop (stale odometry, out of bounds), or None. Raises :class:`GraphError` with
        that reason, or when ``timeout`` [s] passes; the base gets a zero command first.
        """
        tol_xy, tol_th = tolerance
        deadline = time.monotonic() + timeout
        omega_min = min(0.15, omega_max)
        settled = 0
        # position, then heading; a skid steer's turn in place moves its axle sideways, so
        # the position is driven again (at most twice) only if that moved it well out
        heading, returns = False, 0
        while True:
            reason = guard()
            if reason is None and time.monotonic() > deadline:
                reason = f'the drive to the start pose took longer than {timeout:g} s'
            if reason is not None:
                self.hold(0.2)
                raise GraphError(reason)
            assert self.pose is not None
            x, y, theta = self.pose
            dx = goal[0] + icr_offset * math.cos(goal[2]) - x - icr_offset * math.cos(theta)
            dy = goal[1] + icr_offset * math.sin(goal[2]) - y - icr_offset * math.sin(theta)
            dist = math.hypot(dx, dy)
            if heading and dist > 5.0 * tol_xy and returns < 2:
                heading, returns = False, returns + 1
            v = omega = 0.0
            if not heading and dist > tol_xy:
                bearing = wrap(math.atan2(dy, dx) - theta)
                back = abs(bearing) > 0.5 * math.pi
                err = wrap(bearing - math.pi) if back else bearing
                if abs(err) > 0.3 and dist > 2.0 * tol_xy:   # turn in place first
                    omega = math.copysign(max(omega_min, min(omega_max, 1.5 * abs(err))), err)
                else:
                    v = min(v_max, 0.8 * dist + 0.02) * math.cos(err) * (-1.0 if back else 1.0)
                    omega = max(-omega_max, min(omega_max, 2.0 * err))
                settled = 0
            else:
                heading = True
                err = wrap(goal[2] - theta)
                if abs(err) > tol_th:
                    omega = math.copysign(max(omega_min, min(omega_max, 1.5 * abs(err))), err)
                    settled = 0
                else:
                    settled += 1
                    if settled >= 10 and abs(self.velocity[0]) < REST_V and \
                            abs(self.velocity[1]) < REST_OMEGA:
                        self.hold(0.2)
                        return math.hypot(goal[0] - x, goal[1] - y), abs(err)
            self.send(v, omega)
            self.spin(CONTROL_PERIOD)

    # -- other nodes

    def set_parameter(self, node_name: str, name: str, value: Any,
                      timeout: float = 10.0) -> None:
        """Set one parameter of a node through its service; raise GraphError if refused."""
        from rclpy.parameter_client import AsyncParameterClient
        client = AsyncParameterClient(self.node, node_name)
        deadline = time.monotonic() + timeout
        while not client.wait_for_services(timeout_sec=0.05):
            if time.monotonic() > deadline:
                raise GraphError(f'{node_name}: parameter service not available')
            self.spin(0.01)
        from fsmc_ros.graph.collector import set_node_parameter
        set_node_parameter(self.executor, client, node_name, name, value, deadline)

    def node_names(self) -> set[str]:
        """Return the names of the nodes this process sees on the graph."""
        return {n for n, _ in self.node.get_node_names_and_namespaces()}

    def close(self) -> None:
        """Destroy the node and shut its context down."""
        import rclpy
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def node_process(name: str, log: Path, ros_args: Sequence[str],
                 python: str = sys.executable) -> subprocess.Popen:
    """
    Start the package's node ``name`` (``python -m fsmc_ros.nodes.<name> --ros-args ...``).

    In its own session (a Ctrl-C on this terminal reaches this process only, which stops the
    node in order), on this process's domain, discovery on loopback unless set, output to
    ``log``.
    """
    from fsmc_ros.nodes.process import localhost_env
    env = localhost_env()
    env.setdefault('PYTHONUNBUFFERED', '1')
    out = open(log, 'wb')
    try:
        return subprocess.Popen([python, '-m', f'fsmc_ros.nodes.{name}', '--ros-args',
                                 *ros_args], env=env, stdout=out, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, start_new_session=True)
    finally:
        out.close()


def stop_nodes(procs: dict[str, subprocess.Popen],
               sigint_timeout: float = SIGINT_TIMEOUT) -> dict[str, int | None]:
    """Stop node processes (SIGINT, then SIGTERM, then SIGKILL); return their exit codes."""
    return stop_processes(procs, sigint_timeout)


def plant_params(config: Any, directory: Path) -> Path:
    """Write the parameters file of the simulated plant alone, in realtime from its start."""
    from fsmc_ros.core.config import render_yaml
    text = render_yaml(config, 'fsmc bringup --plant-only: the simulated plant alone')
    text += ('simulated_plant:\n  ros__parameters:\n    mode: realtime\n'
             '    start_time: 0.0\n')
    path = directory / 'plant.yaml'
    path.write_text(text, encoding='utf-8')
    return path


def run_plant_only(config: Any, log_dir: str | None = None, duration: float | None = None,
                   on_ready: Callable[[], None] | None = None) -> int:
    """
    Run ``simulated_plant`` alone in realtime, as a robot's driver: /cmd_vel in, /odom out.

    Until SIGINT or SIGTERM (or ``duration`` [s] of wall time); return its exit code. Raises
    :class:`GraphError` if it dies or never publishes.
    """
    import tempfile
    logs = Path(log_dir or tempfile.mkdtemp(prefix='fsmc_plant_'))
    logs.mkdir(parents=True, exist_ok=True)
    # both stop it (also where a shell started it in the background, SIGINT ignored)
    with interrupt_on_stop_signals():
        return _run_plant_only(config, logs, duration, on_ready)


def _run_plant_only(config: Any, logs: Path, duration: float | None,
                    on_ready: Callable[[], None] | None) -> int:
    """Run :func:`run_plant_only`'s node until KeyboardInterrupt or ``duration``."""
    params = plant_params(config, logs)
    procs = {'simulated_plant': node_process('simulated_plant', logs / 'simulated_plant.log',
                                             ['--params-file', str(params)])}
    codes: dict[str, int | None] = {}
    try:
        link = RobotLink(name='fsmc_plant_only')
        try:
            deadline = time.monotonic() + 60.0
            while link.odom_count == 0:
                check_alive(procs, logs)
                if time.monotonic() > deadline:
                    raise GraphError('simulated_plant never published /odom')
                link.spin(0.05)
        finally:
            link.close()
        if on_ready is not None:
            on_ready()
        end = math.inf if duration is None else time.monotonic() + duration
        while time.monotonic() < end:
            check_alive(procs, logs)
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass
    finally:
        codes = stop_nodes(procs)
    code = codes.get('simulated_plant')
    return 0 if code in (0, None, -signal.SIGINT) else int(code)


@contextlib.contextmanager
def interrupt_on_stop_signals() -> Iterator[list[int]]:
    """
    Make SIGINT and SIGTERM raise KeyboardInterrupt meanwhile; yield the signals received.

    A command that moves a robot stops it on either (a supervisor's SIGTERM as much as
    Ctrl-C), also where a shell started it in the background with SIGINT ignored (Python
    then installs no KeyboardInterrupt). The previous handlers come back after (one set
    from C, which Python reports as None, is left as it is).
    """
    received: list[int] = []

    def stop(signum: int, _frame: Any) -> None:
        received.append(signum)
        raise KeyboardInterrupt

    previous = {sig: signal.signal(sig, stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield received
    finally:
        for sig, handler in previous.items():
            if handler is not None:
                signal.signal(sig, handler)
