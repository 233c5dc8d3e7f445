"""MCAP recorder: an observer of the scheduler (docs/architecture.md, MCAP contract).

- One channel per unit instance, ``/<instance>``, one message per (decimated) communication
  point carrying all its Real outputs, arrays grouped (``q: [6 values]``). Encoding: ROS 2 CDR
  with a ``ros2msg`` schema of float64 fields, which Foxglove and PlotJuggler read without
  plugins; a message is a 4-byte header plus the doubles, so recording at 10 kHz stays cheap.
- log_time = publish_time = simulated time in ns from 0.
- Metadata: the resolved scenario, FMU GUIDs and hashes, versions, wall-clock start, and at the
  end the run's status, reason and timings. The scenario YAML is attached.
- Written to ``<file>.part`` and renamed when finished, also when the run fails: a failed or
  interrupted run leaves a finished, readable file with everything up to that moment.
"""

from __future__ import annotations

import json
import platform
import re
import struct
import time
import zlib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
from mcap.records import Chunk, ChunkIndex, MessageIndex
from mcap.writer import CompressionType, IndexType, Writer

try:
    import zstandard
except ImportError:  # mcap then cannot write zstd either
    zstandard = None
try:
    import lz4.frame
except ImportError:
    lz4 = None

CDR_HEADER = b"\x00\x01\x00\x00"  # CDR, little endian
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")  # opcode, record length, channel, sequence, times
_HEAD_SIZE = _MESSAGE_HEAD.size  # 31: log_time at bytes 15-22, publish_time at 23-30
_OPCODE_MESSAGE = 0x05
_INDEX_HEAD = struct.Struct("<BQHI")  # opcode, record length, channel, length of the entries
_OPCODE_MESSAGE_INDEX = 0x07


class FastWriter(Writer):
    """mcap's Writer with quicker ways to add messages and to finish chunks.

    ``Writer.add_message`` builds a record object and writes it field by field (~10 us a
    message here); at 1 kHz for several units that is much of the stepping loop. The fast paths
    (``add_message_fast``, ``add_records`` for many) do the same bookkeeping (statistics, chunk
    message index, chunk size check) and write the records with one struct pack or one write.
    A full chunk is compressed on a worker thread (zstandard and zlib release the GIL) while the
    next one fills, and written, with its message indexes packed at once, before anything that
    follows it in the file. It relies on the Writer's internals (mcap 1.x), so it checks for
    them and falls back to the Writer's own code when they are not there;
    tests/test_recorder.py checks that both write the same bytes.
    """

    MAX_SEALED = 4  # chunks compressing at once, at most (~1 MiB each)

    _INTERNALS = ("_Writer__statistics", "_Writer__chunk_builder", "_Writer__chunk_size",
                  "_Writer__stream", "_Writer__record_builder", "_Writer__flush",
                  "_Writer__chunk_indices", "_Writer__index_types", "_Writer__enable_crcs",
                  "_Writer__compression")

    def start(self, *args, **kwargs):
        self._fast = False  # until the internals are checked
        super().start(*args, **kwargs)
        self._fast = all(hasattr(self, name) for name in self._INTERNALS) and \
            self._Writer__chunk_builder is not None
        self._sealed: list = []  # full chunks whose compression runs, oldest first
        self._compressor = None

    # ---- chunks: compressed on a worker thread, written in order -----------------------------

    def _Writer__finalize_chunk(self):  # overrides the Writer's private method (all callers)
        if not getattr(self, "_fast", False):
            own = getattr(Writer, "_Writer__finalize_chunk", None)
            return own(self) if own is not None else None
        self._write_sealed(keep=self.MAX_SEALED - 1)
        builder = self._Writer__chunk_builder
        if builder.num_messages == 0:
            return None
        self._Writer__statistics.chunk_count += 1
        data = builder.end()
        if self._compressor is None:
            self._compressor = ThreadPoolExecutor(1, thread_name_prefix="mcap-chunk")
        self._sealed.append((self._compressor.submit(self._compress, data),
                             builder.message_start_time, builder.message_end_time,
                             dict(builder.message_indices)))
        builder.reset()
        return None

    def _compress(self, data: bytes) -> tuple[str, bytes, int, int]:
        compression = self._Writer__compression
        if compression == CompressionType.ZSTD:
            name, packed = "zstd", zstandard.compress(data)
        elif compression == CompressionType.LZ4:
            name, packed = "lz4", lz4.frame.compress(data)
        else:
            name, packed = "", data
        crc = zlib.crc32(data) if self._Writer__enable_crcs else 0
        return name, packed, crc, len(data)

    def _write_sealed(self, keep: int = 0) -> None:
        """Write sealed chunks, oldest first, with their message indexes (the Writer's byte
        layout): those compressed already, and while more than ``keep`` are left, the oldest
        (waiting for its compression)."""
        while self._sealed and (self._sealed[0][0].done() or len(self._sealed) > keep):
            future, t_start, t_end, indices = self._sealed.pop(0)
            compression, packed, crc, size = future.result()
            stream, records = self._Writer__stream, self._Writer__record_builder
            self._Writer__flush()
            chunk_start = stream.tell()
            Chunk(compression=compression, data=packed, message_start_time=t_start,
                  message_end_time=t_end, uncompressed_crc=crc,
                  uncompressed_size=size).write(records)
            chunk_index = ChunkIndex(message_start_time=t_start, message_end_time=t_end,
                                     chunk_start_offset=chunk_start, chunk_length=records.count,
                                     message_index_offsets={}, message_index_length=0,
                                     compression=compression, compressed_size=len(packed),
                                     uncompressed_size=size)
            self._Writer__flush()
            index_start = stream.tell()
            if self._Writer__index_types & IndexType.MESSAGE:
                for channel_id, index in indices.items():
                    chunk_index.message_index_offsets[channel_id] = index_start + records.count
                    records.write(_message_index_record(channel_id, index.records))
            chunk_index.message_index_length = records.count
            self._Writer__flush()
            self._Writer__chunk_indices.append(chunk_index)

    def _drain(self) -> None:
        if getattr(self, "_fast", False):
            self._write_sealed()

    def add_attachment(self, *args, **kwargs):
        self._drain()
        return super().add_attachment(*args, **kwargs)

    def add_metadata(self, *args, **kwargs):
        self._drain()
        return super().add_metadata(*args, **kwargs)

    def flush(self):
        self._Writer__finalize_chunk()
        self._drain()
        return super().flush()

    def finish(self):
        self._Writer__finalize_chunk()
        self._drain()
        if self._compressor is not None:
            self._compressor.shutdown()
            self._compressor = None
        return super().finish()

    # ---- messages -------------------------------------------------------------------------------

    def add_message_fast(self, channel_id: int, t_ns: int, data: bytes) -> None:
        if not self._fast:
            self.add_message(channel_id, log_time=t_ns, data=data, publish_time=t_ns)
            return
        stats = self._Writer__statistics
        _widen(stats, stats.message_count == 0, t_ns, t_ns)
        stats.channel_message_counts[channel_id] += 1
        stats.message_count += 1
        chunk = self._Writer__chunk_builder
        _widen(chunk, chunk.num_messages == 0, t_ns, t_ns)
        index = chunk.message_indices.get(channel_id)
        if not index:
            index = chunk.message_indices[channel_id] = MessageIndex(channel_id=channel_id,
                                                                     records=[])
        buffer = chunk.record_writer._buffer
        index.records.append((t_ns, buffer.tell()))
        chunk.num_messages += 1
        buffer.write(message_record(channel_id, t_ns, data))
        if buffer.tell() > self._Writer__chunk_size:
            self._Writer__finalize_chunk()

    def add_records(self, channel_ids, times, sizes, data) -> None:
        """Add many messages given as complete Message records (``message_record`` bytes)
        laid end to end in ``data``, ``sizes`` bytes each, in order: the same file as
        ``add_message_fast`` called once per message, with the bookkeeping done per chunk's
        share in numpy and one buffer write."""
        ids = np.asarray(channel_ids, dtype=np.int64)
        ts = np.asarray(times, dtype=np.int64)
        ends = np.cumsum(np.asarray(sizes, dtype=np.int64))
        data = memoryview(data).cast("B")
        if len(ends) and ends[-1] != len(data):
            raise ValueError(f"records of {int(ends[-1])} bytes in all, got {len(data)} bytes")
        if not self._fast:
            for channel_id, t_ns, end, size in zip(ids.tolist(), ts.tolist(), ends.tolist(),
                                                   np.asarray(sizes).tolist()):
                self.add_message(channel_id, log_time=t_ns, publish_time=t_ns,
                                 data=bytes(data[end - size + _HEAD_SIZE:end]))
            return
        first, count = 0, len(ends)
        while first < count:
            buffer = self._Writer__chunk_builder.record_writer._buffer
            start = int(ends[first - 1]) if first else 0
            in_chunk = buffer.tell() - start + ends[first:]  # buffer size after each message
            over = np.flatnonzero(in_chunk > self._Writer__chunk_size)
            last = first + (int(over[0]) + 1 if len(over) else len(in_chunk))
            offsets = np.concatenate([[buffer.tell()], in_chunk[:last - first - 1]])
            self._book(ids[first:last], ts[first:last], offsets)
            buffer.write(data[start:int(ends[last - 1])])
            if len(over):  # as one by one: the message that overfills the chunk closes it
                self._Writer__finalize_chunk()
            first = last

    def _book(self, ids: np.ndarray, ts: np.ndarray, offsets: np.ndarray) -> None:
        """Statistics and chunk message index of messages going into the current chunk, as
        ``add_message_fast`` keeps them (dict entries in first-seen order)."""
        stats, chunk = self._Writer__statistics, self._Writer__chunk_builder
        t_min, t_max = int(ts.min()), int(ts.max())
        _widen(stats, stats.message_count == 0, t_min, t_max)
        stats.message_count += len(ids)
        _widen(chunk, chunk.num_messages == 0, t_min, t_max)
        chunk.num_messages += len(ids)
        channels, first_seen, counts = np.unique(ids, return_index=True, return_counts=True)
        for k in np.argsort(first_seen).tolist():
            channel_id = int(channels[k])
            stats.channel_message_counts[channel_id] += int(counts[k])
            index = chunk.message_indices.get(channel_id)
            if not index:
                index = chunk.message_indices[channel_id] = MessageIndex(channel_id=channel_id,
                                                                         records=[])
            mine = ids == channel_id
            index.records.append(np.stack([ts[mine], offsets[mine]], axis=1))  # (k, 2) at once


def _widen(record, empty: bool, t_min: int, t_max: int) -> None:
    """Stretch the message time range of mcap's Statistics or chunk builder over [t_min, t_max]
    (an empty one takes t_min as its start, as mcap's Writer does)."""
    if empty or t_min < record.message_start_time:
        record.message_start_time = t_min
    if t_max > record.message_end_time:
        record.message_end_time = t_max


def _message_index_record(channel_id: int, entries: list) -> bytes:
    """A MessageIndex record: channel, then (log time, offset in the chunk) per message.
    ``entries``: (time, offset) tuples (mcap's own) and (k, 2) arrays (``add_records``), in
    the order the messages were added."""
    parts, loose = [], []
    for entry in entries:
        if isinstance(entry, np.ndarray):
            if loose:
                parts.append(np.array(loose, dtype="<u8"))
                loose = []
            parts.append(entry.astype("<u8"))
        else:
            loose.append(entry)
    if loose:
        parts.append(np.array(loose, dtype="<u8"))
    pairs = np.concatenate(parts).tobytes() if parts else b""
    return _INDEX_HEAD.pack(_OPCODE_MESSAGE_INDEX, 6 + len(pairs), channel_id, len(pairs)) + pairs


def message_record(channel_id: int, t_ns: int, data: bytes) -> bytes:
    """One MCAP Message record (opcode, length, channel, sequence 0, log = publish time)."""
    return _MESSAGE_HEAD.pack(_OPCODE_MESSAGE, 22 + len(data), channel_id, 0, t_ns, t_ns) + data


def cdr_records(channel_id: int, times: np.ndarray, values: np.ndarray,
                out: np.ndarray | None = None) -> np.ndarray:
    """Message records of float64-only CDR messages, one per row of ``values`` (rows, n), as
    the rows of a (rows, 35 + 8 n) uint8 array (``out`` if given, e.g. columns of a larger
    block): the bytes ``message_record`` makes."""
    rows, n = values.shape
    start = _HEAD_SIZE + len(CDR_HEADER)  # the doubles start here
    if out is None:
        out = np.empty((rows, start + 8 * n), dtype=np.uint8)
    head = message_record(channel_id, 0, CDR_HEADER + bytes(8 * n))[:start]
    out[:, :start] = np.frombuffer(head, dtype=np.uint8)
    stamps = np.repeat(np.asarray(times, dtype="<u8")[:, None], 2, axis=1)  # log, publish
    out[:, 15:31] = stamps.view(np.uint8)
    if n:
        out[:, start:].view("<f8")[...] = values
    return out


def _record_views(block: np.ndarray) -> list[memoryview]:
    """The rows of a (rows, size) uint8 block as memoryviews (bytes-like, no copies)."""
    size, view = block.shape[1], memoryview(block.reshape(-1))
    return [view[k * size:(k + 1) * size] for k in range(len(block))]


def field_name(name: str) -> str:
    """An FMI base name as a ROS 2 field name ([a-z][a-z0-9_]*)."""
    text = re.sub(r"[^a-z0-9_]", "_", name.lower())
    text = re.sub(r"_+", "_", text).strip("_") or "value"
    return text if text[0].isalpha() else f"v_{text}"


@dataclass
class ChannelLayout:
    """How a unit's output vector becomes one CDR message."""

    schema: str  # ros2msg text
    order: np.ndarray  # permutation of the output vector into field order
    fields: dict[str, list[str]]  # field -> FMI variable names (for readers)


def channel_layout(output_names: list[str]) -> ChannelLayout:
    groups: dict[str, list[tuple[int, int, str]]] = {}
    for position, name in enumerate(output_names):
        match = re.fullmatch(r"(.+)\[(\d+)\]", name)
        base, index = (match.group(1), int(match.group(2))) if match else (name, 0)
        groups.setdefault(base, []).append((index, position, name))
    lines, order, fields, used = [], [], {}, set()
    for base, members in groups.items():
        members.sort()
        fname = field_name(base)
        while fname in used:
            fname += "_"
        used.add(fname)
        fields[fname] = [m[2] for m in members]
        order.extend(m[1] for m in members)
        is_array = len(members) > 1 or members[0][0] > 0
        lines.append(f"float64[{len(members)}] {fname}" if is_array else f"float64 {fname}")
    return ChannelLayout("\n".join(lines) + "\n", np.array(order, dtype=np.intp), fields)


def _field_units(description, fields: dict[str, list[str]]) -> dict[str, str]:
    """field -> physical unit of its FMI variables ('' when none), for readers and plots."""
    return {f: description.variables[names[0]].unit or "" for f, names in fields.items()}


class McapRecorder:
    """Observer that writes every unit's outputs to an MCAP file."""

    def __init__(self, path: str | Path, decimation: dict[str, int] | None = None,
                 extra_channels=None):
        self.path = Path(path)
        self.partial = self.path.with_name(self.path.name + ".part")
        self.decimation = decimation or {}
        self.extra = extra_channels  # e.g. viewer channels: an object with on_start/on_output
        self._stream = None
        self._writer: Writer | None = None
        self._channels: dict[str, tuple[int, ChannelLayout]] = {}
        self._count: dict[str, int] = {}
        self.messages = 0
        self.wall_start = datetime.now(timezone.utc)

    # ---- observer interface ---------------------------------------------------------------

    def on_start(self, sim) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._stream = self.partial.open("wb")
        self._writer = FastWriter(self._stream, compression=CompressionType.ZSTD,
                                  chunk_size=1 << 20)
        self._writer.start(profile="", library="robot-cosim master")
        scenario = sim.system.scenario
        self._write_start_metadata(sim)
        self._writer.add_attachment(create_time=time.time_ns(), log_time=0,
                                    name=scenario.path.name, media_type="application/yaml",
                                    data=scenario.text.encode())
        for name, unit in sim.units.items():
            layout = channel_layout(unit.output_names)
            schema_id = self._writer.register_schema(
                name=f"cosim/msg/{field_name(sim.system.descriptions[name].model_name).title()}"
                     .replace("_", ""),
                encoding="ros2msg", data=layout.schema.encode())
            channel_id = self._writer.register_channel(
                topic=f"/{name}", message_encoding="cdr", schema_id=schema_id,
                metadata={"fields": json.dumps(layout.fields),
                          "units": json.dumps(_field_units(sim.system.descriptions[name],
                                                           layout.fields)),
                          "guid": sim.system.descriptions[name].guid,
                          "step": repr(sim.system.steps_ns[name] / 1e9),
                          "decimation": str(self.decimation.get(name, 1))})
            self._channels[name] = (channel_id, layout)
            self._count[name] = 0
        if self.extra is not None:
            self.extra.on_start(sim, self._writer)

    def on_output(self, unit: str, t_ns: int, outputs: np.ndarray) -> None:
        count = self._count[unit]
        self._count[unit] = count + 1
        if self.extra is not None:
            self.extra.on_output(unit, t_ns, outputs)
        if count % self.decimation.get(unit, 1):
            return
        channel_id, layout = self._channels[unit]
        self._writer.add_message_fast(channel_id, t_ns,
                                      CDR_HEADER + outputs[layout.order].tobytes())
        self.messages += 1

    def on_batch(self, batch) -> None:
        """A :class:`master.schedule.Batch`: the same messages, in the same order, as
        ``on_output`` per output, encoded in numpy per unit and written in one go."""
        extra_batch = getattr(self.extra, "on_batch", None)
        if self.extra is not None and extra_batch is None:  # a hook that only knows on_output
            for unit, t_ns, outputs in batch.records():
                self.on_output(unit, t_ns, outputs)
            return
        n_units, n_rows = len(batch.order), len(batch.t_start_ns)
        extra = sorted(extra_batch(batch) if extra_batch is not None else [],
                       key=lambda m: (m[0], batch.order.index(m[1])))  # stable: step order
        kept = {}  # unit -> the rows it records (decimated)
        for position, unit in enumerate(batch.order):
            rows = np.flatnonzero(batch.reported[:, position])
            count, every = self._count[unit], self.decimation.get(unit, 1)
            self._count[unit] = count + len(rows)
            if every > 1:
                rows = rows[(count + np.arange(len(rows))) % every == 0]
            if len(rows):
                kept[unit] = rows
        if not kept and not extra:
            return
        # the messages in file order: a step's hook messages, then the unit's own
        keys = [np.array([2 * (row * n_units + batch.order.index(unit))
                          for row, unit, *_ in extra], dtype=np.int64)]
        channels = [np.array([m[2] for m in extra], dtype=np.int64)]
        times = [np.array([m[3] for m in extra], dtype=np.int64)]
        extra_records = [message_record(channel_id, t_ns, data)
                         for _, _, channel_id, t_ns, data in extra]
        sizes = [np.array([len(r) for r in extra_records], dtype=np.int64)]
        for position, unit in enumerate(batch.order):
            if unit in kept:
                rows = kept[unit]
                keys.append(2 * (rows * n_units + position) + 1)
                channels.append(np.full(len(rows), self._channels[unit][0], dtype=np.int64))
                times.append(batch.times(unit, rows))
                sizes.append(np.full(len(rows), self._record_size(unit), dtype=np.int64))
                self.messages += len(rows)
        order = np.argsort(np.concatenate(keys), kind="stable")
        regular = all(len(rows) == n_rows for rows in kept.values())
        data = (self._regular_records(batch, kept, extra, extra_records) if regular else
                self._any_records(batch, kept, extra_records, order))
        self._writer.add_records(np.concatenate(channels)[order], np.concatenate(times)[order],
                                 np.concatenate(sizes)[order], data)

    def _record_size(self, unit: str) -> int:
        return _HEAD_SIZE + len(CDR_HEADER) + 8 * len(self._channels[unit][1].order)

    def _unit_values(self, batch, unit: str, rows: np.ndarray) -> np.ndarray:
        columns = batch.slices[unit].start + self._channels[unit][1].order
        every_row = len(rows) == len(batch.t_start_ns)
        return batch.snapshots[:, columns] if every_row else batch.snapshots[rows][:, columns]

    def _regular_records(self, batch, kept, extra, extra_records) -> bytes:
        """Every recorded unit has a message in every row: one (rows, row bytes) block with a
        column range per unit, cut where the hook's messages go in."""
        widths = [self._record_size(u) if u in kept else 0 for u in batch.order]
        column = np.concatenate([[0], np.cumsum(widths)])
        block = np.empty((len(batch.t_start_ns), int(column[-1])), dtype=np.uint8)
        for position, unit in enumerate(batch.order):
            if unit in kept:
                rows = kept[unit]
                cdr_records(self._channels[unit][0], batch.times(unit, rows),
                            self._unit_values(batch, unit, rows),
                            out=block[:, column[position]:column[position + 1]])
        flat, parts, done = memoryview(block.reshape(-1)), [], 0
        for (row, unit, *_), record in zip(extra, extra_records):
            cut = row * block.shape[1] + int(column[batch.order.index(unit)])
            parts += [flat[done:cut], record]
            done = cut
        parts.append(flat[done:])
        return b"".join(parts)

    def _any_records(self, batch, kept, extra_records, order) -> bytes:
        """Any pattern of rows (several rates, decimation): record by record."""
        records = list(extra_records)
        for unit in batch.order:
            if unit in kept:
                rows = kept[unit]
                records += _record_views(cdr_records(self._channels[unit][0],
                                                     batch.times(unit, rows),
                                                     self._unit_values(batch, unit, rows)))
        return b"".join([records[i] for i in order.tolist()])

    def on_progress(self, t_ns: int) -> None:
        pass

    def on_finish(self, sim, error: BaseException | None) -> None:
        if self._writer is None:
            return
        timing = sim.timing
        status = {"status": "ok" if error is None else "failed",
                  "reason": "" if error is None else str(error),
                  "failed_unit": getattr(error, "unit", None) or "",
                  "failed_time_s": "" if getattr(error, "t", None) is None else repr(error.t),
                  "failed_variable": getattr(error, "variable", None) or "",
                  "simulated_s": repr(sim.t_ns / 1e9),
                  "wall_loop_s": repr(timing.wall_loop_s),
                  "wall_per_unit_s": json.dumps(timing.per_unit_s),
                  "wall_do_step_s": json.dumps(timing.do_step_s),
                  "fmi_calls": str(timing.calls),
                  "messages": str(self.messages)}
        self._writer.add_metadata("run", status)
        self._writer.finish()
        self._stream.close()
        self.partial.replace(self.path)
        self._writer = None

    # ---- metadata -----------------------------------------------------------------------------

    def _write_start_metadata(self, sim) -> None:
        system = sim.system
        scenario = system.scenario
        resolved = scenario.model.model_dump(mode="json")
        self._writer.add_metadata("scenario", {
            "name": scenario.model.name, "file": str(scenario.path),
            "resolved_json": json.dumps(resolved), "overrides": json.dumps(scenario.overrides),
            "order": json.dumps(system.order), "base_step_s": repr(system.base_ns / 1e9)})
        self._writer.add_metadata("fmus", {
            name: json.dumps({"path": str(d.path), "guid": d.guid, "sha256": d.sha256,
                              "model_name": d.model_name,
                              "generation_tool": d.md.generationTool or ""})
            for name, d in system.descriptions.items()})
        import fmpy
        import mcap

        self._writer.add_metadata("versions", {
            "python": platform.python_version(), "fmpy": fmpy.__version__,
            "mcap": getattr(mcap, "__version__", "?"), "numpy": np.__version__,
            "platform": platform.platform()})
        self._writer.add_metadata("wall_clock", {"start_utc": self.wall_start.isoformat()})
