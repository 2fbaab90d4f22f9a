"""
The collector: an in-process node that watches the graph and records its time series.

It subscribes to ``/odom``, both ``~/state`` topics (the kinematic one only on a velocity
base, with the plant's ``~/ground_truth`` and ``/reference`` instead), ``/diagnostics`` and
``/recorder/counts``; it tells when every node is up and every publisher has matched its
readers, sets parameters through the nodes' services, and turns what it received into the
time series of the run.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from fsmc_ros import topics as tp
from fsmc_ros.core.trajectory import advance_reference
from fsmc_ros.graph.plan import (COLLECTOR_DEPTH, expected_subscribers, graph_topic, GraphError,
                                 NODES, VELOCITY_NODES)


class Collector:
    """In-process node that watches the graph and records /odom and the controller states."""

    def __init__(self, domain_id: int, namespace: str = '/', model: str = 'torque') -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.signals import SignalHandlerOptions
        from fsmc_ros.nodes.process import keep_discovery_local, make_executor
        from fsmc_ros.nodes.qos import reliable_qos
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseStamped
        from nav_msgs.msg import Odometry
        from std_msgs.msg import Float64MultiArray
        keep_discovery_local()
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        # in the graph's namespace: its relative names resolve as the graph's nodes do
        self.namespace = '/' + namespace.strip('/')
        self.node = rclpy.create_node('fsmc_bringup', context=self.context,
                                      namespace=self.namespace)
        # the nodes' executor: the events executor takes a raw sample without rebuilding
        # a wait set, a third of this process's CPU time per lockstep step
        self.executor = make_executor(context=self.context)
        self.executor.add_node(self.node)
        self.model = model
        self.nodes = VELOCITY_NODES if model == 'velocity' else NODES
        self.odom: dict[int, tuple[float, ...]] = {}
        self.truth: dict[int, tuple[float, ...]] = {}   # velocity base: true pose by stamp
        self.ref: dict[int, tuple[float, ...]] = {}     # velocity base: reference by stamp
        self.kin: dict[int, list[float]] = {}
        self.dyn: dict[int, list[float]] = {}
        self.diagnostics: list[Any] = []
        self.recorder_counts: list[Any] = []   # DiagnosticArrays from /recorder/counts
        # Raw (serialized) while the run goes: this process shares the CPUs with the graph,
        # so it only appends bytes and decodes them when asked (see decode()).
        self.raw: dict[str, list[bytes]] = {'odom': [], 'kin': [], 'dyn': [], 'truth': [],
                                            'ref': []}
        self._decoded = {key: 0 for key in self.raw}
        self._types = {'odom': Odometry, 'kin': Float64MultiArray, 'dyn': Float64MultiArray,
                       'truth': PoseStamped, 'ref': Odometry}
        # A deep reader queue: Fast DDS stores (and acknowledges) samples as they arrive, so
        # this queue, not the publisher's, is what overflows when this Python process falls
        # behind the graph for a moment; 10 000 steps is 30 s of a lockstep run here.
        depth = reliable_qos(COLLECTOR_DEPTH)
        data = [('odom', Odometry, tp.ODOM), ('kin', Float64MultiArray, tp.KINEMATIC_STATE)]
        if model == 'velocity':
            data += [('truth', PoseStamped, tp.GROUND_TRUTH), ('ref', Odometry, tp.REFERENCE)]
        else:
            data.append(('dyn', Float64MultiArray, tp.DYNAMIC_STATE))
        if model == 'torque_truth':   # the MuJoCo plant on motors: its true pose too
            data += [('truth', PoseStamped, tp.GROUND_TRUTH), ('ref', Odometry, tp.REFERENCE)]
        # the subscriptions whose publishers must be there before a run (not /reference: the
        # kinematic controller's expectations cover it)
        self.data_subs = [self.node.create_subscription(
            kind, tp.relative(topic), self.raw[key].append, depth, raw=True)
            for key, kind, topic in data]
        self.subs = self.data_subs + [
            self.node.create_subscription(DiagnosticArray, tp.DIAGNOSTICS,
                                          self.diagnostics.append, 100),
            self.node.create_subscription(DiagnosticArray, tp.relative(tp.RECORDER_COUNTS),
                                          self.recorder_counts.append, 100),
        ]

    def decode(self) -> None:
        """Decode the raw messages received since the last call into the stores by stamp."""
        from rclpy.serialization import deserialize_message
        from fsmc_ros.nodes.messages import (array_stamp_ns, odometry_to_floats,
                                             quaternion_to_yaw, stamp_to_ns)
        for key, raw in self.raw.items():
            start, self._decoded[key] = self._decoded[key], len(raw)
            for data in raw[start:self._decoded[key]]:
                msg = deserialize_message(data, self._types[key])
                if key in ('odom', 'ref'):
                    (self.odom if key == 'odom' else self.ref)[
                        stamp_to_ns(msg.header.stamp)] = odometry_to_floats(msg)
                    continue
                if key == 'truth':
                    q = msg.pose.orientation
                    self.truth[stamp_to_ns(msg.header.stamp)] = (
                        msg.pose.position.x, msg.pose.position.y,
                        quaternion_to_yaw(q.x, q.y, q.z, q.w))
                    continue
                stamp = array_stamp_ns(msg)
                if stamp is not None:
                    (self.kin if key == 'kin' else self.dyn)[stamp] = list(msg.data)

    def spin(self, seconds: float) -> None:
        """Process callbacks for ``seconds`` [s]."""
        from fsmc_ros.nodes.process import spin_for
        spin_for(self.executor, seconds, 0.05)

    def resolve(self, topic: str) -> str:
        """Return a graph topic (:mod:`fsmc_ros.topics`) as the graph's nodes resolve it."""
        return graph_topic(topic, self.namespace)

    def missing(self, mode: str, record: bool) -> list[str]:
        """Nodes and connections not there yet, by name."""
        node = self.node
        names = {n for n, ns in node.get_node_names_and_namespaces() if ns == self.namespace}
        missing = [n for n in self.nodes if n not in names]
        if record and 'recorder' not in names:
            missing.append('recorder')
        need = {(owner, self.resolve(topic)): want for (owner, topic), want in
                expected_subscribers(mode, record, self.model).items()}
        for (owner, topic), want in need.items():
            if node.count_publishers(topic) < 1 or node.count_subscribers(topic) < want:
                missing.append(f'{owner} ({topic})')
        for sub in self.data_subs:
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

    def matched(self) -> dict[str, dict[str, int]]:
        """Subscriptions matched by each node's publishers, by topic, as last reported."""
        out: dict[str, dict[str, int]] = {}
        nodes = getattr(self, 'nodes', NODES)
        # a node reports under its name with its namespace ('robot1/kinematic_controller')
        prefix = getattr(self, 'namespace', '/').strip('/')
        prefix = prefix + '/' if prefix else ''
        for array in reversed(self.diagnostics):
            for status in array.status:
                name = status.name[len(prefix):] if status.name.startswith(prefix) else ''
                if name in out or name not in nodes:
                    continue
                out[name] = {kv.key[:-len(' subscribers')]: int(kv.value)
                             for kv in status.values
                             if kv.key.endswith(' subscribers') and kv.value.isdigit()}
            if len(out) == len(nodes):
                break
        return out

    def recorder_unmatched(self, topics: tuple[str, ...]) -> list[str]:
        """
        Return the recorded ``topics`` (graph names) with no publisher matched by its reader.

        From the latest ``/recorder/counts`` report (all of them before any report). A writer
        that counts the recorder as a reader sends to it before the reader has matched that
        writer: what arrives then is dropped, and if the reader's own discovery is late the
        whole run can pass before it matches (CI once recorded /reference 0 of 51).
        """
        resolve = getattr(self, 'resolve', lambda topic: topic)
        for array in reversed(self.recorder_counts):
            for status in array.status:
                if status.name != 'recorder':
                    continue
                have = {kv.key[:-len(' publishers')]: int(kv.value) for kv in status.values
                        if kv.key.endswith(' publishers') and kv.value.isdigit()}
                return [t for t in topics if have.get(resolve(t), 0) < 1]
        return list(topics)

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
        set_node_parameter(self.executor, client, node_name, name, value,
                           time.monotonic() + timeout)

    def recorder_reports(self, start: int = 0) -> list[dict[str, int]]:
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


def set_node_parameter(executor: Any, client: Any, node_name: str, name: str, value: Any,
                       deadline: float) -> None:
    """Set ``name`` of ``node_name`` by its parameter ``client`` by ``deadline`` (monotonic)."""
    from rclpy.parameter import Parameter
    future = client.set_parameters([Parameter(name, value=value)])
    while not future.done():
        if time.monotonic() > deadline:
            raise GraphError(f'{node_name}: setting {name} timed out')
        executor.spin_once(timeout_sec=0.05)
    result = future.result().results[0]
    if not result.successful:
        raise GraphError(f'{node_name}: {name} refused: {result.reason}')


def collected_series(collector: Collector, t0_ns: int, stamps: list[int]) -> dict[str, np.ndarray]:
    width = len(tp.KINEMATIC_STATE_FIELDS)
    kin = np.array([collector.kin[s] for s in stamps], dtype=float).reshape(-1, width)
    out = {'t': (np.array(stamps, dtype=np.int64) - t0_ns) / 1e9}
    out.update({name: kin[:, i] for i, name in enumerate(tp.KINEMATIC_STATE_FIELDS)})
    dyn_stamps = sorted(collector.dyn)
    if dyn_stamps:
        dyn = np.array([collector.dyn[s] for s in dyn_stamps], dtype=float)
        idx = np.searchsorted(np.array(dyn_stamps), np.array(stamps), side='right') - 1
        idx = np.clip(idx, 0, len(dyn_stamps) - 1)
        out.update({name: dyn[idx, i] for i, name in enumerate(tp.DYNAMIC_STATE_FIELDS)})
    odom = [collector.odom.get(s, (np.nan,) * 5) for s in stamps]
    arr = np.array(odom, dtype=float).reshape(-1, 5)
    for i, name in enumerate(('x', 'y', 'theta', 'v', 'omega')):
        out[name] = arr[:, i]
    truth = getattr(collector, 'truth', {})
    if truth:   # the velocity base: its true pose at the odometry stamps
        arr = np.array([truth.get(s, (np.nan,) * 3) for s in stamps], dtype=float)
        for i, name in enumerate(('x_true', 'y_true', 'theta_true')):
            out[name] = arr[:, i]
    ref = getattr(collector, 'ref', {})
    if ref:
        # the reference in force at each stamp, moved to that stamp along its own motion as
        # the controller does (realtime: the generator ticks out of phase with the base;
        # lockstep: of that stamp, unchanged)
        ref_stamps = sorted(ref)
        idx = np.searchsorted(np.array(ref_stamps), np.array(stamps), side='right') - 1
        rows = np.array([_at_stamp(ref[ref_stamps[i]], s - ref_stamps[i]) if i >= 0
                         else (np.nan,) * 5 for i, s in zip(idx, stamps)],
                        dtype=float).reshape(-1, 5)
        for i, name in enumerate(('x_r', 'y_r', 'theta_r', 'v_r', 'omega_r')):
            out[name] = rows[:, i]
    return out


def _at_stamp(row: tuple[float, ...], after_ns: int) -> tuple[float, ...]:
    """Move a reference row (x_r, y_r, theta_r, v_r, omega_r) ``after_ns`` along its arc."""
    x_r, y_r, th_r, v_r, w_r = row
    return (*advance_reference(x_r, y_r, th_r, v_r, w_r, after_ns / tp.NS_PER_S), v_r, w_r)
