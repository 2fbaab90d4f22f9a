"""
The ``bag`` and ``replay`` sub-commands of the ``fsmc`` CLI.

The CLI calls ``add_bag_parser(subparsers)`` and ``add_replay_parser(subparsers)``; each
sub-command sets ``func`` to a handler taking the parsed namespace and returning an exit code.
Bag errors print one line ``fsmc: error: <message>`` on stderr and return 2.
"""

from __future__ import annotations

import argparse
from datetime import datetime, timezone
import sys
from typing import Any
from collections.abc import Callable

from fsmc_ros.bag import BagError
from fsmc_ros.bag.playback import add_replay_arguments
from fsmc_ros.commands.report import add_param_arg, overrides_of, UsageError


def _guarded(handler: Callable[[argparse.Namespace], int]
             ) -> Callable[[argparse.Namespace], int]:
    def run(args: argparse.Namespace) -> int:
        try:
            return handler(args)
        except BagError as exc:
            print(f'fsmc: error: {exc}', file=sys.stderr)
            return 2
    run.__doc__ = handler.__doc__
    return run


def _time(ns: int) -> str:
    stamp = datetime.fromtimestamp(ns / 1e9, tz=timezone.utc)
    return f'{stamp:%b %d %Y %H:%M:%S}.{ns % 10**9:09d} ({ns // 10**9}.{ns % 10**9:09d})'


def _size(size: int) -> str:
    value, unit = float(size), 0
    units = ('B', 'KiB', 'MiB', 'GiB', 'TiB')
    while value >= 1024 and unit < len(units) - 1:
        value /= 1024
        unit += 1
    return f'{value:.0f} B' if unit == 0 else f'{value:.1f} {units[unit]}'


def _strip(text: str, suffix: str) -> str:
    return text[:-len(suffix)] if text.endswith(suffix) else text


def format_info(reader: Any) -> str:
    """Return what ``ros2 bag info`` prints for an open bag (services listed apart)."""
    topics = [t for _, t in sorted(reader.topics.items()) if not t.service]
    services = [t for _, t in sorted(reader.topics.items()) if t.service]
    pad = ' ' * 19
    files = [f.name if reader.metadata is not None else str(f) for f in reader.files]
    lines = [f'Files:             {files[0]}'] + [pad + f for f in files[1:]]
    lines += [
        f'Bag size:          {_size(sum(f.stat().st_size for f in reader.files))}',
        'Storage id:        mcap',
        f'ROS Distro:        {reader.ros_distro or "unknown"}',
        f'Duration:          {reader.duration_ns // 10**9}.{reader.duration_ns % 10**9:09d}s',
        f'Start:             {_time(reader.start_ns)}',
        f'End:               {_time(reader.end_ns)}',
        f'Messages:          {sum(t.count for t in topics)}',
    ]
    rows = [f'Topic: {t.name} | Type: {t.type} | Count: {t.count} | '
            f'Serialization Format: {t.serialization_format}' for t in topics]
    lines.append('Topic information: ' + (f'\n{pad}'.join(rows)))
    lines.append(f'Services:          {len(services)}')
    rows = [f'Service: {_strip(t.name, "/_service_event")} | Type: {_strip(t.type, "_Event")}'
            f' | Event Count: {t.count} | Serialization Format: {t.serialization_format}'
            for t in services]
    lines.append('Service information: ' + (f'\n{pad}  '.join(rows)))
    return '\n'.join(line.rstrip() for line in lines)


@_guarded
def bag_info(args: argparse.Namespace) -> int:
    """Print topics, types, counts, duration, start and end of a bag."""
    from fsmc_ros.bag import BagReader
    with BagReader(args.bag, tolerant=getattr(args, 'tolerant', False)) as reader:
        print(format_info(reader))
    return 0


@_guarded
def bag_recover(args: argparse.Namespace) -> int:
    """Rescue every complete message of a killed recording into a finished bag."""
    from fsmc_ros.bag import recover
    counts = recover(args.broken, args.out)
    for topic, count in sorted(counts.items()):
        print(f'  {topic}: {count}')
    print(f'recovered {sum(counts.values())} messages into {args.out}')
    return 0


@_guarded
def replay(args: argparse.Namespace) -> int:
    """Republish a bag over ROS 2 (see fsmc_ros.nodes.replay), or serve it to Foxglove."""
    overrides_of(args)   # a bad -p is one line before anything starts
    if args.foxglove is not None:
        return _replay_foxglove(args)
    if args.params:
        raise UsageError('-p sets the run configuration the bag records, which only '
                         '--foxglove uses (limit lines, footprint); the ROS 2 replay '
                         'republishes the recorded messages as they are')
    from fsmc_ros.nodes.replay import run_replay  # rclpy: only when replaying
    return run_replay(args.bag, rate=args.rate, topics=args.topics, clock=args.clock,
                      loop=args.loop)


def _replay_foxglove(args: argparse.Namespace) -> int:
    """Serve the bag over Foxglove WebSocket with playback control (nodes/foxglove_replay)."""
    if args.topics or args.clock:
        raise UsageError('--foxglove serves every topic of the bag and no /clock: '
                         'drop --topics / --clock')
    from fsmc_ros.commands.bringup import check_listen_address
    from fsmc_ros.nodes.foxglove_replay import serve_bag
    check_listen_address(args.foxglove)
    host, port = args.foxglove

    def announce(url: str) -> None:
        print(f'fsmc: serving {args.bag} on {url} (Foxglove: open connection, Foxglove '
              'WebSocket; play, pause, seek and speed from its player); Ctrl-C ends',
              file=sys.stderr)

    try:
        return serve_bag(args.bag, host, port, args.rate, args.loop, announce,
                         overrides_of(args))
    except ValueError as exc:
        raise UsageError(f'--foxglove: {exc}') from None


def add_bag_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``bag info BAG`` and ``bag recover BROKEN OUT`` to an argparse sub-parser set."""
    parser = subparsers.add_parser('bag', help='inspect and recover MCAP bags')
    sub = parser.add_subparsers(dest='bag_command', required=True)
    info = sub.add_parser('info', help='topics, types, counts and duration of a bag')
    info.add_argument('bag', help='bag directory or .mcap file')
    info.add_argument('--tolerant', action='store_true',
                      help='also read an unfinished (killed) recording')
    info.set_defaults(func=bag_info)
    rec = sub.add_parser('recover', help='turn a killed recording into a finished bag')
    rec.add_argument('broken', help='unfinished bag directory or .mcap file')
    rec.add_argument('out', help='new bag directory (must not exist)')
    rec.set_defaults(func=bag_recover)
    return parser


def add_replay_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``replay BAG [--rate R] [--topics ...] [--clock] [--loop] [-p NAME:=VALUE]``."""
    parser = subparsers.add_parser('replay', help='republish a bag with its timing and QoS')
    add_replay_arguments(parser)
    from fsmc_ros.commands.bringup import listen_address
    parser.add_argument('--foxglove', nargs='?', const='127.0.0.1:8765', type=listen_address,
                        metavar='[HOST:]PORT',
                        help='serve the bag over Foxglove WebSocket instead of ROS 2, with '
                             "Foxglove's playback control (default 127.0.0.1:8765)")
    add_param_arg(parser, over="the run's configuration the bag records (its fsmc_ros "
                  'metadata record, else the defaults)', note=': with --foxglove, the '
                  "limit lines (limits.v_max, limits.omega_max) and the robot's footprint "
                  '(robot.half_track); refused without it (the messages go out as recorded)',
                  example='limits.v_max:=0.5')
    parser.set_defaults(func=replay)
    return parser
