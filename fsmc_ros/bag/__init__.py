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

from importlib import import_module
from typing import Any

from .errors import BagError

# Loaded on first use (PEP 562): the mcap library, yaml and the readers cost a command that
# writes or reads no bag (a first ``fsmc sim``) a fifth of a second.
_LAZY = {'read_arrays': 'arrays', 'read_topic_arrays': 'arrays', 'BagReader': 'reader',
         'open_bag': 'reader', 'TopicInfo': 'reader', 'recover': 'recover',
         'BagWriter': 'writer', 'default_qos': 'writer'}

__all__ = ['BagError', 'BagReader', 'BagWriter', 'TopicInfo', 'default_qos', 'open_bag',
           'read_arrays', 'read_topic_arrays', 'recover']


def __getattr__(name: str) -> Any:
    """Return a public name, or a submodule, importing its module on first use."""
    if name in _LAZY:
        value = getattr(import_module(f'{__name__}.{_LAZY[name]}'), name)
        globals()[name] = value
        return value
    try:
        return import_module(f'{__name__}.{name}')
    except ModuleNotFoundError as exc:
        if exc.name != f'{__name__}.{name}':
            raise   # the submodule exists; something it imports does not
        raise AttributeError(f'module {__name__!r} has no attribute {name!r}') from None


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
