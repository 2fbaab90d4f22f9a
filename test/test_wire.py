"""The control path's raw messages (fsmc_ros.nodes.wire) against rclpy's own conversions."""

import math
import random

import pytest

pytest.importorskip('rclpy')

from geometry_msgs.msg import PoseStamped, Twist, TwistStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout  # noqa: E402

from fsmc_ros.nodes import wire  # noqa: E402
from fsmc_ros.nodes.messages import (BadInput, make_array, make_odometry,  # noqa: E402
                                     odometry_to_floats, stamp_to_ns, twist_to_floats)

NAMES = ['', 'odom', 'base_link', 'a' * 13, 'map/odom_frame_x']


def _odometry(rng, frame, child):
    m = make_odometry(rng.randrange(0, 2 ** 31) * 10 ** 9 + rng.randrange(10 ** 9), frame,
                      child, rng.uniform(-9, 9), rng.uniform(-9, 9), rng.uniform(-3, 3),
                      rng.uniform(-2, 2), rng.uniform(-2, 2))
    m.pose.covariance[7] = 1.5   # fields the reader skips, non-zero
    m.twist.twist.linear.y = 0.25
    m.twist.covariance[35] = -2.0
    return m


@pytest.mark.parametrize('seed', range(10))
def test_read_odometry_equals_rclpys_message(seed):
    rng = random.Random(seed)
    m = _odometry(rng, rng.choice(NAMES), rng.choice(NAMES))
    assert wire.read_odometry(serialize_message(m)) == (stamp_to_ns(m.header.stamp),
                                                        odometry_to_floats(m))
    assert wire.stamp_of(serialize_message(m)) == stamp_to_ns(m.header.stamp)


@pytest.mark.parametrize('field', ['x', 'qw', 'v'])
def test_read_odometry_refuses_nan_and_zero_quaternion_as_the_message_path(field):
    m = _odometry(random.Random(1), 'odom', 'base_link')
    if field == 'x':
        m.pose.pose.position.x = math.nan
    elif field == 'v':
        m.twist.twist.linear.x = math.inf
    else:
        q = m.pose.pose.orientation
        q.x = q.y = q.z = q.w = 0.0
    with pytest.raises(BadInput) as raw:
        wire.read_odometry(serialize_message(m))
    with pytest.raises(BadInput) as msg:
        odometry_to_floats(m)
    assert raw.value.reason == msg.value.reason == 'nan_or_inf'


@pytest.mark.parametrize('cut', [0, 3, 11, 40, 120, 400, 723])
def test_truncated_messages_are_malformed_input(cut):
    data = serialize_message(_odometry(random.Random(2), 'odom', 'base_link'))
    assert len(data) > cut
    with pytest.raises(BadInput) as exc:
        wire.read_odometry(data[:cut])
    assert exc.value.reason == 'malformed'
    for reader in (lambda d: wire.read_twist(d, True), wire.read_array):
        with pytest.raises(BadInput):
            reader(data[:min(cut, 9)])


@pytest.mark.parametrize('frame', NAMES)
def test_read_twist_stamped_and_plain(frame):
    m = TwistStamped()
    m.header.frame_id = frame
    m.header.stamp.sec, m.header.stamp.nanosec = 17, 5
    m.twist.linear.x, m.twist.angular.z, m.twist.linear.y = 0.5, -1.25, 9.0
    assert wire.read_twist(serialize_message(m), True) == (17 * 10 ** 9 + 5,
                                                           twist_to_floats(m.twist))
    assert wire.read_twist(serialize_message(m.twist), False) == (None, (0.5, -1.25))
    m.twist.angular.z = math.nan
    with pytest.raises(BadInput):
        wire.read_twist(serialize_message(m), True)


@pytest.mark.parametrize('msg', [
    make_array(('tau_r', 'tau_l'), (1.0, -2.0), 123_456_789_012),
    make_array(('a',), (), None),
    Float64MultiArray(data=[1.0, 2.0, 3.0]),
    Float64MultiArray(layout=MultiArrayLayout(
        dim=[MultiArrayDimension(label='xy', size=1, stride=1),
             MultiArrayDimension(label='abc', size=2, stride=2)], data_offset=3), data=[4.0]),
], ids=['labelled', 'empty', 'no-dims', 'two-dims'])
def test_read_array_equals_the_message(msg):
    label = msg.layout.dim[0].label if msg.layout.dim else ''
    assert wire.read_array(serialize_message(msg)) == (label, tuple(msg.data))


@pytest.mark.parametrize('stamped', [True, False])
def test_twist_wire_publishes_the_message_it_stands_for(stamped):
    w = wire.twist_wire(stamped, 'base_link')
    for stamp, v, omega in ((12_345_678_901, 0.5, -0.25), (0, 0.0, 3.0), (2 ** 40, -1e-9, 7.0)):
        got = deserialize_message(w.fill(stamp, v, omega), TwistStamped if stamped else Twist)
        twist = got.twist if stamped else got
        assert (twist.linear.x, twist.angular.z) == (v, omega)
        assert (twist.linear.y, twist.linear.z, twist.angular.x, twist.angular.y) == (0,) * 4
        if stamped:
            assert stamp_to_ns(got.header.stamp) == stamp
            assert got.header.frame_id == 'base_link'


@pytest.mark.parametrize('frames', [('odom', 'base_link'), ('', ''), ('w' * 9, 'c')])
def test_odometry_wire_round_trips_through_the_reader(frames):
    w = wire.odometry_wire(*frames)
    rng = random.Random(3)
    for _ in range(5):
        m = make_odometry(rng.randrange(10 ** 15), *frames, rng.uniform(-5, 5),
                          rng.uniform(-5, 5), rng.uniform(-3, 3), rng.uniform(-1, 1),
                          rng.uniform(-1, 1))
        p, q, tw = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
        data = w.fill(stamp_to_ns(m.header.stamp), p.x, p.y, q.x, q.y, q.z, q.w,
                      tw.linear.x, tw.angular.z)
        assert deserialize_message(data, Odometry) == m
        assert wire.read_odometry(data) == (stamp_to_ns(m.header.stamp), odometry_to_floats(m))


def test_pose_clock_and_joint_wires():
    pose = deserialize_message(wire.pose_wire('odom').fill(5, 1.0, 2.0, 0.0, 0.0, 0.6, 0.8),
                               PoseStamped)
    assert pose.header.frame_id == 'odom' and stamp_to_ns(pose.header.stamp) == 5
    assert (pose.pose.position.x, pose.pose.position.y, pose.pose.orientation.w) == (1, 2, .8)
    clock = deserialize_message(wire.clock_wire().fill(3 * 10 ** 9 + 7), Clock)
    assert stamp_to_ns(clock.clock) == 3 * 10 ** 9 + 7
    names = ['wheel_right_joint', 'wheel_left_joint']
    j = deserialize_message(wire.joint_wire(names, True).fill(9, 1., 2., 3., 4., 5., 6.),
                            JointState)
    assert (list(j.name), list(j.position), list(j.velocity), list(j.effort)) == (
        names, [1, 2], [3, 4], [5, 6])
    j = deserialize_message(wire.joint_wire(names, False).fill(9, 1., 2., 3., 4.), JointState)
    assert list(j.effort) == [] and list(j.velocity) == [3, 4]


def test_array_wire_follows_the_stamps_digits():
    w = wire.ArrayWire(('s3', 's4', 'tau_r'))
    for stamp in (0, 5_000_000, 9_999_000_000, 10_000_000_000, 123_456_000_000_000, None,
                  7_000_000):
        values = (stamp or 0) * 1e-9, -1.0, 2.5
        got = deserialize_message(w.fill(values, stamp), Float64MultiArray)
        assert got == make_array(('s3', 's4', 'tau_r'), values, stamp)


def test_big_endian_messages_are_read_through_rclpy():
    import struct
    be = b'\x00\x00\x00\x00' + struct.pack('>6d', 0.5, 9.0, 0.0, 0.0, 0.0, -1.5)   # CDR_BE
    assert wire.read_twist(be, False) == (None, (0.5, -1.5))
    with pytest.raises(BadInput) as exc:
        wire.read_twist(b'\x00\x07\x00\x00' + b'\x01' * 10, False)   # no such encapsulation
    assert exc.value.reason == 'malformed'
