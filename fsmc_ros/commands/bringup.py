"""``fsmc bringup``: run the ROS 2 node graph and print the metrics of the run."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

from fsmc_ros.commands.report import (add_param_arg, config_of, report_run,
                                      scenario_options, UsageError)
from fsmc_ros.core.trajectory import PATHS
from fsmc_ros.graph.plan import GraphError


def _namespace(text: str) -> str:
    """Check a ROS namespace: ``/`` or ``/name[/name...]`` of letters, digits and ``_``."""
    ns = '/' + text.strip('/')
    tokens = ns.strip('/').split('/') if ns != '/' else []
    for token in tokens:
        if not token or not (token[0].isalpha() or token[0] == '_') or not all(
                c.isalnum() or c == '_' for c in token):
            raise argparse.ArgumentTypeError(
                f'{text!r} is not a ROS namespace (names of letters, digits and _, not '
                'starting with a digit)')
    return ns


def listen_address(text: str) -> tuple[str, int]:
    """Parse ``--foxglove [HOST:]PORT`` (host default 127.0.0.1) for argparse."""
    from fsmc_ros.nodes.foxglove_server import parse_address
    try:
        return parse_address(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def check_listen_address(address: tuple[str, int] | None, option: str = '--foxglove') -> None:
    """Raise UsageError (one line) unless a server can listen on ``address`` now."""
    if address is None:
        return
    from fsmc_ros.nodes.foxglove_server import check_address
    try:
        check_address(*address)
    except ValueError as exc:
        raise UsageError(f'{option}: {exc}') from None


def cmd_bringup(args: argparse.Namespace) -> int:
    """Run the node graph and print the Table 1 metrics of the run."""
    if args.plant_only:
        return _plant_only(args, scenario_options(args))
    config = config_of(args, scenario_options(args))
    if args.record and Path(args.record).exists():
        raise UsageError(f'--record {args.record}: already exists')
    live_view = getattr(args, 'foxglove', None)
    check_listen_address(live_view)
    if live_view:
        host, port = live_view
        if port == 0:   # any free port: chosen here, so that it can be printed
            from fsmc_ros.nodes.foxglove_server import free_port
            port = free_port(host)
            live_view = (host, port)
        print(f'fsmc: live view on ws://{host}:{port} (Foxglove: open connection, '
              'Foxglove WebSocket; layout config/foxglove/fsmc.json)', file=sys.stderr)
    path = getattr(args, 'path', None)
    if path:
        config = _route_config(config, path, args.duration)
    try:
        from fsmc_ros.graph.run import run_graph
        result = run_graph(config, args.mode, record=args.record, namespace=args.namespace,
                           path_file=path, live_view=live_view)
    except GraphError as exc:
        print(f'fsmc: error: {exc}', file=sys.stderr)
        return 1
    suffix = '; nodes exited ' + ', '.join(f'{n}={c}' for n, c in result.exit_codes.items())
    if path:
        report_run('fsmc bringup', config.with_values(
            scenario__duration=float(result.series['t'][-1])), result.metrics, args.json,
            bag=args.record, suffix=suffix, mode=args.mode, trajectory='path',
            reference='consistent', path=str(path),
            goal_reached=_goal_message(result.diagnostics))
        return 0
    scale = _warn(config, result)
    report_run('fsmc bringup', config, result.metrics, args.json, bag=args.record,
               suffix=suffix, mode=args.mode, time_scale=scale)
    return 0


def _plant_only(args: argparse.Namespace, overrides: dict[str, Any]) -> int:
    """Run the simulated plant alone, as a robot's driver, until Ctrl-C (``--plant-only``)."""
    from fsmc_ros.core.simulation import build_trajectory
    from fsmc_ros.graph.robot import domain_id, run_plant_only
    if args.record or args.path or getattr(args, 'foxglove', None):
        raise UsageError('--plant-only runs the plant alone: no --record, --path or '
                         '--foxglove')
    # a robot has no scheduled disturbance: off unless -p sets one again
    values = {f'disturbance.{c}.amplitude': 0.0 for c in ('dv', 'domega', 'r_v', 'r_omega')}
    values.update(overrides)
    config = config_of(args, values)
    traj, _ = build_trajectory(config)
    x, y, th = traj.initial_pose(config.scenario.initial_error)
    inputs = '/cmd_vel' if config.plant.commands_velocity else '/wheel_torques'

    def ready() -> None:
        print(f'fsmc bringup: simulated_plant alone ({config.plant.model} plant, realtime, '
              f'ROS_DOMAIN_ID={domain_id()}): {inputs} in, /odom out, from ({x:.3f}, '
              f'{y:.3f}, {th:.3f} rad); Ctrl-C stops it', file=sys.stderr, flush=True)

    return run_plant_only(config, duration=args.duration, on_ready=ready)


def _route_config(config: Any, path: str, duration: Any) -> Any:
    """Set the duration of a route run: at most its duration + path.goal_timeout (settled)."""
    from fsmc_ros.core.path import load_waypoints, path_reference_from_config
    route = path_reference_from_config(load_waypoints(path), config)  # PathError: exit 2
    if duration is not None:
        return config
    return config.with_values(scenario__duration=route.duration + config.path.goal_timeout)


def _goal_message(diagnostics: Any) -> Any:
    """Return the kinematic controller's last "goal reached" text on /diagnostics, or None."""
    found = None
    for array in diagnostics:
        for status in array.status:
            if status.name.endswith('kinematic_controller') and \
                    status.message.startswith('goal reached'):
                found = status.message.split(';')[0]
    return found


def _warn(config: Any, result: Any) -> float:
    """Print the warning lines fsmc sim prints for the run (re-timing, gains, divergence)."""
    from types import SimpleNamespace
    from fsmc_ros.core.simulation import build_trajectory, run_warnings
    traj, scale = build_trajectory(config)
    # the reference the generator published (the collector's misses the first stamps of a
    # realtime run, and the torque graph's has none)
    v_r = traj.evaluate(np.asarray(result.series['t'], dtype=float)).v_r
    run = SimpleNamespace(config=config, time_scale=scale, data={'v_r': v_r})
    for line in run_warnings(run, result.metrics):
        print(f'fsmc: warning: {line}', file=sys.stderr)
    return scale.scale


def add_parser(subparsers: Any) -> None:
    """Add the ``bringup`` sub-command to the ``fsmc`` CLI."""
    p = subparsers.add_parser('bringup', help='run the ROS 2 node graph and print its metrics')
    p.add_argument('--mode', choices=('realtime', 'lockstep'), default='lockstep',
                   help='lockstep (plant is the clock, deterministic) or realtime')
    p.add_argument('--trajectory', choices=PATHS, help='reference trajectory (default circle)')
    p.add_argument('--reference', choices=('paper', 'consistent'),
                   help='reference form (default paper)')
    p.add_argument('--controller', help='kinematic law (kinematic.law)')
    p.add_argument('--config', help='YAML parameter file (default config/paper.yaml)')
    p.add_argument('--duration', type=float, help='run duration [s] (sim time in lockstep)')
    p.add_argument('--dt', type=float, help='control step [s]')
    add_param_arg(p, note=': the graph\'s nodes run with it (a --record bag records it)',
                  example='kinematic.k:=20')
    p.add_argument('--record', metavar='BAG_DIR', help='also record the run to a bag')
    p.add_argument('--namespace', default='/', type=_namespace,
                   help='ROS namespace of every node and topic (default /): two graphs with '
                        'different namespaces can share a domain')
    p.add_argument('--path', help='follow the route of a waypoint file (as fsmc sim --path) '
                   'and end once at rest at its goal')
    p.add_argument('--foxglove', nargs='?', const='127.0.0.1:8765', type=listen_address,
                   metavar='[HOST:]PORT',
                   help='also run the live view: the graph over Foxglove WebSocket on '
                        '[HOST:]PORT (default 127.0.0.1:8765; host 127.0.0.1 unless given) '
                        'and RViz markers on live_view/markers')
    p.add_argument('--plant-only', action='store_true',
                   help='run only simulated_plant, in realtime, as a robot\'s driver (/cmd_vel '
                        'in, /odom out; scheduled disturbances off) until Ctrl-C or '
                        '--duration [s]; for fsmc calibrate and the nodes run by hand')
    p.add_argument('--json', action='store_true', help='print one JSON object')
    p.set_defaults(func=cmd_bringup)
