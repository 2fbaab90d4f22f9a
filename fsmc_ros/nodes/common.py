"""
Helpers shared by the fsmc_ros nodes: parameters, QoS, message <-> float conversions, watchdog.

Nothing here computes control: it declares the parameters of :mod:`fsmc_ros.core.params` as
ROS parameters with descriptors, validates every change by building a candidate ``Config``,
checks inputs (NaN/inf, stamp order, sizes), tracks input age for the watchdogs and publishes
``/diagnostics``.

Labelled arrays. Every ``std_msgs/Float64MultiArray`` published by the package has one
dimension whose ``label`` lists the fields in data order, comma-separated, then ``@`` and the
stamp of the state the values belong to as ``<sec>.<nanosec, 9 digits>``, e.g.
``tau_r,tau_l@12.345000000``. A plain consumer reads ``data`` and ignores the label; the graph
uses the stamp for the lockstep handshake (the plant accepts the torques computed from the
state it last published) and for time series of ``~/state``.

QoS (all KEEP_LAST):

============================  ===========  ===============  =====
profile                       reliability  durability       depth
============================  ===========  ===============  =====
``DATA_QOS`` (odom, cmd...)   reliable     volatile         1000
``LATEST_QOS`` (realtime in)  reliable     volatile         1
``STATE_QOS`` (~/state)       reliable     volatile         1000
``LATCHED_QOS`` (paths)       reliable     transient local  1
``CLOCK_QOS`` (/clock)        reliable     volatile         1000
``DIAGNOSTICS_QOS``           reliable     volatile         10
============================  ===========  ===============  =====

The publishers' depth is what a lagging reliable reader can fall behind without loss: a
KEEP_LAST writer whose history is full drops its oldest sample even when a reader has not
acknowledged it (Fast DDS first blocks ``publish`` up to ``max_blocking_time``, 100 ms, per
sample). With depth 10 the recorder of a 1 kHz lockstep run lost samples and slowed the
graph each time it fell 10 samples behind; 1000 samples are about 4 s of a lockstep run at
dt = 1 ms.
"""

from __future__ import annotations

import dataclasses
import math
import os
import signal
import sys
from typing import Any, Callable, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from fsmc_ros.core.config import ConfigError, config_from_flat, flatten, load_config
from fsmc_ros.core.config import parameter_specs
from fsmc_ros.core.params import Config, range_text
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import Float64MultiArray, MultiArrayDimension


def reliable_qos(depth: int, latched: bool = False) -> QoSProfile:
    """Reliable keep-last QoS of ``depth``; ``latched`` keeps it for late joiners."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                  else DurabilityPolicy.VOLATILE))


DATA_QOS = reliable_qos(1000)
STATE_QOS = reliable_qos(1000)
LATCHED_QOS = reliable_qos(1, latched=True)
CLOCK_QOS = reliable_qos(1000)
DIAGNOSTICS_QOS = reliable_qos(10)
# Inputs of a realtime node keep only the newest sample: a controller that fell behind
# acts on the latest state instead of working through a backlog of old ones. Lockstep needs
# every sample (DATA_QOS).
LATEST_QOS = reliable_qos(1)

MODES = ('realtime', 'lockstep')
NS_PER_S = 1_000_000_000


# --------------------------------------------------------------------------- environment

def localhost_env(env: Optional[Mapping[str, str]] = None) -> Dict[str, str]:
    """Copy of ``env`` (default os.environ) with DDS discovery kept on loopback unless set."""
    out = dict(os.environ if env is None else env)
    out.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    return out


def keep_discovery_local() -> None:
    """Set ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` in this process unless the user set it."""
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


def run_node(node_class: Callable[[], Node], args: Optional[List[str]] = None) -> int:
    """
    Run one node until SIGINT or SIGTERM: the Jazzy ``main()`` idiom; return the exit code.

    The signal handlers only set a flag; the spin loop (0.1 s timeout) sees it, then the node
    is destroyed and the context shut down outside any callback, so a signal arriving in the
    middle of a callback or of the executor cannot leave the process hanging. A parameter set
    that fails validation at start is a user error: one line on stderr and exit code 2.
    """
    keep_discovery_local()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop: List[int] = []

    def request_stop(signum: int, _frame: Any) -> None:
        stop.append(signum)

    previous = {sig: signal.signal(sig, request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    node = None
    executor = None
    code = 0
    try:
        node = node_class()
        executor = make_executor()
        executor.add_node(node)
        while not stop and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ConfigError, ValueError, ParameterException) as exc:
        name = getattr(node_class, 'NODE_NAME', 'fsmc_ros')
        print(f'{name}: error: {str(exc).splitlines()[0] if str(exc) else exc!r}',
              file=sys.stderr)
        code = 2
    finally:
        if executor is not None and node is not None:
            executor.remove_node(node)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return code


def make_executor(context: Any = None) -> Any:
    """
    Return the executor of a node process.

    rclpy's C++ EventsExecutor where available, else the SingleThreadedExecutor
    (``FSMC_EXECUTOR=single`` forces the latter).

    The events executor dispatches without rebuilding a wait set per callback, which takes
    about a millisecond off every hop of the control chain on a loaded machine.
    """
    if os.environ.get('FSMC_EXECUTOR', 'events') != 'single':
        try:
            from rclpy.experimental import EventsExecutor
            return EventsExecutor(context=context)
        except ImportError:
            pass
    from rclpy.executors import SingleThreadedExecutor
    return SingleThreadedExecutor(context=context)


# --------------------------------------------------------------------------- conversions

class BadInput(ValueError):
    """An input message that is ignored; ``reason`` is a short key for /diagnostics."""

    def __init__(self, reason: str, detail: str = '') -> None:
        super().__init__(f'{reason}: {detail}' if detail else reason)
        self.reason = reason


def stamp_to_ns(stamp: Any) -> int:
    """Return a builtin_interfaces/Time as integer nanoseconds."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def ns_to_stamp(ns: int) -> TimeMsg:
    """Return integer nanoseconds as a builtin_interfaces/Time."""
    sec, nsec = divmod(int(ns), NS_PER_S)
    return TimeMsg(sec=sec, nanosec=nsec)


def seconds_to_ns(t: float) -> int:
    """Seconds [s] to the nearest integer nanosecond."""
    return int(round(t * NS_PER_S))


def ns_to_seconds(ns: int) -> float:
    """Integer nanoseconds to seconds [s] (exact for the step sizes of a run)."""
    return ns / NS_PER_S


def yaw_to_quaternion(yaw: float) -> Tuple[float, float, float, float]:
    """Planar heading [rad] to a unit quaternion (x, y, z, w) about +z (REP 103)."""
    return 0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)


def quaternion_to_yaw(x: float, y: float, z: float, w: float) -> float:
    """Heading [rad] in (-pi, pi] of a quaternion (rotation about +z of its projection)."""
    if x == 0.0 and y == 0.0:
        return 2.0 * math.atan2(z, w) if w >= 0.0 else 2.0 * math.atan2(-z, -w)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def require_finite(values: Iterable[float], what: str) -> None:
    """Raise :class:`BadInput` ``nan_or_inf`` if any value is NaN or infinite."""
    for v in values:
        if not math.isfinite(v):
            raise BadInput('nan_or_inf', f'{what} has a non-finite value')


def odometry_to_floats(msg: Odometry) -> Tuple[float, float, float, float, float]:
    """
    Return (x [m], y [m], theta [rad], v [m/s], omega [rad/s]) of a nav_msgs/Odometry.

    The twist is the body-frame twist of ``child_frame_id`` (REP 105); a zero quaternion is
    rejected like a NaN, since it has no heading.
    """
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    tw = msg.twist.twist
    require_finite((p.x, p.y, q.x, q.y, q.z, q.w, tw.linear.x, tw.angular.z), 'odometry')
    if q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w < 1e-12:
        raise BadInput('nan_or_inf', 'zero quaternion')
    return p.x, p.y, quaternion_to_yaw(q.x, q.y, q.z, q.w), tw.linear.x, tw.angular.z


def make_odometry(stamp_ns: int, frame_id: str, child_frame_id: str, x: float, y: float,
                  theta: float, v: float, omega: float) -> Odometry:
    """Build a nav_msgs/Odometry from a pose [m, m, rad] and body twist [m/s, rad/s]."""
    msg = Odometry()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x = float(x)
    msg.pose.pose.position.y = float(y)
    qx, qy, qz, qw = yaw_to_quaternion(float(theta))
    o = msg.pose.pose.orientation
    o.x, o.y, o.z, o.w = qx, qy, qz, qw
    msg.twist.twist.linear.x = float(v)
    msg.twist.twist.angular.z = float(omega)
    return msg


def twist_to_floats(twist: Any) -> Tuple[float, float]:
    """Return (v [m/s], omega [rad/s]) of a geometry_msgs/Twist, rejecting NaN/inf."""
    v, w = twist.linear.x, twist.angular.z
    require_finite((v, w), 'twist')
    return v, w


def array_label(fields: Sequence[str], stamp_ns: Optional[int]) -> str:
    """Label of a labelled array: field names, and ``@sec.nanosec`` when stamped."""
    names = ','.join(fields)
    if stamp_ns is None:
        return names
    sec, nsec = divmod(int(stamp_ns), NS_PER_S)
    return f'{names}@{sec}.{nsec:09d}'


def make_array(fields: Sequence[str], values: Sequence[float],
               stamp_ns: Optional[int] = None) -> Float64MultiArray:
    """Build a labelled Float64MultiArray (see the module docstring)."""
    msg = Float64MultiArray()
    n = len(fields)
    msg.layout.dim = [MultiArrayDimension(label=array_label(fields, stamp_ns), size=n,
                                          stride=n)]
    msg.data = [float(v) for v in values]
    return msg


def fill_array(msg: Float64MultiArray, fields: Sequence[str], values: Sequence[float],
               stamp_ns: Optional[int] = None) -> Float64MultiArray:
    """Refill a labelled array made by :func:`make_array` in place (no new message)."""
    msg.layout.dim[0].label = array_label(fields, stamp_ns)
    msg.data = values
    return msg


def set_stamp(stamp: Any, ns: int) -> None:
    """Set a builtin_interfaces/Time in place from integer nanoseconds."""
    stamp.sec, stamp.nanosec = divmod(int(ns), NS_PER_S)


def array_stamp_ns(msg: Float64MultiArray) -> Optional[int]:
    """Stamp [ns] carried by a labelled array, None if it carries none."""
    if not msg.layout.dim:
        return None
    _, sep, stamp = msg.layout.dim[0].label.partition('@')
    if not sep:
        return None
    sec, dot, nsec = stamp.partition('.')
    try:
        return int(sec) * NS_PER_S + (int(nsec.ljust(9, '0')[:9]) if dot else 0)
    except ValueError:
        return None


def array_fields(msg: Float64MultiArray) -> List[str]:
    """Field names of a labelled array (empty if unlabelled)."""
    if not msg.layout.dim:
        return []
    names = msg.layout.dim[0].label.partition('@')[0]
    return names.split(',') if names else []


# --------------------------------------------------------------------------- inputs

class InputMonitor:
    """
    Acceptance and age of one input topic: finite values, stamps in order, watchdog timeout.

    ``timeout`` [s] of 0 disables the watchdog. Ages are taken on the node clock at receipt,
    so a base whose clock is offset from ours does not look stale.
    """

    def __init__(self, topic: str, timeout: float) -> None:
        self.topic = topic
        self.timeout = float(timeout)
        self.last_stamp_ns: Optional[int] = None
        self.last_receive_ns: Optional[int] = None
        self.accepted = 0
        self.rejected: Dict[str, int] = {}
        self.last_rejection = ''
        self.was_stale = False

    def check_stamp(self, stamp_ns: int, allow_equal: bool = False) -> None:
        """Raise :class:`BadInput` ``out_of_order`` for a stamp older than the last one."""
        last = self.last_stamp_ns
        if last is not None and (stamp_ns < last or (stamp_ns == last and not allow_equal)):
            raise BadInput('out_of_order', f'stamp {stamp_ns} ns after {last} ns')

    def accept(self, stamp_ns: int, now_ns: int) -> None:
        """Record an accepted message."""
        self.last_stamp_ns = stamp_ns
        self.last_receive_ns = now_ns
        self.accepted += 1

    def reject(self, exc: BadInput) -> None:
        """Record an ignored message and its reason."""
        self.rejected[exc.reason] = self.rejected.get(exc.reason, 0) + 1
        self.last_rejection = str(exc)

    def state(self, now_ns: int) -> str:
        """Return ``waiting`` (nothing yet), ``ok``, ``stale`` or ``disabled`` (timeout 0)."""
        if self.last_receive_ns is None:
            return 'waiting'
        if self.timeout <= 0.0:
            return 'disabled'
        return 'stale' if now_ns - self.last_receive_ns > self.timeout * NS_PER_S else 'ok'

    def key_values(self, now_ns: int) -> List[KeyValue]:
        """Diagnostic key/values of this input."""
        age = ('' if self.last_receive_ns is None
               else f'{(now_ns - self.last_receive_ns) / NS_PER_S:.3f}')
        out = [KeyValue(key=f'{self.topic} state', value=self.state(now_ns)),
               KeyValue(key=f'{self.topic} age [s]', value=age),
               KeyValue(key=f'{self.topic} timeout [s]', value=f'{self.timeout:g}'),
               KeyValue(key=f'{self.topic} accepted', value=str(self.accepted)),
               KeyValue(key=f'{self.topic} rejected', value=str(sum(self.rejected.values())))]
        for reason, count in sorted(self.rejected.items()):
            out.append(KeyValue(key=f'{self.topic} rejected {reason}', value=str(count)))
        if self.last_rejection:
            out.append(KeyValue(key=f'{self.topic} last rejection', value=self.last_rejection))
        return out


# --------------------------------------------------------------------------- parameters

@dataclasses.dataclass(frozen=True)
class NodeParam:
    """A node-specific parameter (not in the core Config): default, unit and range."""

    default: Any
    desc: str
    unit: str = ''
    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    choices: Optional[Tuple[str, ...]] = None
    read_only: bool = False

    def check(self, name: str, value: Any) -> None:
        """Raise ValueError naming the parameter if ``value`` is outside its range."""
        if self.choices is not None:
            if value not in self.choices:
                raise ValueError(f'{name} = {value!r}: expected one of {", ".join(self.choices)}')
            return
        if isinstance(self.default, bool) or isinstance(self.default, str):
            return
        x = float(value)
        if math.isnan(x) or x < self.lo or x > self.hi or (self.lo_open and x == self.lo):
            lo_b = '(' if self.lo_open else '['
            raise ValueError(f'{name} = {value!r}: out of range, allowed {lo_b}{self.lo:g}, '
                             f'{self.hi:g}]')


def common_node_params() -> Dict[str, NodeParam]:
    """Parameters every fsmc node declares."""
    return {
        'mode': NodeParam('realtime', 'realtime (own timers) or lockstep (plant is the clock)',
                          choices=MODES, read_only=True),
        'diagnostic_period': NodeParam(0.5, 'period of /diagnostics', 's', 0.0, 60.0,
                                       lo_open=True),
    }


def _descriptor(name: str, desc: str, unit: str, lo: float, hi: float, integer: bool,
                read_only: bool, constraints: str) -> ParameterDescriptor:
    d = ParameterDescriptor(name=name, description=f'{desc} [{unit}]' if unit else desc,
                            read_only=read_only, additional_constraints=constraints)
    if math.isfinite(lo) and math.isfinite(hi):
        if integer:
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=float(lo),
                                                         to_value=float(hi), step=0.0)]
    return d


def _ros_value(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else value


class FsmcNode(Node):
    """
    Base of the fsmc nodes: declares their parameters and validates every change.

    Subclasses name the core ``SECTIONS`` they use and their node-specific parameters, and
    implement :meth:`configure`, which builds the core objects from a ``Config`` and the
    node-specific values. A change is accepted only if ``config_from_flat`` and ``configure``
    both succeed; otherwise it is refused with the reason and nothing changes.
    """

    NODE_NAME = 'fsmc_node'
    SECTIONS: Tuple[str, ...] = ()
    EXTRA_KEYS: Tuple[str, ...] = ()   # single dotted config keys outside SECTIONS
    READ_ONLY: Tuple[str, ...] = ()    # config keys that cannot change at runtime

    def __init__(self, node_params: Dict[str, NodeParam], **kwargs: Any) -> None:
        super().__init__(kwargs.pop('node_name', self.NODE_NAME), **kwargs)
        self.node_params = dict(common_node_params(), **node_params)
        base = flatten(load_config(None))
        specs = parameter_specs()
        self.config_keys = [k for k in base if k.split('.')[0] in self.SECTIONS
                            or k in self.EXTRA_KEYS]
        self._base_flat = base
        for key in self.config_keys:
            meta = specs[key]
            descriptor = _descriptor(key, meta['desc'], meta['unit'], meta['lo'], meta['hi'],
                                     meta['integer'], key in self.READ_ONLY, range_text(meta))
            # 'auto' or a number / a list: the type of the value decides.
            descriptor.dynamic_typing = bool(meta.get('auto'))
            self.declare_parameter(key, _ros_value(base[key]), descriptor)
        for name, p in self.node_params.items():
            constraints = ('one of ' + ', '.join(p.choices)) if p.choices else ''
            integer = isinstance(p.default, int) and not isinstance(p.default, bool)
            self.declare_parameter(name, p.default, _descriptor(
                name, p.desc, p.unit, p.lo, p.hi, integer, p.read_only, constraints))
        flat, local = self._current()
        for name, value in local.items():
            self.node_params[name].check(name, value)
        self.config: Config = config_from_flat(flat)
        self.values: Dict[str, Any] = local
        self.mode: str = local['mode']
        self.lockstep = self.mode == 'lockstep'
        self.steady_clock = Clock(clock_type=ClockType.STEADY_TIME)
        self.rejected_parameters = 0
        self.last_parameter_rejection = ''
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics',
                                               DIAGNOSTICS_QOS)
        self._diag_timer = None

    @property
    def input_qos(self) -> QoSProfile:
        """Return the inputs' QoS: every sample in lockstep, only the newest in realtime."""
        return DATA_QOS if self.lockstep else LATEST_QOS

    def finish_setup(self) -> None:
        """Configure from the declared values, then accept validated runtime changes."""
        self.configure(self.config, self.values, initial=True)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._diag_timer = self.create_timer(float(self.values['diagnostic_period']),
                                             self.publish_diagnostics, clock=self.steady_clock)

    def _current(self) -> Tuple[Dict[str, Any], Dict[str, Any]]:
        flat = dict(self._base_flat)
        for key in self.config_keys:
            flat[key] = self.get_parameter(key).value
        local = {name: self.get_parameter(name).value for name in self.node_params}
        return flat, local

    def _on_set_parameters(self, params: List[Parameter]) -> SetParametersResult:
        flat, local = self._current()
        try:
            for p in params:
                if p.name in local:
                    self.node_params[p.name].check(p.name, p.value)
                    local[p.name] = p.value
                elif p.name in flat:
                    flat[p.name] = p.value
            config = config_from_flat(flat)
            self.configure(config, local, initial=False)
        except (ConfigError, ValueError, TypeError) as exc:
            reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            self.rejected_parameters += 1
            self.last_parameter_rejection = reason
            self.get_logger().warning(f'parameter change refused: {reason}')
            return SetParametersResult(successful=False, reason=reason)
        self.config = config
        if self._diag_timer is not None and local['diagnostic_period'] != \
                self.values['diagnostic_period']:
            self._diag_timer.cancel()
            self._diag_timer = self.create_timer(float(local['diagnostic_period']),
                                                 self.publish_diagnostics,
                                                 clock=self.steady_clock)
        self.values = local
        return SetParametersResult(successful=True)

    def configure(self, config: Config, values: Dict[str, Any], initial: bool) -> None:
        """Build (or rebuild) the core objects; raise ValueError to refuse a change."""
        raise NotImplementedError

    # -- time and diagnostics

    def now_ns(self) -> int:
        """Return the node clock (sim time under use_sim_time) [ns]."""
        return self.get_clock().now().nanoseconds

    def diagnostic_status(self, now_ns: int) -> Tuple[Any, str, List[KeyValue]]:
        """Level, message and key/values of this node; overridden by each node."""
        return DiagnosticStatus.OK, 'ok', []

    def matched_subscribers(self) -> Dict[str, int]:
        """
        Subscriptions matched by each data publisher of this node, by topic.

        As the publisher sees them: a reader is only sent samples once this count includes
        it, whatever the graph view of another node says.
        """
        return {pub.topic_name: pub.get_subscription_count() for pub in self.publishers
                if pub.topic_name not in ('/diagnostics', '/parameter_events', '/rosout')}

    def publish_diagnostics(self) -> None:
        """Publish one DiagnosticArray with this node's status."""
        now = self.now_ns()
        level, message, values = self.diagnostic_status(now)
        values = [KeyValue(key='mode', value=self.mode)] + values
        values += [KeyValue(key=f'{topic} subscribers', value=str(count))
                   for topic, count in self.matched_subscribers().items()]
        if self.rejected_parameters:
            values.append(KeyValue(key='parameter changes refused',
                                   value=str(self.rejected_parameters)))
            values.append(KeyValue(key='last refused parameter change',
                                   value=self.last_parameter_rejection))
        status = DiagnosticStatus(level=level, name=f'{self.get_name()}', message=message,
                                  hardware_id='fsmc_ros', values=values)
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = ns_to_stamp(now)
        self._diag_pub.publish(msg)


def inputs_status(monitors: Sequence[InputMonitor], now_ns: int,
                  lockstep: bool) -> Tuple[Any, List[str], List[KeyValue]]:
    """Summarise input monitors: worst level, problems, key/values."""
    level = DiagnosticStatus.OK
    problems: List[str] = []
    values: List[KeyValue] = []
    for m in monitors:
        values += m.key_values(now_ns)
        state = m.state(now_ns)
        if state == 'stale' and not lockstep:
            level = max(level, DiagnosticStatus.ERROR)
            problems.append(f'{m.topic} stale: zero command')
        elif state == 'waiting':
            level = max(level, DiagnosticStatus.WARN)
            problems.append(f'waiting for {m.topic}')
        if m.rejected:
            level = max(level, DiagnosticStatus.WARN)
            problems.append(f'{m.topic}: {sum(m.rejected.values())} rejected')
    return level, problems, values
