"""Reading back the master's MCAP files: a summary for ``cosim inspect`` and signal arrays."""

from __future__ import annotations

import json
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mcap.reader import make_reader

from master.ros2msg import CDR_HEADER


class McapReadError(ValueError):
    """A file that is not a finished, readable MCAP recording."""


@dataclass
class ChannelInfo:
    topic: str
    schema: str
    encoding: str
    count: int
    metadata: dict


@contextmanager
def _reading(path: Path):
    """The MCAP reader of ``path`` and its summary; any problem reading the file is a
    McapReadError naming it."""
    try:
        handle = path.open("rb")
    except OSError as exc:
        raise McapReadError(f"{path}: cannot read: {exc.strerror}") from None
    with handle:
        try:
            reader = make_reader(handle, validate_crcs=True)  # corrupt data is an error
            summary = reader.get_summary()
            if summary is None:
                raise McapReadError(
                    f"{path}: no summary section (truncated or unfinished MCAP file)"
                )
            yield reader, summary
        except McapReadError:
            raise
        except Exception as exc:  # noqa: BLE001 - a parser of bytes from anywhere: a short
            # or corrupt file raises McapError, struct.error, zstd/lz4 errors, EOFError, ...
            raise McapReadError(
                f"{path}: not a readable MCAP file ({type(exc).__name__}: {exc})"
            ) from None


def read_summary(path: str | Path):
    """(channels, metadata, attachments, (t_start_ns, t_end_ns)) of an MCAP file."""
    with _reading(Path(path)) as (reader, summary):
        stats = summary.statistics
        counts = stats.channel_message_counts if stats else {}
        channels = [
            ChannelInfo(
                c.topic,
                summary.schemas[c.schema_id].name if c.schema_id in summary.schemas else "",
                c.message_encoding,
                counts.get(cid, 0),
                dict(c.metadata),
            )
            for cid, c in summary.channels.items()
        ]
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        attachments = [(a.name, a.media_type, len(a.data)) for a in reader.iter_attachments()]
        span = (stats.message_start_time, stats.message_end_time) if stats else (0, 0)
    return channels, metadata, attachments, span


def describe_mcap(path: str | Path) -> str:
    channels, metadata, attachments, (t0, t1) = read_summary(path)
    lines = [
        f"{path}: {sum(c.count for c in channels)} messages, t = {t0 / 1e9:.6g} .. {t1 / 1e9:.6g} s"
    ]
    lines.append("channels:")
    for c in sorted(channels, key=lambda c: c.topic):
        lines.append(f"  {c.topic:<22} {c.count:>8} msgs  {c.encoding}/{c.schema}")
    lines.append("metadata:")
    for name, values in metadata.items():
        for key, value in values.items():
            text = value if len(value) <= 100 else value[:97] + "..."
            lines.append(f"  {name}.{key} = {text}")
    if attachments:
        lines.append("attachments:")
        lines += [f"  {name} ({media}, {size} bytes)" for name, media, size in attachments]
    return "\n".join(lines)


UnitChannel = tuple[np.ndarray, dict[str, np.ndarray]]  # times (s), arrays per field


def read_unit_channel(path: str | Path, topic: str) -> UnitChannel:
    """Times (s) and arrays per field (shape (N,) or (N, k)) of one unit channel."""

    def only_topic(fields: dict[str, dict]) -> list[str]:
        if topic not in fields:
            raise McapReadError(f"{path}: no unit channel {topic!r}")
        return [topic]

    return _read_unit_channels(Path(path), only_topic)[0]


def find_unit_channels(path: str | Path, *needs: tuple[str, ...]) -> list[UnitChannel | None]:
    """For each tuple of field names in ``needs``: the times and arrays per field (as
    :func:`read_unit_channel`) of the first unit channel that records them all, or None. All in
    one pass over the file."""

    def first_with(fields: dict[str, dict]) -> list[str | None]:
        return [
            next((topic for topic, names in fields.items() if all(n in names for n in need)), None)
            for need in needs
        ]

    return _read_unit_channels(Path(path), first_with)


def _read_unit_channels(path: Path, choose) -> list[UnitChannel | None]:
    """The unit channels that ``choose`` names, given every unit channel's fields by topic
    (a list of topics, None for none), read in one pass in file order: the MCAP reader is pure
    Python and parses every record of a chunk, so one pass instead of one per channel, and no
    re-ordering heap, halve the cost (the recorder writes each channel in time order; a
    channel that is not is sorted)."""
    with _reading(path) as (reader, summary):
        fields = {
            c.topic: json.loads(c.metadata["fields"])
            for c in summary.channels.values()
            if "fields" in c.metadata
        }
        chosen = choose(fields)
        topics = [t for t in dict.fromkeys(chosen) if t is not None]
        typed = {
            c.topic: summary.schemas[c.schema_id]
            for c in summary.channels.values()
            if c.topic in topics and not _only_float64(summary.schemas[c.schema_id])
        }
        times: dict[str, list[int]] = {t: [] for t in topics}
        epochs = {
            c.topic: int(c.metadata.get("log_epoch_ns", 0))  # simulated time from 0
            for c in summary.channels.values()
        }
        rows: dict[str, list] = {t: [] for t in topics}
        for _, channel, message in reader.iter_messages(topics=topics, log_time_order=False):
            if message.data[:4] != CDR_HEADER:
                raise McapReadError(f"{path}: {channel.topic}: unexpected encoding header")
            times[channel.topic].append(message.log_time - epochs[channel.topic])
            rows[channel.topic].append(
                message.data
                if channel.topic in typed
                else np.frombuffer(message.data, dtype="<f8", offset=4)
            )
    read = {
        t: _typed_channel(fields[t], typed[t], times[t], rows[t])
        if t in typed
        else _unit_channel(fields[t], times[t], rows[t])
        for t in topics
    }
    return [None if t is None else read[t] for t in chosen]


def _only_float64(schema) -> bool:
    return all(
        line.startswith("float64") for line in schema.data.decode().splitlines() if line.strip()
    )


def _typed_channel(
    fields: dict[str, list[str]], schema, times_ns: list[int], rows: list[bytes]
) -> UnitChannel:
    """A channel with Integer, Boolean or String fields, decoded by mcap-ros2-support:
    numbers as float64 arrays (exact for int32 and bool), strings as str arrays."""
    from mcap_ros2.decoder import DecoderFactory

    decode = DecoderFactory().decoder_for("cdr", schema)
    messages = [decode(data) for data in rows]
    t = np.array(times_ns, dtype=np.int64)
    order = np.argsort(t, kind="stable")
    out = {}
    for name, members in fields.items():
        values = [getattr(messages[k], name) for k in order]
        scalar = len(members) == 1 and not members[0].endswith("]")
        if values and isinstance(values[0] if scalar else values[0][0], str):
            out[name] = np.array(values, dtype=str)
        else:
            out[name] = np.array(values, dtype=float).reshape(len(values), -1)
            out[name] = out[name][:, 0] if scalar else out[name]
    return t[order] / 1e9, out


def _unit_channel(
    fields: dict[str, list[str]], times_ns: list[int], rows: list[np.ndarray]
) -> UnitChannel:
    """A channel's messages (one row of float64 each), in time order, split into its fields."""
    t = np.array(times_ns, dtype=np.int64)
    data = np.array(rows) if rows else np.zeros((0, sum(len(v) for v in fields.values())))
    if np.any(np.diff(t) < 0):
        order = np.argsort(t, kind="stable")
        t, data = t[order], data[order]
    out, col = {}, 0
    for name, members in fields.items():
        width = len(members)
        block = data[:, col : col + width]
        out[name] = block[:, 0] if width == 1 and not members[0].endswith("]") else block
        col += width
    return t / 1e9, out
