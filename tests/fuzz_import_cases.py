"""Seeded damaged and odd robot logs for tests/test_fuzz.py's import cases: each case is a log
file (its bytes and suffix: a CSV, a Parquet table or a ROS 2 MCAP bag) and the `cosim import`
arguments to give with it, made from a small valid log by one or two of the damages a robot's
logger, a careless export or a user makes (rows lost, doubled or swapped, a file cut short,
odd numbers and cells, a column lost or doubled, other separators and encodings, odd units,
JointState arrays of the wrong length, times that go back, other message types)."""

from __future__ import annotations

import csv
import io

import numpy as np

from helpers_ros import FLOAT64_MULTI_ARRAY, JOINT_STATE

N = 6
NAMES = [f"joint_{k}" for k in range(1, N + 1)]
ODD_CELLS = (
    "nan",
    "inf",
    "-inf",
    "1e300",
    "-1e308",
    "1e-320",
    "",
    " ",
    "abc",
    "0x10",
    "1,5",
    "--1",
    "1e",
    "true",
    "null",
    "'1'",
    '"2"',
    "é",
    "\t",
    "9" * 40,
)
TIME_UNITS = ("s", "ms", "us", "ns", "min", "", "S")
POSITION_UNITS = ("rad", "deg", "grad", "", "DEG")


def _log(rng) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """A short valid log: times (s) and per quantity a (rows, 6) array."""
    rows = int(rng.integers(2, 40))
    t = np.cumsum(rng.uniform(1e-3, 2e-2, rows))
    values = {"position": rng.normal(0.0, 1.0, (rows, N))}
    for quantity in ("velocity", "effort", "current"):
        if rng.random() < 0.4:
            values[quantity] = rng.normal(0.0, 5.0, (rows, N))
    return t, values


def _columns(quantity: str) -> list[str]:
    return [f"{quantity[0]}{k}" for k in range(1, N + 1)]


def _table_args(values: dict, rng) -> list[str]:
    args = ["--time", "t"]
    for quantity in values:
        args += [f"--{quantity}", ",".join(_columns(quantity))]
    if rng.random() < 0.2:
        args += ["--time-unit", str(rng.choice(TIME_UNITS))]
    if rng.random() < 0.2:
        args += ["--position-unit", str(rng.choice(POSITION_UNITS))]
    if rng.random() < 0.1:  # a column named that the file lacks, or five of six
        args[args.index("--position") + 1] = str(
            rng.choice(["q1,q2,q3,q4,q5", "q1,q2,q3,q4,q5,qX", "q1,,q3,q4,q5,q6", "t,t,t,t,t,t"])
        )
    return args


def _csv_text(t, values) -> str:
    out = io.StringIO()
    writer = csv.writer(out)
    writer.writerow(["t"] + [c for q in values for c in _columns(q)])
    for k in range(len(t)):
        writer.writerow(
            [repr(float(t[k]))] + [repr(float(v)) for q in values for v in values[q][k]]
        )
    return out.getvalue()


# ---- damages of a CSV text ---------------------------------------------------------------------


def _lines(text):
    return text.splitlines(keepends=True)


def _lose_line(text, rng):
    lines = _lines(text)
    del lines[rng.integers(len(lines))]
    return "".join(lines)


def _double_line(text, rng):
    lines = _lines(text)
    i = rng.integers(len(lines))
    return "".join(lines[: i + 1] + [lines[i]] + lines[i + 1 :])


def _swap_lines(text, rng):
    lines = _lines(text)
    if len(lines) > 2:
        i, j = rng.choice(np.arange(1, len(lines)), 2, replace=False)
        lines[i], lines[j] = lines[j], lines[i]
    return "".join(lines)


def _cut_short(text, rng):
    return text[: rng.integers(len(text) + 1)]


def _odd_cell(text, rng):
    lines = _lines(text)
    i = rng.integers(len(lines))
    cells = lines[i].rstrip("\r\n").split(",")
    cells[rng.integers(len(cells))] = str(rng.choice(ODD_CELLS))
    lines[i] = ",".join(cells) + "\n"
    return "".join(lines)


def _odd_header(text, rng):
    lines = _lines(text)
    cells = lines[0].rstrip("\n").split(",")
    k = rng.integers(len(cells))
    cells[k] = str(rng.choice([cells[(k + 1) % len(cells)], "", "t", "q1 ", "Q1", "é"]))
    lines[0] = ",".join(cells) + "\n"
    return "".join(lines)


def _lose_column(text, rng):
    lines = [line.rstrip("\n").split(",") for line in _lines(text)]
    k = rng.integers(len(lines[0]))
    return "".join(",".join(c[:k] + c[k + 1 :]) + "\n" for c in lines)


def _separator(text, rng):
    return text.replace(",", str(rng.choice([";", "\t", " ", ", "])))


def _encoding(text, rng):
    choice = rng.integers(4)
    if choice == 0:
        return "\ufeff" + text
    if choice == 1:
        return text.replace("\n", "\r\n")
    if choice == 2:
        return text.replace("t,", "t\udce9,", 1)  # a byte that is not UTF-8
    return text + "\n\n\n"


def _only_header(text, rng):
    return _lines(text)[0]


CSV_DAMAGES = (
    _lose_line,
    _double_line,
    _swap_lines,
    _cut_short,
    _odd_cell,
    _odd_cell,
    _odd_header,
    _lose_column,
    _separator,
    _encoding,
    _only_header,
)


# ---- Parquet -----------------------------------------------------------------------------------


def _parquet(t, values, rng) -> bytes:
    import pyarrow as pa
    import pyarrow.parquet as pq

    columns = {"t": pa.array(t)}
    for q, data in values.items():
        for k, name in enumerate(_columns(q)):
            columns[name] = pa.array(data[:, k])
    damage = rng.integers(8)
    names, arrays = list(columns), list(columns.values())
    if damage == 1:  # a column as text
        k = rng.integers(len(arrays))
        arrays[k] = pa.array([str(v) if rng.random() < 0.8 else "x" for v in arrays[k].to_pylist()])
    elif damage == 2:  # nulls
        k = rng.integers(len(arrays))
        cells = arrays[k].to_pylist()
        cells[rng.integers(len(cells))] = None
        arrays[k] = pa.array(cells, pa.float64())
    elif damage == 3:  # a name twice
        names[rng.integers(1, len(names))] = names[1]
    elif damage == 4:  # a nested column
        k = rng.integers(len(arrays))
        arrays[k] = pa.array([[v, v] for v in arrays[k].to_pylist()])
    elif damage == 5:  # time as timestamps
        arrays[0] = pa.array((t * 1e9).astype("int64"), pa.timestamp("ns"))
    elif damage == 6:  # no rows
        arrays = [a.slice(0, 0) for a in arrays]
    out = io.BytesIO()
    pq.write_table(pa.Table.from_arrays(arrays, names=names), out)
    data = out.getvalue()
    if damage == 7:  # cut short
        data = data[: rng.integers(len(data))]
    return data


# ---- ROS 2 bags ----------------------------------------------------------------------------------


def _bag(t, values, rng) -> tuple[bytes, list[str]]:
    from mcap_ros2.writer import Writer

    damage = rng.integers(12)
    out = io.BytesIO()
    writer = Writer(out)
    states = writer.register_msgdef("sensor_msgs/msg/JointState", JOINT_STATE)
    arrays = writer.register_msgdef("std_msgs/msg/Float64MultiArray", FLOAT64_MULTI_ARRAY)
    args = []
    bad_row = int(rng.integers(len(t)))
    for k in range(len(t)):
        ns = int(t[k] * 1e9) + 1_000_000_000
        if damage == 1 and k == bad_row:  # the time goes back
            ns -= 500_000_000
        names, position = list(NAMES), list(values["position"][k])
        velocity = list(values.get("velocity", np.zeros((len(t), 0)))[k])
        effort = list(values.get("effort", np.zeros((len(t), 0)))[k])
        if damage == 2 and k == bad_row:
            position = position[: int(rng.integers(0, N))]
        if damage == 3 and k == bad_row:
            names = names[:4]
        if damage == 4:
            names[1] = names[0]
        if damage == 5 and k == bad_row:
            position[2] = float(rng.choice([np.nan, np.inf]))
        if damage == 6 and k == bad_row:
            velocity = [] if velocity else [0.0] * N
        stamp = {"sec": ns // 10**9, "nanosec": ns % 10**9}
        if damage == 7:
            stamp = {"sec": 0, "nanosec": 0}  # no stamps: the log times count
        writer.write_message(
            "/joint_states",
            states,
            {
                "header": {"stamp": stamp, "frame_id": ""},
                "name": names,
                "position": position,
                "velocity": velocity,
                "effort": effort,
            },
            log_time=ns,
            publish_time=ns,
        )
        if damage in (8, 9):
            count = N if damage == 8 else int(rng.integers(0, 12))
            writer.write_message(
                "/currents",
                arrays,
                {
                    "layout": {"dim": [], "data_offset": 0},
                    "data": list(rng.normal(0.0, 1.0, count)),
                },
                log_time=ns,
                publish_time=ns,
            )
    writer.finish()
    data = out.getvalue()
    if damage in (8, 9):
        args += ["--current-topic", "/currents"]
    if damage == 10:
        data = data[: rng.integers(len(data))]
    if damage == 11:
        args += str(
            rng.choice(
                [
                    "--joints joint_1,joint_2",
                    "--joint-topic /nothing",
                    "--joints joint_6,joint_5,joint_4,joint_3,joint_2,joint_1",
                    "--effort-topic /joint_states",
                ]
            )
        ).split()
    return data, args


def cases(seed: int, n: int) -> list[dict]:
    """``n`` cases: {name, suffix, data (bytes), args}, reproducible by seed."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        t, values = _log(rng)
        kind = str(rng.choice(["csv", "csv", "parquet", "mcap"]))
        if kind == "csv":
            text = _csv_text(t, values)
            for _ in range(rng.integers(1, 3)):
                text = CSV_DAMAGES[rng.integers(len(CSV_DAMAGES))](text, rng)
            data, args = text.encode("utf-8", "surrogateescape"), _table_args(values, rng)
        elif kind == "parquet":
            data, args = _parquet(t, values, rng), _table_args(values, rng)
        else:
            data, args = _bag(t, values, rng)
        out.append({"name": f"{k:03d}_{kind}", "suffix": f".{kind}", "data": data, "args": args})
    return out
