"""Replay over localhost DDS: the messages come back with their timing, rate and /clock."""

import os

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
DOMAIN_ID = 127
os.environ['ROS_DOMAIN_ID'] = str(DOMAIN_ID)

import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

from geometry_msgs.msg import Twist  # noqa: E402
import pytest  # noqa: E402
import rclpy  # noqa: E402
from rclpy.qos import QoSProfile  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

from fsmc_ros.bag import BagWriter, cdr  # noqa: E402

pytestmark = pytest.mark.graph

T0 = 1_700_000_000_000_000_000  # [ns]
TOPIC = '/fsmc_bag_replay_test/cmd_vel'  # a name no other test of the tree uses


def test_replay_republishes_with_timing_and_clock(tmp_path):
    with BagWriter(tmp_path / 'bag') as writer:
        writer.add_topic(TOPIC, 'geometry_msgs/msg/Twist')
        writer.add_topic('/other', 'geometry_msgs/msg/Twist')
        for i in range(20):
            data = cdr.encode('geometry_msgs/msg/Twist', {'linear': {'x': float(i)}})
            writer.write(TOPIC, data, T0 + i * 50_000_000)  # 20 Hz for 1 s
            writer.write('/other', data, T0 + i * 50_000_000 + 1)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    node = rclpy.create_node('replay_listener', context=context)
    got, clocks = [], []
    node.create_subscription(Twist, TOPIC,
                             lambda m: got.append((time.monotonic(), m.linear.x)),
                             QoSProfile(depth=100))
    node.create_subscription(Clock, '/clock', lambda m: clocks.append(m.clock.sec),
                             QoSProfile(depth=100))
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    proc = subprocess.Popen(
        [sys.executable, '-m', 'fsmc_ros.nodes.replay', str(tmp_path / 'bag'), '--rate', '2',
         '--topics', TOPIC, '--clock'], env=dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID)),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 20
        while proc.poll() is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        for _ in range(20):
            executor.spin_once(timeout_sec=0.01)
        _, err = proc.communicate(timeout=5)
    finally:
        if proc.poll() is None:
            proc.kill()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    assert proc.returncode == 0, err.decode()
    assert [x for _, x in got] == [float(i) for i in range(20)]
    # 0.95 s of bag time at rate 2 takes about 0.475 s
    span = got[-1][0] - got[0][0]
    assert 0.35 < span < 0.9, span
    assert clocks and all(c == T0 // 10**9 for c in clocks)


def test_replay_of_a_bag_of_types_not_installed_is_one_line(tmp_path):
    """rosbag2's cdr_test bag holds test_msgs types only: nothing to replay, exit 2."""
    from pathlib import Path
    bags = Path(__file__).resolve().parents[2] / 'shared' / 'bags'
    if not bags.is_dir():
        import pytest
        pytest.skip(f'the shared rosbag2 test bags are not at {bags}')
    fsmc = str(Path(sys.executable).with_name('fsmc'))
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID))
    proc = subprocess.run([fsmc, 'replay', str(bags / 'cdr_test')], capture_output=True,
                          text=True, timeout=60, env=env)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith('fsmc: error: ') and proc.stderr.count('\n') == 1
    assert 'nothing to replay' in proc.stderr
    proc = subprocess.run([fsmc, 'replay', str(bags / 'cdr_test'), '--topics', '/test_topic'],
                          capture_output=True, text=True, timeout=60, env=env)
    assert proc.returncode == 2 and 'test_msgs/msg/BasicTypes is not installed' in proc.stderr


def test_replay_of_an_encoding_it_cannot_decode_is_one_line(tmp_path):
    """A Twist topic whose channel says 'wrong_format': bag info lists it, replay refuses."""
    from pathlib import Path
    from test_bag_layouts import reencoded
    plain = tmp_path / 'plain'
    with BagWriter(plain) as bag:
        bag.add_topic(TOPIC, 'geometry_msgs/msg/Twist')
        bag.write(TOPIC, cdr.encode('geometry_msgs/msg/Twist', {'linear': {'x': 1.0}}), T0)
    odd = tmp_path / 'odd.mcap'
    reencoded(plain / 'plain_0.mcap', odd, 'wrong_format')
    fsmc = str(Path(sys.executable).with_name('fsmc'))
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID))
    proc = subprocess.run([fsmc, 'replay', str(odd)], capture_output=True, text=True,
                          timeout=60, env=env)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith('fsmc: error: ') and proc.stderr.count('\n') == 1
    assert f"topic {TOPIC} has message encoding 'wrong_format'" in proc.stderr
