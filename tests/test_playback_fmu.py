"""The C playback FMU against its Python reference (fmu_sources/playback/reference.py): the same
numbers (hold and linear, at and between the samples, numbers of every kind parsed as
Python's float() parses them), every check of a table in the same order with the same message
(file and line), and a huge or hostile file refused quickly with bounded memory."""

from __future__ import annotations

import os
import time

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from fmu_helpers import Driven, built_unzipped
from fmu_sources import playback
from fmu_sources.playback import MAX_BYTES, MAX_FIELD, MAX_ROWS, reference
from fmu_sources.slave import FmuError

N = 6
HEADER = "time," + ",".join(f"tau_m_ref[{k}]" for k in range(1, N + 1))


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """{name: (path, model description, unzipped directory)} of the C unit and its reference."""
    out = tmp_path_factory.mktemp("playback")
    return built_unzipped((playback.unit_spec(), playback.python_unit_spec()), out)


def start(built, name: str, parameters: dict, instance: str = "unit") -> Driven:
    """An instance with ``parameters`` set, still in Initialization Mode."""
    _, md, directory = built[name]
    unit = Driven(None, instance, parameters=parameters, init=False, unzipped=(md, directory))
    unit.fmu.enterInitializationMode()
    return unit


def write(path, rows, header=HEADER) -> str:
    path.write_text(header + "\n" + "".join(",".join(map(str, r)) + "\n" for r in rows))
    return str(path)


def test_fmu_is_valid_and_interpolation_is_an_enumeration(built):
    path, md, _ = built["playback"]
    assert validate_fmu(str(path)) == []
    variable = next(v for v in md.modelVariables if v.name == "interpolation")
    assert variable.type == "Enumeration" and variable.start == "1"
    assert [(i.name, int(i.value)) for i in variable.declaredType.items] == [
        ("hold", 1),
        ("linear", 2),
    ]


@pytest.mark.parametrize("interpolation", ["hold", "linear"])
def test_same_numbers_as_the_reference(built, tmp_path, interpolation):
    """A table with uneven times and values of every size; steps of varying size that land on
    the samples, between them, within 1e-12 s of them and on the last one: every output equals
    the reference's bit for bit (np.interp, searchsorted), also after fmi2SetFMUstate."""
    rng = np.random.default_rng(9)
    t = np.concatenate([[0.0], np.cumsum(rng.integers(1, 30, 300)) * 1e-4])  # a 0.1 ms grid
    values = rng.normal(size=(len(t), N)) * 10.0 ** rng.uniform(-3, 3, (len(t), N))
    values[::7, 2] = values[1::7, 2][: len(values[::7, 2])]  # equal neighbours (flat segments)
    path = write(
        tmp_path / "table.csv",
        [[repr(float(x)) for x in row] for row in np.column_stack([t, values])],
    )
    units = [
        start(built, name, {"file": path, "interpolation": interpolation}, name)
        for name in ("playback", "playback_py")
    ]
    for u in units:
        u.fmu.exitInitializationMode()
    steps = rng.choice([1e-4, 7e-4, 1.3e-3, 2e-3], 400)
    steps = steps[np.cumsum(steps) < t[-1] - 1e-3]
    got = [[u.get("tau_m_ref")] for u in units]
    for h in steps:
        for u, record in zip(units, got):
            u.step(h)
            record.append(u.get("tau_m_ref"))
    for u, record in zip(units, got):  # onto the last sample, then 1e-13 s past it
        u.step(t[-1] - u.t)
        record.append(u.get("tau_m_ref"))
        u.step(1e-13)
        record.append(u.get("tau_m_ref"))
    assert np.array_equal(np.array(got[0]), np.array(got[1]))
    saved = units[0].fmu.getFMUState()
    units[0].fmu.setFMUState(saved)  # the table is read again from the same parameters
    assert np.array_equal(units[0].get("tau_m_ref"), got[0][-1])
    units[0].fmu.freeFMUState(saved)
    for u in units:
        u.close()


def test_linear_on_the_samples_gives_their_values(built, tmp_path):
    """numpy.interp's edges, stepped exactly onto the samples: -0.0 stays -0.0, a segment from
    1.7e308 to -1.7e308 (whose slope overflows) gives its ends' values, subnormals and flat
    segments theirs, the last sample its own: bit for bit as the reference."""
    t = [0.0, 0.5, 1.0, 1.5, 2.0]
    columns = [
        [-0.0, 0.0, -0.0, 1.0, -0.0],
        [1.7e308, -1.7e308, 1.7e308, -1.7e308, 1.7e308],
        [5e-324, -5e-324, 1e-310, 0.0, 5e-324],
        [3.0] * 5,
        [-0.0] * 5,
        [0.1, 0.2, 0.3, 0.4, 0.5],
    ]
    path = write(tmp_path / "edges.csv", [[t[k], *(repr(c[k]) for c in columns)] for k in range(5)])
    got = []
    for name in ("playback", "playback_py"):
        unit = start(built, name, {"file": path, "interpolation": "linear"}, name)
        unit.fmu.exitInitializationMode()
        values = [unit.get("tau_m_ref")]
        for _ in range(4):
            unit.step(0.5)
            values.append(unit.get("tau_m_ref"))
        unit.close()
        got.append(np.array(values))
    expected = np.array(columns).T
    for values in got:
        assert np.array_equal(values, expected) and np.array_equal(
            np.signbit(values), np.signbit(expected)
        )


def test_numbers_are_parsed_as_pythons_float(built, tmp_path):
    """Decimal numbers of 1 to 25 significant digits, exponents down to the subnormals and
    near 1e308, signs and spaces: played back (held, at the sample times) they are
    float(text) exactly, as the reference reads them."""
    rng = np.random.default_rng(2)
    texts = []
    for _ in range(600):
        digits = "".join(rng.choice(list("0123456789"), rng.integers(1, 26)))
        point = rng.integers(0, len(digits) + 1)
        mantissa = digits[:point] + "." + digits[point:] if rng.uniform() < 0.8 else digits
        exponent = f"e{rng.integers(-345, 283)}" if rng.uniform() < 0.6 else ""
        texts.append(rng.choice(["", "-", "+", " "]) + mantissa + exponent)
    texts += [
        "4.9406564584124654e-324",
        "2.2250738585072011e-308",
        "1.7976931348623157e308",
        "0.1",
        ".5",
        "5.",
        "1e-400",
        "  -0.0  ",
        "123456789012345678901234567890",
    ]
    rows = [
        [k, *(texts[(6 * k + j) % len(texts)] for j in range(N))]
        for k in range(len(texts) // N + 1)
    ]
    path = write(tmp_path / "numbers.csv", rows)
    unit = start(built, "playback", {"file": path})
    unit.fmu.exitInitializationMode()
    expected = np.array([[float(x) for x in row[1:]] for row in rows])
    got = [unit.get("tau_m_ref")]
    for _ in rows[1:]:
        unit.step(1.0)
        got.append(unit.get("tau_m_ref"))
    unit.close()
    assert np.array_equal(np.array(got), expected)
    assert np.array_equal(np.signbit(got), np.signbit(expected))
    assert np.array_equal(reference.read_table(path, "tau_m_ref")[1], expected)


def test_outputs_in_initialization_mode(built, tmp_path):
    """An InitialUnknown: read in Initialization Mode, the value at the start time from the
    table of the parameters as they are then."""
    first = write(tmp_path / "a.csv", [[0.0, 1, 2, 3, 4, 5, 6], [1.0, 0, 0, 0, 0, 0, 0]])
    second = write(tmp_path / "b.csv", [[0.0, -1, -2, -3, -4, -5, -6], [1.0, 0, 0, 0, 0, 0, 0]])
    unit = start(built, "playback", {"file": first})
    assert list(unit.get("tau_m_ref")) == [1, 2, 3, 4, 5, 6]
    unit.set("file", second)
    assert list(unit.get("tau_m_ref")) == [-1, -2, -3, -4, -5, -6]
    unit.fmu.exitInitializationMode()
    assert list(unit.get("tau_m_ref")) == [-1, -2, -3, -4, -5, -6]
    unit.close()


def cases(tmp_path):
    """name -> (file path, the reference's message after "playback: PATH")."""
    good = [[0.0, 1, 2, 3, 4, 5, 6], [0.1, 1, 2, 3, 4, 5, 6]]
    out = {}

    def case(name, text, message, binary=False):
        path = tmp_path / f"{name}.csv"
        (path.write_bytes if binary else path.write_text)(text)
        out[name] = (str(path), message)

    case("empty", "", ": empty file")
    case("header_only", HEADER + "\n", ": no data rows")
    case(
        "missing_columns",
        "time,tau_m_ref[1],x\n0,1,2\n",
        ":1: missing column(s) " + ", ".join(f"tau_m_ref[{k}]" for k in range(2, 7)),
    )
    case(
        "short_row",
        HEADER + "\n0,1,2,3,4,5,6\n0.1,1,2\n",
        ":3: no tau_m_ref[3] (the row has 3 fields)",
    )
    case(
        "blank_line",
        HEADER + "\n0,1,2,3,4,5,6\n\n0.1,1,2,3,4,5,6\n",
        ":3: no time (the row has 0 fields)",
    )
    case("word", HEADER + "\n0,1,2,abc,4,5,6\n", ":2: tau_m_ref[3] is not a number")
    case("hex", HEADER + "\n0x10,1,2,3,4,5,6\n", ":2: time is not a number")
    case("underscore", HEADER + "\n0,1_000,2,3,4,5,6\n", ":2: tau_m_ref[1] is not a number")
    case("nan", HEADER + "\n0,1,2,3,4,5,nan\n", ":2: tau_m_ref[6] is not finite")
    case("overflow", HEADER + "\n0,1,2,3,-1e999,5,6\n", ":2: tau_m_ref[4] is not finite")
    case("word_before_nan", HEADER + "\n0,inf,2,x,4,5,6\n", ":2: tau_m_ref[3] is not a number")
    case("nul", HEADER + "\n0,1,2\x00,3,4,5,6\n", ":2: tau_m_ref[2] is not a number")
    case(
        "time_equal",
        HEADER + "\n0,1,2,3,4,5,6\n0.1,1,2,3,4,5,6\n0.1,1,2,3,4,5,6\n",
        ":4: time does not increase",
    )
    case(
        "time_then_word",
        HEADER + "\n0.2,1,2,3,4,5,6\n0.1,1,2,3,4,5,6\n0.3,1,2,3,4,5,x\n",
        ":4: tau_m_ref[6] is not a number",
    )
    case(
        "long_field",
        HEADER + "\n0,1,2,3,4,5," + "7" * (MAX_FIELD + 1) + "\n",
        f":2: a field longer than {MAX_FIELD} characters",
    )
    case("field_at_limit", HEADER + ",x\n0,1,2,3,4,5,6," + "7" * MAX_FIELD + "\n", None)
    # quoted fields (commas and a line end inside), \r\n and \r line ends: the line counts on
    case(
        "quoted",
        'x,"a,b",' + HEADER + '\r\n1,"multi\nline",0,1,2,3,4,5,6\r2,"y",0.1,1,2,3,"4",5,"z"\n',
        ":4: tau_m_ref[6] is not a number",
    )
    case(
        "no_space_stripping_but_ascii",
        "\xa0time," + HEADER[5:] + "\n",
        ":1: missing column(s) time",
    )
    case("duplicate_name", HEADER + ",time\n0,1,2,3,4,5,6,x\n0.1,1,2,3,4,5,6,y\n", None)
    case("good", HEADER + "\n" + "".join(",".join(map(str, r)) + "\n" for r in good), None)
    out["missing"] = (str(tmp_path / "no" / "such.csv"), ": No such file or directory")
    out["directory"] = (str(tmp_path), ": not a regular file")
    out["device"] = ("/dev/zero", ": not a regular file")
    fifo = tmp_path / "fifo.csv"
    os.mkfifo(fifo)
    out["fifo"] = (str(fifo), ": not a regular file")
    huge = tmp_path / "huge.csv"
    with open(huge, "wb") as handle:  # sparse: no disk used
        handle.truncate(MAX_BYTES + 1)
    out["huge"] = (str(huge), f": larger than {MAX_BYTES} bytes")
    return out


def c_message(built, path: str) -> str | None:
    """The C unit's message at the exit of initialization for the table at ``path`` (None:
    it initialized), '%%' (the logger's format) read as '%'."""
    unit = start(built, "playback", {"file": path})
    try:
        unit.fmu.exitInitializationMode()
    except FMICallException:
        unit.fmu.freeInstance()
        return unit.messages[-1].replace("%%", "%")
    unit.close()
    return None


def reference_message(path: str) -> str | None:
    try:
        reference.read_table(path, "tau_m_ref")
    except FmuError as exc:
        return str(exc)
    return None


def test_every_check_as_the_reference(built, tmp_path):
    """Each bad table gets one message naming the file and the line, the reference's (which
    is also written out here), from the C unit at the exit of initialization; the good ones
    (a duplicate column name: its first one) play back alike. No case takes long: a pipe,
    a device and a 1 GiB file are refused before they are read."""
    for name, (path, expected) in cases(tmp_path).items():
        began = time.monotonic()
        ours = c_message(built, path)
        assert time.monotonic() - began < 5.0, name
        theirs = reference_message(path)
        if expected is None:
            assert ours is None and theirs is None, (name, ours, theirs)
            continue
        assert theirs == f"playback: {path}{expected}", (name, theirs)
        assert ours == f"fmi2ExitInitializationMode: {theirs}", (name, ours)


def test_a_percent_sign_in_the_path_reaches_the_logger_escaped(built, tmp_path):
    path = tmp_path / "100%s.csv"
    unit = start(built, "playback", {"file": str(path)})
    with pytest.raises(FMICallException):
        unit.fmu.exitInitializationMode()
    assert "100%%s.csv: No such file or directory" in unit.messages[-1]
    unit.fmu.freeInstance()


def test_more_rows_than_the_limit_are_refused(built, tmp_path, monkeypatch):
    """MAX_ROWS data rows are the most a table holds (4194304: 70 min at 1 kHz, 235 MB): the
    C unit refuses one more, before it checks the rows' times (equal here); so does the
    reference (with its limit set to 3 here, for speed)."""
    path = tmp_path / "rows.csv"
    path.write_bytes((HEADER + "\n").encode() + b"0,0,0,0,0,0,0\n" * (MAX_ROWS + 1))
    assert c_message(built, str(path)) == (
        f"fmi2ExitInitializationMode: playback: {path}: more than {MAX_ROWS} data rows"
    )
    monkeypatch.setattr(reference, "MAX_ROWS", 3)
    small = write(tmp_path / "small.csv", [[k, 0, 0, 0, 0, 0, 0] for k in range(4)])
    assert reference_message(small) == f"playback: {small}: more than 3 data rows"
    assert (
        reference_message(write(tmp_path / "three.csv", [[k, 0, 0, 0, 0, 0, 0] for k in range(3)]))
        is None
    )


def test_a_time_outside_the_table_is_an_error_naming_both(built, tmp_path):
    path = write(tmp_path / "late.csv", [[0.5, 1, 2, 3, 4, 5, 6], [1.0, 0, 0, 0, 0, 0, 0]])
    unit = start(built, "playback", {"file": path})
    with pytest.raises(FMICallException):
        unit.fmu.exitInitializationMode()
    assert unit.messages[-1] == (
        "fmi2ExitInitializationMode: t = 0 s is outside the table's 0.5 .. 1 s"
    )
    unit.fmu.freeInstance()


def test_a_restored_state_reads_its_table_again(built, tmp_path):
    """The table is not state: fmi2SetFMUstate reads it again from the parameters, and says so
    when it is gone."""
    path = tmp_path / "gone.csv"
    write(path, [[0.0, 1, 2, 3, 4, 5, 6], [1.0, 0, 0, 0, 0, 0, 0]])
    unit = start(built, "playback", {"file": str(path)})
    unit.fmu.exitInitializationMode()
    saved = unit.fmu.getFMUState()
    path.unlink()
    with pytest.raises(FMICallException):
        unit.fmu.setFMUState(saved)
    assert unit.messages[-1] == f"fmi2SetFMUstate: playback: {path}: No such file or directory"
    unit.fmu.freeFMUState(saved)
    unit.fmu.freeInstance()
