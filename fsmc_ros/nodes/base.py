"""
The base of the fsmc_ros nodes: parameters with descriptors, validation, diagnostics.

Nothing here computes control: it declares the parameters of :mod:`fsmc_ros.core.params` as
ROS parameters with descriptors, validates every change by building a candidate ``Config``
and publishes ``/diagnostics``. QoS profiles are in :mod:`fsmc_ros.nodes.qos`, message
conversions in :mod:`fsmc_ros.nodes.messages`, input watchdogs in
:mod:`fsmc_ros.nodes.watchdog`, the process main loop in :mod:`fsmc_ros.nodes.process`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from fsmc_ros.core.config import ConfigError, config_from_flat, flatten
from fsmc_ros.core.config import parameter_specs
from fsmc_ros.core.params import Config, range_text
from fsmc_ros import topics as tp
from fsmc_ros.nodes.messages import ns_to_stamp
from fsmc_ros.nodes.watchdog import InputMonitor
from fsmc_ros.nodes.qos import DATA_QOS, DIAGNOSTICS_QOS, LATEST_QOS
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.clock import Clock, ClockType
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.lifecycle.node import LifecycleNodeMixin
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rclpy.time import Time

MODES = ('realtime', 'lockstep')
# What PlantParams.commands_velocity reads: a node whose limits or profile depend on whether
# /cmd_vel drives the plant (controller_limits) declares both, never one of them.
PLANT_KIND_KEYS = ('plant.model', 'plant.actuation')


@dataclasses.dataclass(frozen=True)
class NodeParam:
    """A node-specific parameter (not in the core Config): default, unit and range."""

    default: Any
    desc: str
    unit: str = ''
    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    choices: tuple[str, ...] | None = None
    read_only: bool = False

    def check(self, name: str, value: Any) -> None:
        """Raise ValueError naming the parameter if ``value`` is outside its range."""
        if self.choices is not None:
            if value not in self.choices:
                raise ValueError(f'{name} = {value!r}: expected one of {", ".join(self.choices)}')
            return
        if isinstance(self.default, (bool, str, tuple, list)):
            return   # the type is the descriptor's (ROS refuses another)
        x = float(value)
        if math.isnan(x) or x < self.lo or x > self.hi or (self.lo_open and x == self.lo):
            lo_b = '(' if self.lo_open else '['
            raise ValueError(f'{name} = {value!r}: out of range, allowed {lo_b}{self.lo:g}, '
                             f'{self.hi:g}]')


def common_node_params() -> dict[str, NodeParam]:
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
    node-specific values, and may add :meth:`validate`. A runtime change is validated in the
    on-set callback (the parameter ranges, ``config_from_flat`` and :meth:`validate`) and
    refused with the reason, nothing changed, if any fails; an accepted change is applied by
    :meth:`configure` in the post-set callback (the Jazzy idiom).
    """

    NODE_NAME = 'fsmc_node'
    SECTIONS: tuple[str, ...] = ()
    EXTRA_KEYS: tuple[str, ...] = ()   # single dotted config keys outside SECTIONS
    READ_ONLY: tuple[str, ...] = ()    # config keys that cannot change at runtime
    # the four graph nodes: the common parameters (mode, diagnostic_period) and a status on
    # /diagnostics every diagnostic_period; the recorder and the replay node report their way
    GRAPH_NODE = True

    def __init__(self, node_params: dict[str, NodeParam], **kwargs: Any) -> None:
        super().__init__(kwargs.pop('node_name', self.NODE_NAME), **kwargs)
        common = common_node_params() if self.GRAPH_NODE else {}
        self.node_params = dict(common, **node_params)
        for name, p in self.node_params.items():
            constraints = ('one of ' + ', '.join(p.choices)) if p.choices else ''
            integer = isinstance(p.default, int) and not isinstance(p.default, bool)
            descriptor = _descriptor(name, p.desc, p.unit, p.lo, p.hi, integer, p.read_only,
                                     constraints)
            if isinstance(p.default, (tuple, list)) and not p.default:
                # rclpy types an empty list as a byte array: a string array, which reads as
                # the empty list while it is not set (_current)
                self.declare_parameter(name, Parameter.Type.STRING_ARRAY, descriptor)
            else:
                self.declare_parameter(name, _ros_value(p.default), descriptor)
        # one source of defaults: the parameter classes (config/paper.yaml is their rendering);
        # a params file or fsmc bringup sets the rest through ROS parameters
        base = flatten(Config())
        specs = parameter_specs()
        sections = self.config_sections()
        self.config_keys = [k for k in base if k.split('.')[0] in sections
                            or k in self.EXTRA_KEYS]
        self._base_flat = base
        for key in self.config_keys:
            meta = specs[key]
            descriptor = _descriptor(key, meta['desc'], meta['unit'], meta['lo'], meta['hi'],
                                     meta['integer'], key in self.READ_ONLY, range_text(meta))
            # 'auto' or a number / a list: the type of the value decides.
            descriptor.dynamic_typing = bool(meta.get('auto'))
            self.declare_parameter(key, _ros_value(base[key]), descriptor)
        flat, local = self._current()
        for name, value in local.items():
            self.node_params[name].check(name, value)
        self.config: Config = config_from_flat(flat)
        self.values: dict[str, Any] = local
        self.mode: str = local.get('mode', 'realtime')
        self.lockstep = self.mode == 'lockstep'
        self.steady_clock = Clock(clock_type=ClockType.STEADY_TIME)
        self.rejected_parameters = 0
        self.last_parameter_rejection = ''
        self.apply_failures = 0   # accepted changes whose configure() raised (a bug)
        self.last_apply_failure = ''
        # set by the node to end the process's spin loop (process.run_node), then finish()
        self.exit_requested = False
        self._diag_pub = self.create_publisher(DiagnosticArray, tp.DIAGNOSTICS,
                                               DIAGNOSTICS_QOS)
        self._diag_timer = None

    def config_sections(self) -> tuple[str, ...]:
        """
        Return the core Config sections declared as parameters (default: ``SECTIONS``).

        Called once the node-specific parameters are declared, so that one of them may
        decide (the recorder's ``run_config``).
        """
        return self.SECTIONS

    def finish(self) -> int:
        """
        Finish the node's work once the spin loop has ended; return the exit code.

        :func:`fsmc_ros.nodes.process.run_node` calls it after SIGINT, SIGTERM or
        ``exit_requested``, before the node is destroyed (the recorder finishes its bag).
        """
        return 0

    def input_monitor(self, topic: str, timeout_param: str) -> InputMonitor:
        """Watchdog of the input ``topic`` (a :mod:`fsmc_ros.topics` name), named as resolved."""
        return InputMonitor(self.resolve_topic_name(tp.relative(topic)),
                            self.values[timeout_param])

    @property
    def input_qos(self) -> QoSProfile:
        """Return the inputs' QoS: every sample in lockstep, only the newest in realtime."""
        return DATA_QOS if self.lockstep else LATEST_QOS

    def finish_setup(self) -> None:
        """Configure from the declared values, then accept validated runtime changes."""
        self.configure_at_start()
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._post_set_parameters)
        if self.GRAPH_NODE:
            self._diag_timer = self.create_timer(float(self.values['diagnostic_period']),
                                                 self.publish_diagnostics,
                                                 clock=self.steady_clock)

    def _current(self) -> tuple[dict[str, Any], dict[str, Any]]:
        flat = dict(self._base_flat)
        for key in self.config_keys:
            flat[key] = self.get_parameter(key).value
        unset = Parameter('', Parameter.Type.STRING_ARRAY, [])
        local = {name: self.get_parameter_or(name, unset).value for name in self.node_params}
        return flat, local

    def configure_at_start(self) -> None:
        """Build the core objects from the declared values (a lifecycle node: on configure)."""
        self.configure(self.config, self.values, initial=True)

    def _candidate(self, params: list[Parameter]) -> tuple[Config, dict[str, Any]]:
        """Return the Config and node values the node would have with ``params`` set."""
        flat, local = self._current()
        for p in params:
            if p.name in local:
                self.node_params[p.name].check(p.name, p.value)
                local[p.name] = p.value
            elif p.name in flat:
                flat[p.name] = p.value
        return config_from_flat(flat), local

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Validate a change (Jazzy: on-set validates, post-set applies); refuse with why."""
        try:
            config, local = self._candidate(params)
            self.validate(config, local)
        except (ConfigError, ValueError, TypeError) as exc:
            reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            self.rejected_parameters += 1
            self.last_parameter_rejection = reason
            self.get_logger().warning(f'parameter change refused: {reason}')
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _post_set_parameters(self, params: list[Parameter]) -> None:
        """Apply a change the on-set callback accepted (the values are set by now)."""
        flat, local = self._current()
        config = config_from_flat(flat)
        try:
            self.configure(config, local, initial=False)
        except Exception as exc:  # noqa: B902 - a bug: say it loudly, keep serving
            import traceback
            self.apply_failures += 1
            self.last_apply_failure = f'{type(exc).__name__}: {exc}'
            self.get_logger().error('applying an accepted parameter change failed (a bug, '
                                    'please report it):\n' + traceback.format_exc())
            return
        self.config = config
        if self._diag_timer is not None and local['diagnostic_period'] != \
                self.values['diagnostic_period']:
            self._diag_timer.cancel()
            self._diag_timer = self.create_timer(float(local['diagnostic_period']),
                                                 self.publish_diagnostics,
                                                 clock=self.steady_clock)
        self.values = local

    def validate(self, config: Config, values: dict[str, Any]) -> None:
        """
        Raise ValueError to refuse a runtime change to ``config`` and ``values``.

        Called in the on-set callback, before anything changes; the parameter ranges and the
        Config's own checks have passed already. Nodes add what only they can check.
        """

    def configure(self, config: Config, values: dict[str, Any], initial: bool) -> None:
        """Build (or rebuild) the core objects from a validated ``config`` and ``values``."""
        raise NotImplementedError

    # -- time and diagnostics

    def now_ns(self) -> int:
        """Return the node clock (sim time under use_sim_time) [ns]."""
        return self.get_clock().now().nanoseconds

    def time_from_odom(self) -> None:
        """
        Lockstep: take this node's sim time from the stamps of /odom, without a /clock reader.

        In lockstep the plant stamps /odom with t_k and then publishes /clock = t_k: the
        same time. A node that reads /odom anyway sets its ROS time from the stamp of each
        accepted /odom (:meth:`follow_odom_time`) instead of taking /clock too, one DDS
        delivery less per node and step. rclpy's TimeSource subscribes to /clock whenever
        ``use_sim_time`` becomes true; that reader is removed here (it comes back if
        ``use_sim_time`` is turned off and on again, and then sets the same times).
        """
        self._ros_clock = self.get_clock()
        source = getattr(self, '_time_source', None)
        if not hasattr(source, '_clock_sub'):
            if self._ros_clock.ros_time_is_active:
                self.get_logger().warning(
                    'this rclpy has no TimeSource._clock_sub: the node keeps its /clock '
                    'reader in lockstep (the same times, one delivery more per step)')
            return
        if source._clock_sub is not None:
            self.destroy_subscription(source._clock_sub)
            source._clock_sub = None

    def follow_odom_time(self, stamp_ns: int) -> None:
        """Lockstep: the node's sim time is now the stamp of an accepted /odom [ns]."""
        self._ros_clock.set_ros_time_override(
            Time(nanoseconds=stamp_ns, clock_type=ClockType.ROS_TIME))

    def diagnostic_status(self, now_ns: int) -> tuple[Any, str, list[KeyValue]]:
        """Level, message and key/values of this node; overridden by each node."""
        return DiagnosticStatus.OK, 'ok', []

    def matched_subscribers(self) -> dict[str, int]:
        """
        Subscriptions matched by each data publisher of this node, by topic.

        As the publisher sees them: a reader is only sent samples once this count includes
        it, whatever the graph view of another node says.
        """
        return {pub.topic_name: pub.get_subscription_count() for pub in self.publishers
                if pub.topic_name not in (tp.DIAGNOSTICS, '/parameter_events', '/rosout')}

    def publish_diagnostics(self) -> None:
        """Publish one DiagnosticArray with this node's status."""
        now = self.now_ns()
        level, message, values = self.diagnostic_status(now)
        values = [KeyValue(key='mode', value=self.mode)] + values
        values += [KeyValue(key=f'{topic} subscribers', value=str(count))
                   for topic, count in self.matched_subscribers().items()]
        if self.apply_failures:
            level = max(level, DiagnosticStatus.ERROR)
            message = f'parameter change not applied: {self.last_apply_failure}'
        if self.rejected_parameters:
            values.append(KeyValue(key='parameter changes refused',
                                   value=str(self.rejected_parameters)))
            values.append(KeyValue(key='last refused parameter change',
                                   value=self.last_parameter_rejection))
        # the node's name with its namespace ('kinematic_controller', 'robot1/kinematic_...')
        name = self.get_fully_qualified_name().lstrip('/')
        status = DiagnosticStatus(level=level, name=name, message=message,
                                  hardware_id='fsmc_ros', values=values)
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = ns_to_stamp(now)
        self._diag_pub.publish(msg)


class FsmcLifecycleNode(FsmcNode, LifecycleNode):
    """
    A managed fsmc node (the two controllers), as Nav2's servers and ros2_control's are.

    configure (re)builds the core objects from the current parameters; activate starts the
    control output; deactivate commands zero once (``publish_zero``) and then publishes
    nothing, so the next stage's watchdog takes over (the dynamic controller brakes on a
    silent ``cmd_vel``, the plant or the base stops on silent torques or commands); cleanup
    drops the controller state. With ``autostart`` (default true) the node configures and
    activates itself at start, so ``ros2 run`` and ``fsmc bringup`` need no lifecycle
    manager. Inputs, parameters and ``/diagnostics`` work in every state.
    """

    def __init__(self, node_params: dict[str, NodeParam], **kwargs: Any) -> None:
        node_params = dict(node_params, autostart=NodeParam(
            True, 'configure and activate at start (false: wait for a lifecycle manager)',
            read_only=True))
        self.active = False
        super().__init__(node_params, **kwargs)

    def configure_at_start(self) -> None:
        """Nothing: the core objects are built on the configure transition."""

    def finish_setup(self) -> None:
        """Set up as every fsmc node, then configure and activate with ``autostart``."""
        super().finish_setup()
        if self.values['autostart']:
            self.trigger_configure()
            self.trigger_activate()

    def _LifecycleNodeMixin__change_state(self, transition_id: int) -> TransitionCallbackReturn:
        # rclpy (Jazzy) raises RCLError out of the change_state service callback when a
        # transition is requested by id that the current state does not have, which ends the
        # executor and the process; a lifecycle manager's mistake must only be refused.
        try:
            return LifecycleNodeMixin._LifecycleNodeMixin__change_state(self, transition_id)
        except _rclpy.RCLError as exc:
            self.get_logger().warning(f'lifecycle transition {transition_id} refused from '
                                      f'{self.lifecycle_state}: {str(exc).splitlines()[0]}')
            return TransitionCallbackReturn.FAILURE

    @property
    def lifecycle_state(self) -> str:
        """Label of the current lifecycle state (``unconfigured``, ``inactive``, ...)."""
        return self._state_machine.current_state[1]

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Build the core objects from the current parameters."""
        self.reset_control()
        self.configure(self.config, self.values, initial=True)
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Start publishing the control output."""
        self.active = True
        self.publish_diagnostics()
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Command zero once, then publish no control output."""
        self.active = False
        self.publish_zero()
        self.publish_diagnostics()
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Drop the controller and its state."""
        self.reset_control()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop the output; the process ends as usual."""
        if self.active:
            self.active = False
            self.publish_zero()
        return TransitionCallbackReturn.SUCCESS

    def reset_control(self) -> None:
        """Forget the controller and every step state (overridden by each controller)."""

    def publish_zero(self) -> None:
        """Publish one zero control output (overridden by each controller)."""

    def lifecycle_key_values(self) -> list[KeyValue]:
        """Return the lifecycle state as /diagnostics key/values."""
        return [KeyValue(key='lifecycle', value=self.lifecycle_state)]
