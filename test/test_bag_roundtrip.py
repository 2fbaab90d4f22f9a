"""Write then read: own reader, rosbags, mcap + mcap_ros2, metadata.yaml, columnar arrays."""

from pathlib import Path

import numpy as np
import pytest
import yaml

from fsmc_ros.bag import BagError, BagReader, BagWriter, cdr, read_arrays, read_topic_arrays
from fsmc_ros.bench.bag import STATE_LABELS

T0 = 1_700_000_000_000_000_000  # [ns]


def make_messages(n=300, seed=1):
    """Return [(topic, type, dict, bytes, log_ns, pub_ns)] for three of the graph's topics."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        t = T0 + i * 10_000_000
        odom = cdr.zero_message('nav_msgs/msg/Odometry')
        odom['header'] = {'stamp': {'sec': t // 10**9, 'nanosec': t % 10**9},
                          'frame_id': 'odom'}
        odom['child_frame_id'] = 'base_link'
        yaw = rng.uniform(-np.pi, np.pi)
        odom['pose']['pose']['position'] = {'x': rng.normal(), 'y': rng.normal(), 'z': 0.0}
        odom['pose']['pose']['orientation'] = {'x': 0.0, 'y': 0.0, 'z': np.sin(yaw / 2),
                                               'w': np.cos(yaw / 2)}
        odom['twist']['twist']['linear']['x'] = rng.normal()
        odom['twist']['twist']['angular']['z'] = rng.normal()
        odom['_yaw'] = yaw
        cmd = cdr.zero_message('geometry_msgs/msg/TwistStamped')
        cmd['header'] = dict(odom['header'], frame_id='base_link')
        cmd['twist']['linear']['x'] = rng.normal()
        cmd['twist']['angular']['z'] = rng.normal()
        state = {'layout': {'dim': [{'label': lab, 'size': 1, 'stride': 1}
                                    for lab in STATE_LABELS], 'data_offset': 0},
                 'data': rng.normal(size=len(STATE_LABELS))}
        for topic, type_name, msg, dt in (('/odom', 'nav_msgs/msg/Odometry', odom, 0),
                                          ('/cmd_vel', 'geometry_msgs/msg/TwistStamped',
                                           cmd, 1000),
                                          ('/kinematic_controller/state',
                                           'std_msgs/msg/Float64MultiArray', state, 2000)):
            data = cdr.encode(type_name, msg)
            pub = t - 500 if 'header' in msg else t + dt
            out.append((topic, type_name, msg, data, t + dt, pub))
    return out


@pytest.fixture
def bag(tmp_path):
    msgs = make_messages()
    path = tmp_path / 'run'
    with BagWriter(path) as writer:
        for topic, type_name, *_ in msgs[:3]:
            writer.add_topic(topic, type_name)
        for topic, _, _, data, log, pub in msgs:
            writer.write(topic, data, log, pub)
    return path, msgs


def test_write_then_read_is_byte_identical(bag):
    path, msgs = bag
    with BagReader(path) as reader:
        got = list(reader.messages())
        assert reader.message_count == len(msgs)
        assert {t: i.count for t, i in reader.topics.items()} == {
            '/odom': 300, '/cmd_vel': 300, '/kinematic_controller/state': 300}
    assert [(t, ty, bytes(d), log, pub) for t, ty, d, log, pub in got] == [
        (t, ty, d, log, pub) for t, ty, _, d, log, pub in msgs]
    # the bare .mcap file reads the same
    with BagReader(path / 'run_0.mcap') as reader:
        assert len(list(reader.messages())) == len(msgs)


def test_rosbags_reads_it(bag):
    from rosbags.highlevel import AnyReader
    path, msgs = bag
    with AnyReader([path]) as reader:
        assert {c.topic: (c.msgtype, c.msgcount) for c in reader.connections} == {
            '/odom': ('nav_msgs/msg/Odometry', 300),
            '/cmd_vel': ('geometry_msgs/msg/TwistStamped', 300),
            '/kinematic_controller/state': ('std_msgs/msg/Float64MultiArray', 300)}
        decoded = [(c.topic, ts, reader.deserialize(raw, c.msgtype))
                   for c, ts, raw in reader.messages()]
    assert len(decoded) == len(msgs)
    for (topic, ts, m), (t2, _, msg, _, log, _) in zip(decoded, msgs):
        assert (topic, ts) == (t2, log)
        if topic == '/odom':
            assert m.pose.pose.position.x == msg['pose']['pose']['position']['x']
            assert m.twist.twist.angular.z == msg['twist']['twist']['angular']['z']
            assert m.header.frame_id == 'odom' and m.child_frame_id == 'base_link'
        elif topic == '/cmd_vel':
            assert m.twist.linear.x == msg['twist']['linear']['x']
        else:
            assert [d.label for d in m.layout.dim] == STATE_LABELS
            np.testing.assert_array_equal(m.data, msg['data'])


def test_mcap_ros2_reads_it(bag):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    path, msgs = bag
    with open(path / 'run_0.mcap', 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert reader.get_header().profile == 'ros2'
        assert summary.statistics.message_count == len(msgs)
        assert len(summary.chunk_indexes) >= 3  # 3 s of log time, a chunk each second
        assert all(s.encoding == 'ros2msg' for s in summary.schemas.values())
        assert all(c.message_encoding == 'cdr' and 'offered_qos_profiles' in c.metadata
                   for c in summary.channels.values())
        decoded = list(reader.iter_decoded_messages(log_time_order=True))
    assert len(decoded) == len(msgs)
    for (_, channel, message, ros), (topic, _, msg, _, log, pub) in zip(decoded, msgs):
        assert (channel.topic, message.log_time, message.publish_time) == (topic, log, pub)
        if topic == '/odom':
            assert ros.pose.pose.position.y == msg['pose']['pose']['position']['y']


def test_metadata_agrees_with_mcap(bag):
    path, msgs = bag
    info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['relative_file_paths'] == ['run_0.mcap']
    assert info['ros_distro'] == 'jazzy'
    with BagReader(path) as reader:
        assert info['message_count'] == reader.message_count
        assert info['duration']['nanoseconds'] == reader.duration_ns
        assert info['starting_time']['nanoseconds_since_epoch'] == reader.start_ns
        topics = {t['topic_metadata']['name']: (t['topic_metadata']['type'], t['message_count'])
                  for t in info['topics_with_message_count']}
        assert topics == {n: (i.type, i.count) for n, i in reader.topics.items()}
    for t in info['topics_with_message_count']:
        assert t['topic_metadata']['serialization_format'] == 'cdr'
        assert t['topic_metadata']['offered_qos_profiles'][0]['reliability'] == 'reliable'


def test_schema_is_rosbag2_ros2msg(bag):
    path, _ = bag
    with BagReader(path) as reader:
        text = reader.topics['/odom'].definition
    sep = '\n' + '=' * 80 + '\nMSG: '
    assert text.count(sep) == 9
    names = [block.split('\n', 1)[0] for block in text.split(sep)[1:]]
    assert names[0] == 'geometry_msgs/PoseWithCovariance' and 'std_msgs/Header' in names
    assert len(set(names)) == len(names)


def test_columnar_arrays(bag):
    path, msgs = bag
    odom = [m for m in msgs if m[0] == '/odom']
    arrays = read_topic_arrays(path, '/odom')
    np.testing.assert_allclose(arrays['x'], [m[2]['pose']['pose']['position']['x']
                                             for m in odom])
    np.testing.assert_allclose(arrays['yaw'], [m[2]['_yaw'] for m in odom], atol=1e-12)
    np.testing.assert_allclose(arrays['omega'], [m[2]['twist']['twist']['angular']['z']
                                                 for m in odom])
    np.testing.assert_allclose(arrays['t'], [m[4] * 1e-9 for m in odom])
    np.testing.assert_allclose(arrays['stamp'], [m[4] * 1e-9 for m in odom])
    state = read_arrays(path)['/kinematic_controller/state']
    assert list(state['labels']) == STATE_LABELS
    assert state['data'].shape == (300, len(STATE_LABELS))
    np.testing.assert_array_equal(state['data'][7], [m for m in msgs if m[0].startswith(
        '/kin')][7][2]['data'])


def test_columnar_falls_back_when_layout_differs(tmp_path):
    with BagWriter(tmp_path / 'mixed') as writer:
        writer.add_topic('/odom', 'nav_msgs/msg/Odometry')
        for i, frame in enumerate(['odom', 'odom', 'odomX', 'map', 'odom']):
            msg = cdr.zero_message('nav_msgs/msg/Odometry')
            msg['header']['frame_id'] = frame
            msg['pose']['pose']['position']['x'] = float(i)
            writer.write('/odom', cdr.encode('nav_msgs/msg/Odometry', msg), T0 + i)
    arrays = read_topic_arrays(tmp_path / 'mixed', '/odom')
    np.testing.assert_array_equal(arrays['x'], [0, 1, 2, 3, 4])


def test_refuses_to_overwrite(bag):
    path, _ = bag
    with pytest.raises(BagError, match='overwrite'):
        BagWriter(path)


def test_unwritable_directory(tmp_path):
    # a regular file as the parent: unwritable even for root, unlike chmod
    blocker = tmp_path / 'not_a_dir'
    blocker.write_text('x')
    with pytest.raises(BagError, match='cannot create bag'):
        BagWriter(blocker / 'bag')


def test_full_disk_raises(tmp_path):
    if not Path('/dev/full').exists():
        pytest.skip('no /dev/full')
    writer = BagWriter(tmp_path / 'full')
    writer.add_topic('/odom', 'nav_msgs/msg/Odometry')
    writer._file = open('/dev/full', 'wb', buffering=0)
    writer._mcap._Writer__stream = writer._file  # the mcap library writer's output
    data = cdr.encode('nav_msgs/msg/Odometry', {})
    with pytest.raises(BagError, match='disk full'):
        for i in range(100):
            writer.write('/odom', data, T0 + i * 10**9)
    with pytest.raises(BagError, match='disk full'):
        writer.close()
