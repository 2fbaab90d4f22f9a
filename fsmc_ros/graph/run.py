"""
A graph run: the whole node graph, each node in its own OS process, without ``ros2``.

:func:`run_graph` starts the four nodes (three on a velocity base, ``plant.model:
velocity``: no dynamic controller; the plant takes ``/cmd_vel``), and the recorder with
``record``, as
``python -m fsmc_ros.nodes.<name> --ros-args --params-file <run.yaml>``, in a fresh
``ROS_DOMAIN_ID`` unless one is set, with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless
set. A collector node in this process subscribes to ``/odom`` and both ``~/state`` topics,
waits until every node is up and every topic of the graph has its publishers and
subscribers, then starts the run by setting ``start_time`` on the plant (and the trajectory
generator in realtime) through their parameter services. After the duration (simulated time
in lockstep) every process gets SIGINT, then SIGTERM, then SIGKILL after timeouts. The
collected series give the Table 1 metrics through :func:`fsmc_ros.core.metrics.compute_metrics`.

With ``record`` the recorder runs on sim time in lockstep (log_time = t_k, like ``fsmc sim
--out``). It is not part of the lockstep handshake, so it may lag the graph: at the end of a
lockstep run the launcher waits until the recorder's message counts (``/recorder/counts``)
have reached what the graph published and stopped growing, then stops the graph
nodes, and the recorder last, which finishes the bag.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any
from collections.abc import Callable

import numpy as np

from fsmc_ros import topics as tp
from fsmc_ros.core.params import Config
from fsmc_ros.core.simulation import disturbance_window, step_count
from fsmc_ros.graph.collector import collected_series, Collector
from fsmc_ros.graph.plan import (graph_model, graph_nodes, GraphError, graph_params_file,
                                 LOCKSTEP_SETTLE, LOCKSTEP_STALL, node_arguments,
                                 PER_STEP_TOPICS, per_step_topics, pick_domain_id,
                                 RECORDER_SIGINT_TIMEOUT, REALTIME_LEAD)
from fsmc_ros.graph.processes import check_alive, cpu_seconds, killed_at_stop, stop_processes


@dataclasses.dataclass
class GraphResult:
    """What a graph run produced: time series by stamp, metrics, exit codes."""

    mode: str
    config: Config
    series: dict[str, np.ndarray]
    metrics: dict[str, Any]
    exit_codes: dict[str, int | None]
    wall_s: float
    run_wall_s: float
    log_dir: str
    diagnostics: list[Any] = dataclasses.field(default_factory=list)
    t0_ns: int = 0   # stamp of simulated t = 0 (the start of a realtime run) [ns]
    route: Any = None   # the PathReference of a route run (path_file), else None
    # CPU time of each process during the run [s] (graph.processes.cpu_seconds; Linux)
    run_cpu_s: dict[str, float] = dataclasses.field(default_factory=dict)


def run_graph(config: Config, mode: str = 'lockstep', domain_id: int | None = None,
              record: str | None = None, connect_timeout: float = 60.0,
              node_params: dict[str, dict[str, Any]] | None = None,
              log_dir: str | None = None, python: str = sys.executable,
              on_collector: Callable[[Any], None] | None = None,
              namespace: str = '/', path_file: str | None = None,
              live_view: tuple[str, int] | None = None) -> GraphResult:
    """
    Run the graph of ``config`` in ``mode`` for ``config.scenario.duration``; return its result.

    Every node runs in ``namespace`` (their topics with it; /clock remapped into it), so two
    graphs can share a domain.

    With ``path_file`` the generator follows that route and the plant starts on its start;
    the run ends as :func:`~fsmc_ros.core.path_sim.simulate_path` ends it (at rest at the
    goal for ``path.settle_time``: :func:`~fsmc_ros.core.path_sim.settled_index` on the
    collected series), or after ``config.scenario.duration``; the metrics include the path
    metrics.

    Raises :class:`GraphError` naming the node if a node dies, never connects or the run
    does not finish; every process started is stopped in any case. ``on_collector`` is
    called with the in-process collector once it exists (for benchmarks that watch it).

    With ``live_view`` = (host, port) the live view node (:mod:`fsmc_ros.nodes.live_view`)
    runs beside the graph, in its namespace, serving it over Foxglove WebSocket there; the
    run starts once it serves.
    """
    if mode not in ('realtime', 'lockstep'):
        raise ValueError(f'mode = {mode!r}: expected realtime or lockstep')
    wall0 = time.monotonic()
    domain = pick_domain_id() if domain_id is None else int(domain_id)
    logs = Path(log_dir or tempfile.mkdtemp(prefix='fsmc_bringup_'))
    logs.mkdir(parents=True, exist_ok=True)
    route = None
    if path_file is not None:
        route, node_params = _route_params(config, path_file, node_params)
    params = graph_params_file(config, mode, logs, node_params, bool(record), namespace)
    from fsmc_ros.nodes.process import localhost_env
    env = localhost_env()
    env['ROS_DOMAIN_ID'] = str(domain)
    env.setdefault('PYTHONUNBUFFERED', '1')
    n = step_count(config.scenario.duration, config.scenario.dt)  # steps t_1 .. t_n
    collector = Collector(domain, namespace, graph_model(config))
    if on_collector is not None:
        on_collector(collector)
    procs: dict[str, subprocess.Popen] = {}
    files = []
    names = list(graph_nodes(config)) + (['recorder'] if record else []) + (
        ['live_view'] if live_view else [])
    codes: dict[str, int | None] = {}
    run_wall = 0.0
    run_cpu: dict[str, float] = {}
    end_ns: list[int] = []   # a route run: stamp of its last step, once known
    try:
        for name in names:
            cmd = [python, '-m', f'fsmc_ros.nodes.{name}', '--ros-args', '--params-file',
                   str(params)] + node_arguments(namespace)
            if name == 'recorder':
                # on sim time in lockstep: log_time = t_k (its timers are on the steady clock)
                cmd += ['-p', f'output:={record}', '-p', 'run_config:=true']
                if mode == 'lockstep':
                    cmd += ['-p', 'use_sim_time:=true']
            if name == 'live_view':
                cmd += ['-p', f'host:={live_view[0]}', '-p', f'port:={int(live_view[1])}']
            out = open(logs / f'{name}.log', 'wb')
            files.append(out)
            procs[name] = subprocess.Popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT,
                                           stdin=subprocess.DEVNULL, start_new_session=True)
        deadline = time.monotonic() + connect_timeout
        while True:
            check_alive(procs, logs)
            missing = collector.missing(mode, bool(record))
            if record and not missing:
                # the recorder's side too: what a writer sends before then is lost to the bag
                topics = tuple(t for t in per_step_topics(config)
                               if mode == 'lockstep' or t != tp.CLOCK)   # realtime: no /clock
                missing = [f'recorder ({t}: publisher not matched by its reader)'
                           for t in collector.recorder_unmatched(topics)]
            if live_view and collector.node.count_publishers(
                    collector.resolve(tp.LIVE_VIEW_MARKERS)) < 1:
                missing.append('live_view')   # it advertises its markers once it serves
            if not missing:
                break
            if time.monotonic() > deadline:
                raise GraphError('never connected: ' + ', '.join(missing))
            collector.spin(0.1)
        starters = ['simulated_plant'] + (['trajectory_generator'] if mode == 'realtime'
                                          else [])
        clients = {name: collector.parameter_client(name) for name in starters}
        if mode == 'lockstep':
            collector.spin(LOCKSTEP_SETTLE)
        run0 = time.monotonic()
        cpu0 = cpu_seconds(procs)
        if mode == 'lockstep':
            collector.set_parameter(clients['simulated_plant'], 'simulated_plant',
                                    'start_time', 0.0)
            t0_ns = 0
            early = _route_end(collector, route, config, 0, end_ns) if route else None
            _wait_lockstep_end(collector, procs, logs, n, config.scenario.dt, early)
            if end_ns:
                n = int(round(end_ns[0] / 1e9 / config.scenario.dt))
            if record:
                _wait_recorder(collector, procs, logs, n, per_step_topics(config))
        else:
            start = time.time() + REALTIME_LEAD
            t0_ns = int(round(start * 1e9))
            for name, client in clients.items():
                collector.set_parameter(client, name, 'start_time', start)
            if time.time() > start:
                raise GraphError(f'starting the run took longer than {REALTIME_LEAD} s')
            early = _route_end(collector, route, config, t0_ns, end_ns) if route else None
            checked = time.monotonic()
            while time.time() < start + config.scenario.duration:
                check_alive(procs, logs)
                collector.spin(0.05)
                if early is not None and time.monotonic() - checked > 0.25:
                    checked = time.monotonic()
                    if early():
                        break
        run_wall = time.monotonic() - run0
        cpu = cpu_seconds(procs)
        run_cpu = {k: v - cpu0[k] for k, v in cpu.items() if k in cpu0}
        collector.spin(0.1)
    finally:
        # the graph first, the recorder last: it keeps receiving until the publishers are gone
        codes = stop_processes({k: p for k, p in procs.items() if k != 'recorder'})
        if 'recorder' in procs:
            codes.update(stop_processes({'recorder': procs['recorder']},
                                        RECORDER_SIGINT_TIMEOUT))
        for f in files:
            f.close()
        collected = collector
        collected.decode()
        collected.close()
    # a node that had to be killed once the run was over left the results whole (the
    # recorder is the exception: its bag is not finished): said, with its stacks in its log
    hung = [n for n, c in codes.items() if n != 'recorder' and killed_at_stop(c)]
    for name in hung:
        print(f'fsmc: warning: {name} did not exit on SIGINT and was killed after '
              f'the run; its threads\' stacks are in {logs / (name + ".log")}', file=sys.stderr)
    failed = {n: c for n, c in codes.items() if c not in (0, None) and n not in hung}
    if failed:
        name, code = next(iter(failed.items()))
        raise GraphError(f'{name} exited with code {code} (log: {logs / (name + ".log")})')
    if mode == 'lockstep':
        _check_lockstep_complete(collected, n, config.scenario.dt)
    stamps = sorted(s for s in collected.kin if s >= t0_ns)
    if mode == 'realtime':
        stamps = [s for s in stamps if s <= t0_ns + int(config.scenario.duration * 1e9)]
    if end_ns:
        stamps = [s for s in stamps if s <= end_ns[0]]
    if len(stamps) < 2:
        raise GraphError('kinematic_controller published fewer than two states')
    series = collected_series(collected, t0_ns, stamps)
    from fsmc_ros.core.metrics import compute_metrics
    metrics = compute_metrics(series, disturbance_window(config), config.scenario.threshold)
    if route is not None:
        from fsmc_ros.core.metrics import path_metrics
        p = config.path
        metrics.update(path_metrics(series, route.polyline(), route.goal, route.goal_yaw,
                                    route.duration, route.length, p.goal_tolerance,
                                    p.goal_speed_tolerance, p.yaw_goal_tolerance,
                                    p.settle_time, p.goal_omega_tolerance))
    return GraphResult(mode, config, series, metrics, codes, time.monotonic() - wall0,
                       run_wall, str(logs), collected.diagnostics, t0_ns, route, run_cpu)


def _route_params(config: Config, path_file: str,
                  node_params: dict[str, dict[str, Any]] | None
                  ) -> tuple[Any, dict[str, dict[str, Any]]]:
    """Parameterize the route (PathError for a bad file) and hand the file to the nodes."""
    from fsmc_ros.core.path import load_waypoints, path_reference_from_config
    route = path_reference_from_config(load_waypoints(path_file), config)
    file = str(Path(path_file).resolve())
    params = {k: dict(v) for k, v in (node_params or {}).items()}
    for name in ('trajectory_generator', 'simulated_plant'):
        params.setdefault(name, {})['path_file'] = file
    return route, params


def _route_end(collector: Collector, route: Any, config: Config, t0_ns: int,
               end_ns: list[int]) -> Callable[[], bool]:
    """
    Return a check whether a route run is over (at rest at its goal for the settle time).

    It decodes the /odom received since its last call (only /odom: the collector shares the
    CPUs with the graph and decodes the rest at the end), finds the end step with
    :func:`~fsmc_ros.core.path_sim.settled_index`, stores its stamp in ``end_ns`` and says
    True once the last per-step messages of that step are in (the kinematic state, and the
    dynamic state or, on a velocity base, the true pose).
    """
    from rclpy.serialization import deserialize_message
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry
    from fsmc_ros.core.path_sim import settled_index
    from fsmc_ros.nodes.messages import odometry_to_floats, stamp_to_ns
    odom: dict[int, tuple[float, ...]] = {}
    seen = [0]
    velocity = getattr(collector, 'model', 'torque') == 'velocity'

    def newest(key: str) -> int | None:
        raw = collector.raw[key]
        if not raw:
            return None
        if key == 'truth':
            return stamp_to_ns(deserialize_message(raw[-1], PoseStamped).header.stamp)
        return _newest_stamp(raw)

    def over() -> bool:
        if not end_ns:
            raw = collector.raw['odom']
            new, seen[0] = raw[seen[0]:], len(raw)
            for data in new:
                msg = deserialize_message(data, Odometry)
                odom[stamp_to_ns(msg.header.stamp)] = odometry_to_floats(msg)
            stamps = sorted(s for s in odom if s >= t0_ns)
            if not stamps:
                return False
            rows = np.array([odom[s] for s in stamps], dtype=float).reshape(-1, 5)
            series = {'t': (np.array(stamps, dtype=np.int64) - t0_ns) / 1e9,
                      'x': rows[:, 0], 'y': rows[:, 1], 'theta': rows[:, 2], 'v': rows[:, 3],
                      'omega': rows[:, 4]}
            i = settled_index(series, route.goal, route.goal_yaw, route.duration, config.path)
            if i is None:
                return False
            end_ns.append(stamps[i])
        last = [newest('kin'), newest('truth' if velocity else 'dyn')]
        return all(s is not None and s >= end_ns[0] for s in last)

    return over


def _newest_stamp(raw: list[bytes]) -> int | None:
    """Stamp [ns] of the newest serialized controller state in ``raw`` (None if none)."""
    if not raw:
        return None
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Float64MultiArray
    from fsmc_ros.nodes.messages import array_stamp_ns
    return array_stamp_ns(deserialize_message(raw[-1], Float64MultiArray))


def _wait_lockstep_end(collector: Collector, procs: dict[str, subprocess.Popen], logs: Path,
                       n: int, dt: float, early: Callable[[], bool] | None = None) -> None:
    """
    Spin until both controller states of the last step t_n arrived (or ``early()`` says so).

    Only the newest message of each is decoded while the run goes (the collector shares the
    CPUs with the graph). Raise :class:`GraphError` if a node dies or no new state arrives
    for ``LOCKSTEP_STALL`` s.
    """
    from fsmc_ros.nodes.messages import seconds_to_ns
    last = seconds_to_ns(n * dt)
    kin, dyn = collector.raw['kin'], collector.raw['dyn']
    # a velocity base has no dynamic controller: the kinematic state ends the run
    velocity = getattr(collector, 'model', 'torque') == 'velocity'
    seen, quiet_since = -1, time.monotonic()
    checked = time.monotonic()
    while True:
        count = len(kin) + len(dyn)
        if count != seen:
            seen, quiet_since = count, time.monotonic()
            if _newest_stamp(kin) == last and (velocity or _newest_stamp(dyn) == last):
                return
            if early is not None and time.monotonic() - checked > 0.5:
                checked = time.monotonic()
                if early():
                    return
        elif time.monotonic() - quiet_since > LOCKSTEP_STALL:
            stamp = _newest_stamp(kin)
            at = 'before t_0' if stamp is None else f'at t = {stamp / 1e9:g} s'
            raise GraphError(f'lockstep run stalled {at} of {n * dt:g} s: no controller '
                             f'state for {LOCKSTEP_STALL:g} s')
        check_alive(procs, logs)
        collector.spin(0.05)


def _check_lockstep_complete(collector: Collector, n: int, dt: float) -> None:
    """
    Raise :class:`GraphError` unless every step t_0 .. t_n was received on every topic.

    A lockstep run has exactly one /odom and one state per controller per step; a gap means
    this process fell more than the QoS depth behind the graph and the run cannot be
    analysed (it is never filled in).
    """
    from fsmc_ros.nodes.messages import seconds_to_ns
    want = [seconds_to_ns(k * dt) for k in range(n + 1)]
    stores = [(tp.ODOM, collector.odom), (tp.KINEMATIC_STATE, collector.kin)]
    model = getattr(collector, 'model', 'torque')
    if model == 'velocity':
        stores.append((tp.GROUND_TRUTH, collector.truth))
    else:
        stores.append((tp.DYNAMIC_STATE, collector.dyn))
    if model == 'torque_truth':
        stores.append((tp.GROUND_TRUTH, collector.truth))
    for topic, store in stores:
        lost = [s for s in want if s not in store]
        if lost:
            raise GraphError(f'{topic}: {len(lost)} of {n + 1} steps not received, first at '
                             f't = {lost[0] / 1e9:g} s (bringup fell behind the graph)')


def _wait_recorder(collector: Collector, procs: dict[str, subprocess.Popen], logs: Path,
                   n: int, topics: tuple[str, ...] = PER_STEP_TOPICS) -> None:
    """
    Wait until the recorder has written every message of the lockstep run.

    That is: at least ``n + 1`` on each per-step topic, at least what the collector itself
    received on ``/odom`` and the ``~/state`` topics (re-sends included), and per-step counts
    that no longer grow over two of its reports. Raise :class:`GraphError` once the counts
    have not grown for ``LOCKSTEP_STALL`` s while some are short (a lost message), or after
    a budget that grows with ``n``.
    """
    budget = 30.0 + 0.01 * n
    resolve = getattr(collector, 'resolve', lambda topic: topic)
    start = time.monotonic()
    grew = start
    previous: dict[str, int] | None = None
    seen = 0
    short: dict[str, tuple[int, int]] = {}
    while True:
        check_alive(procs, logs)
        reports = collector.recorder_reports(seen)
        seen = len(collector.recorder_counts)
        for counts in reports:
            need = {topic: n + 1 for topic in topics}
            need[tp.ODOM] = max(n + 1, len(collector.raw['odom']))
            need[tp.KINEMATIC_STATE] = max(n + 1, len(collector.raw['kin']))
            if tp.DYNAMIC_STATE in need:
                need[tp.DYNAMIC_STATE] = max(n + 1, len(collector.raw['dyn']))
            # the recorder counts by the names it recorded: resolved in the graph's namespace
            need = {resolve(t): k for t, k in need.items()}
            have = {t: counts.get(t, 0) for t in need}   # not /diagnostics: it never stops
            short = {t: (have[t], k) for t, k in need.items() if have[t] < k}
            if not short and have == previous:
                return
            if have != previous:
                grew = time.monotonic()
            previous = have
        now = time.monotonic()
        if now - start > budget or (short and now - grew > LOCKSTEP_STALL):
            text = ', '.join(f'{t} {have} of {want}' for t, (have, want) in short.items())
            raise GraphError(f'recorder did not receive every message after {now - start:.0f} s'
                             + (f': {text}' if text else ''))
        collector.spin(0.05)
