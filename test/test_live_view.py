"""
The live view over real localhost DDS and a real WebSocket: ``fsmc bringup --foxglove``.

One realtime bringup (module fixture) is watched by an rclpy subscriber on ``/odom`` and
``live_view/markers`` and by an independent Foxglove WebSocket client written here with the
``websockets`` library (not the SDK's client): it offers ``foxglove.websocket.v1`` and the
SDK's successor ``foxglove.sdk.v1``, reads the advertisements, subscribes to ``/odom``,
decodes the binary message-data frames with ``rclpy.serialization``, and then vanishes
(its TCP connection aborted, no close handshake), which ``/diagnostics`` must count.
"""

import asyncio
import json
import os
import socket
import struct
import subprocess
import sys
import threading
import time

import pytest

pytest.importorskip('rclpy')
websockets = pytest.importorskip('websockets')

DOMAIN_ID = 43
os.environ['ROS_DOMAIN_ID'] = str(DOMAIN_ID)

from conftest import FOXGLOVE_SUBPROTOCOLS, foxglove_connect, free_port  # noqa: E402
from fsmc_ros import topics as tp  # noqa: E402
from fsmc_ros.bag.msgdefs import schema_text  # noqa: E402

pytestmark = pytest.mark.graph

SUBPROTOCOLS = FOXGLOVE_SUBPROTOCOLS
DURATION = 10.0         # [s] of the realtime run: the test's own DDS discovery takes seconds
WANT = 120              # /odom messages of a moving robot the client takes, then vanishes
SUBSCRIPTION = 7        # the client's subscription id
OP_MESSAGE_DATA = 0x01


def _env():
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID))
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    return env


async def _client(port: int, deadline: float, ready, counted) -> dict:
    """Connect (retrying until the server is up), subscribe to /odom, take WANT moving.

    The WebSocket subscription waits for ``ready()``: the test's rclpy node has matched the
    graph (an /odom message and a live view status in), so that both watch the same messages.
    It vanishes once it has WANT positions and ``counted()``: a status with it subscribed has
    reached the test's node (a status published while it was subscribed can arrive late).
    """
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message
    out = {'advertised': {}, 'frames': [], 'server_info': None}
    ws = await foxglove_connect(port, deadline, 'the live view')
    out['subprotocol'] = ws.subprotocol
    subscribed = False
    positions = set()   # the plant publishes its start pose until the run starts
    while (len(positions) < WANT or not counted()) and time.monotonic() < deadline:
        try:
            msg = await asyncio.wait_for(ws.recv(), timeout=0.2)
        except asyncio.TimeoutError:
            msg = None
        if msg is None or isinstance(msg, str):
            op = json.loads(msg) if msg is not None else {'op': None}
            if op['op'] == 'serverInfo':
                out['server_info'] = op
            elif op['op'] == 'advertise':
                for channel in op['channels']:
                    out['advertised'][channel['topic']] = channel
            if not subscribed and tp.ODOM in out['advertised'] and ready():
                subscribed = True
                await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                    {'id': SUBSCRIPTION, 'channelId': out['advertised'][tp.ODOM]['id']}]}))
        elif msg[0] == OP_MESSAGE_DATA:
            sub, log_time = struct.unpack_from('<IQ', msg, 1)
            out['frames'].append((sub, log_time, bytes(msg[13:])))
            positions.add(deserialize_message(out['frames'][-1][2],
                                              Odometry).pose.pose.position.x)
    # vanish: drop the TCP connection without a close handshake
    ws.transport.abort()
    out['vanished_at'] = time.monotonic()
    return out


@pytest.fixture(scope='module')
def live_run():
    """One realtime bringup with --foxglove, watched over DDS and over the WebSocket."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from visualization_msgs.msg import MarkerArray
    port = free_port()
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    node = rclpy.create_node('fsmc_test_live_view', context=ctx)
    got = {'odom': {}, 'markers': [], 'diagnostics': []}
    qos = QoSProfile(depth=10_000, reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(Odometry, tp.ODOM, lambda m: got['odom'].__setitem__(
        (m.header.stamp.sec, m.header.stamp.nanosec), m), qos)
    node.create_subscription(MarkerArray, tp.LIVE_VIEW_MARKERS,
                             lambda m: got['markers'].append(m), qos)
    node.create_subscription(DiagnosticArray, tp.DIAGNOSTICS, lambda m: got['diagnostics'].append(
        (time.monotonic(), m)), qos)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    proc = subprocess.Popen(
        [sys.executable, '-m', 'fsmc_ros.cli', 'bringup', '--mode', 'realtime', '--duration',
         str(DURATION), '--reference', 'consistent', '--foxglove', f'127.0.0.1:{port}',
         '--json'], env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        def ready() -> bool:
            return bool(got['odom']) and any(s.name == 'live_view' for _, a in got['diagnostics']
                                             for s in a.status)

        def counted() -> bool:
            return any(s.name == 'live_view' and any(
                kv.key == 'subscribed clients' and kv.value == '1' for kv in s.values)
                for _, a in list(got['diagnostics']) for s in a.status)

        client = asyncio.run(_client(port, time.monotonic() + 90.0, ready, counted))
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        executor.shutdown(timeout_sec=2.0)
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    assert proc.returncode == 0, stderr
    return {'client': client, 'port': port, 'stdout': stdout, 'stderr': stderr, **got}


def test_bringup_serves_the_graph_over_foxglove_websocket(live_run):
    client = live_run['client']
    assert client['subprotocol'] in SUBPROTOCOLS
    assert client['server_info'] is not None
    adv = client['advertised']
    # the graph's topics, each encoded cdr with the ros2msg schema a bag would carry
    for topic in (tp.ODOM, tp.REFERENCE, tp.CMD_VEL, tp.WHEEL_TORQUES, tp.KINEMATIC_STATE,
                  tp.DYNAMIC_STATE, tp.REFERENCE_PATH, tp.DIAGNOSTICS):
        assert topic in adv, (topic, sorted(adv))
        channel = adv[topic]
        assert channel['encoding'] == 'cdr', channel
        assert channel['schemaEncoding'] == 'ros2msg', channel
        assert channel['schema'] == schema_text(channel['schemaName']), topic
    assert adv[tp.ODOM]['schemaName'] == 'nav_msgs/msg/Odometry'
    # and the derived channels in Foxglove's own schemas
    assert adv[tp.LIVE_VIEW_SCENE]['schemaName'] == 'foxglove.SceneUpdate'
    assert adv[tp.LIVE_VIEW_TRANSFORM]['schemaName'] == 'foxglove.FrameTransform'


def test_odom_frames_decode_to_what_an_rclpy_subscriber_received(live_run):
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message
    frames = live_run['client']['frames']
    assert len(frames) >= 50
    assert {sub for sub, _, _ in frames} == {SUBSCRIPTION}
    received = live_run['odom']
    matched = 0
    for _, log_time, payload in frames:
        msg = deserialize_message(payload, Odometry)
        key = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        if key not in received:
            continue   # best effort on the way to the live view: a sample may be missing
        matched += 1
        ref = received[key]
        assert msg == ref, key   # every field: header, frames, pose, twist, covariances
        assert log_time > 0
    assert matched >= 50, (matched, len(frames), len(received))
    # and the frames carry motion, not one message repeated
    xs = {deserialize_message(p, Odometry).pose.pose.position.x for _, _, p in frames}
    assert len(xs) >= WANT


def test_markers_show_the_scene_in_the_odom_frame(live_run):
    markers = live_run['markers']
    assert len(markers) >= 5
    last = markers[-1]
    by_ns = {m.ns: m for m in last.markers}
    assert set(by_ns) == {'reference_path', 'trail', 'footprint', 'error', 'goal'}
    assert all(m.header.frame_id == 'odom' for m in last.markers)
    assert len(by_ns['reference_path'].points) >= 2
    # the trail grows as the robot moves
    trails = [len({m.ns: m for m in a.markers}.get('trail', by_ns['trail']).points)
              for a in markers if any(m.ns == 'trail' for m in a.markers)]
    assert trails[-1] > trails[0] >= 0
    # the footprint sits on a pose the plant published, the error arrow starts there
    foot = by_ns['footprint'].pose.position
    poses = [(m.pose.pose.position.x, m.pose.pose.position.y) for m in live_run['odom'].values()]
    assert min(abs(foot.x - x) + abs(foot.y - y) for x, y in poses) < 1e-12
    start = by_ns['error'].points[0]
    assert (start.x, start.y) == (foot.x, foot.y)


def test_a_vanished_client_is_counted_on_diagnostics(live_run):
    gone = live_run['client']['vanished_at']
    statuses = [(t, s) for t, a in live_run['diagnostics'] for s in a.status
                if s.name == 'live_view']
    assert statuses, 'the live view published no status'
    before = [{kv.key: kv.value for kv in s.values} for t, s in statuses if t < gone]
    after = [{kv.key: kv.value for kv in s.values} for t, s in statuses if t > gone + 1.5]
    assert any(v['subscribed clients'] == '1' for v in before), before
    assert after, 'no status after the client vanished'
    assert after[-1]['clients'] == '0' and after[-1]['subscriptions'] == '0', after[-1]
    assert int(after[-1]['clients disconnected']) >= 1
    assert int(after[-1][f'{tp.ODOM} forwarded']) >= WANT


def _one_line_exit_2(args, timeout=60):
    out = subprocess.run([sys.executable, '-m', *args], capture_output=True, text=True,
                         timeout=timeout, env=_env())
    assert out.returncode == 2, (out.returncode, out.stderr)
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    return lines[0]


def test_port_in_use_or_bad_address_is_one_line_and_exit_2():
    with socket.socket() as busy:
        busy.bind(('127.0.0.1', 0))
        busy.listen(1)
        port = busy.getsockname()[1]
        line = _one_line_exit_2(['fsmc_ros.cli', 'bringup', '--foxglove', f'127.0.0.1:{port}'])
        assert 'in use' in line and str(port) in line, line
        line = _one_line_exit_2(['fsmc_ros.nodes.live_view', '--ros-args', '-p',
                                 f'port:={port}'])
        assert line.startswith('live_view: error:') and 'in use' in line, line
    for bad in ('999.1.2.3:8765', 'no-such-host.invalid:8765', '127.0.0.1:65536',
                '127.0.0.1:port'):
        line = _one_line_exit_2(['fsmc_ros.cli', 'bringup', '--foxglove', bad])
        assert line.startswith('fsmc: error:'), line
    line = _one_line_exit_2(['fsmc_ros.nodes.live_view', '--ros-args', '-p',
                             'host:=no-such-host.invalid'])
    assert 'bad address' in line, line
