"""
MCAP bags in the rosbag2 layout, on the ``mcap`` library.

Writing, reading, recovery, fast columnar decoding, and the run's configuration as a
metadata record (``runconfig``).

Public API::

    BagWriter(path, chunk_size=1 << 20, chunk_period=1.0)   context manager
        .add_topic(name, type_name, qos=None, definition=None, type_hash=None)
        .write(topic, cdr_bytes, log_time_ns, publish_time_ns=None)
        .add_metadata(name, items), .flush(), .close()
    BagReader(path, tolerant=False)                          context manager
        .topics (name -> TopicInfo(name, type, count, qos, definition, ..., service))
        .message_count, .start_ns, .end_ns, .duration_ns, .files, .ros_distro
        .metadata_records, .metadata_record(name)
        .messages(topics=None) -> (topic, type, bytes, log_time_ns, publish_time_ns)
        .check_decodable(topics=None)   BagError for a topic that is not CDR-encoded
    read_topic_arrays(bag, topic) -> dict[str, np.ndarray]
    recover(broken, out) -> dict[str, int]
    cdr.encode(type_name, msg_dict) / cdr.decode(type_name, data)
    BagError
"""

from .arrays import read_arrays, read_topic_arrays
from .errors import BagError
from .reader import BagReader, open_bag, TopicInfo
from .recover import recover
from .writer import BagWriter, default_qos

__all__ = ['BagError', 'BagReader', 'BagWriter', 'TopicInfo', 'default_qos', 'open_bag',
           'read_arrays', 'read_topic_arrays', 'recover']
