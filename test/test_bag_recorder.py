"""The recorder node over a real localhost DDS graph: SIGINT, SIGTERM, SIGKILL, 1 kHz."""

import os

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
DOMAIN_ID = 111
os.environ['ROS_DOMAIN_ID'] = str(DOMAIN_ID)

import signal  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

from nav_msgs.msg import Odometry, Path  # noqa: E402
import pytest  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402

from conftest import DEADLINE_S, wait_recorder, wait_recording  # noqa: E402
from fsmc_ros.bag import BagReader, cdr, recover  # noqa: E402
from fsmc_ros.bench.bag import bench_recorder, start_recorder  # noqa: E402

pytestmark = pytest.mark.graph

ENV = dict(os.environ)
# names no other test of the tree publishes, so parallel runs cannot add messages; each
# test adds a suffix of its own: a stopped or killed recorder's reader can linger in the
# publisher's discovery, which then counts it as the next recorder's
ODOM = '/fsmc_bag_recorder_test/odom'
LATCHED_TOPIC = '/fsmc_bag_recorder_test/reference_path'
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
# Deep enough for every message of a test: a KEEP_LAST writer of depth 10 drops its oldest
# unacknowledged sample once a recorder (busy on a loaded machine) falls 10 behind, which is
# the publisher's loss, not the recorder's (the graph's publishers are as deep: nodes/qos.py).
DEEP = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


def publish_odom(pub, seconds, rate_hz=100.0):
    """Publish stamped odometry at a fixed rate; return [(wall time, bytes)]."""
    sent = []
    start = time.monotonic()
    for i in range(int(seconds * rate_hz)):
        delay = start + i / rate_hz - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        msg = Odometry()
        msg.header.frame_id = 'odom'
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(time.time_ns(), 10**9)
        msg.pose.pose.position.x = float(i)
        pub.publish(msg)
        sent.append((time.monotonic(), serialize_message(msg)))
    return sent


def canon(data):
    """Odometry bytes with the padding zeroed (rclpy leaves padding uninitialized)."""
    return cdr.encode('nav_msgs/msg/Odometry', cdr.decode('nav_msgs/msg/Odometry', data))


def finish(proc, sig):
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=DEADLINE_S)
    return proc.returncode, err.decode()


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_signal_gives_finished_bag_with_every_message(node, tmp_path, sig):
    topic, latched = f'{ODOM}_{sig.name.lower()}', f'{LATCHED_TOPIC}_{sig.name.lower()}'
    path_pub = node.create_publisher(Path, latched, LATCHED)
    path_msg = Path()
    path_msg.header.frame_id = 'odom'
    path_pub.publish(path_msg)  # before the recorder exists: only transient-local gets it
    odom_pub = node.create_publisher(Odometry, topic, DEEP)
    bag = tmp_path / 'bag'
    proc = start_recorder(bag, [topic, latched], ENV)
    try:
        wait_recording(node, [odom_pub, path_pub], proc, bag)
        sent = publish_odom(odom_pub, 1.5)
        # the recorder's own count, not a sleep: under load it was still behind at 0.5 s
        wait_recorder(node, proc, bag, {f'{topic} messages': len(sent),
                                        f'{latched} messages': 1})
        code, err = finish(proc, sig)
    finally:
        if proc.poll() is None:
            proc.kill()
        node.destroy_publisher(path_pub)
        node.destroy_publisher(odom_pub)
    assert code == 0 and 'Traceback' not in err, err
    assert (bag / 'metadata.yaml').is_file()
    with BagReader(bag) as reader:  # strict: summary and footer present
        assert reader.topics[latched].count == 1
        assert reader.topics[latched].qos[0]['durability'] == 'transient_local'
        odom = [m for m in reader.messages() if m[0] == topic]
    assert [canon(m[2]) for m in odom] == [canon(data) for _, data in sent]
    # publish_time is the header stamp, log_time the receive time (not before it)
    for (_, _, data, log_time, pub_time), (_, sent_data) in zip(odom, sent):
        stamp = int.from_bytes(sent_data[4:8], 'little', signed=True) * 10**9 + \
            int.from_bytes(sent_data[8:12], 'little')
        assert pub_time == stamp and log_time >= stamp


def test_sigkill_loses_at_most_one_second(node, tmp_path):
    odom_pub = node.create_publisher(Odometry, ODOM + '_kill', DEEP)
    proc = start_recorder(tmp_path / 'killed', [ODOM + '_kill'], ENV)
    try:
        wait_recording(node, [odom_pub], proc, tmp_path / 'killed')
        sent = publish_odom(odom_pub, 3.5)
        kill_time = time.monotonic()
        proc.kill()
        proc.wait(timeout=10)
    finally:
        node.destroy_publisher(odom_pub)
    assert not (tmp_path / 'killed' / 'metadata.yaml').exists()
    old = [canon(data) for t, data in sent if t < kill_time - 1.0]
    counts = recover(tmp_path / 'killed', tmp_path / 'fixed')
    with BagReader(tmp_path / 'fixed') as reader:
        got = [canon(m[2]) for m in reader.messages()]
    assert counts[ODOM + '_kill'] == len(got) >= len(old) > 200
    assert got[:len(old)] == old


def test_recorder_keeps_up_at_1khz(tmp_path):
    result = bench_recorder(2.0, 1000.0, tmp_path, domain_id=DOMAIN_ID + 1)
    assert result['recorder_exit_code'] == 0
    assert result['recorder_dropped_messages'] == 0, result


def test_unwritable_output_is_a_clear_error(tmp_path):
    blocker = tmp_path / 'file'
    blocker.write_text('x')
    proc = subprocess.run(
        [sys.executable, '-m', 'fsmc_ros.nodes.recorder', '--ros-args', '-p',
         f'output:={blocker / "bag"}'], env=ENV, capture_output=True, timeout=30)
    err = proc.stderr.decode()
    assert proc.returncode != 0
    assert 'recorder: error: cannot create bag' in err and 'Traceback' not in err


def test_run_config_goes_into_the_bag(node, tmp_path):
    """run_config:=true with the run's parameters file: the Config as a metadata record."""
    from fsmc_ros.bag.runconfig import bag_config
    from fsmc_ros.core.config import load_config, render_yaml
    config = load_config(None, {'kinematic.law': 'kanayama', 'scenario.threshold': 0.25})
    params = tmp_path / 'run.yaml'
    params.write_text(render_yaml(config, 'test run'))
    # a topic of its own: the SIGKILLed recorder's reader of ODOM lingers in discovery, and
    # wait_subscribed would take it for this recorder's (then the topic was never recorded)
    topic = ODOM + '_run_config'
    bag = tmp_path / 'bag'
    odom_pub = node.create_publisher(Odometry, topic, 10)
    proc = subprocess.Popen(
        [sys.executable, '-m', 'fsmc_ros.nodes.recorder', '--ros-args', '--params-file',
         str(params), '-p', f'output:={bag}', '-p', f'topics:=[{topic}]',
         '-p', 'run_config:=true'], env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        wait_recording(node, [odom_pub], proc, bag)
        sent = publish_odom(odom_pub, 0.3)
        time.sleep(1.0)
        code, err = finish(proc, signal.SIGINT)
    finally:
        if proc.poll() is None:
            proc.kill()
        node.destroy_publisher(odom_pub)
    assert code == 0, err
    with BagReader(bag) as reader:
        assert bag_config(reader) == config
        assert reader.metadata_record('fsmc_ros')['law'] == 'kanayama'
        # (how many of the first messages arrive is test_signal_gives_...'s subject)
        assert reader.topics[topic].count <= len(sent)
        assert reader.topics[topic].type_hash.startswith('RIHS01_')
