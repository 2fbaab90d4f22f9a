"""Turn a killed recording into a finished bag."""

from __future__ import annotations

import os

from .errors import BagError
from .reader import BagReader
from .writer import BagWriter


def recover(broken: str | os.PathLike, out: str | os.PathLike) -> dict[str, int]:
    """
    Copy every complete message of an unfinished bag into a finished bag at ``out``.

    The MCAP metadata records (the run's config) are kept too. Returns the number of
    messages kept per topic.
    """
    with BagReader(broken, tolerant=True) as reader:
        if not reader.topics:
            raise BagError(f'{broken}: nothing to recover (no topics)')
        with BagWriter(out) as writer:
            for name, items in reader.metadata_records:
                if name != 'rosbag2':  # the new bag writes its own
                    writer.add_metadata(name, items)
            for name, info in reader.topics.items():
                writer.add_topic(name, info.type, qos=info.qos or None,
                                 definition=info.definition or None)
            for topic, _, data, log_time, pub in reader.messages():
                writer.write(topic, data, log_time, pub)
            return writer.counts
