"""Changes made while a run goes (a live client's settings), recorded and replayed.

- What may be changed: what a scenario's events may set - a unit's inputs that no connection
  feeds, and its tunable parameters (:func:`settable`).
- Each applied change is one message on the recording's ``/events`` channel (registered at the
  first change, so a run without changes records exactly what it did before): log time = the
  base step before which it was applied; ROS 2 CDR ``cosim/msg/Event`` with the target
  ``unit.var``, the value as JSON text (floats round-trip exactly) and as a number.
- :class:`Replay` reads them back (``cosim run --events-from RUN.mcap``) as an observer whose
  changes are due at the same steps, so the run, and its recording, repeat to the last bit.
"""

from __future__ import annotations

import json
import math
import struct
from dataclasses import dataclass
from pathlib import Path

from master.fmi_types import FLOATS, INTEGERS
from master.manipulator import Manipulator
from master.ros2msg import CDR_HEADER
from master.system import range_problem, value_type_problem

EVENTS_TOPIC = "/events"
EVENT_SCHEMA_NAME = "cosim/msg/Event"
EVENT_SCHEMA = "string target\nstring value\nfloat64 number\n"


@dataclass(frozen=True)
class Settable:
    unit: str
    var: str
    type: str  # FMI type: FMI 2.0's Real, Integer, Boolean, String, Enumeration, or FMI 3.0's
    kind: str  # "input" or "parameter"
    start: object  # the value the run starts with
    variable: object = None  # the FMU's variable (master.fmu.Variable): its range

    @property
    def target(self) -> str:
        return f"{self.unit}.{self.var}"


def _typed(type_: str, text) -> object:
    if type_ in FLOATS:
        return float(text)
    if type_ in INTEGERS:
        return int(text)
    if type_ == "Boolean":
        return text if isinstance(text, bool) else str(text).lower() in ("1", "true")
    return str(text)


def settable(system) -> dict[str, Settable]:
    """``unit.var`` -> what a change may set: unconnected inputs and tunable parameters, with
    the values the scenario starts them at; not an FMI 3.0 Binary, whose bytes a change (a
    number, true/false or text: the /events message) cannot carry. (Clocks are not variables
    here: master.fmi3_variables keeps them apart.)"""
    fed = {(link.dst_unit, link.dst_var) for link in system.links}
    out = {}
    for unit, desc in system.descriptions.items():
        for var in desc.variables.values():
            if var.type == "Binary":
                continue
            if var.causality == "input" and (unit, var.name) not in fed:
                kind = "input"
                start = system.input_values.get(unit, {}).get(var.name, var.start)
            elif var.causality == "parameter" and var.variability == "tunable":
                kind = "parameter"
                start = system.parameters.get(unit, {}).get(var.name, var.start)
            else:
                continue
            if start is None:
                start = 0.0 if var.type in FLOATS else ""
            out[f"{unit}.{var.name}"] = Settable(
                unit, var.name, var.type, kind, _typed(var.type, start), var
            )
    return out


def check_change(targets: dict[str, Settable], target: str, value) -> tuple[str, str, object]:
    """(unit, var, value of the variable's type) of a requested change; ValueError saying
    what was expected."""
    if target not in targets:
        raise ValueError(
            f"{target!r} cannot be set while running: expected an unconnected "
            "input or a tunable parameter as unit.variable"
        )
    item = targets[target]
    if item.type in FLOATS:
        if (
            isinstance(value, bool)
            or not isinstance(value, (int, float))
            or not math.isfinite(value)
        ):
            raise ValueError(f"{target}: expected a finite number, got {value!r}")
        value = float(value)
    elif item.type in INTEGERS:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or value != int(value):
            raise ValueError(f"{target}: expected an integer, got {value!r}")
        value = int(value)
    elif item.type == "Boolean":
        if not isinstance(value, bool):
            raise ValueError(f"{target}: expected true or false, got {value!r}")
    else:
        value = str(value)
    variable = item.variable
    if variable is not None:
        problem = value_type_problem(item.type, value, variable.fmi) or range_problem(
            variable, value
        )
        if problem:
            raise ValueError(f"{target}: {problem}")
    return item.unit, item.var, value


# ---- the /events channel ------------------------------------------------------------------------


def _cdr_string(text: str, offset: int) -> tuple[bytes, int]:
    data = text.encode() + b"\0"
    pad = b"\0" * (-offset % 4)
    return pad + struct.pack("<I", len(data)) + data, offset + len(pad) + 4 + len(data)


def encode_event(target: str, value) -> bytes:
    """``cosim/msg/Event`` as CDR."""
    first, offset = _cdr_string(target, 0)
    second, offset = _cdr_string(json.dumps(value), offset)
    number = float(value) if isinstance(value, (int, float)) else math.nan
    pad = b"\0" * (-offset % 8)
    return CDR_HEADER + first + second + pad + struct.pack("<d", number)


def decode_event(data: bytes) -> tuple[str, object]:
    """(target, value) of a ``cosim/msg/Event`` CDR message."""
    body, offset, texts = data[len(CDR_HEADER) :], 0, []
    for _ in range(2):
        offset += -offset % 4
        (size,) = struct.unpack_from("<I", body, offset)
        texts.append(body[offset + 4 : offset + 4 + size - 1].decode())
        offset += 4 + size
    return texts[0], json.loads(texts[1])


class EventsChannel:
    """Writes applied changes to ``/events`` of an MCAP writer (channel made at the first)."""

    def __init__(self, writer):
        self.writer = writer  # it adds the run's epoch to the log times
        self.channel_id: int | None = None

    def write(self, t_ns: int, unit: str, var: str, value) -> None:
        if self.channel_id is None:
            schema = self.writer.register_schema(
                name=EVENT_SCHEMA_NAME, encoding="ros2msg", data=EVENT_SCHEMA.encode()
            )
            self.channel_id = self.writer.register_channel(
                topic=EVENTS_TOPIC,
                message_encoding="cdr",
                schema_id=schema,
                metadata={
                    "what": "changes applied while the run went, before the base step "
                    "at the log time"
                },
            )
        self.writer.add_message(
            self.channel_id,
            log_time=t_ns,
            publish_time=t_ns,
            data=encode_event(f"{unit}.{var}", value),
        )


class EventsFileError(ValueError):
    """A recording's /events cannot be replayed."""


def read_events(path: str | Path) -> list[tuple[int, str, object]]:
    """(simulated time ns, target, value) of every ``/events`` message of a recording, in
    order (log time less the run's epoch, ``log_epoch_ns`` of the channel)."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    events = []
    try:
        with open(path, "rb") as stream:
            reader = make_reader(stream)
            for _, channel, message in reader.iter_messages(
                topics=[EVENTS_TOPIC], log_time_order=False
            ):
                target, value = decode_event(message.data)
                epoch = int(channel.metadata.get("log_epoch_ns", 0))
                events.append((message.log_time - epoch, target, value))
    except OSError as exc:
        raise EventsFileError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except (McapError, struct.error, UnicodeDecodeError, ValueError) as exc:
        raise EventsFileError(f"{path}: not a readable recording with /events: {exc}") from None
    return events


class Replay(Manipulator):
    """Applies a recording's changes again at the same base steps."""

    def __init__(self, events: list[tuple[int, str, str, object]]):
        self.events = list(events)  # (t_ns, unit, var, value), time order

    def change_times(self) -> list[int]:
        return sorted({e[0] for e in self.events})

    def changes(self, t_ns: int) -> list[tuple[str, str, object]]:
        return [(unit, var, value) for when, unit, var, value in self.events if when == t_ns]


def replay_from(path: str | Path, system) -> Replay:
    """The changes recorded in ``path``, checked against ``system``; EventsFileError."""
    targets = settable(system)
    events = []
    for t_ns, target, value in read_events(path):
        try:
            unit, var, value = check_change(targets, target, value)
        except ValueError as exc:
            raise EventsFileError(f"{path}: /events at t = {t_ns / 1e9:.9g} s: {exc}") from None
        t = t_ns
        if t < 0 or t % system.base_ns:
            raise EventsFileError(
                f"{path}: /events at t = {t / 1e9:.9g} s: not a base step "
                f"of this scenario (base step {system.base_ns / 1e9:g} s)"
            )
        events.append((t, unit, var, value))
    return Replay(events)
