"""
Replay node: republishes a bag's serialized messages with their timing and QoS.

Like ``ros2 bag play``: each message is published when ``(log_time - first) / rate`` has
elapsed on the steady clock; ``clock`` publishes rosgraph_msgs/Clock with the bag time. The
playback is a steady-clock timer of the executor (every ``TICK_PERIOD``: each message whose
scaled time is due), on the main loop of every fsmc node
(:func:`fsmc_ros.nodes.process.run_node`). It starts once every publisher has matched a
subscriber (at most 10 s); at the end of the bag (without ``loop``) the node ends the loop,
and :meth:`Replay.finish` waits until reliable readers acknowledged every message.

ROS parameters (``replay BAG [--rate R] [--topics ...] [--clock] [--loop]`` and ``fsmc
replay`` set them from their arguments; a bad value is one line ``PROG: error: ...`` and exit
code 2):
  bag (string, read-only): bag directory or .mcap file.
  rate (double, default 1, in (0, 1000]): time scale; a change applies from the current
    bag time on.
  topics (string[], read-only, default empty: every topic but service events): only these.
  clock (bool, read-only, default false): publish /clock with the bag time.
  loop (bool, default false): start again at the end of the bag.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from functools import partial
from typing import Any
from collections.abc import Iterator

from fsmc_ros.bag import BagError, BagReader
from fsmc_ros.bag.playback import add_replay_arguments
from fsmc_ros.bag.msgdefs import normalize_type
from fsmc_ros.core.params import Config
from fsmc_ros.nodes.base import FsmcNode, NodeParam
from fsmc_ros.nodes.process import run_node
from fsmc_ros.nodes.recorder import message_class
import rclpy
from rclpy.duration import Duration
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

TICK_PERIOD = 0.001          # [s] playback timer: a message is late by at most this
SUBSCRIBER_TIMEOUT = 10.0    # [s] wait for every publisher to match a subscriber
MATCH_GRACE = 0.3            # [s] the subscriber side may match the publisher a little later
FLUSH_TIMEOUT = 5.0          # [s] wait for reliable readers to acknowledge, at the end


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


def node_params() -> dict[str, NodeParam]:
    """Parameters of the replay node."""
    return {
        'bag': NodeParam('', 'bag directory or .mcap file', read_only=True),
        'rate': NodeParam(1.0, 'time scale of the playback (2: twice as fast)', '', 0.0,
                          1000.0, lo_open=True),
        'topics': NodeParam((), 'only these topics (empty: every topic but service events)',
                            read_only=True),
        'clock': NodeParam(False, 'publish /clock with the bag time', read_only=True),
        'loop': NodeParam(False, 'start again at the end of the bag'),
    }


class Replay(FsmcNode):
    """Publishes the messages of a bag in real time (scaled by ``rate``) from a timer."""

    NODE_NAME = 'replay'
    GRAPH_NODE = False

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(node_params(), **kwargs)
        if not self.values['bag']:
            raise BagError('no bag given (parameter bag)')
        self.reader = BagReader(self.values['bag'])
        try:
            self._add_publishers(list(self.values['topics']) or None)
        except BagError:
            self.reader.close()
            raise
        self.rate = float(self.values['rate'])
        self.published = 0
        self._messages: Iterator[tuple[str, str, bytes, int, int]] | None = None
        self._pending: tuple[str, bytes, int] | None = None
        self._first = 0            # [ns] log time of the first message of the bag
        self._anchor = (0, 0)      # (steady [ns], bag time since the first message [ns])
        self._pass_published = 0
        now = self.steady_clock.now().nanoseconds
        self._wait_until = now + int(SUBSCRIBER_TIMEOUT * 1e9)
        self._start_at: int | None = None
        self.finish_setup()
        self.create_timer(TICK_PERIOD, self._tick, clock=self.steady_clock)

    def _add_publishers(self, topics: list[str] | None) -> None:
        reader = self.reader
        # like ros2 bag play: service-event topics only when asked for
        self.topics = [t for t, info in reader.topics.items()
                       if (t in topics if topics is not None else not info.service)]
        missing = sorted(set(topics or ()) - set(reader.topics))
        if missing:
            raise BagError(f'{reader.path}: no topic {", ".join(missing)} in the bag')
        reader.check_decodable(self.topics)  # raw bytes go out as CDR: refuse other encodings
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
            self.get_logger().warning(line)
        self.clock_pub = (self.create_publisher(Clock, '/clock', 10)
                          if self.values['clock'] else None)

    def configure(self, config: Config, values: dict[str, Any], initial: bool) -> None:
        """Apply ``rate`` (from the current bag time on) and ``loop``."""
        rate = float(values['rate'])
        if not initial and self._messages is not None and rate != self.rate:
            now = self.steady_clock.now().nanoseconds
            steady, bag = self._anchor
            self._anchor = (now, bag + int((now - steady) * self.rate))
        self.rate = rate

    def _ready(self, now: int) -> bool:
        """Return True once subscribers matched (or the wait is over), after a grace."""
        if self._start_at is None:
            if now < self._wait_until and any(
                    p.get_subscription_count() == 0 for p in self.pubs.values()):
                return False
            self._start_at = now + int(MATCH_GRACE * 1e9)
        return now >= self._start_at

    def _start_pass(self, now: int) -> None:
        self._messages = self.reader.messages(self.topics)
        self._pass_published = 0
        self._pending = None
        self._anchor = (now, 0)
        self._first = -1

    def _tick(self) -> None:
        """Publish every message whose scaled time is due; at the end, loop or end the loop."""
        now = self.steady_clock.now().nanoseconds
        if self.exit_requested:
            return
        if self._messages is None:
            if not self._ready(now):
                return
            self._start_pass(now)
        while True:
            if self._pending is None:
                item = next(self._messages, None)
                if item is None:
                    if self.values['loop'] and self._pass_published:
                        self._start_pass(now)
                        continue
                    self.exit_requested = True
                    return
                topic, _, data, log_time, _ = item
                self._first = log_time if self._first < 0 else self._first
                self._pending = (topic, data, log_time)
            topic, data, log_time = self._pending
            steady, bag = self._anchor
            if steady + (log_time - self._first - bag) / self.rate > now:
                return
            if self.clock_pub is not None:
                msg = Clock()
                msg.clock.sec, msg.clock.nanosec = divmod(log_time, 10**9)
                self.clock_pub.publish(msg)
            self.pubs[topic].publish(data)
            self.published += 1
            self._pass_published += 1
            self._pending = None

    def flush(self, timeout: float) -> bool:
        """Wait up to ``timeout`` s until reliable readers acknowledged every message."""
        deadline = time.monotonic() + timeout
        pubs = list(self.pubs.values()) + ([self.clock_pub] if self.clock_pub else [])
        return all(p.wait_for_all_acked(Duration(seconds=max(deadline - time.monotonic(), 0.0)))
                   for p in pubs)

    def finish(self) -> int:
        """Wait for the acknowledgements, then close the bag."""
        try:
            # Destroying a writer drops what its readers have not acknowledged yet: without
            # this the last message of a bag was lost (seen under load in test_bag_replay).
            if self.published and rclpy.ok(context=self.context):
                self.flush(FLUSH_TIMEOUT)
        finally:
            self.reader.close()
        return 0


def replay_overrides(bag: str | os.PathLike, rate: float = 1.0,
                     topics: list[str] | None = None, clock: bool = False,
                     loop: bool = False) -> list[Parameter]:
    """Return the replay node's parameters for the arguments of ``replay BAG ...``."""
    params = [Parameter('bag', value=os.fspath(bag)), Parameter('rate', value=float(rate)),
              Parameter('clock', value=bool(clock)), Parameter('loop', value=bool(loop))]
    if topics:
        params.append(Parameter('topics', value=list(topics)))
    return params


def run_replay(bag: str | os.PathLike, rate: float = 1.0, topics: list[str] | None = None,
               clock: bool = False, loop: bool = False, args: list[str] | None = None,
               prog: str = 'fsmc') -> int:
    """Replay a bag until its end (or forever with ``loop``); return an exit code."""
    overrides = replay_overrides(bag, rate, topics, clock, loop)
    return run_node(partial(Replay, parameter_overrides=overrides), args, prog=prog)


def main(args: list[str] | None = None) -> int:
    """Console entry point: ``replay BAG [--rate R] [--topics ...] [--clock] [--loop]``."""
    parser = argparse.ArgumentParser(prog='replay')
    add_replay_arguments(parser)
    argv = ['replay'] + list(sys.argv[1:] if args is None else args)
    ns = parser.parse_args(rclpy.utilities.remove_ros_args(argv)[1:])
    return run_replay(ns.bag, ns.rate, ns.topics, ns.clock, ns.loop, args=argv, prog='replay')


if __name__ == '__main__':
    sys.exit(main())
