"""Decoding benchmark: this package's columnar decoder against rosbags and mcap_ros2."""

from __future__ import annotations

import os
from pathlib import Path
import time
from typing import Any

import numpy as np

from fsmc_ros import topics as tp
from fsmc_ros.bag import BagReader, BagWriter, cdr, read_arrays

BENCH_TOPIC = '/fsmc_bench/recorder'
# The kinematic state labelled one dimension per field (the second labelling readers accept).
STATE_LABELS = list(tp.KINEMATIC_STATE_FIELDS)


def _stamped(msg: dict[str, Any], frame: str) -> dict[str, Any]:
    msg['header']['frame_id'] = frame
    return msg


def _templates() -> dict[str, tuple[str, dict[str, Any]]]:
    odom = _stamped(cdr.zero_message('nav_msgs/msg/Odometry'), 'odom')
    odom['child_frame_id'] = 'base_link'
    ref = _stamped(cdr.zero_message('nav_msgs/msg/Odometry'), 'odom')
    ref['child_frame_id'] = 'reference'
    cmd = _stamped(cdr.zero_message('geometry_msgs/msg/TwistStamped'), 'base_link')
    tau = {'layout': {'dim': [{'label': 'tau_r', 'size': 1, 'stride': 1},
                              {'label': 'tau_l', 'size': 1, 'stride': 1}],
                      'data_offset': 0}, 'data': [0.0, 0.0]}
    state = {'layout': {'dim': [{'label': label, 'size': 1, 'stride': 1}
                                for label in STATE_LABELS], 'data_offset': 0},
             'data': [0.0] * len(STATE_LABELS)}
    joints = _stamped(cdr.zero_message('sensor_msgs/msg/JointState'), '')
    joints['name'] = list(tp.WHEEL_JOINTS)
    joints['position'] = joints['velocity'] = joints['effort'] = [0.0, 0.0]
    return {
        '/odom': ('nav_msgs/msg/Odometry', odom),
        '/reference': ('nav_msgs/msg/Odometry', ref),
        '/cmd_vel': ('geometry_msgs/msg/TwistStamped', cmd),
        '/wheel_torques': ('std_msgs/msg/Float64MultiArray', tau),
        '/kinematic_controller/state': ('std_msgs/msg/Float64MultiArray', state),
        '/joint_states': ('sensor_msgs/msg/JointState', joints),
    }


def write_synthetic(path: str | os.PathLike, seconds: float = 3600.0,
                    rate_hz: float = 100.0, seed: int = 0) -> int:
    """
    Write a synthetic recording of the graph's topics; return the message count.

    Every message gets random values in its numeric fields (same layout as the real graph).
    """
    rng = np.random.default_rng(seed)
    n = int(seconds * rate_hz)
    t0 = 1_700_000_000 * 10**9  # [ns]
    step = int(1e9 / rate_hz)  # [ns]
    times = t0 + np.arange(n, dtype=np.int64) * step
    matrices = {}
    for topic, (type_name, msg) in _templates().items():
        sample = cdr.encode(type_name, msg)
        lay = cdr.layout(type_name, sample)
        mat = np.tile(np.frombuffer(sample, np.uint8), (n, 1))
        for field, (offset, dtype, count) in lay.fields.items():
            width = dtype.itemsize * (count or 1)
            if field.endswith('stamp.sec'):
                values = (times // 10**9).astype('<i4')
            elif field.endswith('stamp.nanosec'):
                values = (times % 10**9).astype('<u4')
            elif dtype.kind == 'f':
                values = rng.standard_normal((n, count or 1)).astype(dtype)
            else:
                continue
            mat[:, offset:offset + width] = np.ascontiguousarray(values).view(
                np.uint8).reshape(n, width)
        matrices[topic] = (type_name, [row.tobytes() for row in mat])
    with BagWriter(path) as bag:
        for topic, (type_name, _) in matrices.items():
            bag.add_topic(topic, type_name)
        rows = list(matrices.items())
        for i in range(n):
            log_time = int(times[i])
            for k, (topic, (_, data)) in enumerate(rows):
                bag.write(topic, data[i], log_time + k * 1000)
    return n * len(matrices)


def _rate(func, budget_s: float) -> tuple[float, int, bool]:
    start = time.perf_counter()
    count, complete = func(start + budget_s)
    return count / (time.perf_counter() - start), count, complete


def bench_decode(tmpdir: str | os.PathLike, seconds: float = 3600.0, rate_hz: float = 100.0,
                 competitor_budget_s: float = 5.0) -> dict[str, Any]:
    """
    Write a synthetic recording, then measure messages/s of three decoders on it.

    This package decodes every topic completely with ``read_topic_arrays``. rosbags
    (AnyReader + deserialize) and mcap_ros2 (DecoderFactory) decode the same file in log-time
    order until ``competitor_budget_s`` seconds have passed; their rates are per message.
    """
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader

    bag = Path(tmpdir) / 'bench_decode'
    total = write_synthetic(bag, seconds, rate_hz)

    def ours(_deadline: float) -> tuple[int, bool]:
        arrays = read_arrays(bag)
        return sum(len(a['t']) for a in arrays.values()), True

    def rosbags(deadline: float) -> tuple[int, bool]:
        count = 0
        with AnyReader([bag]) as reader:
            for connection, _, raw in reader.messages():
                reader.deserialize(raw, connection.msgtype)
                count += 1
                if count % 1000 == 0 and time.perf_counter() > deadline:
                    return count, False
        return count, True

    def mcap_ros2(deadline: float) -> tuple[int, bool]:
        count = 0
        with open(bag / f'{bag.name}_0.mcap', 'rb') as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            for _ in reader.iter_decoded_messages():
                count += 1
                if count % 1000 == 0 and time.perf_counter() > deadline:
                    return count, False
        return count, True

    ours_rate, ours_count, _ = _rate(ours, float('inf'))
    rb_rate, rb_count, rb_complete = _rate(rosbags, competitor_budget_s)
    mr_rate, mr_count, mr_complete = _rate(mcap_ros2, competitor_budget_s)
    return {
        'messages_in_file': total,
        'decode_msgs_per_s': ours_rate,
        'decode_messages': ours_count,
        'rosbags_msgs_per_s': rb_rate,
        'rosbags_messages': rb_count,
        'rosbags_complete': rb_complete,
        'mcap_ros2_msgs_per_s': mr_rate,
        'mcap_ros2_messages': mr_count,
        'mcap_ros2_complete': mr_complete,
        'competitor_note': ('competitors measured on a time-bounded prefix of '
                            f'{competitor_budget_s} s when not complete'),
        'decode_speedup_vs_rosbags': ours_rate / rb_rate,
        'decode_speedup_vs_mcap_ros2': ours_rate / mr_rate,
    }


def start_recorder(output: str | os.PathLike, topics: list[str], env: dict[str, str],
                   chunk_flush_period: float = 0.5):
    """Start the recorder node as a subprocess (stdout/stderr piped); return the Popen."""
    import subprocess
    import sys
    args = [sys.executable, '-m', 'fsmc_ros.nodes.recorder', '--ros-args',
            '-p', f'output:={output}', '-p', f'topics:=[{",".join(topics)}]',
            '-p', f'chunk_flush_period:={chunk_flush_period}']
    return subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def bench_recorder(seconds: float = 2.0, rate_hz: float = 1000.0,
                   tmpdir: str | os.PathLike | None = None,
                   domain_id: int = 129) -> dict[str, Any]:
    """
    Publish one topic at ``rate_hz`` for ``seconds`` to a recorder subprocess.

    Returns the published and recorded counts and ``recorder_dropped_messages``.
    """
    import signal
    import tempfile

    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray

    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env['ROS_DOMAIN_ID'] = str(domain_id)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    workdir = Path(tmpdir or tempfile.mkdtemp(prefix='fsmc_bench_'))
    output = workdir / 'bench_recorder'
    proc = start_recorder(output, [BENCH_TOPIC], env)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    try:
        node = rclpy.create_node('bench_publisher', context=context)
        pub = node.create_publisher(
            Float64MultiArray, BENCH_TOPIC,
            QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
        deadline = time.monotonic() + 20.0
        while pub.get_subscription_count() == 0:
            if time.monotonic() > deadline or proc.poll() is not None:
                raise RuntimeError('recorder did not subscribe to /bench')
            time.sleep(0.05)
        time.sleep(0.2)
        msg = Float64MultiArray(data=[0.0] * 4)
        n = int(seconds * rate_hz)
        start = time.monotonic()
        for i in range(n):
            due = start + i / rate_hz
            delay = due - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            msg.data[0] = float(i)
            pub.publish(msg)
        elapsed = time.monotonic() - start
        time.sleep(1.0)
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=20)
        node.destroy_node()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        rclpy.try_shutdown(context=context)
    with BagReader(output) as reader:
        recorded = reader.topics[BENCH_TOPIC].count if BENCH_TOPIC in reader.topics else 0
    return {'recorder_published_messages': n, 'recorder_recorded_messages': recorded,
            'recorder_dropped_messages': n - recorded,
            'recorder_publish_rate_hz': n / elapsed, 'recorder_exit_code': proc.returncode}
