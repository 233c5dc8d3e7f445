"""A recording as a ROS 2 bag: a folder with ``metadata.yaml`` and the MCAP file itself.

The recordings are written for the ROS 2 tools already (header profile ``ros2``, every channel
ROS 2 CDR with a ``ros2msg`` schema, sequence numbers counting per channel); ``ros2 bag`` reads
the .mcap file alone, while readers of bag folders (rosbags' ``AnyReader``) want the folder
layout of rosbag2, with the topic list, message counts and time range in ``metadata.yaml``
(rosbag2 metadata version 5). The MCAP file is hard-linked into the folder (copied across file
systems), not rewritten.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

BAG_VERSION = 5


class BagError(ValueError):
    """A recording that cannot be a ROS 2 bag."""


def _summary(mcap: Path):
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    try:
        with open(mcap, "rb") as stream:
            reader = make_reader(stream)
            return reader.get_header(), reader.get_summary()
    except OSError as exc:
        raise BagError(f"{mcap}: cannot read: {exc.strerror or exc}") from None
    except McapError as exc:
        raise BagError(f"{mcap}: not a readable MCAP file: {exc}") from None


def bag_metadata(mcap: Path) -> dict:
    """The ``rosbag2_bagfile_information`` of a recording (BagError if a channel is not CDR)."""
    header, summary = _summary(mcap)
    if summary is None or summary.statistics is None:
        raise BagError(f"{mcap}: has no summary (an unfinished recording? try cosim recover)")
    if header.profile != "ros2":
        raise BagError(f"{mcap}: profile {header.profile!r}, expected 'ros2' (written by an "
                       "older version: run it again)")
    stats = summary.statistics
    topics = []
    for channel in sorted(summary.channels.values(), key=lambda c: c.id):
        schema = summary.schemas.get(channel.schema_id)
        if channel.message_encoding != "cdr" or schema is None or schema.encoding != "ros2msg":
            raise BagError(f"{mcap}: channel {channel.topic} is {channel.message_encoding} "
                           "without a ros2msg schema, not ROS 2 CDR")
        topics.append({"topic_metadata": {"name": channel.topic, "type": schema.name,
                                          "serialization_format": "cdr",
                                          "offered_qos_profiles": ""},
                       "message_count": stats.channel_message_counts.get(channel.id, 0)})
    start = stats.message_start_time if stats.message_count else 0
    return {"rosbag2_bagfile_information": {
        "version": BAG_VERSION, "storage_identifier": "mcap",
        "relative_file_paths": [mcap.name],
        "duration": {"nanoseconds": (stats.message_end_time - start)
                     if stats.message_count else 0},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": stats.message_count, "topics_with_message_count": topics,
        "compression_format": "", "compression_mode": "",
        "files": [{"path": mcap.name, "starting_time": {"nanoseconds_since_epoch": start},
                   "duration": {"nanoseconds": (stats.message_end_time - start)
                                if stats.message_count else 0},
                   "message_count": stats.message_count}]}}


def write_bag(mcap: str | Path, folder: str | Path) -> Path:
    """``folder`` as a ROS 2 bag of the recording ``mcap``; returns ``folder/metadata.yaml``."""
    from ruamel.yaml import YAML

    mcap, folder = Path(mcap), Path(folder)
    metadata = bag_metadata(mcap)
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / mcap.name
    if target.resolve() != mcap.resolve():
        target.unlink(missing_ok=True)
        try:
            os.link(mcap, target)
        except OSError:
            shutil.copyfile(mcap, target)
    path = folder / "metadata.yaml"
    yaml = YAML()
    yaml.default_flow_style = False
    with open(path, "w") as stream:
        yaml.dump(metadata, stream)
    return path
