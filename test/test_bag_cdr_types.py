"""
CDR of every message type in the ROS 2 Jazzy wheels the package depends on, against rclpy.

For generated messages of each type (hypothesis), the bytes of ``cdr.encode`` equal
``rclpy.serialization.serialize_message`` (except the alignment padding, which rclpy leaves
uninitialized) and ``cdr.decode`` reads back the values ``deserialize_message`` reads:
types with no fields, nested messages, fixed, bounded and unbounded arrays, strings.
"""

import os

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

from pathlib import Path  # noqa: E402
import sys  # noqa: E402

from hypothesis import given, HealthCheck, settings, strategies as st  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

from fsmc_ros.bag import cdr  # noqa: E402
from fsmc_ros.bag.msgdefs import fields_of, PRIMITIVES  # noqa: E402
from fsmc_ros.nodes.recorder import message_class  # noqa: E402

PACKAGES = ('std_msgs', 'geometry_msgs', 'nav_msgs', 'sensor_msgs', 'diagnostic_msgs',
            'builtin_interfaces', 'rosgraph_msgs', 'rcl_interfaces', 'action_msgs',
            'actionlib_msgs', 'shape_msgs', 'stereo_msgs', 'trajectory_msgs',
            'visualization_msgs', 'lifecycle_msgs', 'unique_identifier_msgs',
            'service_msgs', 'type_description_interfaces')
SHARE = Path(sys.prefix) / 'share'
TYPES = sorted(f'{pkg}/msg/{path.stem}' for pkg in PACKAGES
               for path in (SHARE / pkg / 'msg').glob('*.msg'))
INT_RANGES = {'B': (0, 255), 'b': (-128, 127), 'h': (-2**15, 2**15 - 1), 'H': (0, 2**16 - 1),
              'i': (-2**31, 2**31 - 1), 'I': (0, 2**32 - 1), 'q': (-2**63, 2**63 - 1),
              'Q': (0, 2**64 - 1)}
TEXT = st.text(alphabet=st.characters(min_codepoint=1, max_codepoint=0x7E), max_size=8)


def _element(field):
    if field.base in ('string', 'wstring'):
        if field.string_bound is not None:
            return st.text(alphabet=st.characters(min_codepoint=1, max_codepoint=0x7E),
                           max_size=min(field.string_bound, 8))
        return TEXT
    if field.base in PRIMITIVES:
        code = PRIMITIVES[field.base][0]
        if code == '?':
            return st.booleans()
        if code == 'f':
            return st.floats(width=32, allow_nan=False)
        if code == 'd':
            return st.floats(allow_nan=False)
        return st.integers(*INT_RANGES[code])
    return st.deferred(lambda: message_strategy(field.base))


def message_strategy(type_name):
    """Messages of the type as dicts, with short sequences and strings."""
    parts = {}
    for field in fields_of(type_name):
        one = _element(field)
        if field.array is None:
            parts[field.name] = one
        elif field.array >= 0:
            parts[field.name] = st.lists(one, min_size=field.array, max_size=field.array)
        else:
            parts[field.name] = st.lists(one, max_size=min(field.bound or 3, 3))
    return st.fixed_dictionaries(parts)


def to_ros(type_name, msg):
    """Build the rclpy message object from a dict (lists or numpy arrays)."""
    obj = message_class(type_name)()
    for field in fields_of(type_name):
        value = msg[field.name]
        if isinstance(value, np.ndarray):
            value = value.tolist()
        if field.base not in PRIMITIVES and field.base not in ('string', 'wstring'):
            value = [to_ros(field.base, v) for v in value] if field.array is not None \
                else to_ros(field.base, value)
        elif field.base == 'byte':
            value = [bytes([v]) for v in value] if field.array is not None else bytes([value])
        if field.array is not None and field.array >= 0 and field.base in PRIMITIVES \
                and field.base != 'byte':
            value = np.array(value, dtype=cdr._NP[PRIMITIVES[field.base][0]])
        setattr(obj, field.name, value)
    return obj


def data_mask(type_name, data):
    """Bytes that carry data; rclpy leaves alignment padding uninitialized."""
    lay = cdr.layout(type_name, data)
    mask = np.zeros(len(data), bool)
    mask[:4] = True
    for offset, dtype, count in lay.fields.values():
        mask[offset:offset + dtype.itemsize * (count if count is not None else 1)] = True
    for offset, size in lay.structure:
        mask[offset:offset + size] = True
    return mask


def test_every_package_type_is_covered():
    assert len(TYPES) > 100 and 'std_msgs/msg/Empty' in TYPES
    assert 'rcl_interfaces/msg/ParameterEvent' in TYPES and 'nav_msgs/msg/Odometry' in TYPES


@pytest.mark.parametrize('type_name', TYPES)
def test_cdr_equals_rclpy(type_name):
    cls = message_class(type_name)

    @settings(max_examples=8, deadline=None, derandomize=True,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
    @given(msg=message_strategy(type_name))
    def check(msg):
        ours = cdr.encode(type_name, msg)
        theirs = serialize_message(to_ros(type_name, msg))
        assert len(ours) == len(theirs)
        mask = data_mask(type_name, theirs)
        assert np.array_equal(np.frombuffer(ours, np.uint8)[mask],
                              np.frombuffer(theirs, np.uint8)[mask])
        # decoded values equal rclpy's, both ways
        assert to_ros(type_name, cdr.decode(type_name, theirs)) == \
            deserialize_message(theirs, cls)
        assert deserialize_message(ours, cls) == to_ros(type_name, msg)
    check()


def test_a_nested_empty_takes_one_byte():
    """std_msgs/Empty inside a message: one byte, and the next field stays in place."""
    from fsmc_ros.bag.msgdefs import parse_fields
    defs = {'pkg/msg/Outer': parse_fields('std_msgs/Empty e\nuint8 after\n', 'pkg')}

    def resolver(name):
        return defs[name] if name in defs else fields_of(name)

    data = cdr.encode('pkg/msg/Outer', {'e': {}, 'after': 7}, resolver)
    # header, the Empty's byte, the uint8, then the fixed-size type's padding to 4 bytes
    assert data == b'\x00\x01\x00\x00' + b'\x00' + b'\x07' + b'\x00\x00'
    assert cdr.decode('pkg/msg/Outer', data, resolver) == {'e': {}, 'after': 7}
