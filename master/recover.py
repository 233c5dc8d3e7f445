"""Recover what a killed run left: its ``<file>.mcap.part`` becomes a readable recording.

A run that ends in any other way (finished, failed, interrupted) renames its own finished file.
A run killed outright (SIGKILL, a power cut) leaves the partial file: a header, the start
metadata and attachment, and the chunks written so far, the last one possibly cut off. This
module reads its records in order until the first that is incomplete or corrupt, and writes
them into a new MCAP file with mcap's own Writer, with the partial file's header profile (a
recording's ``ros2``, so that the result exports as a ROS 2 bag like any other), adding the
``run`` metadata a finished run has: status ``failed`` and the reason. A finished file (one
with a footer: a run that ended, however it ended, wrote it whole) is refused: it needs no
recovery, and rewriting it would mark a run that finished as killed.
"""

from __future__ import annotations

import fcntl
import os
from dataclasses import dataclass
from pathlib import Path

from mcap.records import Attachment, Channel, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import Writer


class RecoverError(ValueError):
    """The partial file cannot be recovered; the message names it."""


@dataclass
class Recovered:
    output: Path
    messages: int
    last_time_s: float
    stopped_at: str  # why reading ended: "end of file" or the reader's error


def _records(partial: Path) -> tuple[list, str]:
    """The records of ``partial`` up to the first that cannot be read, and why it stopped."""
    records = []
    try:
        with partial.open("rb") as stream:
            for record in StreamReader(stream, validate_crcs=True).records:
                records.append(record)
    except Exception as exc:  # noqa: BLE001 - a cut-off file ends in any of the parser's errors
        return records, f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    return records, "end of file"


def _still_written(partial: Path) -> bool:
    """True while a run holds the partial file's lock (master.recorder.claim_partial)."""
    with partial.open("rb") as stream:
        try:
            fcntl.flock(stream.fileno(), fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
    return False


def recover(partial: str | Path, output: str | Path | None = None) -> Recovered:
    """Write the readable records of ``partial`` to ``output`` (default: its name without
    ``.part``) with status failed; RecoverError when there is nothing to recover."""
    partial = Path(partial)
    if not partial.is_file():
        raise RecoverError(f"{partial}: no such file")
    if _still_written(partial):
        raise RecoverError(f"{partial}: a run is still writing it")
    records, stopped_at = _records(partial)
    if any(isinstance(r, Footer) for r in records):
        status = next(
            (
                r.metadata.get("status")
                for r in records
                if isinstance(r, Metadata) and r.name == "run"
            ),
            None,
        )
        raise RecoverError(
            f"{partial}: a finished recording"
            + (f" (status {status})" if status else "")
            + ", not the partial file of a killed run: nothing to recover"
        )
    if not any(isinstance(r, (Schema, Channel)) for r in records):
        raise RecoverError(f"{partial}: no MCAP records to recover ({stopped_at})")
    output = Path(output) if output else partial.with_name(partial.name.removesuffix(".part"))
    if output == partial:
        raise RecoverError(f"{partial}: name the recovered file with -o (it has no .part)")
    written = output.with_name(output.name + ".recovering")
    with written.open("wb") as stream:
        messages, last_ns = _write(records, stream, partial, stopped_at)
    os.replace(written, output)
    return Recovered(output, messages, last_ns / 1e9, stopped_at)


def _write(records: list, stream, partial: Path, stopped_at: str) -> tuple[int, int]:
    """The records into a new MCAP file on ``stream``, ids renumbered as mcap's Writer gives
    them; (number of messages, last log time in ns)."""
    writer = Writer(stream)
    profile = next((r.profile for r in records if isinstance(r, Header)), "")
    writer.start(profile=profile, library="robot-cosim recover")
    schemas: dict[int, int] = {}
    channels: dict[int, int] = {}
    messages = last_ns = 0
    for record in records:
        if isinstance(record, Schema):
            schemas[record.id] = writer.register_schema(record.name, record.encoding, record.data)
        elif isinstance(record, Channel):
            channels[record.id] = writer.register_channel(
                record.topic,
                record.message_encoding,
                schemas.get(record.schema_id, 0),
                dict(record.metadata),
            )
        elif isinstance(record, Message) and record.channel_id in channels:
            writer.add_message(
                channels[record.channel_id],
                record.log_time,
                record.data,
                record.publish_time,
                record.sequence,
            )
            messages += 1
            last_ns = max(last_ns, record.log_time)
        elif isinstance(record, Metadata) and record.name != "run":
            writer.add_metadata(record.name, dict(record.metadata))
        elif isinstance(record, Attachment):
            writer.add_attachment(
                record.create_time, record.log_time, record.name, record.media_type, record.data
            )
    writer.add_metadata(
        "run",
        {
            "status": "failed",
            "reason": f"the run was killed; recovered from {partial.name}: {messages} messages up "
            f"to t = {last_ns / 1e9:.9g} s (reading stopped at: {stopped_at})",
            "simulated_s": repr(last_ns / 1e9),
            "messages": str(messages),
        },
    )
    writer.finish()
    return messages, last_ns
