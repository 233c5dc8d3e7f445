"""MCAP recorder: an observer of the scheduler (docs/architecture.md, MCAP contract).

- One channel per unit instance with outputs, ``/<instance>``, one message per (decimated)
  communication point carrying all its outputs, arrays grouped (``q: [6 values]``). Encoding:
  ROS 2 CDR with a ``ros2msg`` schema of float64 fields (Reals), then int32 (Integers,
  Enumerations), bool and string fields, which Foxglove and PlotJuggler read without plugins;
  a unit with Real outputs only is a 4-byte header plus the doubles, so recording at 10 kHz
  stays cheap.
- ``/log``: the FMUs' log messages (rcl_interfaces/msg/Log), written when the run ends.
- log_time = publish_time = simulated time in ns from 0, or from a given epoch (then every
  channel's metadata has ``log_epoch_ns``).
- Metadata: the resolved scenario, FMU GUIDs and hashes, versions, wall-clock start, and at the
  end the run's status, reason and timings. The scenario YAML is attached.
- Written to ``<file>.part`` and renamed when finished, also when the run fails: a failed or
  interrupted run leaves a finished, readable file with everything up to that moment. The
  ``.part`` file is locked (flock) from the recorder's creation, before the run starts, so a
  second run to the same file is refused at once instead of mixing two runs in one file; a
  ``.part`` left by a killed run holds no lock and is overwritten.
- Off the stepping thread: a native batch is copied and handed to a writer thread
  (:mod:`master.writer_thread`, a bounded queue of QUEUE_BATCHES batches), which encodes it,
  the viewer's channels with it, and writes it (the chunks' compression runs on the writer's
  own worker thread); changes (``/events``) follow the batches through the same queue. A
  single output (the Python loop, the outputs at t = 0, a unit that ended the run) waits for
  the queue to run empty and is written at once: the messages keep their order, and the file
  is the one an inline recorder writes, byte for byte.
"""

from __future__ import annotations

import dataclasses
import fcntl
import json
import os
import platform
import struct
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from master.cdr_layout import ChannelLayout, cdr_records, channel_layout  # noqa: F401
from master.fmu import STATUS_NAMES
from master.mcap_writer import MESSAGE_HEAD_SIZE, McapWriter, message_record
from master.observer import Observer
from master.ros2msg import CDR_HEADER, TIME_DEFINITION, field_name
from master.writer_thread import WriterThread

ZSTD_LEVEL = -3  # of the chunks (see on_start)
LOG_TOPIC = "/log"
LOG_SCHEMA = (
    """\
builtin_interfaces/Time stamp
uint8 level
string name
string msg
string file
string function
uint32 line
"""
    + TIME_DEFINITION
)
# fmi2Status -> rcl_interfaces/msg/Log level (DEBUG 10, INFO 20, WARN 30, ERROR 40, FATAL 50)
LOG_LEVELS = {
    "fmi2OK": 20,
    "fmi2Warning": 30,
    "fmi2Discard": 30,
    "fmi2Error": 40,
    "fmi2Fatal": 50,
    "fmi2Pending": 20,
}


def encode_log(t_ns: int, unit: str, record) -> bytes:
    """One FMU log message as rcl_interfaces/msg/Log in CDR."""
    status = STATUS_NAMES.get(record.status, "fmi2OK")
    text = f"[{record.category}] {record.message}" if record.category else record.message
    parts, offset = [CDR_HEADER], 0
    for kind, value in (
        ("iI", (t_ns // 1_000_000_000, t_ns % 1_000_000_000)),
        ("B", (LOG_LEVELS.get(status, 20),)),
        ("s", unit),
        ("s", text),
        ("s", ""),
        ("s", ""),
        ("I", (0,)),
    ):
        if kind == "s":
            value = value.encode("utf-8") + b"\0"
            head = len(value).to_bytes(4, "little")
            pad = -offset % 4
            parts += [b"\0" * pad, head, value]
            offset += pad + 4 + len(value)
            continue
        size = struct.calcsize("<" + kind[0])
        pad = -offset % size
        data = struct.pack("<" + kind, *value)
        parts += [b"\0" * pad, data]
        offset += pad + len(data)
    return b"".join(parts)


def _record_views(block: np.ndarray) -> list[memoryview]:
    """The rows of a (rows, size) uint8 block as memoryviews (bytes-like, no copies)."""
    size, view = block.shape[1], memoryview(block.reshape(-1))
    return [view[k * size : (k + 1) * size] for k in range(len(block))]


def _field_units(description, fields: dict[str, list[str]]) -> dict[str, str]:
    """field -> the physical unit its FMI variables share, for readers and plots; '' when
    they declare none, and when an array's elements declare different units (no one unit is
    the field's)."""
    declared = {
        f: {description.variables[n].unit or "" for n in names} for f, names in fields.items()
    }
    return {f: units.pop() if len(units) == 1 else "" for f, units in declared.items()}


class RecordingBusyError(RuntimeError):
    """Another run is writing the same recording."""


def claim_partial(partial: Path):
    """``partial`` opened for writing under an exclusive lock (RecordingBusyError when another
    process holds it); truncated only once the lock is held."""
    partial.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(partial, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise RecordingBusyError(
            f"{partial.with_suffix('')}: another run is writing this "
            f"recording now ({partial} is locked)"
        ) from None
    os.ftruncate(fd, 0)
    return os.fdopen(fd, "wb")


def _copied(batch):
    """A batch whose arrays are the recorder's own (the loop reuses its arrays)."""
    return dataclasses.replace(
        batch,
        t_start_ns=batch.t_start_ns.copy(),
        reported=batch.reported.copy(),
        snapshots=batch.snapshots.copy(),
    )


class McapRecorder(Observer):
    """Observer that writes every unit's outputs to an MCAP file (claimed at creation)."""

    # native batches waiting for the writer thread, at most (each at most the loop's
    # Simulation.BATCH_BYTES of snapshots; a SIGKILL loses those in the queue)
    QUEUE_BATCHES = 2
    works_behind = True  # the writer thread encodes a batch after on_batch returns
    TRIM_EVERY_S = 1.0  # the writer thread gives freed heap memory back at most this often

    def __init__(
        self,
        path: str | Path,
        decimation: dict[str, int] | None = None,
        extra_channels=None,
        mirror=None,
        log_epoch_ns: int = 0,
    ):
        self.path = Path(path)
        self.partial = self.path.with_name(self.path.name + ".part")
        self.decimation = decimation or {}
        self.extra = extra_channels  # e.g. viewer channels: an object with on_start/on_output
        self.mirror = mirror  # wraps the writer: also sends every record elsewhere (--live)
        self._events = None  # /events: changes applied while running (master.steering)
        self.log_epoch_ns = int(log_epoch_ns)  # log times = this + simulated time
        self._stream = None
        self._writer: McapWriter | None = None
        self._channels: dict[str, tuple[int, ChannelLayout]] = {}
        self._count: dict[str, int] = {}
        self._units: dict = {}
        self._log_channel: int | None = None
        self.logged: list = []  # (unit, LogRecord) of every FMU log message written
        self.messages = 0
        self.wall_start = datetime.now(timezone.utc)
        self._queue: WriterThread | None = None  # the writer thread, from on_start
        self.drain_s = 0.0  # wall time the run waited at its end for the queue to run empty
        self._stream = claim_partial(self.partial)

    @property
    def started(self) -> bool:
        return self._writer is not None

    def discard(self) -> None:
        """Give up the recording: its .part file is removed (the run never started, or the
        file cannot be written, e.g. on a full disk, and would stay unreadable)."""
        if self._queue is not None:
            self._queue.close(cancel=True)
            self._queue = None
        if self._writer is not None:
            self._writer.abandon()
            self._writer = None
        if self._stream is not None and not self._stream.closed:
            self.partial.unlink(missing_ok=True)
            try:
                self._stream.close()
            except OSError:  # its buffer cannot be flushed (the disk is full): no matter
                pass

    # ---- observer interface ---------------------------------------------------------------

    def on_start(self, sim) -> None:
        # zstd's fast level -3: simulated doubles barely compress (paper_ctc_model's 5.4 MB of
        # messages: 3.57 MB at zstd's default level 3, 3.77 MB at -3), and -3 takes a quarter
        # of level 3's time, which on a busy machine comes out of the stepping loop's
        self._writer = McapWriter(
            self._stream,
            compression="zstd",
            chunk_size=1 << 20,
            time_offset_ns=self.log_epoch_ns,
            zstd_level=ZSTD_LEVEL,
        )
        self._writer.start(profile="ros2", library="robot-cosim master")  # ROS 2 tools read it
        if self.mirror is not None:
            self._writer = self.mirror(self._writer)
        scenario = sim.system.scenario
        self._write_start_metadata(sim)
        self._writer.add_attachment(
            create_time=time.time_ns(),
            log_time=0,
            name=scenario.path.name,
            media_type="application/yaml",
            data=scenario.text.encode(),
        )
        self._units = sim.units
        for name, unit in sim.units.items():
            desc = sim.system.descriptions[name]
            if not unit.output_names and not unit.string_output_names:
                continue  # a unit without outputs has nothing to record
            layout = channel_layout(
                unit.output_names,
                [desc.variables[n].info for n in unit.output_names],
                unit.string_output_names,
                [desc.variables[n].info for n in unit.string_output_names],
                desc.fmi_version,
            )
            schema_id = self._writer.register_schema(
                name=f"cosim/msg/{field_name(sim.system.descriptions[name].model_name).title()}".replace(
                    "_", ""
                ),
                encoding="ros2msg",
                data=layout.schema.encode(),
            )
            metadata = {
                "fields": json.dumps(layout.fields),
                "units": json.dumps(_field_units(desc, layout.fields)),
                "guid": desc.guid,
                "step": repr(sim.system.steps_ns[name] / 1e9),
                "decimation": str(self.decimation.get(name, 1)),
            }
            if desc.fmi_version == 3:  # FMI 3.0 arrays: their dimensions (row-major fields)
                metadata["dimensions"] = json.dumps(
                    {
                        f: list(desc.variables[n[0]].shape)
                        for f, n in layout.fields.items()
                        if desc.variables[n[0]].shape
                    }
                )
            channel_id = self._writer.register_channel(
                topic=f"/{name}", message_encoding="cdr", schema_id=schema_id, metadata=metadata
            )
            self._channels[name] = (channel_id, layout)
        self._count = {name: 0 for name in sim.units}
        if self.extra is not None:
            self.extra.on_start(sim, self._writer)
        self._queue = WriterThread(
            self.QUEUE_BATCHES, name="cosim-recorder", trim_every_s=self.TRIM_EVERY_S
        )

    def drain(self) -> None:
        """Wait until the writer thread has written every batch handed over; raises what
        writing one raised (an OSError: the disk is full)."""
        if self._queue is not None:
            start = time.perf_counter()
            try:
                self._queue.drain()
            finally:
                self.drain_s += time.perf_counter() - start

    def on_output(self, unit: str, t_ns: int, outputs: np.ndarray) -> None:
        if not self._queue.idle:  # after the batches before it, the writer thread idle
            self._queue.drain()
        self._write_output(unit, t_ns, outputs)

    def _write_output(self, unit: str, t_ns: int, outputs: np.ndarray) -> None:
        count = self._count[unit]
        self._count[unit] = count + 1
        if self.extra is not None:
            self.extra.on_output(unit, t_ns, outputs)
        if count % self.decimation.get(unit, 1) or unit not in self._channels:
            return
        channel_id, layout = self._channels[unit]
        data = (
            CDR_HEADER + outputs[layout.order].tobytes()
            if layout.only_real
            else layout.encode(outputs, self._units[unit].string_outputs)
        )
        self._writer.add_message(channel_id, log_time=t_ns, publish_time=t_ns, data=data)
        self.messages += 1

    # ---- the FMUs' log messages ---------------------------------------------------------------

    def _write_logs(self) -> None:
        """Every FMU log message not written yet, on ``/log`` (rcl_interfaces/msg/Log, CDR:
        the FMU's status as the level, the instance as the name, ``[category] message``),
        stamped with the unit's time when it logged; the channel is made with the first.
        Written when the run ends, so both stepping loops write them at the same place."""
        for name, unit in self._units.items():
            records, unit.log = unit.log, []
            for record in records:
                if self._log_channel is None:
                    schema = self._writer.register_schema(
                        name="rcl_interfaces/msg/Log", encoding="ros2msg", data=LOG_SCHEMA.encode()
                    )
                    self._log_channel = self._writer.register_channel(
                        topic=LOG_TOPIC,
                        message_encoding="cdr",
                        schema_id=schema,
                        metadata={"levels": json.dumps(LOG_LEVELS)},
                    )
                t_ns = max(0, int(round(record.t * 1e9)))
                self._writer.add_message(
                    self._log_channel,
                    log_time=t_ns,
                    publish_time=t_ns,
                    data=encode_log(t_ns, name, record),
                )
                self.logged.append((name, record))

    def on_batch(self, batch) -> None:
        """A :class:`master.schedule.Batch`, copied, for the writer thread."""
        self._queue.put(self._write_batch, _copied(batch))

    def _write_batch(self, batch) -> None:
        """The same messages, in the same order, as ``on_output`` per output, encoded in
        numpy per unit and written in one go (the writer thread)."""
        extra_batch = getattr(self.extra, "on_batch", None)
        if self.extra is not None and extra_batch is None:  # a hook that only knows on_output
            for unit, t_ns, outputs in batch.records():
                self._write_output(unit, t_ns, outputs)
            return
        n_units, n_rows = len(batch.order), len(batch.t_start_ns)
        extra = sorted(
            extra_batch(batch) if extra_batch is not None else [],
            key=lambda m: (m[0], batch.order.index(m[1])),
        )  # stable: step order
        kept = {}  # unit -> the rows it records (decimated)
        for position, unit in enumerate(batch.order):
            rows = np.flatnonzero(batch.reported[:, position])
            count, every = self._count[unit], self.decimation.get(unit, 1)
            self._count[unit] = count + len(rows)
            if every > 1:
                rows = rows[(count + np.arange(len(rows))) % every == 0]
            if len(rows) and unit in self._channels:
                kept[unit] = rows
        if not kept and not extra:
            return
        # the messages in file order: a step's hook messages, then the unit's own
        keys = [
            np.array(
                [2 * (row * n_units + batch.order.index(unit)) for row, unit, *_ in extra],
                dtype=np.int64,
            )
        ]
        channels = [np.array([m[2] for m in extra], dtype=np.int64)]
        times = [np.array([m[3] for m in extra], dtype=np.int64)]
        extra_records = [
            message_record(channel_id, t_ns, data) for _, _, channel_id, t_ns, data in extra
        ]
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
        data = (
            self._regular_records(batch, kept, extra, extra_records)
            if regular
            else self._any_records(batch, kept, extra_records, order)
        )
        self._writer.add_records(
            np.concatenate(channels)[order],
            np.concatenate(times)[order],
            np.concatenate(sizes)[order],
            data,
        )

    def _record_size(self, unit: str) -> int:
        return MESSAGE_HEAD_SIZE + len(CDR_HEADER) + self._channels[unit][1].fixed_size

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
                cdr_records(
                    self._channels[unit][0],
                    batch.times(unit, rows),
                    self._unit_values(batch, unit, rows),
                    out=block[:, column[position] : column[position + 1]],
                    segments=self._channels[unit][1].segments,
                )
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
                records += _record_views(
                    cdr_records(
                        self._channels[unit][0],
                        batch.times(unit, rows),
                        self._unit_values(batch, unit, rows),
                        segments=self._channels[unit][1].segments,
                    )
                )
        return b"".join([records[i] for i in order.tolist()])

    def on_progress(self, t_ns: int) -> None:
        pass

    def on_change(self, t_ns: int, unit: str, var: str, value) -> None:
        self._queue.put(self._write_change, t_ns, unit, var, value)

    def _write_change(self, t_ns: int, unit: str, var: str, value) -> None:
        from master.steering import EventsChannel

        if self._events is None:
            self._events = EventsChannel(self._writer)
        self._events.write(t_ns, unit, var, value)
        self.messages += 1

    def on_finish(self, sim, error: BaseException | None) -> None:
        if self._writer is None:
            return
        try:
            self.drain()
        except OSError:
            raise
        except Exception as exc:  # noqa: BLE001 - a bug in writing a batch: the run failed
            error = error or exc
        self._queue.close()
        self._queue = None
        self._write_logs()
        for name, notes in getattr(sim, "notes", {}).items():  # e.g. realtime statistics
            self._writer.add_metadata(name, notes)
        timing = sim.timing
        status = {
            "status": "ok" if error is None else "failed",
            "reason": getattr(sim, "end_reason", "") if error is None else str(error),
            "failed_unit": getattr(error, "unit", None) or "",
            "failed_time_s": "" if getattr(error, "t", None) is None else repr(error.t),
            "failed_variable": getattr(error, "variable", None) or "",
            "simulated_s": repr(sim.t_ns / 1e9),
            "wall_loop_s": repr(timing.wall_loop_s),
            "wall_per_unit_s": json.dumps(timing.per_unit_s),
            "wall_do_step_s": json.dumps(timing.do_step_s),
            "fmi_calls": str(timing.calls),
            "messages": str(self.messages),
        }
        self._writer.add_metadata("run", status)
        self._writer.finish()
        self._stream.flush()
        self.partial.replace(self.path)  # still locked: no other run can claim it meanwhile
        self._stream.close()
        self._writer = None

    # ---- metadata -----------------------------------------------------------------------------

    def _write_start_metadata(self, sim) -> None:
        system = sim.system
        scenario = system.scenario
        resolved = scenario.model.model_dump(mode="json")
        self._writer.add_metadata(
            "scenario",
            {
                "name": scenario.model.name,
                "file": str(scenario.path),
                "resolved_json": json.dumps(resolved),
                "overrides": json.dumps(scenario.overrides),
                "order": json.dumps(system.order),
                "base_step_s": repr(system.base_ns / 1e9),
            },
        )
        self._writer.add_metadata(
            "fmus", {name: json.dumps(d.metadata()) for name, d in system.descriptions.items()}
        )
        import fmpy
        import mcap

        self._writer.add_metadata(
            "versions",
            {
                "python": platform.python_version(),
                "fmpy": fmpy.__version__,
                "mcap": getattr(mcap, "__version__", "?"),
                "numpy": np.__version__,
                "platform": platform.platform(),
            },
        )
        self._writer.add_metadata("wall_clock", {"start_utc": self.wall_start.isoformat()})
