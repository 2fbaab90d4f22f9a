"""The pure-Python CDR codec against rclpy.serialization, for each of the graph's types."""

import os

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

from fsmc_ros.bag import cdr  # noqa: E402
from fsmc_ros.bag.msgdefs import PRIMITIVES  # noqa: E402
from fsmc_ros.nodes.recorder import message_class  # noqa: E402
from test_bag_cdr_types import data_mask, to_ros  # noqa: E402

TYPES = ['nav_msgs/msg/Odometry', 'nav_msgs/msg/Path', 'geometry_msgs/msg/Twist',
         'geometry_msgs/msg/TwistStamped', 'std_msgs/msg/Float64MultiArray',
         'sensor_msgs/msg/JointState', 'diagnostic_msgs/msg/DiagnosticArray',
         'rosgraph_msgs/msg/Clock']


def random_message(type_name, rng):
    """Fill a message dict of the type with random values and random-length sequences."""
    from fsmc_ros.bag.msgdefs import fields_of
    out = {}
    for field in fields_of(type_name):
        def one():
            if field.base in ('string', 'wstring'):
                return ''.join(rng.choice(list('abcxyz_/'), rng.integers(0, 12)))
            if field.base in PRIMITIVES:
                code = PRIMITIVES[field.base][0]
                if code == '?':
                    return bool(rng.integers(2))
                if code in 'fd':
                    return float(np.float32(rng.normal())) if code == 'f' else rng.normal()
                if field.name in ('sec',):
                    return int(rng.integers(-2**31, 2**31))
                bits = {'B': 8, 'b': 7, 'h': 15, 'H': 16, 'i': 31, 'I': 32, 'q': 63, 'Q': 64}
                return int(rng.integers(0, 2 ** min(bits[code], 62)))
            return random_message(field.base, rng)
        if field.array is None:
            out[field.name] = one()
        else:
            n = field.array if field.array >= 0 else int(rng.integers(0, 4))
            out[field.name] = [one() for _ in range(n)]
    return out


@pytest.mark.parametrize('type_name', TYPES)
def test_codec_equals_rclpy(type_name):
    rng = np.random.default_rng(abs(hash(type_name)) % 1000)
    for _ in range(20):
        msg = random_message(type_name, rng)
        ours = cdr.encode(type_name, msg)
        theirs = serialize_message(to_ros(type_name, msg))
        assert len(ours) == len(theirs)
        mask = data_mask(type_name, theirs)
        assert np.array_equal(np.frombuffer(ours, np.uint8)[mask],
                              np.frombuffer(theirs, np.uint8)[mask])
        # and both sides read what the other wrote
        assert cdr.encode(type_name, cdr.decode(type_name, theirs)) == ours
        cls = message_class(type_name)
        assert deserialize_message(ours, cls) == to_ros(type_name, msg)


def test_truncated_cdr_is_a_bag_error():
    data = cdr.encode('sensor_msgs/msg/JointState', {'name': ['a', 'b'], 'position': [1.0],
                                                     'velocity': [2.0], 'effort': [3.0]})
    for cut in range(4, len(data) - 1):
        with pytest.raises(cdr.BagError):
            cdr.decode('sensor_msgs/msg/JointState', data[:cut])


def test_row_encoder_rows_equal_encode_of_each_message():
    """RowEncoder: a sample's layout, the numeric columns set per row, as encode() writes."""
    rng = np.random.default_rng(7)
    rows = 5
    sample = cdr.zero_message('nav_msgs/msg/Odometry')
    sample['header'] = {'stamp': {'sec': 0, 'nanosec': 0}, 'frame_id': 'odom'}
    sample['child_frame_id'] = 'base_link'
    sec = rng.integers(0, 2 ** 31 - 1, rows)
    nanosec = rng.integers(0, 10 ** 9, rows)
    x, wz = rng.normal(size=rows), rng.normal(size=rows)
    covariance = rng.normal(size=(rows, 36))
    got = cdr.RowEncoder('nav_msgs/msg/Odometry', sample).encode_rows(
        {'header.stamp.sec': sec, 'header.stamp.nanosec': nanosec, 'pose.pose.position.x': x,
         'twist.twist.angular.z': wz, 'pose.covariance': covariance}, rows)
    for i in range(rows):
        msg = cdr.decode('nav_msgs/msg/Odometry', cdr.encode('nav_msgs/msg/Odometry', sample))
        msg['header']['stamp'] = {'sec': int(sec[i]), 'nanosec': int(nanosec[i])}
        msg['pose']['pose']['position']['x'] = float(x[i])
        msg['twist']['twist']['angular']['z'] = float(wz[i])
        msg['pose']['covariance'] = covariance[i]
        assert got[i] == cdr.encode('nav_msgs/msg/Odometry', msg), i
    # a variable-length layout: the sample's lengths hold for every row
    joints = {'header': {'frame_id': 'base_link'}, 'name': ['right', 'left'],
              'position': [0.0, 0.0], 'velocity': [0.0, 0.0], 'effort': []}
    enc = cdr.RowEncoder('sensor_msgs/msg/JointState', joints)
    position = rng.normal(size=(rows, 2))
    for i, data in enumerate(enc.encode_rows({'position': position}, rows)):
        assert data == cdr.encode('sensor_msgs/msg/JointState',
                                  dict(joints, position=position[i]))
    with pytest.raises(cdr.BagError, match="no numeric field 'name'"):
        enc.encode_rows({'name': [[1, 2]] * rows}, rows)
    with pytest.raises(cdr.BagError, match='3 values a row, the layout holds 2'):
        enc.encode_rows({'position': np.zeros((rows, 3))}, rows)
