"""
Bag writer: a rosbag2 bag directory (metadata.yaml version 9 + ``<name>_0.mcap``).

The MCAP file is written by ``mcap.writer.Writer`` as rosbag2 Jazzy writes it: profile
``ros2``, zstd chunks with CRCs (closed at ``chunk_size`` bytes or ``chunk_period`` s of log
time), chunk and message indexes, a summary with statistics, summary and data-section CRCs,
channel and schema ids from 1, a sequence number per channel, ``topic_type_hash`` from the
installed type description, and the ``rosbag2`` metadata record.
"""

from __future__ import annotations

import errno
import os
from pathlib import Path
import time
from typing import Any

from mcap.writer import CompressionType, Writer
import yaml

from . import msgdefs
from .errors import BagError

LIBRARY = 'fsmc_ros bag writer (mcap python library)'
INFINITE_DURATION = {'sec': 9223372036, 'nsec': 854775807}


def default_qos(reliability: str = 'reliable', durability: str = 'volatile',
                depth: int = 10) -> dict[str, Any]:
    """Return one QoS profile in rosbag2's version 9 form."""
    return {
        'history': 'keep_last',
        'depth': depth,
        'reliability': reliability,
        'durability': durability,
        'deadline': dict(INFINITE_DURATION),
        'lifespan': dict(INFINITE_DURATION),
        'liveliness': 'automatic',
        'liveliness_lease_duration': dict(INFINITE_DURATION),
        'avoid_ros_namespace_conventions': False,
    }


def qos_yaml(profiles: list[dict[str, Any]]) -> str:
    """Serialize QoS profiles as the YAML list rosbag2 puts in channel metadata."""
    return yaml.safe_dump(profiles, default_flow_style=False, sort_keys=False)


class BagWriter:
    """
    Write a rosbag2-compatible MCAP bag directory.

    Use as a context manager; ``close()`` always finishes the MCAP file (summary, indexes)
    and writes ``metadata.yaml``. A chunk is flushed to the file when it holds
    ``chunk_size`` bytes or spans ``chunk_period`` seconds of log time, and by ``flush()``.

    Example::

        with BagWriter('run1') as bag:
            bag.add_topic('/odom', 'nav_msgs/msg/Odometry')
            bag.write('/odom', cdr_bytes, log_time_ns)
    """

    def __init__(self, path: str | os.PathLike, chunk_size: int = 1 << 20,
                 chunk_period: float = 1.0) -> None:
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f'refusing to overwrite existing bag {self.path}')
        self.mcap_path = self.path / f'{self.path.name}_0.mcap'
        try:
            self.path.mkdir(parents=True)
            self._file = open(self.mcap_path, 'xb')
        except OSError as exc:
            raise BagError(f'cannot create bag {self.path}: {exc.strerror}') from None
        self._chunk_period_ns = int(chunk_period * 1e9)  # [ns]
        self._mcap = Writer(self._file, chunk_size=chunk_size,
                            compression=CompressionType.ZSTD, enable_crcs=True,
                            enable_data_crcs=True)
        self._topics: dict[str, dict[str, Any]] = {}
        self._schemas: dict[str, int] = {}
        self._records: list[tuple[str, dict[str, str]]] = []
        self._chunk_start: int | None = None  # log time of the open chunk's first message
        self._start: int | None = None
        self._end = 0
        self._closed = False
        self._failed: BagError | None = None
        self._guard(lambda: self._mcap.start(profile='ros2', library=LIBRARY))

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _guard(self, action) -> Any:
        if self._failed is not None:
            raise self._failed
        try:
            return action()
        except OSError as exc:
            reason = 'disk full' if exc.errno == errno.ENOSPC else exc.strerror
            self._failed = BagError(f'cannot write bag {self.path}: {reason}')
            raise self._failed from None

    @property
    def topics(self) -> dict[str, str]:
        """Topic name -> type name of the topics added so far."""
        return {name: t['type'] for name, t in self._topics.items()}

    @property
    def counts(self) -> dict[str, int]:
        """Topic name -> number of messages written so far."""
        return {name: t['count'] for name, t in self._topics.items()}

    def add_topic(self, name: str, type_name: str,
                  qos: list[dict[str, Any]] | str | None = None,
                  definition: str | None = None, type_hash: str | None = None) -> None:
        """
        Declare a topic; its schema comes from the installed .msg files unless given.

        ``type_hash`` is the ``RIHS01_...`` type description hash (rclpy reports it for a
        topic's publishers); by default it is read from the installed type description.

        ``qos`` is a list of QoS profiles in rosbag2's form (see ``default_qos``), or the
        YAML text of one; the default is one reliable, volatile, depth-10 profile.
        """
        if self._closed:
            raise BagError(f'bag {self.path} is closed')
        if name in self._topics:
            if self._topics[name]['type'] != type_name:
                raise BagError(f'topic {name} already added with type '
                               f'{self._topics[name]["type"]}')
            return
        type_name = msgdefs.normalize_type(type_name)
        profiles = yaml.safe_load(qos) if isinstance(qos, str) else qos
        profiles = profiles if profiles is not None else [default_qos()]
        if type_name not in self._schemas:
            text = definition if definition is not None else msgdefs.schema_text(type_name)
            self._schemas[type_name] = self._guard(lambda: self._mcap.register_schema(
                type_name, 'ros2msg', text.encode('utf-8')))
        type_hash = type_hash if type_hash else msgdefs.type_hash(type_name)
        channel_id = self._guard(lambda: self._mcap.register_channel(
            name, 'cdr', self._schemas[type_name],
            {'offered_qos_profiles': qos_yaml(profiles), 'topic_type_hash': type_hash}))
        self._topics[name] = {'type': type_name, 'id': channel_id, 'qos': profiles,
                              'count': 0, 'seq': 0, 'hash': type_hash}

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """Append one serialized (CDR) message; times are in ns since the epoch."""
        if self._closed:
            raise BagError(f'bag {self.path} is closed')
        info = self._topics.get(topic)
        if info is None:
            raise BagError(f'topic {topic} was not added to bag {self.path}')
        log_time_ns = int(log_time_ns)
        pub = log_time_ns if publish_time_ns is None else int(publish_time_ns)
        start = self._chunk_start
        if start is not None and abs(log_time_ns - start) >= self._chunk_period_ns:
            self.flush()
        info['seq'] += 1
        self._guard(lambda: self._mcap.add_message(
            info['id'], log_time_ns, bytes(data), pub, sequence=info['seq'] & 0xFFFFFFFF))
        if self._chunk_start is None:
            self._chunk_start = log_time_ns
        self._start = log_time_ns if self._start is None else min(self._start, log_time_ns)
        self._end = max(self._end, log_time_ns)
        info['count'] += 1

    def add_metadata(self, name: str, items: dict[str, str]) -> None:
        """Add an MCAP Metadata record (name -> string map), e.g. the run's configuration."""
        if self._closed:
            raise BagError(f'bag {self.path} is closed')
        items = {str(k): str(v) for k, v in items.items()}
        self._guard(lambda: self._mcap.add_metadata(name, items))
        self._records.append((name, items))

    def flush(self) -> None:
        """Write the open chunk to the file now (the recorder calls this on a timer)."""
        if not self._closed:
            self._guard(self._mcap.flush)
            self._chunk_start = None

    def metadata(self) -> dict[str, Any]:
        """Return the rosbag2 version 9 metadata of what was written so far."""
        start = self._start or 0
        duration = (self._end - start) if self._start is not None else 0
        count = sum(t['count'] for t in self._topics.values())
        rel = self.mcap_path.name
        return {'rosbag2_bagfile_information': {
            'version': 9,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': count,
            'topics_with_message_count': [{
                'topic_metadata': {
                    'name': name,
                    'type': t['type'],
                    'serialization_format': 'cdr',
                    'offered_qos_profiles': t['qos'],
                    'type_description_hash': t['hash'],
                },
                'message_count': t['count'],
            } for name, t in self._topics.items()],
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [rel],
            'files': [{
                'path': rel,
                'starting_time': {'nanoseconds_since_epoch': start},
                'duration': {'nanoseconds': duration},
                'message_count': count,
            }],
            'custom_data': {},
            'ros_distro': os.environ.get('ROS_DISTRO') or 'jazzy',
        }}

    def close(self) -> None:
        """Finish the MCAP file (summary, footer) and write metadata.yaml; idempotent."""
        if self._closed:
            return
        self._closed = True
        meta = self.metadata()
        try:
            if self._failed is None:
                self._mcap.add_metadata('rosbag2', {'serialized_metadata': yaml.safe_dump(
                    meta['rosbag2_bagfile_information'], sort_keys=False)})
                self._mcap.finish()
                self._file.flush()
            self._file.close()
            tmp = self.path / 'metadata.yaml.tmp'
            tmp.write_text(yaml.safe_dump(meta, sort_keys=False), encoding='utf-8')
            tmp.replace(self.path / 'metadata.yaml')
        except OSError as exc:
            reason = 'disk full' if exc.errno == errno.ENOSPC else exc.strerror
            raise BagError(f'cannot finish bag {self.path}: {reason}') from None
        if self._failed is not None:
            raise self._failed


def timestamped_name(prefix: str = 'fsmc') -> str:
    """Return ``<prefix>_YYYY_MM_DD-HH_MM_SS`` like rosbag2's default bag names."""
    return time.strftime(f'{prefix}_%Y_%m_%d-%H_%M_%S')
