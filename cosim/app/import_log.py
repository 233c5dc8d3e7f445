"""``cosim import``: a robot's log as a recording of the project's MCAP contract, so that
``cosim compare``, ``plot``, ``export``, ``identify`` and the viewers read it unchanged.

The measured signals go to the channels and names the twin records them under:

| log | channel | field (FMI names) |
|---|---|---|
| joint positions | ``/mechanics`` | ``q`` (``q[1..6]``), rad |
| joint velocities (optional) | ``/mechanics`` | ``qd``, rad/s |
| joint efforts (optional) | ``/drivetrain`` | ``tau_j``, N m (the torque on the joint) |
| motor currents (optional) | ``/drives`` | ``i_q``, A |

Sources: a CSV or Parquet table (a time column and named columns; a mapping file or flags
say which column is what and in which unit), or a ROS 2 bag stored as MCAP:
``sensor_msgs/msg/JointState`` (position, velocity, effort per joint, by name) and
optionally a second topic of motor currents or efforts (``sensor_msgs/msg/JointState`` whose
effort field holds them, or ``std_msgs/msg/Float64MultiArray``), sampled onto the joint
states' times (linear interpolation inside their span).

Every input is checked before anything is written: a table's header (no column twice), at
least MIN_SAMPLES samples, finite values, times that increase by at least a nanosecond (the
recording's times are whole nanoseconds) and span at most MAX_SPAN_NS (what 64-bit nanoseconds
hold); a bag's JointState arrays as long as its names. The recording is written under a
temporary name and renamed when whole (support.atomic): a failure leaves nothing.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from master.cli import EXIT_OK, EXIT_USAGE

N = 6
MIN_SAMPLES = 2  # a recording's step is the spacing of its samples: one sample has none
MAX_SPAN_NS = 2**63 - 1  # log times are int64 nanoseconds: about 292 years
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
UNITS = {  # quantity -> unit -> factor to SI
    "position": {"rad": 1.0, "deg": np.pi / 180.0},
    "velocity": {"rad/s": 1.0, "deg/s": np.pi / 180.0},
    "effort": {"N.m": 1.0, "N*m": 1.0, "Nm": 1.0, "mN.m": 1e-3},
    "current": {"A": 1.0, "mA": 1e-3},
}
TARGET = {
    "position": ("mechanics", "q", "rad"),
    "velocity": ("mechanics", "qd", "rad/s"),
    "effort": ("drivetrain", "tau_j", "N.m"),
    "current": ("drives", "i_q", "A"),
}


class ImportError_(ValueError):
    """A log that cannot be imported; the message names the file and the row or message."""


@dataclass
class Signals:
    """The imported log: times (s) and per quantity a (T, 6) array in SI units."""

    t: np.ndarray
    values: dict[str, np.ndarray] = field(default_factory=dict)
    source: str = ""


# ---- tables (CSV, Parquet) ------------------------------------------------------------------


@dataclass
class Mapping:
    time: str = "t"
    time_unit: str = "s"
    columns: dict[str, list[str]] = field(default_factory=dict)  # quantity -> 6 columns
    units: dict[str, str] = field(default_factory=dict)


def load_mapping(path: Path) -> Mapping:
    """A mapping file: ``time: {column, unit}`` and per quantity ``{columns: [6], unit}``."""
    from support.yamlsource import YamlSourceError, load_yaml

    try:
        _, data = load_yaml(path)
    except YamlSourceError as exc:
        raise ImportError_(str(exc)) from None
    if not isinstance(data, dict):
        raise ImportError_(
            f"{path}: expected a mapping of time, {', '.join(UNITS)}; got {type(data).__name__}"
        )
    mapping = Mapping()
    for key, value in data.items():
        if key == "time":
            if not isinstance(value, dict) or "column" not in value:
                raise ImportError_(f"{path}: time: expected {{column: NAME, unit: s|ms|us|ns}}")
            mapping.time, mapping.time_unit = str(value["column"]), str(value.get("unit", "s"))
        elif key in UNITS:
            if not isinstance(value, dict) or not isinstance(value.get("columns"), list):
                raise ImportError_(f"{path}: {key}: expected {{columns: [6 names], unit: ...}}")
            mapping.columns[key] = [str(c) for c in value["columns"]]
            mapping.units[key] = str(value.get("unit", next(iter(UNITS[key]))))
        else:
            raise ImportError_(f"{path}: {key}: unknown key; expected time, {', '.join(UNITS)}")
    return mapping


def _check_mapping(source: Path, mapping: Mapping) -> None:
    if mapping.time_unit not in TIME_UNITS:
        raise ImportError_(
            f"{source}: time unit {mapping.time_unit!r} unknown; expected one "
            f"of {', '.join(TIME_UNITS)}"
        )
    if "position" not in mapping.columns:
        raise ImportError_(
            f"{source}: no joint position columns given (--position or the "
            "mapping's position: columns)"
        )
    for quantity, names in mapping.columns.items():
        if len(names) != N:
            raise ImportError_(f"{source}: {quantity}: expected {N} columns, got {len(names)}")
        unit = mapping.units[quantity]
        if unit not in UNITS[quantity]:
            raise ImportError_(
                f"{source}: {quantity}: unit {unit!r} unknown; expected one of "
                f"{', '.join(UNITS[quantity])}"
            )


def read_table(source: Path, mapping: Mapping) -> Signals:
    """A CSV or Parquet log, checked: every named column present, every value finite, time
    strictly increasing (errors name the row: data rows count from 1, after the header)."""
    _check_mapping(source, mapping)
    table = _table_columns(source)
    needed = [mapping.time] + [c for names in mapping.columns.values() for c in names]
    missing = [c for c in needed if c not in table]
    if missing:
        raise ImportError_(
            f"{source}: missing column(s) {', '.join(missing)}; the file has {', '.join(table)}"
        )
    t = _finite(source, mapping.time, table[mapping.time]) * TIME_UNITS[mapping.time_unit]
    check_times(source, t, "row")
    signals = Signals(t - t[0], source=str(source))
    for quantity, names in mapping.columns.items():
        factor = UNITS[quantity][mapping.units[quantity]]
        signals.values[quantity] = (
            np.column_stack([_finite(source, c, table[c]) for c in names]) * factor
        )
    return signals


def _first_not_after(t: np.ndarray) -> int | None:
    """The index of the first time not after the one before it, or None."""
    bad = np.flatnonzero(np.diff(t) <= 0)
    return int(bad[0]) + 1 if bad.size else None


def check_times(source, t: np.ndarray, what: str, numbers=None) -> None:
    """Sample times (s) a recording can hold: at least MIN_SAMPLES, each at least 1 ns after
    the one before, spanning at most MAX_SPAN_NS ns (``what`` and ``numbers``: how an error
    names a sample, "row" and 1, 2, ... by default, or "message" and the messages' numbers)."""
    numbers = range(1, len(t) + 1) if numbers is None else numbers
    if len(t) < MIN_SAMPLES:
        raise ImportError_(
            f"{source}: {len(t)} sample(s); a recording needs at least "
            f"{MIN_SAMPLES} (it has a step between samples)"
        )
    k = _first_not_after(t)
    if k is not None:
        raise ImportError_(
            f"{source}: {what} {numbers[k]}: time {t[k]:.9g} s does not "
            f"increase (previous {what} {t[k - 1]:.9g} s)"
        )
    span = float(t[-1] - t[0])
    if not span * 1e9 <= MAX_SPAN_NS:  # Python compares a float and an int exactly
        raise ImportError_(
            f"{source}: the times span {span!r} s; a recording holds at most "
            f"{MAX_SPAN_NS // 10**9}.{MAX_SPAN_NS % 10**9:09d} s (64-bit nanoseconds): is the time "
            "unit right?"
        )
    k = _first_not_after(np.round((t - t[0]) * 1e9))
    if k is not None:
        raise ImportError_(
            f"{source}: {what} {numbers[k]}: time {t[k]:.12g} s is within a "
            f"nanosecond of the previous {what}'s {t[k - 1]:.12g} s (a recording's "
            "times are whole nanoseconds)"
        )


def _finite(source: Path, column: str, values: np.ndarray) -> np.ndarray:
    try:
        values = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        values = np.array([_number(v) for v in values])
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        raise ImportError_(
            f"{source}: row {bad[0] + 1}: column {column}: value is not a finite number"
        )
    return values


def _number(value) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return float("nan")


def _table_columns(source: Path) -> dict[str, np.ndarray]:
    import pyarrow as pa

    try:
        if source.suffix.lower() == ".parquet":
            import pyarrow.parquet as pq

            _unique_names(source, pq.read_schema(source).names)
            table = pq.read_table(source)
        else:
            import pyarrow.csv as pcsv

            table = pcsv.read_csv(source)
        names = table.column_names
    except (OSError, pa.ArrowException, UnicodeDecodeError) as exc:  # the reason's first
        lines = str(exc).strip().splitlines()  # line (the rest: a schema)
        reason = lines[0] if lines else type(exc).__name__
        raise ImportError_(f"{source}: cannot read the table: {reason}") from None
    _unique_names(source, names)
    return {name: table.column(k).to_numpy(zero_copy_only=False) for k, name in enumerate(names)}


def _unique_names(source: Path, names: list[str]) -> None:
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ImportError_(
            f"{source}: column(s) {', '.join(map(repr, twice))} appear more than once in the header"
        )


# ---- ROS 2 bags (MCAP) ----------------------------------------------------------------------


def read_ros2_bag(
    source: Path,
    joints: list[str] | None,
    joint_topic: str,
    extra_topic: str | None,
    extra_quantity: str,
) -> Signals:
    """JointState messages of ``joint_topic`` (positions, velocities and efforts of the named
    joints, in that order; default: the first message's names) and optionally the motor
    currents or efforts of ``extra_topic``, decoded by mcap's ROS 2 decoder."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    try:
        handle = source.open("rb")
    except OSError as exc:
        raise ImportError_(f"{source}: cannot read: {exc.strerror}") from None
    rows: dict[str, list] = {joint_topic: [], extra_topic: []}
    with handle:
        try:
            reader = make_reader(handle, decoder_factories=[DecoderFactory()])
            topics = [joint_topic] + ([extra_topic] if extra_topic else [])
            for index, (schema, channel, message, ros) in enumerate(
                reader.iter_decoded_messages(topics=topics)
            ):
                rows[channel.topic].append((index, message.log_time, schema.name, ros))
        except Exception as exc:  # noqa: BLE001 - any parser failure of a foreign file
            raise ImportError_(
                f"{source}: not a readable ROS 2 MCAP bag ({type(exc).__name__}: {exc})"
            ) from None
    if not rows[joint_topic]:
        raise ImportError_(f"{source}: no messages on {joint_topic}")
    signals = _joint_states(source, rows[joint_topic], joints)
    if extra_topic:
        if not rows[extra_topic]:
            raise ImportError_(f"{source}: no messages on {extra_topic}")
        t_extra, values = _extra(source, rows[extra_topic], joints or signals.source.split(","))
        inside = (signals.t + signals.t0 >= t_extra[0] - 1e-12) & (
            signals.t + signals.t0 <= t_extra[-1] + 1e-12
        )
        if not inside.all():
            raise ImportError_(
                f"{source}: {extra_topic} covers {t_extra[0]:.6g} .. "
                f"{t_extra[-1]:.6g} s, the joint states "
                f"{signals.t[0] + signals.t0:.6g} .. "
                f"{signals.t[-1] + signals.t0:.6g} s"
            )
        signals.values[extra_quantity] = np.column_stack(
            [np.interp(signals.t + signals.t0, t_extra, values[:, j]) for j in range(N)]
        )
    signals.source = str(source)
    return signals


def _joint_states(source: Path, rows, joints) -> Signals:
    names = joints or list(rows[0][3].name)
    if len(names) != N:
        raise ImportError_(
            f"{source}: message {rows[0][0]}: expected {N} joints, got "
            f"{len(names)} ({', '.join(names)}); name them with --joints"
        )
    t, data = [], {"position": [], "velocity": [], "effort": []}
    for index, log_time, schema, msg in rows:
        if schema != "sensor_msgs/msg/JointState":
            raise ImportError_(
                f"{source}: message {index}: type {schema}, expected sensor_msgs/msg/JointState"
            )
        where = {n: k for k, n in enumerate(msg.name)}
        _check_lengths(source, index, msg, ("position", "velocity", "effort"))
        missing = [n for n in names if n not in where]
        if missing:
            raise ImportError_(f"{source}: message {index}: joint(s) {', '.join(missing)} missing")
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        t.append(stamp if stamp > 0 else log_time * 1e-9)
        for key in data:
            values = list(getattr(msg, key))
            if values:
                if len(data[key]) != len(t) - 1:
                    raise ImportError_(
                        f"{source}: message {index}: {key} given (earlier messages had none)"
                    )
                row = [values[where[n]] for n in names]
                if not np.all(np.isfinite(row)):
                    raise ImportError_(f"{source}: message {index}: {key} is not finite")
                data[key].append(row)
            elif data[key]:
                raise ImportError_(
                    f"{source}: message {index}: {key} missing (earlier messages had it)"
                )
    t = np.array(t)
    check_times(source, t, "message", [r[0] for r in rows])
    if not data["position"]:
        raise ImportError_(f"{source}: the joint states carry no positions")
    signals = Signals(t - t[0], source=",".join(names))
    signals.t0 = t[0]
    for key, values in data.items():
        if values:
            signals.values[key] = np.array(values)
    return signals


def _check_lengths(source: Path, index: int, msg, fields) -> None:
    """A JointState's arrays that are given hold one value per name."""
    for key in fields:
        count = len(getattr(msg, key))
        if count and count != len(msg.name):
            raise ImportError_(
                f"{source}: message {index}: {count} {key} value(s) for {len(msg.name)} joint names"
            )


def _extra(source: Path, rows, names) -> tuple[np.ndarray, np.ndarray]:
    t, values = [], []
    for index, log_time, schema, msg in rows:
        if schema == "sensor_msgs/msg/JointState":
            where = {n: k for k, n in enumerate(msg.name)}
            _check_lengths(source, index, msg, ("effort",))
            if any(n not in where for n in names) or not msg.effort:
                raise ImportError_(
                    f"{source}: message {index}: expected efforts of {', '.join(names)}"
                )
            row = [msg.effort[where[n]] for n in names]
            stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        elif schema == "std_msgs/msg/Float64MultiArray":
            row, stamp = list(msg.data), 0.0
            if len(row) != N:
                raise ImportError_(
                    f"{source}: message {index}: expected {N} values, got {len(row)}"
                )
        else:
            raise ImportError_(
                f"{source}: message {index}: type {schema}, expected "
                "sensor_msgs/msg/JointState or std_msgs/msg/Float64MultiArray"
            )
        if not np.all(np.isfinite(row)):
            raise ImportError_(f"{source}: message {index}: value is not finite")
        t.append(stamp if stamp > 0 else log_time * 1e-9)
        values.append(row)
    t = np.array(t)
    check_times(source, t, "message", [r[0] for r in rows])
    return t, np.array(values)


# ---- the recording ----------------------------------------------------------------------------


def write_recording(signals: Signals, out: Path, command: str) -> list[str]:
    """The signals as unit channels (module docstring), one message per sample."""
    from master.mcap_writer import McapWriter
    from master.recorder import cdr_records

    channels: dict[str, list[tuple[str, str, np.ndarray]]] = {}
    for quantity, values in signals.values.items():
        unit, base, si = TARGET[quantity]
        channels.setdefault(unit, []).append((base, si, values))
    from support.atomic import atomic_path

    t_ns = np.round(signals.t * 1e9).astype(np.int64)
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as partial, open(partial, "wb") as stream:
        writer = McapWriter(stream, compression="zstd", chunk_size=1 << 20)
        writer.start(profile="ros2", library="robot-cosim import")  # ROS 2 tools read it
        writer.add_metadata(
            "scenario", {"name": out.stem, "imported_from": signals.source, "command": command}
        )
        for unit, members in channels.items():
            schema = "".join(f"float64[{N}] {base}\n" for base, _, _ in members)
            fields = {base: [f"{base}[{k + 1}]" for k in range(N)] for base, _, _ in members}
            schema_id = writer.register_schema(
                name=f"cosim/msg/{unit.title()}", encoding="ros2msg", data=schema.encode()
            )
            channel_id = writer.register_channel(
                topic=f"/{unit}",
                message_encoding="cdr",
                schema_id=schema_id,
                metadata={
                    "fields": json.dumps(fields),
                    "units": json.dumps({base: si for base, si, _ in members}),
                    "guid": "",
                    "step": repr(float(np.median(np.diff(signals.t)))),
                    "decimation": "1",
                    "imported": "true",
                },
            )
            values = np.hstack([v for _, _, v in members])
            records = cdr_records(channel_id, t_ns, values)
            writer.add_records(
                np.full(len(records), channel_id),
                t_ns,
                np.full(len(records), records.shape[1]),
                records.tobytes(),
            )
        writer.add_metadata("run", {"status": "ok", "reason": "imported"})
        writer.finish()
    return [f"/{u}" for u in channels]


# ---- the command ------------------------------------------------------------------------------


def add_import_command(commands) -> None:
    p = commands.add_parser(
        "import",
        help="a robot's log (CSV, Parquet, ROS 2 MCAP bag) as a recording",
        epilog="example: cosim import log.csv --time t --position q1,q2,q3,q4,q5,q6 "
        "--position-unit deg --current i1,i2,i3,i4,i5,i6 -o runs/measured.mcap",
        description="Write a robot's measured joint positions (and velocities, efforts, "
        "motor currents) as a recording of the project's MCAP contract: "
        "/mechanics q, qd; /drivetrain tau_j; /drives i_q. Tables name their "
        "columns by a mapping file (--map) or flags; ROS 2 bags give "
        "sensor_msgs/msg/JointState on --joint-topic and optionally currents or "
        "efforts on --current-topic / --effort-topic. Exit 0 ok, 2 bad log.",
    )
    p.add_argument("log", help="a .csv, .parquet or ROS 2 .mcap file")
    p.add_argument("-o", "--out", help="recording to write (default: runs/<log name>.mcap)")
    p.add_argument(
        "--map",
        help="mapping file (YAML): time: {column, unit}; position / "
        "velocity / effort / current: {columns: [6], unit}",
    )
    p.add_argument("--time", help="time column (default t)")
    p.add_argument("--time-unit", help="s, ms, us or ns (default s)")
    for quantity in UNITS:
        p.add_argument(f"--{quantity}", help=f"six {quantity} columns, comma-separated")
        p.add_argument(f"--{quantity}-unit", help=f"{' | '.join(UNITS[quantity])}")
    p.add_argument(
        "--joint-topic",
        default="/joint_states",
        help="bag: topic of sensor_msgs/msg/JointState (default /joint_states)",
    )
    p.add_argument(
        "--joints", help="bag: the six joint names in order (default: the first message's)"
    )
    p.add_argument("--current-topic", help="bag: topic of the motor currents")
    p.add_argument(
        "--effort-topic", help="bag: topic of the joint efforts (if not in the joint states)"
    )
    p.set_defaults(handler=_import)


def _mapping_of(args) -> Mapping:
    mapping = load_mapping(Path(args.map)) if args.map else Mapping()
    if args.time:
        mapping.time = args.time
    if args.time_unit:
        mapping.time_unit = args.time_unit
    for quantity, units in UNITS.items():
        columns = getattr(args, quantity)
        if columns:
            mapping.columns[quantity] = [c.strip() for c in columns.split(",")]
        unit = getattr(args, f"{quantity}_unit")
        if unit:
            mapping.units[quantity] = unit
        if quantity in mapping.columns and quantity not in mapping.units:
            mapping.units[quantity] = next(iter(units))
    return mapping


def _import(args) -> int:
    from master.run import output_problems

    source = Path(args.log)
    out = Path(args.out) if args.out else Path("runs") / f"{source.stem}.mcap"
    try:
        if not source.is_file():
            raise ImportError_(f"{source}: no such file")
        if source.suffix.lower() == ".mcap":
            if args.current_topic and args.effort_topic:
                raise ImportError_("give --current-topic or --effort-topic, not both")
            extra = args.current_topic or args.effort_topic
            joints = [j.strip() for j in args.joints.split(",")] if args.joints else None
            signals = read_ros2_bag(
                source,
                joints,
                args.joint_topic,
                extra,
                "current" if args.current_topic else "effort",
            )
        else:
            signals = read_table(source, _mapping_of(args))
        for problem in output_problems(out):  # (after the log: it may create the folder)
            raise ImportError_(f"-o {out}: {problem}")
    except ImportError_ as exc:
        print(f"cosim import: {exc}", file=sys.stderr)
        return EXIT_USAGE
    topics = write_recording(signals, out, "cosim import " + " ".join(sys.argv[2:]))
    print(
        f"wrote {out}: {len(signals.t)} samples, t = 0 .. {signals.t[-1]:.6g} s, "
        f"channels {', '.join(topics)}"
    )
    return EXIT_OK
