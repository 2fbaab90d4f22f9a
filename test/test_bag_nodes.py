"""The recorder and the replay node as fsmc nodes: descriptors, validation, timer playback."""

import os

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
DOMAIN_ID = 129
os.environ['ROS_DOMAIN_ID'] = str(DOMAIN_ID)

import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import pytest  # noqa: E402

rclpy = pytest.importorskip('rclpy')

from geometry_msgs.msg import Twist  # noqa: E402
from rcl_interfaces.msg import ParameterType  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile  # noqa: E402
from rclpy.signals import SignalHandlerOptions  # noqa: E402

from fsmc_ros.bag import BagReader, BagWriter, cdr  # noqa: E402
from fsmc_ros.nodes.recorder import Recorder  # noqa: E402
from fsmc_ros.nodes.replay import Replay, replay_overrides  # noqa: E402

pytestmark = pytest.mark.graph

ENV = dict(os.environ)
TOPIC = '/fsmc_bag_nodes_test/cmd_vel'  # a name no other test of the tree uses
T0 = 1_700_000_000_000_000_000  # [ns]
TIMEOUT = 20.0  # [s] bound of every wait


@pytest.fixture
def context():
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID, signal_handler_options=SignalHandlerOptions.NO)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def descriptors(node, names):
    return dict(zip(names, node.describe_parameters(names)))


def write_bag(path, n=5):
    with BagWriter(path) as writer:
        writer.add_topic(TOPIC, 'geometry_msgs/msg/Twist')
        for i in range(n):
            writer.write(TOPIC, cdr.encode('geometry_msgs/msg/Twist', {'linear': {'x': float(i)}}),
                         T0 + i * 20_000_000)  # 50 Hz


def test_recorder_parameters_have_descriptors_ranges_and_are_fixed(context, tmp_path):
    node = Recorder(context=context, parameter_overrides=[
        Parameter('output', value=str(tmp_path / 'bag')),
        Parameter('topics', value=['/fsmc_bag_nodes_test/nothing'])])
    try:
        names = ['output', 'topics', 'chunk_flush_period', 'discovery_period', 'run_config']
        d = descriptors(node, names)
        assert all(d[n].read_only for n in names)
        flush = d['chunk_flush_period'].floating_point_range[0]
        assert (flush.from_value, flush.to_value) == (0.0, 1.0)
        assert d['chunk_flush_period'].description.endswith('[s]')
        discovery = d['discovery_period'].floating_point_range[0]
        assert (discovery.from_value, discovery.to_value) == (0.0, 10.0)
        assert d['topics'].type == ParameterType.PARAMETER_STRING_ARRAY
        # not a graph node: no mode, and without run_config no Config parameter
        assert not node.has_parameter('mode') and not node.has_parameter('kinematic.k')
        result = node.set_parameters([Parameter('chunk_flush_period', value=0.2)])[0]
        assert not result.successful and node.get_parameter('chunk_flush_period').value == 0.5
    finally:
        code = node.finish()
        node.destroy_node()
    assert code == 0
    with BagReader(tmp_path / 'bag') as reader:   # finished: strict read
        assert reader.topics == {}


def test_recorder_run_config_declares_the_config_with_ranges_read_only(context, tmp_path):
    node = Recorder(context=context, parameter_overrides=[
        Parameter('output', value=str(tmp_path / 'bag')), Parameter('run_config', value=True),
        Parameter('kinematic.k', value=12.0)])
    try:
        d = node.describe_parameters(['kinematic.k'])[0]
        assert d.read_only and d.floating_point_range[0].from_value == 0.0
        assert node.config.kinematic.k == 12.0
    finally:
        assert node.finish() == 0
        node.destroy_node()


@pytest.mark.parametrize('value', ['2.0', '0.0', '-0.5'])
def test_out_of_range_chunk_flush_period_exits_2_with_one_line(tmp_path, value):
    proc = subprocess.run(
        [sys.executable, '-m', 'fsmc_ros.nodes.recorder', '--ros-args', '-p',
         f'chunk_flush_period:={value}', '-p', f'output:={tmp_path / "bag"}'],
        env=ENV, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith('recorder: error: ') and proc.stderr.count('\n') == 1, \
        proc.stderr
    assert 'chunk_flush_period' in proc.stderr
    assert not (tmp_path / 'bag').exists()


def test_out_of_range_rate_of_the_replay_script_exits_2_with_one_line(tmp_path):
    write_bag(tmp_path / 'bag')
    replay = os.path.join(os.path.dirname(sys.executable), 'replay')
    proc = subprocess.run([replay, str(tmp_path / 'bag'), '--rate', '5000'], env=ENV,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith('replay: error: ') and proc.stderr.count('\n') == 1
    assert 'rate' in proc.stderr


def test_replay_parameters_validation_and_timer_playback_to_the_end(context, tmp_path):
    write_bag(tmp_path / 'bag')
    probe = rclpy.create_node('probe', context=context)
    got = []
    probe.create_subscription(Twist, TOPIC, lambda m: got.append(m.linear.x),
                              QoSProfile(depth=100))
    node = Replay(context=context, parameter_overrides=replay_overrides(tmp_path / 'bag'))
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(probe)
    executor.add_node(node)
    try:
        names = ['bag', 'rate', 'topics', 'clock', 'loop']
        d = descriptors(node, names)
        assert d['bag'].read_only and d['topics'].read_only and d['clock'].read_only
        rate = d['rate'].floating_point_range[0]
        assert (rate.from_value, rate.to_value) == (0.0, 1000.0) and not d['rate'].read_only
        assert d['topics'].type == ParameterType.PARAMETER_STRING_ARRAY
        assert node.values['topics'] == [] and node.topics == [TOPIC]
        refused = node.set_parameters([Parameter('rate', value=0.0)])[0]
        assert not refused.successful and 'rate' in refused.reason and node.rate == 1.0
        assert node.set_parameters([Parameter('rate', value=4.0)])[0].successful
        assert node.rate == 4.0
        deadline = time.monotonic() + TIMEOUT
        while not node.exit_requested and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert node.exit_requested, 'the replay never reached the end of its bag'
        assert node.finish() == 0   # every reliable reader acknowledged
        for _ in range(20):
            executor.spin_once(timeout_sec=0.01)
    finally:
        executor.shutdown()
        node.destroy_node()
        probe.destroy_node()
    assert node.published == 5
    assert got == [0.0, 1.0, 2.0, 3.0, 4.0]
