"""
Benchmarks of the node graph, for ``fsmc bench`` (each returns a flat dict of figures).

- :func:`bench_message_costs`: an Odometry taken through rclpy against read raw, a publish
  of a message against bytes, and the kinematic law's step alone [us];
- :func:`bench_controller_callback`: compute time of the kinematic controller's /odom
  callback (reading the raw message, core step, publishing), called directly with the bytes
  its raw subscription receives, p50 and p99 [us];
- :func:`bench_odom_to_cmd_latency`: /odom -> /cmd_vel round trip through a kinematic
  controller process, against an rclpy ping-pong process (Odometry -> TwistStamped, no
  computation) measured in the same run, interleaved; the difference of the medians is what
  the controller adds [us];
- :func:`bench_realtime_missed_periods`: the realtime graph at 200 Hz; the plant counts the
  periods whose torques (labelled with the stamp of the state they answer) arrived after
  the next tick;
- :func:`bench_lockstep`: lockstep steps per second of the whole graph;
- :func:`bench_live_view_latency`: the /odom -> /cmd_vel round trip with the live view
  serving one subscribed Foxglove client, over the same without the live view, in
  alternating blocks of one run.

``python -m fsmc_ros.bench.nodes echo`` runs the ping-pong echo node; ``... wsclient PORT``
the live view benchmark's WebSocket client.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from typing import Any

import numpy as np

from fsmc_ros import topics as tp

BENCH_DOMAIN_ID = 181  # outside the tests' 140-180


def _percentiles(samples: list[float]) -> dict[str, float]:
    a = np.asarray(samples, dtype=float)
    return {'p50': float(np.percentile(a, 50)), 'p99': float(np.percentile(a, 99))}


def _odom_msg(stamp_ns: int, x: float) -> Any:
    from fsmc_ros.nodes.messages import make_odometry
    return make_odometry(stamp_ns, 'odom', 'base_link', x, 0.1, 0.2, 1.0, 0.5)


def bench_controller_callback(samples: int = 3000) -> dict[str, Any]:
    """Compute time of the kinematic controller callback (direct calls) [us]."""
    import rclpy
    from rclpy.context import Context
    from fsmc_ros.nodes.process import keep_discovery_local
    from fsmc_ros.nodes.kinematic_controller import KinematicControllerNode
    keep_discovery_local()
    ctx = Context()
    rclpy.init(context=ctx, domain_id=BENCH_DOMAIN_ID)
    from rclpy.parameter import Parameter
    # watchdogs off: every call is a full step, however slow the machine
    node = KinematicControllerNode(context=ctx, parameter_overrides=[
        Parameter('odom_timeout', value=0.0), Parameter('reference_timeout', value=0.0)])
    try:
        from rclpy.serialization import serialize_message
        dt_ns = 5_000_000
        node.on_reference(serialize_message(_odom_msg(0, 0.5)))
        # the bytes a raw subscription hands the callback, made before the timed calls
        inputs = [serialize_message(_odom_msg(k * dt_ns, 0.01 * np.sin(k * 0.01)))
                  for k in range(1, samples + 1)]
        times = []
        for data in inputs:
            t0 = time.perf_counter()
            node.on_odom(data)
            times.append((time.perf_counter() - t0) * 1e6)
        assert node.steps == samples, 'every call must be a control step'
        p = _percentiles(times[100:])
        return {'controller_callback_p50_us': p['p50'], 'controller_callback_p99_us': p['p99']}
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def _per_call_us(func: Any, calls: int) -> float:
    """Return the median over 5 batches of ``calls`` calls of ``func`` [us per call]."""
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(calls):
            func()
        times.append((time.perf_counter() - t0) / calls * 1e6)
    return float(np.median(times))


def bench_message_costs(calls: int = 2000) -> dict[str, Any]:
    """
    Measure what a message costs a node in Python against the law itself [us per call].

    Taking an Odometry as rclpy converts it (deserialize + read the fields) against reading
    the raw bytes (:func:`fsmc_ros.nodes.wire.read_odometry`); publishing a TwistStamped
    message against the same as bytes (no subscriber); one step of the kinematic law.
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.serialization import deserialize_message, serialize_message
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    from fsmc_ros.core.config import load_config
    from fsmc_ros.core.kinematic import KinematicController
    from fsmc_ros.core.limits import controller_limits
    from fsmc_ros.nodes.messages import odometry_to_floats
    from fsmc_ros.nodes.process import keep_discovery_local
    from fsmc_ros.nodes.qos import DATA_QOS
    from fsmc_ros.nodes.wire import read_odometry, twist_wire
    keep_discovery_local()
    data = serialize_message(_odom_msg(123_456_789, 0.5))
    config = load_config()
    law = KinematicController(config.kinematic, config.fuzzy, controller_limits(config),
                              config.robot)
    k = [0]

    def law_step() -> None:
        k[0] += 1
        law.step(k[0] * 0.005, 0.005, 0.01, 0.1, 0.2, 1.0, 0.5, 0.5, 0.1, 0.2, 1.0, 0.5)

    out = {'odom_take_rclpy_us': _per_call_us(
               lambda: odometry_to_floats(deserialize_message(data, Odometry)), calls),
           'odom_read_raw_us': _per_call_us(lambda: read_odometry(data), calls),
           'kinematic_law_step_us': _per_call_us(law_step, calls)}
    ctx = Context()
    rclpy.init(context=ctx, domain_id=BENCH_DOMAIN_ID)
    node = rclpy.create_node('fsmc_bench_messages', context=ctx)
    try:
        pub = node.create_publisher(TwistStamped, '/fsmc_bench_twist', DATA_QOS)
        msg = TwistStamped()
        wire = twist_wire(True, 'base_link')
        out['publish_message_us'] = _per_call_us(lambda: pub.publish(msg), calls)
        out['publish_bytes_us'] = _per_call_us(
            lambda: pub.publish(wire.fill(123_456_789, 0.5, 0.1)), calls)
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    return out


def _start(args: list[str], env: dict[str, str]) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, '-m'] + args, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL,
                            start_new_session=True)


def bench_odom_to_cmd_latency(rounds: int = 500) -> dict[str, Any]:
    """Median /odom -> /cmd_vel round trip minus the median rclpy ping-pong [us]."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    from fsmc_ros.graph.processes import stop_processes
    from fsmc_ros.nodes.process import keep_discovery_local, localhost_env
    from fsmc_ros.nodes.qos import DATA_QOS
    keep_discovery_local()
    env = localhost_env()
    env['ROS_DOMAIN_ID'] = str(BENCH_DOMAIN_ID)
    procs = {
        'kinematic_controller': _start(
            ['fsmc_ros.nodes.kinematic_controller', '--ros-args', '-p', 'odom_timeout:=0.0',
             '-p', 'reference_timeout:=0.0'], env),
        'echo': _start(['fsmc_ros.bench.nodes', 'echo'], env),
    }
    ctx = Context()
    rclpy.init(context=ctx, domain_id=BENCH_DOMAIN_ID)
    node = rclpy.create_node('fsmc_bench_latency', context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    got: dict[str, list[float]] = {'cmd': [], 'pong': []}
    try:
        odom_pub = node.create_publisher(Odometry, tp.ODOM, DATA_QOS)
        ref_pub = node.create_publisher(Odometry, tp.REFERENCE, DATA_QOS)
        ping_pub = node.create_publisher(Odometry, '/ping', DATA_QOS)
        node.create_subscription(TwistStamped, tp.CMD_VEL,
                                 lambda m: got['cmd'].append(time.perf_counter()), DATA_QOS)
        node.create_subscription(TwistStamped, '/pong',
                                 lambda m: got['pong'].append(time.perf_counter()), DATA_QOS)
        deadline = time.monotonic() + 60.0
        while (odom_pub.get_subscription_count() < 1 or ref_pub.get_subscription_count() < 1
               or ping_pub.get_subscription_count() < 1 or node.count_publishers(tp.CMD_VEL) < 1
               or node.count_publishers('/pong') < 1):
            if time.monotonic() > deadline:
                raise RuntimeError('latency benchmark: nodes did not connect')
            ex.spin_once(timeout_sec=0.1)
        now = node.get_clock().now().nanoseconds
        ref_pub.publish(_odom_msg(now, 0.5))
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        lat: dict[str, list[float]] = {'cmd': [], 'pong': []}
        for k in range(rounds):
            for kind, pub in (('cmd', odom_pub), ('pong', ping_pub)):
                n = len(got[kind])
                stamp = node.get_clock().now().nanoseconds
                msg = _odom_msg(stamp, 0.01 * k)
                t0 = time.perf_counter()
                pub.publish(msg)
                limit = t0 + 1.0
                while len(got[kind]) == n and time.perf_counter() < limit:
                    ex.spin_once(timeout_sec=0.1)
                if len(got[kind]) > n:
                    lat[kind].append((got[kind][-1] - t0) * 1e6)
        cmd, pong = _percentiles(lat['cmd']), _percentiles(lat['pong'])
        return {'odom_to_cmd_latency_p50_us': cmd['p50'],
                'odom_to_cmd_latency_p99_us': cmd['p99'],
                'pingpong_latency_p50_us': pong['p50'], 'pingpong_latency_p99_us': pong['p99'],
                'odom_to_cmd_latency_added_us': cmd['p50'] - pong['p50'],
                'latency_rounds': min(len(lat['cmd']), len(lat['pong']))}
    finally:
        ex.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        stop_processes(procs)


def _plant_figures(diagnostics: list[Any]) -> dict[str, str]:
    values: dict[str, str] = {}
    for array in diagnostics:
        for status in array.status:
            if status.name == 'simulated_plant':
                values = {kv.key: kv.value for kv in status.values}
    return values


def bench_realtime_missed_periods(duration: float = 5.0) -> dict[str, Any]:
    """Share of the plant's 200 Hz periods whose torques came late, in a realtime run."""
    from fsmc_ros.core.config import load_config
    from fsmc_ros.graph import run_graph
    config = load_config(None, {'scenario.duration': duration, 'scenario.dt': 0.001,
                                'scenario.reference': 'consistent'})
    result = run_graph(config, 'realtime', domain_id=BENCH_DOMAIN_ID,
                       node_params={'simulated_plant': {'rate': 200.0,
                                                        'diagnostic_period': 0.25}})
    figures = _plant_figures(result.diagnostics)
    periods = int(figures.get('periods', '0'))
    missed = int(figures.get('missed periods', '0'))
    return {'realtime_missed_period_share': missed / periods if periods else float('nan'),
            'realtime_periods': periods,
            'realtime_final_position_error_m': result.metrics['final_position_error']}


def pingpong_rtt(rounds: int = 300) -> dict[str, float]:
    """
    Round trip [us] of the rclpy ping-pong (an Odometry out, a TwistStamped back).

    The echo is a node process with the executor and QoS of the controller nodes, and both
    ends send and take the messages raw as the graph's nodes do, so that one round trip is
    two one-way DDS hops of the graph with nothing computed or converted.
    """
    import rclpy
    from rclpy.context import Context
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    from fsmc_ros.graph.processes import stop_processes
    from fsmc_ros.nodes.process import keep_discovery_local, localhost_env, make_executor
    from fsmc_ros.nodes.qos import DATA_QOS
    keep_discovery_local()
    env = localhost_env()
    env['ROS_DOMAIN_ID'] = str(BENCH_DOMAIN_ID)
    procs = {'echo': _start(['fsmc_ros.bench.nodes', 'echo'], env)}
    ctx = Context()
    rclpy.init(context=ctx, domain_id=BENCH_DOMAIN_ID)
    node = rclpy.create_node('fsmc_bench_pingpong', context=ctx)
    ex = make_executor(context=ctx)
    ex.add_node(node)
    got: list[float] = []
    try:
        from rclpy.serialization import serialize_message
        ping = node.create_publisher(Odometry, '/ping', DATA_QOS)
        node.create_subscription(TwistStamped, '/pong',
                                 lambda m: got.append(time.perf_counter()), DATA_QOS, raw=True)
        deadline = time.monotonic() + 60.0
        while ping.get_subscription_count() < 1 or node.count_publishers('/pong') < 1:
            if time.monotonic() > deadline:
                raise RuntimeError('ping-pong benchmark: the echo did not connect')
            ex.spin_once(timeout_sec=0.1)
        rtt: list[float] = []
        for k in range(rounds + 20):
            n = len(got)
            msg = serialize_message(_odom_msg(node.get_clock().now().nanoseconds, 0.01 * k))
            t0 = time.perf_counter()
            ping.publish(msg)
            limit = t0 + 1.0
            while len(got) == n and time.perf_counter() < limit:
                ex.spin_once(timeout_sec=0.1)
            if len(got) > n and k >= 20:  # the first rounds warm the path up
                rtt.append((got[-1] - t0) * 1e6)
        return _percentiles(rtt)
    finally:
        ex.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        stop_processes(procs)


def bench_lockstep(duration: float = 3.0, dt: float = 0.001) -> dict[str, Any]:
    """
    Lockstep steps per second of the whole graph, against its transport floor and its CPU.

    One lockstep step is three one-way DDS hops (plant -> kinematic -> dynamic -> plant):
    ``lockstep_step_over_floor`` is the step time over 1.5 ping-pong round trips (p50),
    measured in the same run. ``lockstep_cpu_us_per_step`` is the CPU time of every process
    of the run (the nodes and bringup's collector) per step; over the cores it bounds the
    step from below whatever the scheduling: ``lockstep_cpu_bound_over_floor`` is that
    bound over the same floor. ``lockstep_deliveries_per_step``: the graph's reader
    deliveries per step (:func:`fsmc_ros.graph.plan.lockstep_deliveries`; the floor has 3).
    """
    from fsmc_ros.bench.kernel import load_average
    from fsmc_ros.core.config import load_config
    from fsmc_ros.graph import run_graph
    from fsmc_ros.graph.plan import lockstep_deliveries
    rtt = pingpong_rtt()
    config = load_config(None, {'scenario.duration': duration, 'scenario.dt': dt})
    result = run_graph(config, 'lockstep', domain_id=BENCH_DOMAIN_ID)
    steps = len(result.series['t'])
    step_us = result.run_wall_s / steps * 1e6
    floor_us = 1.5 * rtt['p50']
    out = {'lockstep_steps_per_s': steps / result.run_wall_s, 'lockstep_steps': steps,
           'lockstep_step_us': step_us, 'pingpong_rtt_p50_us': rtt['p50'],
           'lockstep_step_over_floor': step_us / floor_us,
           'lockstep_deliveries_per_step': lockstep_deliveries(config),
           'lockstep_load_average': load_average()}
    if len(result.run_cpu_s) > 1:   # the nodes' CPU time was readable (Linux)
        per = {k: v / steps * 1e6 for k, v in result.run_cpu_s.items()}
        cpu_us = sum(per.values())
        out.update(lockstep_cpu_us_per_step=cpu_us,
                   lockstep_cpu_us_per_step_by_process={k: round(v, 1)
                                                        for k, v in per.items()},
                   lockstep_cpu_bound_over_floor=cpu_us / (os.cpu_count() or 1) / floor_us)
    return out


LIVE_VIEW_DOMAIN_ID = 183   # its own: the controller must see no other bench's /odom
# alternating blocks with and without the live view, each: on a loaded 2-core machine one
# block's p50 varies by 30 % from the next, so many short blocks
LIVE_VIEW_PAIRS = 8
LIVE_VIEW_ROUNDS = 150       # round trips per block


def _round_trips(node: Any, ex: Any, pub: Any, got: list[float], rounds: int) -> list[float]:
    """Publish ``rounds`` /odom messages one at a time; each reply's round trip [us]."""
    out = []
    for k in range(rounds):
        n = len(got)
        msg = _odom_msg(node.get_clock().now().nanoseconds, 0.01 * (k % 100))
        t0 = time.perf_counter()
        pub.publish(msg)
        limit = t0 + 1.0
        while len(got) == n and time.perf_counter() < limit:
            ex.spin_once(timeout_sec=0.1)
        if len(got) > n:
            out.append((got[-1] - t0) * 1e6)
    return out


def bench_live_view_latency(pairs: int = LIVE_VIEW_PAIRS, rounds: int = LIVE_VIEW_ROUNDS,
                            client: bool = True) -> dict[str, Any]:
    """
    /odom -> /cmd_vel p50 with the live view serving one subscribed client, over without.

    One kinematic controller process; blocks of ``rounds`` round trips alternate (the
    order swapped every pair) between: the live view process running with a WebSocket
    client process subscribed to /odom and /cmd_vel (reading every frame), and neither
    running (``client`` False: the live view with no client, to tell the two costs apart).
    ``live_view_latency_ratio`` is the p50 of all "with" rounds over the p50 of all
    "without" rounds; ``live_view_client_frames`` what the client received (it was served).
    """
    import socket
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    from fsmc_ros.bench.kernel import load_average
    from fsmc_ros.graph.processes import cpu_seconds, stop_processes
    from fsmc_ros.nodes.process import keep_discovery_local, localhost_env
    from fsmc_ros.nodes.qos import DATA_QOS
    keep_discovery_local()
    env = localhost_env()
    env['ROS_DOMAIN_ID'] = str(LIVE_VIEW_DOMAIN_ID)
    controller = {'kinematic_controller': _start(
        ['fsmc_ros.nodes.kinematic_controller', '--ros-args', '-p', 'odom_timeout:=0.0',
         '-p', 'reference_timeout:=0.0'], env)}
    ctx = Context()
    rclpy.init(context=ctx, domain_id=LIVE_VIEW_DOMAIN_ID)
    node = rclpy.create_node('fsmc_bench_live_view', context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    got: list[float] = []
    lat: dict[str, list[float]] = {'with': [], 'without': []}
    frames = 0
    cpu: dict[str, float] = {}   # [s] CPU of each process in the "with" blocks, and wall
    try:
        odom_pub = node.create_publisher(Odometry, tp.ODOM, DATA_QOS)
        ref_pub = node.create_publisher(Odometry, tp.REFERENCE, DATA_QOS)
        node.create_subscription(TwistStamped, tp.CMD_VEL,
                                 lambda m: got.append(time.perf_counter()), DATA_QOS)

        def wait(check: Any, what: str, timeout: float = 60.0) -> None:
            deadline = time.monotonic() + timeout
            while not check():
                if time.monotonic() > deadline:
                    raise RuntimeError(f'live view benchmark: {what}')
                ex.spin_once(timeout_sec=0.05)

        wait(lambda: odom_pub.get_subscription_count() >= 1 and ref_pub.get_subscription_count()
             >= 1 and node.count_publishers(tp.CMD_VEL) >= 1, 'the controller did not connect')
        ref_pub.publish(_odom_msg(node.get_clock().now().nanoseconds, 0.5))
        _round_trips(node, ex, odom_pub, got, 50)   # warm the path up
        for pair in range(pairs):
            for kind in (('with', 'without') if pair % 2 == 0 else ('without', 'with')):
                if kind == 'without':
                    wait(lambda: odom_pub.get_subscription_count() == 1,
                         'the live view did not go')
                    lat[kind] += _round_trips(node, ex, odom_pub, got, rounds)
                    continue
                with socket.socket() as s:
                    s.bind(('127.0.0.1', 0))
                    port = s.getsockname()[1]
                view = {'live_view': _start(['fsmc_ros.nodes.live_view', '--ros-args', '-p',
                                             f'port:={port}'], env)}
                ws = subprocess.Popen(
                    [sys.executable, '-m', 'fsmc_ros.bench.nodes', 'wsclient',
                     str(port if client else 0)],
                    env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                    start_new_session=True)
                try:
                    wait(lambda: odom_pub.get_subscription_count() >= 2,
                         'the live view did not subscribe')
                    # the client subscribes once the live view advertised /odom and /cmd_vel
                    _round_trips(node, ex, odom_pub, got, 20)
                    if client and ws.stdout.readline().strip() != 'subscribed':
                        raise RuntimeError('live view benchmark: the client did not subscribe')
                    _round_trips(node, ex, odom_pub, got, 20)
                    procs = dict(view, client=ws, **controller)
                    cpu0, wall0 = cpu_seconds(procs), time.monotonic()
                    lat[kind] += _round_trips(node, ex, odom_pub, got, rounds)
                    cpu1, wall = cpu_seconds(procs), time.monotonic() - wall0
                    for name in ('live_view', 'client', 'kinematic_controller'):
                        if name in cpu0 and name in cpu1:
                            cpu[name] = cpu.get(name, 0.0) + cpu1[name] - cpu0[name]
                    cpu['wall'] = cpu.get('wall', 0.0) + wall
                finally:
                    ws.send_signal(signal.SIGINT)
                    try:
                        out, _ = ws.communicate(timeout=10)
                        frames += int(out.split()[-1]) if out.split() else 0
                    except (subprocess.TimeoutExpired, ValueError):
                        ws.kill()
                        ws.communicate()
                    stop_processes(view)
        with_p, without_p = _percentiles(lat['with']), _percentiles(lat['without'])
        return {'live_view_latency_ratio': with_p['p50'] / without_p['p50'],
                'live_view_latency_p50_us': with_p['p50'],
                'live_view_absent_latency_p50_us': without_p['p50'],
                'live_view_latency_p99_us': with_p['p99'],
                'live_view_absent_latency_p99_us': without_p['p99'],
                'live_view_rounds': min(len(lat['with']), len(lat['without'])),
                'live_view_client_frames': frames,
                'live_view_load_average': load_average(),
                # CPU share [cores] of the live view, the client and the controller while
                # served (the "with" blocks)
                **{f'live_view_cpu_cores_{k}': v / cpu['wall'] for k, v in cpu.items()
                   if k != 'wall' and cpu.get('wall')}}
    finally:
        ex.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        stop_processes(controller)


def ws_client_main(port: int) -> int:
    """
    Run the live view benchmark's Foxglove client: subscribe to /odom and /cmd_vel, read.

    Prints ``subscribed`` once subscribed, and on SIGINT the number of frames received.
    """
    import asyncio
    import json
    import websockets
    frames = [0]
    if not port:   # no client (bench_live_view_latency(client=False))
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
        signal.sigwait({signal.SIGINT, signal.SIGTERM})
        print(0, flush=True)
        return 0

    async def run() -> None:
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        loop.add_signal_handler(signal.SIGINT, stop.set)
        loop.add_signal_handler(signal.SIGTERM, stop.set)
        deadline = time.monotonic() + 60.0
        while True:
            try:
                ws = await websockets.connect(f'ws://127.0.0.1:{port}', max_size=None,
                                              subprotocols=['foxglove.sdk.v1'])
                break
            except OSError:
                if time.monotonic() > deadline or stop.is_set():
                    return
                await asyncio.sleep(0.1)
        channels: dict[str, int] = {}
        subscribed = False

        async def read() -> None:
            nonlocal subscribed
            async for msg in ws:   # every frame, as a viewer takes them
                if isinstance(msg, bytes):
                    frames[0] += msg[0] == 0x01
                    continue
                op = json.loads(msg)
                if op['op'] == 'advertise':
                    channels.update({c['topic']: c['id'] for c in op['channels']})
                if not subscribed and {tp.ODOM, tp.CMD_VEL} <= set(channels):
                    subscribed = True
                    await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                        {'id': i, 'channelId': channels[t]}
                        for i, t in enumerate((tp.ODOM, tp.CMD_VEL))]}))
                    print('subscribed', flush=True)

        reader = asyncio.ensure_future(read())
        await asyncio.wait([reader, asyncio.ensure_future(stop.wait())],
                           return_when=asyncio.FIRST_COMPLETED)
        reader.cancel()
        await ws.close()

    asyncio.run(run())
    print(frames[0], flush=True)
    return 0


BENCHMARKS = {
    'node_messages': bench_message_costs,
    'node_callback': bench_controller_callback,
    'node_latency': bench_odom_to_cmd_latency,
    'node_realtime': bench_realtime_missed_periods,
    'node_lockstep': bench_lockstep,
    'live_view': bench_live_view_latency,
}


class EchoNode:
    """
    Ping-pong echo: answer each /ping Odometry with a TwistStamped on /pong.

    Both raw, as the graph's nodes take and send the control path's messages
    (:mod:`fsmc_ros.nodes.wire`): the echo costs the transport and nothing else.
    """

    NODE_NAME = 'fsmc_bench_echo'

    def __new__(cls) -> Any:
        """Build the echo node (an rclpy Node, spun like the fsmc nodes by ``run_node``)."""
        import rclpy
        from geometry_msgs.msg import TwistStamped
        from nav_msgs.msg import Odometry
        from fsmc_ros.nodes.qos import LATEST_QOS
        from fsmc_ros.nodes.wire import stamp_of, twist_wire
        node = rclpy.create_node(cls.NODE_NAME)
        pub = node.create_publisher(TwistStamped, '/pong', LATEST_QOS)
        reply = twist_wire(True, 'base_link')

        def echo(data: bytes) -> None:
            pub.publish(reply.fill(stamp_of(data) or 0, 0.0, 0.0))

        node.create_subscription(Odometry, '/ping', echo, LATEST_QOS, raw=True)
        return node


def echo_main(args: list[str] | None = None) -> int:
    """Run the ping-pong echo with the same executor and QoS as the controller nodes."""
    from fsmc_ros.nodes.process import run_node
    return run_node(EchoNode, args)


if __name__ == '__main__':
    if len(sys.argv) > 1 and sys.argv[1] == 'echo':
        sys.exit(echo_main(sys.argv[2:]))
    if len(sys.argv) > 2 and sys.argv[1] == 'wsclient':
        sys.exit(ws_client_main(int(sys.argv[2])))
    import json
    out: dict[str, Any] = {}
    for name in sys.argv[1:] or list(BENCHMARKS):
        out.update(BENCHMARKS[name]())
    print(json.dumps(out, sort_keys=True))
    os._exit(0)
