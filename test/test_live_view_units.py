"""The live view's pieces without DDS: the scene, the address parsing, the bag server."""

import asyncio
import json
import math
import os
import re
import socket
import struct
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip('rclpy')
websockets = pytest.importorskip('websockets')

from conftest import foxglove_connect, replay_over_foxglove  # noqa: E402
from fsmc_ros.nodes.foxglove_server import check_address, parse_address  # noqa: E402

T0 = 1_700_000_000_000_000_000   # [ns] log time of the first message of the test bag
N = 300                          # /odom messages of the test bag, 100 Hz


def _odom(stamp_ns, x, y, theta):
    from fsmc_ros.nodes.messages import make_odometry
    from rclpy.serialization import serialize_message
    return serialize_message(make_odometry(stamp_ns, 'odom', 'base_link', x, y, theta, 0.5,
                                           0.1))


def _path(points):
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path
    from rclpy.serialization import serialize_message
    msg = Path()
    msg.header.frame_id = 'odom'
    for x, y in points:
        p = PoseStamped()
        p.pose.position.x, p.pose.position.y = x, y
        msg.poses.append(p)
    return serialize_message(msg)


def _goal(x, y):
    from geometry_msgs.msg import PoseStamped
    from rclpy.serialization import serialize_message
    p = PoseStamped()
    p.pose.position.x, p.pose.position.y = x, y
    return serialize_message(p)


@pytest.mark.parametrize('text, expected', [
    ('8765', ('127.0.0.1', 8765)), ('0.0.0.0:9000', ('0.0.0.0', 9000)),
    ('localhost:0', ('localhost', 0)), ('[::1]:8765', ('::1', 8765))])
def test_parse_address(text, expected):
    assert parse_address(text) == expected


@pytest.mark.parametrize('text', ['', ':', 'host:', '127.0.0.1:65536', '127.0.0.1:-1',
                                  '[::1]8765', 'x:y'])
def test_parse_address_refuses_malformed_text(text):
    with pytest.raises(ValueError):
        parse_address(text)


def test_check_address_refuses_a_port_in_use_and_an_unknown_host():
    with socket.socket() as busy:
        busy.bind(('127.0.0.1', 0))
        busy.listen(1)
        port = busy.getsockname()[1]
        with pytest.raises(ValueError, match='in use'):
            check_address('127.0.0.1', port)
    check_address('127.0.0.1', port)   # free again
    with pytest.raises(ValueError, match='bad address'):
        check_address('no-such-host.invalid', 8765)


def test_scene_trail_goal_error_and_markers():
    from builtin_interfaces.msg import Time
    from fsmc_ros.nodes.scene import Scene, TRAIL_SPACING
    scene = Scene(trail_length=3, footprint=(0.4, 0.3))
    assert scene.transform() is None and scene.goal_point() is None
    # two poses closer than the spacing make one trail point; the trail keeps the newest 3
    scene.take('odom', _odom(1, 0.0, 0.0, 0.0))
    scene.take('odom', _odom(2, TRAIL_SPACING / 2, 0.0, 0.0))
    assert list(scene.trail) == [(0.0, 0.0)]
    for k in range(1, 5):
        scene.take('odom', _odom(2 + k, 0.1 * k, 0.0, math.pi / 2))
    np.testing.assert_allclose(list(scene.trail), [(0.2, 0.0), (0.3, 0.0), (0.4, 0.0)],
                               rtol=0, atol=1e-12)
    scene.take('reference', _odom(9, 1.0, 2.0, 0.0))
    np.testing.assert_allclose(scene.error_vector(), (0.4, 0.0, 1.0, 2.0), rtol=0, atol=1e-12)
    scene.take('reference_path', _path([(0.0, 0.0), (1.0, 1.0), (2.0, 0.5)]))
    assert scene.goal_point() == (2.0, 0.5)        # no /goal: the end of the path
    scene.take('goal', _goal(3.0, -1.0))
    assert scene.goal_point() == (3.0, -1.0)
    scene.take('odom', b'\x00\x01\x00\x00')       # truncated: counted, state kept
    assert scene.rejected == 1 and scene.pose[1] == pytest.approx(0.4)
    # Foxglove's message objects show their fields only in their repr
    tf = repr(scene.transform())
    assert 'parent_frame_id="odom"' in tf and 'child_frame_id="base_link"' in tf, tf
    z, w = re.search(r'rotation=Some\(Quaternion \{ x: [^,]+, y: [^,]+, z: ([^,]+), '
                     r'w: ([^ ]+) \}', tf).groups()
    assert (float(z), float(w)) == pytest.approx((math.sin(math.pi / 4),
                                                  math.cos(math.pi / 4)))   # yaw pi/2
    markers = {m.ns: m for m in scene.markers(Time(sec=5)).markers}
    assert set(markers) == {'reference_path', 'trail', 'footprint', 'error', 'goal'}
    assert {m.header.frame_id for m in markers.values()} == {'odom'}
    np.testing.assert_allclose([(p.x, p.y) for p in markers['error'].points],
                               [(0.4, 0.0), (1.0, 2.0)], rtol=0, atol=1e-12)
    assert (markers['goal'].pose.position.x, markers['goal'].pose.position.y) == (3.0, -1.0)
    assert (markers['footprint'].scale.x, markers['footprint'].scale.y) == (0.4, 0.3)
    assert len(markers['reference_path'].points) == 3
    update = repr(scene.scene_update(5 * 10**9))
    assert set(re.findall(r'\bid: "([^"]+)"', update)) == set(markers), update
    assert set(re.findall(r'frame_id: "([^"]*)"', update)) == {'odom'}


def _write_bag(path):
    """/odom at 100 Hz along x (x = k / 100 m) and a latched /reference_path."""
    from fsmc_ros.bag import BagWriter
    msgs = []
    with BagWriter(path, chunk_period=0.1) as writer:
        writer.add_topic('/odom', 'nav_msgs/msg/Odometry')
        writer.add_topic('/reference_path', 'nav_msgs/msg/Path')
        writer.write('/reference_path', _path([(0.0, 0.0), (3.0, 0.0)]), T0)
        for k in range(N):
            stamp = T0 + k * 10_000_000
            data = _odom(stamp, k / 100.0, 0.0, 0.0)
            writer.write('/odom', data, stamp)
            msgs.append((stamp, data))
    return dict(msgs)


def _control(command, speed, seek, request_id):
    """A playbackControlRequest frame (binary opcode 3 of the protocol)."""
    rid = request_id.encode()
    return struct.pack('<BBfBQI', 3, command, speed, seek is not None, seek or 0,
                       len(rid)) + rid


async def _watch_bag(port):
    ws = await foxglove_connect(port, time.monotonic() + 60.0, 'the replay')
    out = {'frames': [], 'states': []}
    out['info'] = json.loads(await ws.recv())
    adv = {}
    while '/odom' not in adv or '/live_view/scene' not in adv:
        op = json.loads(await ws.recv())
        if op['op'] == 'advertise':
            adv.update({c['topic']: c for c in op['channels']})
    out['advertised'] = adv
    await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
        {'id': 1, 'channelId': adv['/odom']['id']}]}))

    async def take(seconds, phase):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            try:
                msg = await asyncio.wait_for(ws.recv(), timeout=0.05)
            except asyncio.TimeoutError:
                continue
            if isinstance(msg, bytes) and msg[0] == 0x01:
                _, log_time = struct.unpack_from('<IQ', msg, 1)
                out['frames'].append((phase, time.monotonic(), log_time, bytes(msg[13:])))
            elif isinstance(msg, bytes) and msg[0] == 0x05:   # playbackState
                status, now, speed, seek, n = struct.unpack_from('<BQf?I', msg, 1)
                out['states'].append((status, now, speed, seek, msg[19:19 + n].decode()))

    await take(0.5, 'play')
    await ws.send(_control(1, 1.0, None, 'pause'))   # pause
    await take(0.2, 'pausing')
    await take(0.4, 'paused')
    await ws.send(_control(0, 2.0, T0 + 1_000_000_000, 'seek'))   # seek to 1 s, play at 2x
    await take(0.5, 'seeked')
    await ws.close()
    return out


def test_replay_serves_a_bag_with_playback_control(tmp_path):
    bag = tmp_path / 'bag'
    sent = _write_bag(bag)
    out, code, stderr = replay_over_foxglove(bag, _watch_bag)
    assert code == 0, stderr
    info = out['info']
    assert 'playbackControl' in info['capabilities']
    assert info['dataStartTime'] == {'sec': T0 // 10**9, 'nsec': 0}
    end = T0 + (N - 1) * 10_000_000
    assert info['dataEndTime'] == {'sec': end // 10**9, 'nsec': end % 10**9}
    odom = out['advertised']['/odom']
    assert (odom['encoding'], odom['schemaEncoding']) == ('cdr', 'ros2msg')
    assert out['advertised']['/live_view/scene']['schemaName'] == 'foxglove.SceneUpdate'
    # every frame is the bag's message at its log time, byte for byte
    assert out['frames']
    for _, _, log_time, data in out['frames']:
        assert sent[log_time] == data
    played = [f for f in out['frames'] if f[0] == 'play']
    assert len(played) >= 20
    assert [f[2] for f in played] == sorted(sent)[:len(played)]   # in order, from the start
    assert not [f for f in out['frames'] if f[0] == 'paused']
    states = {s[4]: s for s in out['states']}
    assert states['pause'][0] == 1                                # Paused
    status, now, speed, did_seek, _ = states['seek']
    assert (status, now, speed, did_seek) == (0, T0 + 1_000_000_000, 2.0, True)
    seeked = [f for f in out['frames'] if f[0] == 'seeked']
    assert seeked[0][2] == T0 + 1_000_000_000
    # at twice the speed: about 2 s of bag time per s of wall time
    rate = (seeked[-1][2] - seeked[0][2]) / 1e9 / (seeked[-1][1] - seeked[0][1])
    assert 1.5 < rate < 2.5, rate


def test_a_slow_client_loses_its_oldest_messages_and_is_counted():
    """
    A client that stops reading: logging never waits for it, the event is counted.

    (The SDK's "outbox full" record is throttled to one per 30 s per process: this is the
    only test of this process that makes one.)
    """
    from websockets.sync.client import connect
    from fsmc_ros.nodes.foxglove_server import FoxgloveServer
    server = FoxgloveServer('127.0.0.1', 0, backlog=16)
    try:
        channel = server.add_topic('/odom', 'nav_msgs/msg/Odometry')
        ws = connect(f'ws://127.0.0.1:{server.port}', subprotocols=['foxglove.sdk.v1'],
                     max_queue=4)   # reads 4 messages ahead, then no more: a stuck viewer
        ws.socket.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        channels = {}
        while '/odom' not in channels:   # serverInfo, then the advertisements
            op = json.loads(ws.recv(timeout=5))
            channels.update({c['topic']: c['id'] for c in op.get('channels', [])})
        ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
            {'id': 1, 'channelId': channels['/odom']}]}))
        deadline = time.monotonic() + 10
        while not channel.has_sinks():
            assert time.monotonic() < deadline
            time.sleep(0.01)
        payload = b'\x00\x01\x00\x00' + bytes(20_000)
        t0 = time.monotonic()
        for k in range(20_000):      # 400 MB: more than every socket buffer holds
            channel.log(payload, log_time=k)
            if server.monitor.figures()['slow client events']:
                break
        logging = time.monotonic() - t0
        figures = server.monitor.figures()
        assert figures['slow client events'] >= 1, figures
        assert figures['clients'] == 1 and figures['clients connected'] == 1, figures
        # logging never waited for the stuck client
        assert logging < 5.0, logging
        ws.socket.close()   # vanish
    finally:
        server.stop()


LOWER = '''
import os, threading
from fsmc_ros.nodes.live_view import lower_priority
lower_priority()
seen = []
t = threading.Thread(target=lambda: seen.append(os.sched_getscheduler(0)))
t.start()
t.join()
print(os.sched_getscheduler(0), seen[0], os.sched_getscheduler(0) == os.SCHED_IDLE, os.nice(0))
'''


@pytest.mark.skipif(not hasattr(os, 'SCHED_IDLE'), reason='SCHED_IDLE is Linux-only')
def test_the_live_view_runs_idle_and_its_later_threads_too():
    out = subprocess.run([sys.executable, '-c', LOWER], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    from fsmc_ros.nodes.live_view import NICE
    main, thread, idle, nice = out.stdout.split()
    assert idle == 'True' and main == thread == str(os.SCHED_IDLE)
    assert int(nice) >= NICE   # and nice +10, for where the policy is refused
