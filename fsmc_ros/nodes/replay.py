"""
Replay node: republishes a bag's serialized messages with their timing and QoS.

Like ``ros2 bag play``: each message is published when ``(log_time - first) / rate`` has
elapsed on the wall clock; ``clock`` publishes rosgraph_msgs/Clock with the bag time.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time
from typing import Any

from fsmc_ros.bag import BagError, BagReader
from fsmc_ros.bag.playback import add_replay_arguments
from fsmc_ros.bag.msgdefs import normalize_type
from fsmc_ros.nodes.recorder import message_class
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock


def qos_from_profiles(profiles: list[dict[str, Any]]) -> QoSProfile:
    """Return the QoS to publish with from a topic's recorded offered_qos_profiles."""
    if not profiles:
        return QoSProfile(depth=10)
    first = profiles[0]

    def policy(value: Any, enum: Any, default: Any) -> Any:
        try:
            return enum[str(value).upper()] if not isinstance(value, int) else enum(value)
        except (KeyError, ValueError):
            return default

    reliable = all(policy(p.get('reliability'), ReliabilityPolicy, ReliabilityPolicy.RELIABLE)
                   == ReliabilityPolicy.RELIABLE for p in profiles)
    latched = all(policy(p.get('durability'), DurabilityPolicy, DurabilityPolicy.VOLATILE)
                  == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=max(int(first.get('depth', 10) or 10), 1),
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


class Replay(Node):
    """Publishes the messages of an open bag in real time (scaled by ``rate``)."""

    def __init__(self, reader: BagReader, rate: float = 1.0, topics: list[str] | None = None,
                 clock: bool = False) -> None:
        super().__init__('replay')
        self.reader = reader
        self.rate = rate
        # like ros2 bag play: service-event topics only when asked for
        self.topics = [t for t, info in reader.topics.items()
                       if (t in topics if topics is not None else not info.service)]
        missing = sorted(set(topics or ()) - set(reader.topics))
        if missing:
            raise BagError(f'{reader.path}: no topic {", ".join(missing)} in the bag')
        self.pubs = {}
        skipped = []
        for name in list(self.topics):
            info = reader.topics[name]
            try:
                msg_type = message_class(normalize_type(info.type))
            except (ImportError, AttributeError, ValueError, BagError):
                if topics is not None:
                    raise BagError(f'cannot replay {name}: message type {info.type} '
                                   'is not installed') from None
                # a robot's log holds types of packages not installed here: skip, say so
                skipped.append(f'skipping {name}: message type {info.type} is not installed')
                self.topics.remove(name)
                continue
            self.pubs[name] = self.create_publisher(msg_type, name,
                                                    qos_from_profiles(info.qos))
        if not self.topics:
            raise BagError(f'{reader.path}: nothing to replay (no topic of an installed type)')
        for line in skipped:
            self.get_logger().warn(line)
        self.clock_pub = self.create_publisher(Clock, '/clock', 10) if clock else None
        self.published = 0

    def wait_for_subscribers(self, timeout: float) -> None:
        """Give discovery up to ``timeout`` s to match subscribers to every publisher."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and any(
                p.get_subscription_count() == 0 for p in self.pubs.values()):
            time.sleep(0.05)
        time.sleep(0.3)  # the subscriber side may match the publisher a little later

    def play_once(self, stop: list[int]) -> None:
        """Publish every selected message once, at its scaled time."""
        start_wall = time.monotonic()
        first = None
        for topic, _, data, log_time, _ in self.reader.messages(self.topics):
            if stop or not rclpy.ok():
                return
            first = log_time if first is None else first
            due = start_wall + (log_time - first) * 1e-9 / self.rate
            delay = due - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            if self.clock_pub is not None:
                msg = Clock()
                msg.clock.sec, msg.clock.nanosec = divmod(log_time, 10**9)
                self.clock_pub.publish(msg)
            self.pubs[topic].publish(data)
            self.published += 1

    def flush(self, timeout: float) -> bool:
        """Wait up to ``timeout`` s until reliable readers acknowledged every message."""
        from rclpy.duration import Duration
        deadline = time.monotonic() + timeout
        pubs = list(self.pubs.values()) + ([self.clock_pub] if self.clock_pub else [])
        return all(p.wait_for_all_acked(Duration(seconds=max(deadline - time.monotonic(), 0.0)))
                   for p in pubs)


def run_replay(bag: str | os.PathLike, rate: float = 1.0, topics: list[str] | None = None,
               clock: bool = False, loop: bool = False) -> int:
    """Replay a bag until its end (or forever with ``loop``); return an exit code."""
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    with BagReader(bag) as reader:
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        stop: list[int] = []
        previous = {s: signal.signal(s, lambda n, _f: stop.append(n))
                    for s in (signal.SIGINT, signal.SIGTERM)}
        node = None
        try:
            node = Replay(reader, rate, topics, clock)
            node.wait_for_subscribers(10.0)
            while not stop:
                node.play_once(stop)
                if not loop:
                    break
            # Destroying a writer drops what its readers have not acknowledged yet: without
            # this the last message of a bag was lost (seen under load in test_bag_replay).
            node.flush(5.0)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
    return 0


def main(args: list[str] | None = None) -> int:
    """Console entry point: ``replay BAG [--rate R] [--topics ...] [--clock] [--loop]``."""
    parser = argparse.ArgumentParser(prog='replay')
    add_replay_arguments(parser)
    argv = list(sys.argv[1:] if args is None else args)
    ns = parser.parse_args(rclpy.utilities.remove_ros_args(['replay'] + argv)[1:])
    try:
        return run_replay(ns.bag, ns.rate, ns.topics, ns.clock, ns.loop)
    except BagError as exc:
        print(f'replay: error: {exc}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
