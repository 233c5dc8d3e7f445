"""A recording as a ROS 2 bag: a folder with ``metadata.yaml`` and the MCAP file itself.

The recordings are written for the ROS 2 tools already (header profile ``ros2``, every channel
ROS 2 CDR with a ``ros2msg`` schema, sequence numbers counting per channel); ``ros2 bag`` reads
the .mcap file alone, while readers of bag folders (rosbags' ``AnyReader``) want the folder
layout of rosbag2, with the topic list, message counts and time range in ``metadata.yaml``
(rosbag2 metadata version 5). The MCAP file is hard-linked into the folder (copied across file
systems), not rewritten. The folder must be new, empty, or this recording's own bag from an
earlier export (only its ``metadata.yaml`` naming this file, and the file): anything else in
it - another bag's ``metadata.yaml`` among them - is left alone and the export refused.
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
        raise BagError(
            f"{mcap}: profile {header.profile!r}, expected 'ros2' (written by an "
            "older version: run it again)"
        )
    stats = summary.statistics
    topics = []
    for channel in sorted(summary.channels.values(), key=lambda c: c.id):
        schema = summary.schemas.get(channel.schema_id)
        if channel.message_encoding != "cdr" or schema is None or schema.encoding != "ros2msg":
            raise BagError(
                f"{mcap}: channel {channel.topic} is {channel.message_encoding} "
                "without a ros2msg schema, not ROS 2 CDR"
            )
        topics.append(
            {
                "topic_metadata": {
                    "name": channel.topic,
                    "type": schema.name,
                    "serialization_format": "cdr",
                    "offered_qos_profiles": "",
                },
                "message_count": stats.channel_message_counts.get(channel.id, 0),
            }
        )
    start = stats.message_start_time if stats.message_count else 0
    return {
        "rosbag2_bagfile_information": {
            "version": BAG_VERSION,
            "storage_identifier": "mcap",
            "relative_file_paths": [mcap.name],
            "duration": {
                "nanoseconds": (stats.message_end_time - start) if stats.message_count else 0
            },
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": stats.message_count,
            "topics_with_message_count": topics,
            "compression_format": "",
            "compression_mode": "",
            "files": [
                {
                    "path": mcap.name,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {
                        "nanoseconds": (stats.message_end_time - start)
                        if stats.message_count
                        else 0
                    },
                    "message_count": stats.message_count,
                }
            ],
        }
    }


def _own_bag(folder: Path, mcap: Path) -> bool:
    """True when ``folder`` holds only an earlier export of ``mcap``: its metadata.yaml (a
    rosbag2 one naming only that file) and that file."""
    from ruamel.yaml import YAML, YAMLError

    entries = {p.name for p in folder.iterdir()}
    if not entries <= {"metadata.yaml", mcap.name}:
        return False
    if "metadata.yaml" not in entries:  # the recording itself only, e.g. -o its own folder
        return (folder / mcap.name).resolve() == mcap.resolve()
    try:
        info = YAML(typ="safe").load((folder / "metadata.yaml").read_text())
        return info["rosbag2_bagfile_information"]["relative_file_paths"] == [mcap.name]
    except (OSError, UnicodeDecodeError, YAMLError, KeyError, TypeError):
        return False


def target_problem(mcap: Path, folder: Path) -> str | None:
    """Why ``folder`` cannot receive the bag of ``mcap`` (None: it can)."""
    if folder.exists() and not folder.is_dir():
        return f"{folder}: is a file; expected a folder for the bag"
    if folder.is_dir() and any(folder.iterdir()) and not _own_bag(folder, mcap):
        names = sorted(p.name for p in folder.iterdir())
        shown = ", ".join(names[:5]) + (", ..." if len(names) > 5 else "")
        return (
            f"{folder}: not empty ({shown}) and not an earlier export of {mcap.name}; "
            "nothing was changed: name a new or empty folder with -o"
        )
    return None


def write_bag(mcap: str | Path, folder: str | Path) -> Path:
    """``folder`` as a ROS 2 bag of the recording ``mcap``; returns ``folder/metadata.yaml``.
    BagError for a recording that is not a ROS 2 one and for a folder that holds anything
    but an earlier export of this recording (see the module docstring)."""
    from ruamel.yaml import YAML

    from support.atomic import atomic_path

    mcap, folder = Path(mcap), Path(folder)
    metadata = bag_metadata(mcap)
    problem = target_problem(mcap, folder)
    if problem is not None:
        raise BagError(problem)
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
    with atomic_path(path) as partial, open(partial, "w") as stream:
        yaml.dump(metadata, stream)
    return path
