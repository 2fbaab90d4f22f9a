"""
``fsmc bringup``: the whole node graph, each node in its own OS process, without ``ros2``.

:func:`run_graph` starts the four nodes (and the recorder with ``record``) as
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

import argparse
import dataclasses
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Tuple

import numpy as np

from fsmc_ros.core.config import load_config, render_yaml
from fsmc_ros.core.params import Config
from fsmc_ros.core.simulation import step_count
from fsmc_ros.core.trajectory import PATHS

NODES = ('trajectory_generator', 'kinematic_controller', 'dynamic_controller',
         'simulated_plant')
KIN_FIELDS = ('x_e', 'y_e', 'theta_e', 's1', 's2', 's2_dot', 'g', 'g_hat', 'v_c', 'omega_c')
DYN_FIELDS = ('s3', 's4', 'v_c_dot', 'omega_c_dot', 'tau_r', 'tau_l')
SIGINT_TIMEOUT = 5.0    # [s] wall time a node gets to exit after SIGINT
SIGTERM_TIMEOUT = 3.0   # [s] then after SIGTERM, before SIGKILL
RECORDER_SIGINT_TIMEOUT = 30.0  # [s] the recorder finishes the bag (summary, indexes) first
# topics on which the lockstep graph publishes at least one message per step t_0 .. t_n
PER_STEP_TOPICS = ('/clock', '/odom', '/joint_states', '/disturbance', '/reference',
                   '/cmd_vel', '/wheel_torques', '/kinematic_controller/state',
                   '/dynamic_controller/state')
REALTIME_LEAD = 0.5     # [s] between "connected" and t = 0 of a realtime run
# [s] between "connected" (as this process sees the graph) and the start of a lockstep run:
# a publisher matches a subscription it has discovered a little later, and t_0 sent before
# would only reach that reader in a re-send (a duplicate t_0 in a recorded bag)
LOCKSTEP_SETTLE = 0.5
# [s] lockstep re-send period of the plant under bringup: the graph is reliable and matched,
# so a re-send only answers a slow step (a loaded machine), never a lost message; each one
# is a duplicate state in a recorded bag
LOCKSTEP_RETRY = 2.0
# [s] wall time without a new controller state after which a lockstep run has stalled (the
# plant re-sends every LOCKSTEP_RETRY, so a live graph is never this quiet)
LOCKSTEP_STALL = 30.0
COLLECTOR_DEPTH = 10_000  # reader queue of the collector's per-step subscriptions [messages]


class GraphError(RuntimeError):
    """A node died, never connected, or the run did not finish; the message names it."""


@dataclasses.dataclass
class GraphResult:
    """What a graph run produced: time series by stamp, metrics, exit codes."""

    mode: str
    config: Config
    series: Dict[str, np.ndarray]
    metrics: Dict[str, Any]
    exit_codes: Dict[str, Optional[int]]
    wall_s: float
    run_wall_s: float
    log_dir: str
    diagnostics: List[Any] = dataclasses.field(default_factory=list)
    t0_ns: int = 0   # stamp of simulated t = 0 (the start of a realtime run) [ns]


def _node_section(name: str, params: Dict[str, Any]) -> str:
    lines = [f'/{name}:', '  ros__parameters:']
    for key, value in params.items():
        if isinstance(value, bool):
            text = 'true' if value else 'false'
        elif isinstance(value, str):
            text = json.dumps(value)
        else:
            text = repr(value)
        lines.append(f'    {key}: {text}')
    return '\n'.join(lines) + '\n'


def graph_params_file(config: Config, mode: str, directory: Path,
                      node_params: Optional[Dict[str, Dict[str, Any]]] = None,
                      record: bool = False) -> Path:
    """Write the ROS 2 params file of a run: the config for all nodes, then per-node values."""
    sections = {name: {'mode': mode} for name in NODES}
    sections['simulated_plant']['start_time'] = -1.0
    if mode == 'lockstep':
        for name in ('trajectory_generator', 'kinematic_controller', 'dynamic_controller'):
            sections[name]['use_sim_time'] = True
        for name in ('kinematic_controller', 'dynamic_controller'):
            sections[name]['use_stamped_cmd_vel'] = True
        sections['simulated_plant']['lockstep_retry_period'] = LOCKSTEP_RETRY
        # the plant's own start condition: /odom (and /clock, which has more) and the state
        # topics matched as bringup expects
        need = expected_subscribers(mode, record)
        sections['simulated_plant']['start_subscribers'] = need[('simulated_plant', '/odom')]
        sections['simulated_plant']['start_state_subscribers'] = need.get(
            ('simulated_plant', '/joint_states'), 0)
    else:
        sections['trajectory_generator']['start_time'] = -1.0
    for name, extra in (node_params or {}).items():
        sections.setdefault(name, {}).update(extra)
    text = render_yaml(config, 'fsmc bringup run parameters')
    text += ''.join(_node_section(n, p) for n, p in sections.items())
    path = directory / 'run.yaml'
    path.write_text(text, encoding='utf-8')
    return path


def expected_subscribers(mode: str, record: bool) -> Dict[Tuple[str, str], int]:
    """Subscriptions each publisher of the graph must have matched before t_0, by (node, topic)."""
    extra = 1 if record else 0
    need = {('trajectory_generator', '/reference'): 1 + extra,     # kinematic controller
            ('kinematic_controller', '/cmd_vel'): 1 + extra,        # dynamic controller
            ('kinematic_controller', '/kinematic_controller/state'): 1 + extra,  # bringup
            ('dynamic_controller', '/wheel_torques'): 1 + extra,     # plant
            ('dynamic_controller', '/dynamic_controller/state'): 1 + extra,      # bringup
            ('simulated_plant', '/odom'): 3 + extra}                 # controllers, bringup
    if mode == 'lockstep':
        # the generator twice (its lockstep input and its sim time), both controllers; the
        # recorder twice (a recorded topic and its sim time)
        need[('simulated_plant', '/clock')] = 4 + 2 * extra
    if record:
        need[('simulated_plant', '/joint_states')] = 1
        need[('simulated_plant', '/disturbance')] = 1
    return need


def pick_domain_id() -> int:
    """Return ROS_DOMAIN_ID from the environment, or a random one in [1, 100]."""
    value = os.environ.get('ROS_DOMAIN_ID')
    if value:
        return int(value)
    return random.SystemRandom().randint(1, 100)


class _Collector:
    """In-process node that watches the graph and records /odom and the controller states."""

    def __init__(self, domain_id: int) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        from fsmc_ros.nodes.common import keep_discovery_local, reliable_qos
        from diagnostic_msgs.msg import DiagnosticArray
        from nav_msgs.msg import Odometry
        from std_msgs.msg import Float64MultiArray
        keep_discovery_local()
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node('fsmc_bringup', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.odom: Dict[int, Tuple[float, ...]] = {}
        self.kin: Dict[int, List[float]] = {}
        self.dyn: Dict[int, List[float]] = {}
        self.diagnostics: List[Any] = []
        self.recorder_counts: List[Any] = []   # DiagnosticArrays from /recorder/counts
        # Raw (serialized) while the run goes: this process shares the CPUs with the graph,
        # so it only appends bytes and decodes them when asked (see decode()).
        self.raw: Dict[str, List[bytes]] = {'odom': [], 'kin': [], 'dyn': []}
        self._decoded = {'odom': 0, 'kin': 0, 'dyn': 0}
        self._types = {'odom': Odometry, 'kin': Float64MultiArray, 'dyn': Float64MultiArray}
        # A deep reader queue: Fast DDS stores (and acknowledges) samples as they arrive, so
        # this queue, not the publisher's, is what overflows when this Python process falls
        # behind the graph for a moment; 10 000 steps is 30 s of a lockstep run here.
        depth = reliable_qos(COLLECTOR_DEPTH)
        self.subs = [
            self.node.create_subscription(Odometry, '/odom', self.raw['odom'].append, depth,
                                          raw=True),
            self.node.create_subscription(Float64MultiArray, '/kinematic_controller/state',
                                          self.raw['kin'].append, depth, raw=True),
            self.node.create_subscription(Float64MultiArray, '/dynamic_controller/state',
                                          self.raw['dyn'].append, depth, raw=True),
            self.node.create_subscription(DiagnosticArray, '/diagnostics',
                                          self.diagnostics.append, 100),
            self.node.create_subscription(DiagnosticArray, '/recorder/counts',
                                          self.recorder_counts.append, 100),
        ]

    def decode(self) -> None:
        """Decode the raw messages received since the last call into the stores by stamp."""
        from rclpy.serialization import deserialize_message
        from fsmc_ros.nodes.common import array_stamp_ns, odometry_to_floats, stamp_to_ns
        for key, raw in self.raw.items():
            start, self._decoded[key] = self._decoded[key], len(raw)
            for data in raw[start:self._decoded[key]]:
                msg = deserialize_message(data, self._types[key])
                if key == 'odom':
                    self.odom[stamp_to_ns(msg.header.stamp)] = odometry_to_floats(msg)
                    continue
                stamp = array_stamp_ns(msg)
                if stamp is not None:
                    (self.kin if key == 'kin' else self.dyn)[stamp] = list(msg.data)

    def spin(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return
            self.executor.spin_once(timeout_sec=min(left, 0.05))

    def missing(self, mode: str, record: bool) -> List[str]:
        """Nodes and connections not there yet, by name."""
        node = self.node
        names = {n for n, _ in node.get_node_names_and_namespaces()}
        missing = [n for n in NODES if n not in names]
        if record and 'recorder' not in names:
            missing.append('recorder')
        need = expected_subscribers(mode, record)
        for (owner, topic), want in need.items():
            if node.count_publishers(topic) < 1 or node.count_subscribers(topic) < want:
                missing.append(f'{owner} ({topic})')
        for sub in self.subs[:3]:
            if sub.get_publisher_count() < 1:
                missing.append(f'{sub.topic_name} publisher')
        if missing:
            return missing
        # The graph view above is this process's; a publisher only sends to the readers it
        # has matched itself, which every node reports on /diagnostics.
        matched = self.matched()
        for (owner, topic), want in need.items():
            have = matched.get(owner, {}).get(topic, 0)
            if have < want:
                missing.append(f'{owner} ({topic}: {have} of {want} subscribers matched)')
        return missing

    def matched(self) -> Dict[str, Dict[str, int]]:
        """Subscriptions matched by each node's publishers, by topic, as last reported."""
        out: Dict[str, Dict[str, int]] = {}
        for array in reversed(self.diagnostics):
            for status in array.status:
                if status.name in out or status.name not in NODES:
                    continue
                out[status.name] = {kv.key[:-len(' subscribers')]: int(kv.value)
                                    for kv in status.values
                                    if kv.key.endswith(' subscribers') and kv.value.isdigit()}
            if len(out) == len(NODES):
                break
        return out

    def parameter_client(self, node_name: str, timeout: float = 10.0) -> Any:
        """Return a parameter client of ``node_name`` once its services are available."""
        from rclpy.parameter_client import AsyncParameterClient
        client = AsyncParameterClient(self.node, node_name)
        deadline = time.monotonic() + timeout
        while not client.wait_for_services(timeout_sec=0.1):
            if time.monotonic() > deadline:
                raise GraphError(f'{node_name}: parameter service not available')
            self.spin(0.01)
        return client

    def set_parameter(self, client: Any, node_name: str, name: str, value: float,
                      timeout: float = 10.0) -> None:
        """Set one parameter of a node through its service; raise GraphError if refused."""
        from rclpy.parameter import Parameter
        deadline = time.monotonic() + timeout
        future = client.set_parameters([Parameter(name, value=value)])
        while not future.done():
            if time.monotonic() > deadline:
                raise GraphError(f'{node_name}: setting {name} timed out')
            self.executor.spin_once(timeout_sec=0.05)
        result = future.result().results[0]
        if not result.successful:
            raise GraphError(f'{node_name}: {name} refused: {result.reason}')

    def recorder_reports(self, start: int = 0) -> List[Dict[str, int]]:
        """
        Messages written per topic, in each /recorder/counts report from ``start``.

        Raise :class:`GraphError` if a report says the middleware lost messages.
        """
        out = []
        for array in self.recorder_counts[start:]:
            for status in array.status:
                if status.name != 'recorder' or not status.values:
                    continue
                lost = [f'{kv.key[:-len(" lost")]} {kv.value}' for kv in status.values
                        if kv.key.endswith(' lost')]
                if lost:
                    raise GraphError('recorder: messages lost by the middleware: '
                                     + ', '.join(lost))
                out.append({kv.key[:-len(' messages')]: int(kv.value)
                            for kv in status.values if kv.key.endswith(' messages')})
        return out

    def close(self) -> None:
        import rclpy
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def stop_processes(procs: Dict[str, subprocess.Popen],
                   sigint_timeout: float = SIGINT_TIMEOUT) -> Dict[str, Optional[int]]:
    """SIGINT every process, then SIGTERM, then SIGKILL after timeouts; return exit codes."""
    for sig, timeout in ((signal.SIGINT, sigint_timeout), (signal.SIGTERM, SIGTERM_TIMEOUT),
                         (signal.SIGKILL, 5.0)):
        alive = [p for p in procs.values() if p.poll() is None]
        if not alive:
            break
        for p in alive:
            try:
                p.send_signal(sig)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + timeout
        for p in alive:
            try:
                p.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
    return {name: p.poll() for name, p in procs.items()}


def _series(collector: _Collector, t0_ns: int, stamps: List[int]) -> Dict[str, np.ndarray]:
    kin = np.array([collector.kin[s] for s in stamps], dtype=float).reshape(-1, len(KIN_FIELDS))
    out = {'t': (np.array(stamps, dtype=np.int64) - t0_ns) / 1e9}
    out.update({name: kin[:, i] for i, name in enumerate(KIN_FIELDS)})
    dyn_stamps = sorted(collector.dyn)
    if dyn_stamps:
        dyn = np.array([collector.dyn[s] for s in dyn_stamps], dtype=float)
        idx = np.searchsorted(np.array(dyn_stamps), np.array(stamps), side='right') - 1
        idx = np.clip(idx, 0, len(dyn_stamps) - 1)
        out.update({name: dyn[idx, i] for i, name in enumerate(DYN_FIELDS)})
    odom = [collector.odom.get(s, (np.nan,) * 5) for s in stamps]
    arr = np.array(odom, dtype=float).reshape(-1, 5)
    for i, name in enumerate(('x', 'y', 'theta', 'v', 'omega')):
        out[name] = arr[:, i]
    return out


def run_graph(config: Config, mode: str = 'lockstep', domain_id: Optional[int] = None,
              record: Optional[str] = None, connect_timeout: float = 60.0,
              node_params: Optional[Dict[str, Dict[str, Any]]] = None,
              log_dir: Optional[str] = None, python: str = sys.executable,
              on_collector: Optional[Callable[[Any], None]] = None) -> GraphResult:
    """
    Run the graph of ``config`` in ``mode`` for ``config.scenario.duration``; return its result.

    Raises :class:`GraphError` naming the node if a node dies, never connects or the run
    does not finish; every process started is stopped in any case. ``on_collector`` is
    called with the in-process collector once it exists (for benchmarks that watch it).
    """
    if mode not in ('realtime', 'lockstep'):
        raise ValueError(f'mode = {mode!r}: expected realtime or lockstep')
    wall0 = time.monotonic()
    domain = pick_domain_id() if domain_id is None else int(domain_id)
    logs = Path(log_dir or tempfile.mkdtemp(prefix='fsmc_bringup_'))
    logs.mkdir(parents=True, exist_ok=True)
    params = graph_params_file(config, mode, logs, node_params, bool(record))
    from fsmc_ros.nodes.common import localhost_env
    env = localhost_env()
    env['ROS_DOMAIN_ID'] = str(domain)
    env.setdefault('PYTHONUNBUFFERED', '1')
    n = step_count(config.scenario.duration, config.scenario.dt)  # steps t_1 .. t_n
    collector = _Collector(domain)
    if on_collector is not None:
        on_collector(collector)
    procs: Dict[str, subprocess.Popen] = {}
    files = []
    names = list(NODES) + (['recorder'] if record else [])
    codes: Dict[str, Optional[int]] = {}
    run_wall = 0.0
    try:
        for name in names:
            cmd = [python, '-m', f'fsmc_ros.nodes.{name}', '--ros-args', '--params-file',
                   str(params)]
            if name == 'recorder':
                # on sim time in lockstep: log_time = t_k (its timers are on the steady clock)
                cmd += ['-p', f'output:={record}', '-p', 'run_config:=true']
                if mode == 'lockstep':
                    cmd += ['-p', 'use_sim_time:=true']
            out = open(logs / f'{name}.log', 'wb')
            files.append(out)
            procs[name] = subprocess.Popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT,
                                           stdin=subprocess.DEVNULL, start_new_session=True)
        deadline = time.monotonic() + connect_timeout
        while True:
            _check_alive(procs, logs)
            missing = collector.missing(mode, bool(record))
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
        if mode == 'lockstep':
            collector.set_parameter(clients['simulated_plant'], 'simulated_plant',
                                    'start_time', 0.0)
            t0_ns = 0
            _wait_lockstep_end(collector, procs, logs, n, config.scenario.dt)
            if record:
                _wait_recorder(collector, procs, logs, n)
        else:
            start = time.time() + REALTIME_LEAD
            t0_ns = int(round(start * 1e9))
            for name, client in clients.items():
                collector.set_parameter(client, name, 'start_time', start)
            if time.time() > start:
                raise GraphError(f'starting the run took longer than {REALTIME_LEAD} s')
            while time.time() < start + config.scenario.duration:
                _check_alive(procs, logs)
                collector.spin(0.05)
        run_wall = time.monotonic() - run0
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
    failed = {n: c for n, c in codes.items() if c not in (0, None)}
    if failed:
        name, code = next(iter(failed.items()))
        raise GraphError(f'{name} exited with code {code} (log: {logs / (name + ".log")})')
    if mode == 'lockstep':
        _check_lockstep_complete(collected, n, config.scenario.dt)
    stamps = sorted(s for s in collected.kin if s >= t0_ns)
    if mode == 'realtime':
        stamps = [s for s in stamps if s <= t0_ns + int(config.scenario.duration * 1e9)]
    if len(stamps) < 2:
        raise GraphError('kinematic_controller published fewer than two states')
    series = _series(collected, t0_ns, stamps)
    from fsmc_ros.core.metrics import compute_metrics
    metrics = compute_metrics(series, config.disturbance.window(), config.scenario.threshold)
    return GraphResult(mode, config, series, metrics, codes, time.monotonic() - wall0,
                       run_wall, str(logs), collected.diagnostics, t0_ns)


def _newest_stamp(raw: List[bytes]) -> Optional[int]:
    """Stamp [ns] of the newest serialized controller state in ``raw`` (None if none)."""
    if not raw:
        return None
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Float64MultiArray
    from fsmc_ros.nodes.common import array_stamp_ns
    return array_stamp_ns(deserialize_message(raw[-1], Float64MultiArray))


def _wait_lockstep_end(collector: _Collector, procs: Dict[str, subprocess.Popen], logs: Path,
                       n: int, dt: float) -> None:
    """
    Spin until both controller states of the last step t_n arrived.

    Only the newest message of each is decoded while the run goes (the collector shares the
    CPUs with the graph). Raise :class:`GraphError` if a node dies or no new state arrives
    for ``LOCKSTEP_STALL`` s.
    """
    from fsmc_ros.nodes.common import seconds_to_ns
    last = seconds_to_ns(n * dt)
    kin, dyn = collector.raw['kin'], collector.raw['dyn']
    seen, quiet_since = -1, time.monotonic()
    while True:
        count = len(kin) + len(dyn)
        if count != seen:
            seen, quiet_since = count, time.monotonic()
            if _newest_stamp(kin) == last and _newest_stamp(dyn) == last:
                return
        elif time.monotonic() - quiet_since > LOCKSTEP_STALL:
            stamp = _newest_stamp(kin)
            at = 'before t_0' if stamp is None else f'at t = {stamp / 1e9:g} s'
            raise GraphError(f'lockstep run stalled {at} of {n * dt:g} s: no controller '
                             f'state for {LOCKSTEP_STALL:g} s')
        _check_alive(procs, logs)
        collector.spin(0.05)


def _check_lockstep_complete(collector: _Collector, n: int, dt: float) -> None:
    """
    Raise :class:`GraphError` unless every step t_0 .. t_n was received on every topic.

    A lockstep run has exactly one /odom and one state per controller per step; a gap means
    this process fell more than the QoS depth behind the graph and the run cannot be
    analysed (it is never filled in).
    """
    from fsmc_ros.nodes.common import seconds_to_ns
    want = [seconds_to_ns(k * dt) for k in range(n + 1)]
    for topic, store in (('/odom', collector.odom),
                         ('/kinematic_controller/state', collector.kin),
                         ('/dynamic_controller/state', collector.dyn)):
        lost = [s for s in want if s not in store]
        if lost:
            raise GraphError(f'{topic}: {len(lost)} of {n + 1} steps not received, first at '
                             f't = {lost[0] / 1e9:g} s (bringup fell behind the graph)')


def _wait_recorder(collector: _Collector, procs: Dict[str, subprocess.Popen], logs: Path,
                   n: int) -> None:
    """
    Wait until the recorder has written every message of the lockstep run.

    That is: at least ``n + 1`` on each per-step topic, at least what the collector itself
    received on ``/odom`` and the ``~/state`` topics (re-sends included), and per-step counts
    that no longer grow over two of its reports. Raise :class:`GraphError` once the counts
    have not grown for ``LOCKSTEP_STALL`` s while some are short (a lost message), or after
    a budget that grows with ``n``.
    """
    budget = 30.0 + 0.01 * n
    start = time.monotonic()
    grew = start
    previous: Optional[Dict[str, int]] = None
    seen = 0
    short: Dict[str, Tuple[int, int]] = {}
    while True:
        _check_alive(procs, logs)
        reports = collector.recorder_reports(seen)
        seen = len(collector.recorder_counts)
        for counts in reports:
            need = {topic: n + 1 for topic in PER_STEP_TOPICS}
            need['/odom'] = max(n + 1, len(collector.raw['odom']))
            need['/kinematic_controller/state'] = max(n + 1, len(collector.raw['kin']))
            need['/dynamic_controller/state'] = max(n + 1, len(collector.raw['dyn']))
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


def _check_alive(procs: Dict[str, subprocess.Popen], logs: Path) -> None:
    for name, p in procs.items():
        code = p.poll()
        if code is not None:
            tail = ''
            try:
                lines = (logs / f'{name}.log').read_text(errors='replace').strip().splitlines()
                tail = f': {lines[-1]}' if lines else ''
            except OSError:
                pass
            raise GraphError(f'{name} died (exit code {code}){tail}')


def cmd_bringup(args: argparse.Namespace) -> int:
    """Run the node graph and print the Table 1 metrics of the run."""
    overrides: Dict[str, Any] = {}
    for name in ('trajectory', 'reference', 'duration', 'dt'):
        value = getattr(args, name, None)
        if value is not None:
            overrides[f'scenario.{name}'] = value
    if args.controller is not None:
        overrides['kinematic.law'] = args.controller
    config = load_config(args.config, overrides)
    if args.record and Path(args.record).exists():
        raise ValueError(f'--record {args.record}: already exists')
    try:
        result = run_graph(config, args.mode, record=args.record)
    except GraphError as exc:
        print(f'fsmc: error: {exc}', file=sys.stderr)
        return 1
    from fsmc_ros.cli import report_run
    report_run('fsmc bringup', config, result.metrics, args.json, bag=args.record,
               suffix='; nodes exited ' + ', '.join(
                   f'{n}={c}' for n, c in result.exit_codes.items()),
               mode=args.mode)
    return 0


def add_parsers(subparsers: Any) -> None:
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
    p.add_argument('--record', metavar='BAG_DIR', help='also record the run to a bag')
    p.add_argument('--json', action='store_true', help='print one JSON object')
    p.set_defaults(func=cmd_bringup)
