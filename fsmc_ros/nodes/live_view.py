"""
Live view node: the graph's topics over the Foxglove WebSocket protocol, and RViz markers.

``ros2 run fsmc_ros live_view`` (or the ``live_view`` console script, or ``fsmc bringup
--foxglove [HOST:]PORT``, which starts it beside the graph) serves, with ``foxglove-sdk``:

- every topic of the graph once it appears, advertised with encoding ``cdr`` and its
  ``ros2msg`` schema, each message forwarded as the bytes received (a raw subscription: no
  deserialize / serialize);
- ``live_view/transform`` (``foxglove.FrameTransform``, ``odom -> base_link``, at most every
  ``transform_period``) and ``live_view/scene`` (``foxglove.SceneUpdate``: reference path,
  trail, footprint, error vector, goal; every ``scene_period``);

and publishes the same scene for RViz on ``live_view/markers``
(``visualization_msgs/MarkerArray``, frame ``odom``). A separate, lifecycle-free process: it
runs only on CPU time the graph leaves (``SCHED_IDLE``, else nice +10), subscribes best
effort (a reliable writer never waits for it), is never woken per message (a timer takes
the readers' queues every ``poll_period``), and only hands bytes to the
SDK's bounded per-client outboxes (:mod:`fsmc_ros.nodes.foxglove_server`), so it cannot
slow a controller. Topic names are relative: ``__ns`` and remaps apply.

ROS parameters (read-only; a bad value, a port in use or a bad address is one line
``live_view: error: ...`` and exit code 2):
  host (string, default 127.0.0.1): address to listen on (loopback unless told otherwise).
  port (int, default 8765, in [0, 65535]; 0: any free port).
  topics (string[], default: the graph's topics): the ROS topics served.
  backlog (int, default 256, in [16, 100000]): outbox of each client [messages]; a slow
    client loses its oldest messages past it (counted), never a queue that grows.
  scene_period (double, s, default 0.1): period of the scene and the markers.
  transform_period (double, s, default 0.02): the transform at most this often.
  poll_period (double, s, default 0.02): the readers' queues (200 messages a topic) are
    taken this often; a message is forwarded at most that much later.
  trail_length (int, default 5000): points of the robot's trail kept.
  discovery_period (double, s, default 0.5): how often the graph is polled for topics.
  diagnostic_period (double, s, default 1): period of its status on ``/diagnostics``
    (clients, disconnections, slow-client events, messages forwarded).
"""

from __future__ import annotations

import os
import sys
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from fsmc_ros import topics as tp
from fsmc_ros.bag.errors import BagError
from fsmc_ros.core.params import Config
from fsmc_ros.nodes.base import FsmcNode, NodeParam
from fsmc_ros.nodes.foxglove_server import DEFAULT_BACKLOG, DEFAULT_HOST, DEFAULT_PORT
from fsmc_ros.nodes.foxglove_server import FoxgloveServer
from fsmc_ros.nodes.messages import ns_to_stamp
from fsmc_ros.nodes.process import run_node
from fsmc_ros.nodes.recorder import message_class
from fsmc_ros.nodes.scene import Scene
import rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from visualization_msgs.msg import MarkerArray

# the graph's topics as the nodes name them: relative, but /diagnostics and /clock (which a
# namespaced graph remaps into its namespace, fsmc_ros.graph.plan.node_arguments)
GRAPH_TOPICS = [t if t in (tp.DIAGNOSTICS, tp.CLOCK) else tp.relative(t)
                for t in tp.RECORDED + (tp.PLAN,)]
SCENE_INPUTS = {tp.ODOM: 'odom', tp.REFERENCE: 'reference', tp.REFERENCE_PATH: 'reference_path',
                tp.GOAL: 'goal'}
NICE = 10          # the live view yields the CPU to the graph (nice +10, see lower_priority)
VIEW_DEPTH = 200   # [messages] reader queue of a streamed topic: 0.2 s at 1 kHz per poll


def node_params() -> dict[str, NodeParam]:
    """Parameters of the live view (all read-only: the server is started once)."""
    return {
        'host': NodeParam(DEFAULT_HOST, 'address to listen on', read_only=True),
        'port': NodeParam(DEFAULT_PORT, 'port to listen on (0: any free port)', '', 0, 65535,
                          read_only=True),
        'topics': NodeParam(list(GRAPH_TOPICS), 'ROS topics served', read_only=True),
        'backlog': NodeParam(DEFAULT_BACKLOG, "outbox of each client (a slow client's "
                             'oldest messages are dropped past it)', 'messages', 16, 100_000,
                             read_only=True),
        'scene_period': NodeParam(0.1, 'period of the scene and the markers', 's', 0.0, 10.0,
                                  lo_open=True, read_only=True),
        'transform_period': NodeParam(0.02, 'the odom -> base_link transform at most this '
                                      'often', 's', 0.0, 10.0, read_only=True),
        'trail_length': NodeParam(5000, "points of the robot's trail kept", '', 2, 1_000_000,
                                  read_only=True),
        'poll_period': NodeParam(0.02, "the readers' queues are taken this often (the "
                                 'process is never woken per message)', 's', 0.0, 1.0,
                                 lo_open=True, read_only=True),
        'discovery_period': NodeParam(0.5, 'how often the graph is polled for topics', 's',
                                      0.0, 10.0, lo_open=True, read_only=True),
        'diagnostic_period': NodeParam(1.0, 'period of the status on /diagnostics', 's', 0.0,
                                       60.0, lo_open=True, read_only=True),
    }


def view_qos(publishers: list[Any]) -> QoSProfile:
    """
    Return the QoS of a viewer's subscription to a topic with these publishers' infos.

    Latched topics (the paths, the goal) reliable and transient local, to get the one
    message; every other one best effort, so that no writer ever waits for the viewer.
    """
    latched = bool(publishers) and all(
        i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in publishers)
    if latched:
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=VIEW_DEPTH,
                      reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)


class LiveView(FsmcNode):
    """Serves the graph's topics (raw) and its scene over Foxglove WebSocket; RViz markers."""

    NODE_NAME = 'live_view'
    GRAPH_NODE = False
    SECTIONS = ('robot', 'limits')   # the footprint (2 * half_track); the command limits

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(node_params(), **kwargs)
        self.server: FoxgloveServer | None = None
        self.forwarded: dict[str, int] = {}
        self._subs: dict[str, Any] = {}
        self._last_transform = -1
        self.finish_setup()

    def configure(self, config: Config, values: dict[str, Any], initial: bool) -> None:
        """Start the server, the discovery, the scene and the diagnostics (once)."""
        if not initial:
            return
        side = 2.0 * config.robot.half_track + 0.1   # [m] the wheels outside the track
        self.scene = Scene(int(values['trail_length']), (side, side))
        self.wanted = {self.resolve_topic_name(t): t for t in values['topics']}
        self.scene_inputs = {self.resolve_topic_name(tp.relative(t)): kind
                             for t, kind in SCENE_INPUTS.items()}
        self.transform_period_ns = int(float(values['transform_period']) * 1e9)
        self.server = FoxgloveServer(
            values['host'], int(values['port']), name=self.get_fully_qualified_name(),
            backlog=int(values['backlog']), log=self.get_logger().warning,
            scene_topic=self.resolve_topic_name(tp.relative(tp.LIVE_VIEW_SCENE)),
            transform_topic=self.resolve_topic_name(tp.relative(tp.LIVE_VIEW_TRANSFORM)))
        # The readers live on a node no executor waits on: DDS queues their messages and
        # nothing in this process runs per message; _poll takes the queues in batches. The
        # names are resolved by this node (namespace and remaps apply) and passed absolute.
        self.reader = rclpy.create_node(f'{self.get_name()}_reader', context=self.context,
                                        namespace=self.get_namespace(),
                                        use_global_arguments=False,
                                        start_parameter_services=False)
        self.markers_pub = self.create_publisher(MarkerArray, tp.relative(
            tp.LIVE_VIEW_MARKERS), QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE))
        self.create_timer(float(values['discovery_period']), self._discover,
                          clock=self.steady_clock)
        self.create_timer(float(values['poll_period']), self._poll, clock=self.steady_clock)
        self.create_timer(float(values['scene_period']), self._publish_scene,
                          clock=self.steady_clock)
        self.create_timer(float(values['diagnostic_period']), self.publish_diagnostics,
                          clock=self.steady_clock)
        self._discover()
        self.get_logger().info(f'serving the graph on {self.server.url} (Foxglove: open '
                               'connection, Foxglove WebSocket)')

    def _discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subs or topic not in self.wanted or not types:
                continue
            type_name = types[0]
            try:
                msg_type = message_class(type_name)
                channel = self.server.add_topic(topic, type_name)
            except (ImportError, AttributeError, ValueError, BagError) as exc:
                self.get_logger().warning(f'cannot serve {topic} ({type_name}): {exc}')
                self._subs[topic] = None
                continue
            kind = self.scene_inputs.get(topic)
            self.forwarded[topic] = 0
            qos = view_qos(self.get_publishers_info_by_topic(topic))
            sub = self.reader.create_subscription(msg_type, topic, _never_called, qos, raw=True)
            self._subs[topic] = (sub, channel, kind)
            self.get_logger().info(f'serving {topic} ({type_name})')

    def _poll(self) -> None:
        """Take every queued message of every topic; forward it raw; update the scene."""
        for topic, entry in self._subs.items():
            if entry is None:
                continue
            sub, channel, kind = entry
            for _ in range(2 * VIEW_DEPTH):   # bounded: a flood waits for the next poll
                with sub.handle:
                    taken = sub.handle.take_message(sub.msg_type, True)
                if taken is None:
                    break
                data, info = taken
                # the receive time on this node's clock, as the recorder's log_time
                now = info.get('received_timestamp') or self.now_ns()
                channel.log(data, log_time=now)      # into the bounded outboxes: never waits
                self.forwarded[topic] += 1
                if kind is not None:
                    self.scene.take(kind, data)
        now = self.now_ns()
        if now - self._last_transform >= self.transform_period_ns:
            transform = self.scene.transform()
            if transform is not None and self.server.transform.has_sinks():
                self._last_transform = now
                self.server.transform.log(transform, log_time=now)

    def _publish_scene(self) -> None:
        now = self.now_ns()
        if self.server.scene.has_sinks():
            self.server.scene.log(self.scene.scene_update(now), log_time=now)
        self.server.log_limits(self.config.limits.v_max, self.config.limits.omega_max, now)
        if self.markers_pub.get_subscription_count() > 0:
            self.markers_pub.publish(self.scene.markers(ns_to_stamp(now)))

    def publish_diagnostics(self) -> None:
        """Publish the server's status: clients, disconnections, slow clients, counts."""
        figures = self.server.monitor.figures()
        level = DiagnosticStatus.WARN if figures['slow client events'] else DiagnosticStatus.OK
        message = (f"{figures['clients']} client(s) on {self.server.url}"
                   + (f"; {figures['slow client events']} slow-client event(s): oldest "
                      'messages dropped' if figures['slow client events'] else ''))
        values = [KeyValue(key='address', value=self.server.url),
                  KeyValue(key='backlog per client', value=str(self.server_backlog()))]
        values += [KeyValue(key=k, value=str(v)) for k, v in figures.items()]
        values.append(KeyValue(key='topics served', value=str(len(self.forwarded))))
        values += [KeyValue(key=f'{t} forwarded', value=str(n))
                   for t, n in sorted(self.forwarded.items())]
        if self.scene.rejected:
            values.append(KeyValue(key='scene messages unreadable',
                                   value=str(self.scene.rejected)))
        status = DiagnosticStatus(level=level, name=self.get_fully_qualified_name().lstrip('/'),
                                  message=message, hardware_id='fsmc_ros', values=values)
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = ns_to_stamp(self.now_ns())
        self._diag_pub.publish(msg)

    def server_backlog(self) -> int:
        """Return the outbox size of each client [messages]."""
        return int(self.values['backlog'])

    def finish(self) -> int:
        """Stop the server and drop the readers."""
        if self.server is not None:
            self.server.stop()
        reader = getattr(self, 'reader', None)
        if reader is not None:
            reader.destroy_node()
        return 0


def _never_called(data: bytes) -> None:
    """Do nothing: no executor waits on the readers (LiveView._poll takes their queues)."""


def main(args: list[str] | None = None) -> int:
    """Run the live view (at a lower CPU priority) until SIGINT or SIGTERM; return the code."""
    lower_priority()
    return run_node(LiveView, args)


def lower_priority(increment: int = NICE) -> None:
    """
    Run this process only on CPU time the graph leaves: ``SCHED_IDLE``, else ``nice``.

    Called first, before any thread starts: on Linux the policy and the nice value are per
    thread and inherited by the threads created after them, so they cover the middleware's
    and the SDK's threads too. ``SCHED_IDLE`` (Linux) lets any normal thread that wakes
    preempt the viewer at once, so a controller woken by /odom never waits for it; where it
    is not permitted, nice +``increment`` makes the viewer yield on a busy machine.
    """
    try:
        os.nice(increment)
    except (AttributeError, OSError):
        pass   # not POSIX, or not permitted: the view runs at the usual priority
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
    except (AttributeError, OSError):
        pass   # not Linux, or not permitted: nice alone


if __name__ == '__main__':
    sys.exit(main())
