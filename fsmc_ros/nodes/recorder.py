"""
Recorder node: writes the graph's topics, serialized, into a rosbag2-layout MCAP bag.

ROS parameters (declared with descriptors and ranges, validated at start: a bad value is one
line ``recorder: error: ...`` and exit code 2; all read-only, they hold for the whole bag):
  output (string, default ``fsmc_YYYY_MM_DD-HH_MM_SS``): bag directory, must not exist.
  topics (string[], default: the graph's topics): topics recorded once they appear.
  chunk_flush_period (double, s, default 0.5, in (0, 1]): the open chunk is written to the
    file at least this often, so a SIGKILL loses at most about that much data.
  discovery_period (double, s, default 0.1, in (0, 10]): how often the graph is polled for
    new topics.
  run_config (bool, default false): also declare every parameter of the run's Config (the
    graph's parameters file carries them, as ``fsmc bringup --record`` passes it; the
    defaults are the parameter classes') and write that Config into the bag as the
    ``fsmc_ros`` MCAP metadata record.

log_time is the receive time on the node clock (sim time under use_sim_time, as ``fsmc
bringup --mode lockstep --record`` runs it); publish_time is the header stamp for types with a
std_msgs/Header, else the receive time. The discovery and flush timers run on the steady
clock, so under sim time they do not wait for a /clock that only starts once the recorder
is subscribed.

Every flush period it publishes on ``~/counts`` (``/recorder/counts``, a
diagnostic_msgs/DiagnosticArray, not recorded) one status ``recorder`` (hardware_id: the bag)
with the number of messages written per topic (key ``<topic> messages``), of the publishers
its reader has matched (``<topic> publishers``: a publisher that counts the recorder as a
subscriber may not be matched on the recorder's side yet, and what it sends before then
arrives only once it is) and of messages the middleware reported lost (``message_lost``
event, key ``<topic> lost``): ``fsmc bringup`` starts a run once every per-step topic has a
matched publisher here, and waits for these counts to reach what the graph published before
it stops the nodes. ``/diagnostics`` carries
only errors, repeated every flush period: a write failure, or that same status once a
message was lost.

It runs on the main loop of every fsmc node (:func:`fsmc_ros.nodes.process.run_node`): on
SIGINT or SIGTERM the loop ends and :meth:`Recorder.finish` finishes the bag (summary,
indexes, metadata.yaml); the exit code is 1 if the recording failed.
"""

from __future__ import annotations

import importlib
import sys
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from fsmc_ros import topics as tp
from fsmc_ros.bag import BagError, BagWriter
from fsmc_ros.bag.cdr import header_stamp_ns
from fsmc_ros.bag.msgdefs import fields_of
from fsmc_ros.bag.runconfig import config_record, RECORD
from fsmc_ros.bag.writer import INFINITE_DURATION, timestamped_name
from fsmc_ros.core.params import Config, flatten
from fsmc_ros.nodes.base import FsmcNode, NodeParam
from fsmc_ros.nodes.process import run_node
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

DEFAULT_TOPICS = list(tp.RECORDED)
# Reader queue per topic: Fast DDS stores samples as they arrive, so this queue is what
# overflows while this process is busy (compressing a chunk, a loaded machine): 10 s at 1 kHz.
QUEUE_DEPTH = 10_000


def message_class(type_name: str) -> Any:
    """Import the Python class of ``pkg/msg/Type``."""
    pkg, ns, name = type_name.split('/')
    return getattr(importlib.import_module(f'{pkg}.{ns}'), name)


def _duration(d: Any) -> dict[str, int]:
    ns = d.nanoseconds
    if ns <= 0 or ns >= (1 << 63) - 1:
        return dict(INFINITE_DURATION) if ns != 0 else {'sec': 0, 'nsec': 0}
    return {'sec': ns // 10**9, 'nsec': ns % 10**9}


def qos_to_dict(qos: Any) -> dict[str, Any]:
    """Return an rclpy QoSProfile in rosbag2's metadata version 9 form."""
    return {
        'history': qos.history.name.lower(),
        'depth': qos.depth,
        'reliability': qos.reliability.name.lower(),
        'durability': qos.durability.name.lower(),
        'deadline': _duration(qos.deadline),
        'lifespan': _duration(qos.lifespan),
        'liveliness': qos.liveliness.name.lower(),
        'liveliness_lease_duration': _duration(qos.liveliness_lease_duration),
        'avoid_ros_namespace_conventions': qos.avoid_ros_namespace_conventions,
    }


def node_params() -> dict[str, NodeParam]:
    """Parameters of the recorder (all read-only: they hold for the whole bag)."""
    return {
        'output': NodeParam('', 'bag directory, must not exist (empty: '
                            'fsmc_YYYY_MM_DD-HH_MM_SS)', read_only=True),
        'topics': NodeParam(DEFAULT_TOPICS, 'topics recorded once they appear',
                            read_only=True),
        'chunk_flush_period': NodeParam(0.5, 'the open chunk is written at least this often '
                                        '(what a SIGKILL loses at most)', 's', 0.0, 1.0,
                                        lo_open=True, read_only=True),
        'discovery_period': NodeParam(0.1, 'how often the graph is polled for new topics', 's',
                                      0.0, 10.0, lo_open=True, read_only=True),
        'run_config': NodeParam(False, "declare the run's Config as parameters and write it "
                                'into the bag (fsmc_ros metadata record)', read_only=True),
    }


class Recorder(FsmcNode):
    """Subscribes (raw, no deserialization) to the configured topics and writes a bag."""

    NODE_NAME = 'recorder'
    GRAPH_NODE = False
    # with run_config: the Config written into the bag at start, so fixed
    READ_ONLY = tuple(flatten(Config()))

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(node_params(), **kwargs)
        self.output = ''
        self.wanted: list[str] = []
        self.failed: str | None = None
        self.counts: dict[str, int] = {}
        self.lost: dict[str, int] = {}   # messages the middleware reports lost, by topic
        self._subs: dict[str, Any] = {}
        self._stamped: dict[str, bool] = {}
        self.bag: BagWriter | None = None
        self.finish_setup()

    def config_sections(self) -> tuple[str, ...]:
        """Every section of the Config with ``run_config``, none without."""
        if self.get_parameter('run_config').value:
            return tuple(dict.fromkeys(key.split('.')[0] for key in self.READ_ONLY))
        return ()

    def configure(self, config: Config, values: dict[str, Any], initial: bool) -> None:
        """Open the bag and start discovery and flushing (once: every parameter is fixed)."""
        if not initial:
            return   # use_sim_time or another parameter of rclpy's: nothing to rebuild
        output = values['output'] or timestamped_name()
        self.wanted = list(values['topics'])
        period = float(values['chunk_flush_period'])
        # chunks also close on log time, so even a busy topic is flushed on time
        self.bag = BagWriter(output, chunk_period=period)
        if values['run_config']:
            self.bag.add_metadata(RECORD, config_record(config))
        self.output = output
        self._counts = self.create_publisher(DiagnosticArray, '~/counts', 10)
        self.create_timer(float(values['discovery_period']), self._discover,
                          clock=self.steady_clock)
        self.create_timer(period, self._flush, clock=self.steady_clock)
        self._discover()
        self.get_logger().info(f'recording to {output}')

    def _discover(self) -> None:
        if self.failed:
            return
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subs or topic not in self.wanted or not types:
                continue
            type_name = types[0]
            try:
                msg_type = message_class(type_name)
                stamped = fields_of(type_name)[:1]
                self._stamped[topic] = bool(stamped) and stamped[0].base == 'std_msgs/msg/Header'
            except (ImportError, AttributeError, ValueError, BagError) as exc:
                self.get_logger().warning(f'cannot record {topic} ({type_name}): {exc}')
                self._subs[topic] = None
                continue
            infos = self.get_publishers_info_by_topic(topic)
            offered = [qos_to_dict(i.qos_profile) for i in infos]
            reliable = bool(infos) and all(
                i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
            latched = bool(infos) and all(
                i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
            qos = QoSProfile(
                depth=QUEUE_DEPTH,
                reliability=ReliabilityPolicy.RELIABLE if reliable
                else ReliabilityPolicy.BEST_EFFORT,
                durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                else DurabilityPolicy.VOLATILE)
            try:
                hashes = [str(i.topic_type_hash) for i in infos]
                self.bag.add_topic(topic, type_name, qos=offered or None, type_hash=next(
                    (h for h in hashes if h.startswith('RIHS01_')), None))
            except BagError as exc:
                self._fail(str(exc))
                return
            self.counts[topic] = 0
            events = SubscriptionEventCallbacks(
                message_lost=lambda info, t=topic: self._on_lost(t, info.total_count_change))
            self._subs[topic] = self.create_subscription(
                msg_type, topic, lambda data, t=topic: self._on_message(t, data), qos,
                raw=True, event_callbacks=events)
            self.get_logger().info(f'recording {topic} ({type_name})')

    def _on_message(self, topic: str, data: bytes) -> None:
        if self.failed:
            return
        log_time = self.get_clock().now().nanoseconds
        publish_time = log_time
        if self._stamped[topic] and len(data) >= 12:
            publish_time = header_stamp_ns(data)
        try:
            self.bag.write(topic, data, log_time, publish_time)
        except BagError as exc:
            self._fail(str(exc))
            return
        self.counts[topic] += 1

    def _on_lost(self, topic: str, count: int) -> None:
        """Count messages the middleware lost before this node took them (never silent)."""
        self.lost[topic] = self.lost.get(topic, 0) + int(count)
        self.get_logger().error(f'{topic}: {count} message(s) lost by the middleware '
                                f'({self.lost[topic]} in all)')

    def _flush(self) -> None:
        if self.failed:
            self._publish_failure()  # keep saying so: a monitor may connect later
            return
        try:
            self.bag.flush()
        except BagError as exc:
            self._fail(str(exc))
            return
        self._publish_counts()

    def _publish_counts(self) -> None:
        values = [KeyValue(key=f'{topic} messages', value=str(n))
                  for topic, n in sorted(self.counts.items())]
        values += [KeyValue(key=f'{topic} publishers',
                            value=str(self._subs[topic].get_publisher_count()))
                   for topic in sorted(self.counts)]
        values += [KeyValue(key=f'{topic} lost', value=str(n))
                   for topic, n in sorted(self.lost.items())]
        lost = sum(self.lost.values())
        status = DiagnosticStatus(
            level=DiagnosticStatus.ERROR if lost else DiagnosticStatus.OK, name='recorder',
            message=(f'recording {len(self.counts)} topics'
                     + (f'; {lost} messages lost by the middleware' if lost else '')),
            hardware_id=self.output, values=values)
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._counts.publish(msg)
        if lost:
            self._diag_pub.publish(msg)   # a loss is an error a monitor must see

    def _fail(self, reason: str) -> None:
        self.failed = reason
        self.get_logger().error(f'recording stopped: {reason}')
        self._publish_failure()

    def _publish_failure(self) -> None:
        status = DiagnosticStatus(level=DiagnosticStatus.ERROR, name='recorder',
                                  message=f'recording stopped: {self.failed}',
                                  hardware_id=self.output)
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(msg)

    def finish(self) -> int:
        """Finish the bag (summary, indexes, metadata.yaml); return 1 if recording failed."""
        if self.bag is not None:
            try:
                self.bag.close()
            except BagError as exc:
                self.failed = self.failed or str(exc)
        if self.failed:
            print(f'recorder: error: {self.failed}', file=sys.stderr)
            return 1
        return 0


def main(args: list[str] | None = None) -> int:
    """Run the recorder until SIGINT or SIGTERM, then finish the bag; return the exit code."""
    return run_node(Recorder, args)


if __name__ == '__main__':
    sys.exit(main())
