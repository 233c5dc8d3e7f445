"""FMI 3.0 Co-Simulation FMUs the project's builder did not make (tests/c_fmus3.py:
hand-written modelDescription.xml and C, compiled here) through ``cosim run`` and ``cosim
validate``, beside FMI 2.0 ones: every FMI 3.0 type as parameter, input, --set value, event,
connection and recorded field; arrays (whole or element-wise, a structural parameter sizing
them); a clock; an FMU that ends the run itself (FMI 3.0 terminateSimulation, FMI 2.0
fmi2Discard with fmi2Terminated); early return refused; log messages. Recorded outputs are
checked against fmpy's own ``simulate_fmu`` for the same steps, exactly, in both stepping
loops where both can run the system, and every channel is decoded with mcap-ros2-support.
The FMUs are strict where FMI 3.0 is (tests/c_fmus3.py): a master that reads an output after
setting an input in Step Mode, touches a clocked variable outside Event Mode or sets a
structural parameter outside Configuration Mode fails there."""

from __future__ import annotations

import fmpy
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from c_fmus import COUNTER_C, COUNTER_XML, build_fmu
from c_fmus3 import (
    ARRAYS_C,
    ARRAYS_XML,
    CLOCK_C,
    CLOCK_XML,
    STOP_C,
    STOP_XML,
    TYPES_C,
    TYPES_XML,
    build_fmu3,
    clock_variant,
)
from helpers_mcap import decoded as decoded_by
from helpers_mcap import metadata, scenario
from cosim.app.cli import EXIT_FAILED, EXIT_OK, EXIT_USAGE
from master.run import run_scenario

NUMERIC = ("f64", "f32", "i8", "u8", "i16", "u16", "i32", "u32", "i64", "u64", "bool", "enum")
ALL = NUMERIC + ("str", "bin")


def _without(xml: str, *prefixes: str) -> str:
    """The modelDescription without the variables (and their structure) named so: the same
    binary seen as an FMU without them (the C loop cannot move Strings and Binary values)."""
    import re

    vrs = set()
    kept = []
    for line in xml.splitlines(keepends=True):
        match = re.search(r'name="([a-z0-9_]+)" valueReference="(\d+)"', line)
        if match and match.group(1).startswith(prefixes):
            vrs.add(match.group(2))
            continue
        ref = re.search(r'<(Output|InitialUnknown) valueReference="(\d+)"', line)
        if ref and ref.group(2) in vrs:
            continue
        kept.append(line)
    return "".join(kept)


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    folder = tmp_path_factory.mktemp("c_fmus3")
    return {
        "types": build_fmu3(folder, "types", TYPES_XML, TYPES_C),
        "numbers": build_fmu3(
            folder / "numbers", "types", _without(TYPES_XML, "str_", "bin_"), TYPES_C
        ),
        "arrays": build_fmu3(folder, "arrays", ARRAYS_XML, ARRAYS_C),
        "stop": build_fmu3(folder, "stop", STOP_XML, STOP_C),
        "early": build_fmu3(folder / "early", "stop", STOP_XML, STOP_C, {"EARLY_RETURN": "1"}),
        "sampler": build_fmu3(folder, "sampler", CLOCK_XML, CLOCK_C),
        "fixed_clock": build_fmu3(
            folder / "fixed",
            "sampler",
            clock_variant(CLOCK_XML, intervalVariability="fixed"),
            CLOCK_C,
            {"CLOCK_INTERVAL": "0.02"},
        ),
        "off_grid_clock": build_fmu3(
            folder / "off",
            "sampler",
            clock_variant(CLOCK_XML, intervalVariability="fixed"),
            CLOCK_C,
            {"CLOCK_INTERVAL": "0.015"},
        ),
        "counter2": build_fmu(
            folder / "fmi2", "counter", COUNTER_XML, "#define TERMINATE_AT_LIMIT 1\n" + COUNTER_C
        ),
    }


def decoded(path) -> dict[str, list[tuple[int, object]]]:
    """topic -> [(log time, message)], decoded by mcap-ros2-support (raises if it cannot)."""
    return decoded_by(path, (DecoderFactory(),))


def field(messages, name: str) -> list:
    return [getattr(value, name) for _, value in messages]


def as_list(value):
    return value.tolist() if isinstance(value, np.ndarray) else value


# ---- every type: parameters, inputs, --set, connections, recorded fields -------------------------

TYPED_VALUES = {  # parameter, input: each type near its range's ends
    "f64": (1.25, -2.5),
    "f32": (0.1, 3.5),
    "i8": (-100, -28),
    "u8": (200, 55),
    "i16": (-30000, -2767),
    "u16": (60000, 5535),
    "i32": (-2000000000, -147483648),
    "u32": (4000000000, 294967295),
    "i64": (-9000000000000000000, -223372036854775808),
    "u64": (18000000000000000000, 446744073709551615),
    "bool": (True, False),
    "enum": (1, 3),
    "str": ("-p", "in"),
    "bin": ("ff00", "0x0102"),
}


def _yaml(value) -> str:
    return (
        ("true" if value else "false")
        if isinstance(value, bool)
        else (f'"{value}"' if isinstance(value, str) else repr(value))
    )


def _reference_values(kinds) -> dict:
    """fmpy's start values of the same parameters and inputs (Binary as hexadecimal text
    without 0x, an Enumeration by its value)."""
    out = {}
    for kind in kinds:
        for suffix, value in zip(("par", "in"), TYPED_VALUES[kind]):
            if kind == "bin":
                value = value.removeprefix("0x")
            out[f"{kind}_{suffix}"] = value
    return out


@pytest.mark.parametrize(
    "which, engine", [("types", "python"), ("numbers", "python"), ("numbers", "native")]
)
def test_every_type_as_parameter_and_input_equals_fmpy(tmp_path, fmus, which, engine):
    """Each type's output is its input and parameter combined in the FMU: the recorded
    values equal fmpy's simulate_fmu of the same FMU, values and steps, exactly (Int64 and
    UInt64 beyond 2**53 too); the C loop moves the numeric types through fmi3Get/Set."""
    kinds = ALL if which == "types" else NUMERIC
    parameters = {f"{k}_par": TYPED_VALUES[k][0] for k in kinds}
    inputs = {f"{k}_in": TYPED_VALUES[k][1] for k in kinds}
    listed = lambda values: ", ".join(f"{k}: {_yaml(v)}" for k, v in values.items())  # noqa
    path = scenario(
        tmp_path,
        "name: types\nstop_time: 0.3\nunits:\n  t:\n"
        f"    fmu: {fmus[which]}\n    step: 0.1\n"
        f"    parameters: {{{listed(parameters)}}}\n    inputs: {{{listed(inputs)}}}\n",
    )
    run_scenario(path, tmp_path / "r.mcap", engine=engine, progress=False)
    topics = decoded(tmp_path / "r.mcap")
    reference = fmpy.simulate_fmu(
        str(fmus[which]),
        stop_time=0.3,
        output_interval=0.1,
        start_values=_reference_values(kinds),
        output=[f"{k}_out" for k in NUMERIC] + ["steps"],
    )
    assert [t for t, _ in topics["/t"]] == [round(t * 1e9) for t in reference["time"]]
    for kind in NUMERIC:
        name = f"{kind}_out"
        assert field(topics["/t"], name) == [as_list(v) for v in reference[name]], name
    if which == "types":  # fmpy records no Strings or Binaries: the FMU's own rule
        assert field(topics["/t"], "str_out") == ["in-p"] * 4
        assert [bytes(v) for v in field(topics["/t"], "bin_out")] == [b"\x01\x02\xff\x00"] * 4
    assert field(topics["/t"], "steps") == [0, 1, 2, 3]
    assert field(topics["/t"], "u64_out")[-1] == 18000000000000000000 + 446744073709551615
    assert field(topics["/t"], "i8_out")[-1] == -128


@pytest.mark.parametrize("engine", ["python", "native"])
def test_every_numeric_type_connects_and_takes_set_values_and_events(tmp_path, fmus, engine):
    """a's outputs drive b's inputs of the same type; --set and an event change a's
    parameters and inputs: b's outputs (its parameters 0) equal a's at every step."""
    connections = "\n".join(f"  - a.{k}_out -> b.{k}_in" for k in NUMERIC)
    path = scenario(
        tmp_path,
        f"""
name: connected
stop_time: 0.4
units:
  a: {{fmu: {fmus["numbers"]}, step: 0.1}}
  b: {{fmu: {fmus["numbers"]}, step: 0.1, parameters: {{enum_par: low}}}}
connections:
{connections}
events:
  - {{time: 0.2, set: a.u64_in, value: 18446744073709551615}}
  - {{time: 0.2, set: a.i8_par, value: -128}}
  - {{time: 0.2, set: a.enum_in, value: high}}
""",
    )
    sets = ["a.f32_par=0.5", "a.i64_in=9007199254740993", "a.bool_par=true"]
    run_scenario(path, tmp_path / "r.mcap", [*sets], engine=engine, progress=False)
    topics = decoded(tmp_path / "r.mcap")
    for kind in NUMERIC:
        name = f"{kind}_out"
        assert field(topics["/b"], name) == field(topics["/a"], name), name
    assert field(topics["/a"], "i64_out") == [9007199254740993] * 5
    assert field(topics["/a"], "u64_out") == [5000000000] * 3 + [18446744073709551615] * 2
    assert field(topics["/a"], "i8_out") == [-3] * 3 + [-128 - 3 + 256] * 2  # wraps in C
    assert field(topics["/a"], "f32_out") == [np.float32(0.75)] * 5
    assert field(topics["/a"], "bool_out") == [False] * 5  # true != true
    assert field(topics["/a"], "enum_out") == [2, 2, 2, 3, 3]  # par 1 (low): the input


def test_every_channel_of_a_mixed_recording_decodes(tmp_path, cosim, fmus):
    """An FMI 2.0 and FMI 3.0 system (types of every kind, arrays, a Binary array): every
    channel decodes with mcap-ros2-support; the fields have the ROS 2 types of the FMI types
    and the FMI 3.0 arrays their dimensions in the channel metadata."""
    path = scenario(
        tmp_path,
        f"""
name: mixed
stop_time: 0.2
units:
  t: {{fmu: {fmus["types"]}, step: 0.1}}
  arr: {{fmu: {fmus["arrays"]}, step: 0.1}}
  count: {{fmu: {fmus["counter2"]}, step: 0.1, parameters: {{limit: 1000}}}}
""",
    )
    code, _, err = cosim("run", path, "-o", tmp_path / "r.mcap")
    assert code == EXIT_OK, err
    topics = decoded(tmp_path / "r.mcap")
    assert set(topics) == {"/t", "/arr", "/count"}
    with open(tmp_path / "r.mcap", "rb") as handle:
        summary = make_reader(handle).get_summary()
    schemas = {
        summary.channels[c].topic: summary.schemas[summary.channels[c].schema_id]
        for c in summary.channels
    }
    lines = set(schemas["/t"].data.decode().splitlines())
    assert {
        "float64 f64_out",
        "float32 f32_out",
        "int8 i8_out",
        "uint8 u8_out",
        "int16 i16_out",
        "uint16 u16_out",
        "int32 i32_out",
        "uint32 u32_out",
        "int64 i64_out",
        "uint64 u64_out",
        "bool bool_out",
        "string str_out",
        "uint8[] bin_out",
        "int64 enum_out",
    } <= lines
    arrays = schemas["/arr"].data.decode()
    assert "int16[6] m" in arrays and "cosim/Bytes[2] blobs" in arrays
    dims = {
        summary.channels[c].topic: summary.channels[c].metadata.get("dimensions")
        for c in summary.channels
    }
    assert (
        dims["/arr"] == '{"y": [3], "big_out": [2], "huge": [2], "m": [2, 3], '
        '"not_flags": [2], "labels": [2], "blobs": [2]}'
    )
    assert dims["/count"] is None  # an FMI 2.0 channel as it was
    ((_, last),) = topics["/arr"][-1:]
    assert [bytes(b.data) for b in last.blobs] == [b"\xca\xfe\x02", b"\x02"]
    assert list(last.m) == [10 * i + j + 2 for i in (1, 2) for j in (1, 2, 3)]  # row-major


# ---- arrays --------------------------------------------------------------------------------------


def test_arrays_as_fmpy_computes_them(tmp_path, fmus):
    """At the structural parameter's start (n = 3; fmpy does not resize arrays): whole arrays
    given as lists, one element by --set: y = gains u, the 2x3 matrix in row-major order and
    the 64-bit integers beyond 2**53 equal fmpy's, exactly."""
    path = scenario(
        tmp_path,
        f"""
name: arrays
stop_time: 0.3
units:
  arr:
    fmu: {fmus["arrays"]}
    step: 0.1
    parameters: {{gains: [1.5, -2, 3]}}
    inputs: {{u: [0.5, 0.25, 0.125], big_in: [-9223372036854775808, 9223372036854775807]}}
""",
    )
    run_scenario(path, tmp_path / "r.mcap", ["arr.u[3]=4"], progress=False)
    start = {
        "gains": [1.5, -2, 3],
        "u": [0.5, 0.25, 4.0],
        "big_in": [-9223372036854775808, 9223372036854775807],
    }
    reference = fmpy.simulate_fmu(
        str(fmus["arrays"]),
        stop_time=0.3,
        output_interval=0.1,
        start_values=start,
        output=["y", "m", "big_out", "huge", "not_flags"],
    )
    ours = decoded(tmp_path / "r.mcap")["/arr"]
    assert len(ours) == len(reference) == 4
    for (_, message), row in zip(ours, reference):
        for name in ("y", "m", "big_out", "huge", "not_flags"):
            assert list(getattr(message, name)) == row[name].reshape(-1).tolist(), name
    assert list(ours[-1][1].y) == [0.75, -0.5, 12.0]


def test_a_structural_parameter_sizes_the_arrays(tmp_path, fmus):
    """n = 5, set in Configuration Mode, makes gains, u and y five long: y = gains u element
    by element, also after an event sets one element of the tunable gains (the others kept
    as the scenario set them)."""
    path = scenario(
        tmp_path,
        f"""
name: arrays
stop_time: 0.3
units:
  arr:
    fmu: {fmus["arrays"]}
    step: 0.1
    parameters: {{n: 5, gains: [1, 2, 3, 4, 5]}}
    inputs: {{u: [0.5, 0.25, 0.125, 0.0625, 2]}}
events:
  - {{time: 0.2, set: "arr.gains[4]", value: -1.5}}
""",
    )
    summary = run_scenario(path, tmp_path / "r.mcap", ["arr.u[5]=4"], progress=False)
    assert summary.log == []  # n set in Configuration Mode (elsewhere the FMU warns)
    ys = [list(message.y) for _, message in decoded(tmp_path / "r.mcap")["/arr"]]
    assert ys == [[0.5, 0.5, 0.375, 0.25, 20.0]] * 3 + [[0.5, 0.5, 0.375, -1.5 * 0.0625, 20.0]]


def test_arrays_connect_whole_or_element_wise(tmp_path, fmus):
    """A whole array drives another unit's array, one element a scalar input, one element
    of a matrix an element of a vector."""
    path = scenario(
        tmp_path,
        f"""
name: wired
stop_time: 0.1
units:
  one: {{fmu: {fmus["arrays"]}, step: 0.01, inputs: {{u: [1, 2, 3]}}}}
  two: {{fmu: {fmus["arrays"]}, step: 0.01}}
  s: {{fmu: {fmus["sampler"]}, step: 0.01}}
connections:
  - one.y -> two.u
  - one.y[3] -> s.x
  - "one.m[2,1] -> two.row[4]"
auto_connect: false
""",
    )
    run_scenario(path, tmp_path / "r.mcap", progress=False)
    topics = decoded(tmp_path / "r.mcap")
    assert list(topics["/one"][-1][1].y) == [1.0, 4.0, 9.0]  # gains 1 2 3 times u
    assert list(topics["/two"][-1][1].y) == [1.0, 8.0, 27.0]
    assert field(topics["/s"], "u")[-1] == -18.0  # -gain x, x = one.y[3]


def test_types_and_shapes_that_do_not_fit_are_reported_naming_both_ends(tmp_path, cosim, fmus):
    path = scenario(
        tmp_path,
        f"""
name: wrong
stop_time: 0.1
units:
  t: {{fmu: {fmus["types"]}, step: 0.1}}
  arr: {{fmu: {fmus["arrays"]}, step: 0.1, parameters: {{n: 4, "gains[1]": 2}}}}
  two: {{fmu: {fmus["arrays"]}, step: 0.1}}
  c2: {{fmu: {fmus["counter2"]}, step: 0.1}}
  s: {{fmu: {fmus["sampler"]}, step: 0.1}}
  one: {{fmu: {fmus["arrays"]}, step: 0.1, parameters: {{n: 1, gains: 1, u: 0.5}}}}
connections:
  - t.i8_out -> t.i16_in
  - t.f32_out -> t.f64_in
  - t.i32_out -> c2.limit
  - arr.m -> two.row
  - arr.y -> two.u
  - t.u64_out -> t.i64_in
  - s.sample -> s.x
  - t.f64_out -> one.u  # FMI 3.0: a variable with a <Dimension> is an array, even of one
auto_connect: false
""",
    )
    code, _, err = cosim("validate", path)
    assert code == EXIT_USAGE
    for expected in (
        "connections[0]: type mismatch: t.i8_out is Int8, t.i16_in is Int16",
        "connections[1]: type mismatch: t.f32_out is Float32, t.f64_in is Float64",
        "connections[2]: c2.limit is a parameter; a connection goes from an output to an input",
        "connections[3]: shape mismatch: arr.m is 2x3, two.row is 6",
        "connections[4]: arr.y has 4 elements but two.u has 3",
        "connections[5]: type mismatch: t.u64_out is UInt64, t.i64_in is Int64",
        "connections[6]: s.sample is a clock: connections of clocks are not supported",
        "connections[7]: shape mismatch: t.f64_out is a scalar, one.u is 1; a connection "
        "joins arrays of the same dimensions",
        "units.arr.parameters: gains: gains[2] is not given and has no start value; an "
        "FMI 3.0 array is set whole: give all 4 elements of gains",
        "units.arr: input u[1] is not connected and has no start value",
    ):
        assert expected in err, (expected, err)


@pytest.mark.parametrize(
    "setting, expected",
    [
        (
            "t.i8_par=128",
            "units.t.parameters.i8_par: expected an Int8 value in [-128, 127], got 128",
        ),
        ("t.u8_in=-1", "expected a UInt8 value in [0, 255], got -1"),
        ("t.u64_par=18446744073709551616", "[0, 18446744073709551615], got 18446744073709551616"),
        ("t.f32_par=1e39", "expected a Float32 value (finite, at most 3.40282e+38 in magnitude)"),
        ("t.bin_par=xyz", "expected a Binary value as hexadecimal text"),
        ("t.enum_in=highest", "expected an Enumeration item (low, middle, high) or its value"),
        ("t.enum_in=4", "4 is not one of its items' values 1 (low), 2 (middle), 3 (high)"),
        ("t.bool_in=1", "expected a Boolean value, got 1"),
    ],
)
def test_a_value_that_does_not_fit_its_fmi3_type_is_refused(
    tmp_path, cosim, fmus, setting, expected
):
    path = scenario(
        tmp_path, f"name: v\nstop_time: 0.1\nunits:\n  t: {{fmu: {fmus['types']}, step: 0.1}}\n"
    )
    code, _, err = cosim("validate", path, "--set", setting)
    assert code == EXIT_USAGE and expected in err, err


# ---- clocks --------------------------------------------------------------------------------------


def test_a_clock_samples_its_input_at_its_ticks_and_holds_between(tmp_path, fmus):
    """The sampler's clock ticks every 0.01 s; it steps every 0.005 s and its input x
    changes by events at 0.02 and 0.035 s: u = -2 x of the x at the last tick, counted by
    samples (one at t = 0), held between the ticks; t_sampled is each tick's time. The
    system steps in the Python loop (the compiled one does no clocks)."""
    path = scenario(
        tmp_path,
        f"""
name: sampled
stop_time: 0.05
units:
  s: {{fmu: {fmus["sampler"]}, step: 0.005, inputs: {{x: 1}}}}
events:
  - {{time: 0.02, set: s.x, value: 3}}
  - {{time: 0.035, set: s.x, value: 5}}
""",
    )
    run_scenario(path, tmp_path / "r.mcap", progress=False)
    rows = decoded(tmp_path / "r.mcap")["/s"]
    assert [time for time, _ in rows] == [5_000_000 * k for k in range(11)]
    assert field(rows, "samples") == [1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 6]
    # x = 3 from 0.02 s: the tick at 0.02 s ended the step before; the one at 0.03 takes it
    assert field(rows, "u") == [-2] * 6 + [-6] * 2 + [-10] * 3
    assert field(rows, "t_sampled") == pytest.approx(
        [0.0, 0.0, 0.01, 0.01, 0.02, 0.02, 0.03, 0.03, 0.04, 0.04, 0.05], abs=1e-15
    )


def test_a_fixed_clock_asks_its_interval_in_initialization(tmp_path, cosim, fmus):
    """A fixed clock without intervalDecimal: its interval (0.02 s) from
    fmi3GetIntervalDecimal; 0.015 s is not on the unit's grid of 0.01 s: the run fails
    saying so."""
    path = scenario(
        tmp_path,
        f"name: f\nstop_time: 0.1\nunits:\n  s: {{fmu: {fmus['fixed_clock']}, step: 0.01}}\n",
    )
    run_scenario(path, tmp_path / "r.mcap", progress=False)
    assert field(decoded(tmp_path / "r.mcap")["/s"], "samples")[-1] == 6  # 0, 0.02, ..., 0.1
    path = scenario(
        tmp_path,
        f"name: f\nstop_time: 0.1\nunits:\n  s: {{fmu: {fmus['off_grid_clock']}, step: 0.01}}\n",
        "off.yaml",
    )
    code, _, err = cosim("run", path, "-o", tmp_path / "off.mcap")
    assert code == EXIT_FAILED
    assert (
        "s: fmi3GetIntervalDecimal says clock sample ticks with interval 0.015 s, which is "
        "not a multiple of the unit's step 0.01 s: its ticks must be communication points"
    ) in err


def test_clocks_the_master_cannot_activate_are_refused_by_validate(tmp_path, cosim, fmus):
    folder = tmp_path / "variants"
    variants = {
        "triggered": clock_variant(CLOCK_XML, intervalVariability="triggered"),
        "countdown": clock_variant(CLOCK_XML, intervalVariability="countdown"),
        "output": CLOCK_XML.replace(
            '<Clock name="sample" valueReference="1" causality="input"',
            '<Clock name="sample" valueReference="1" causality="output"',
        ),
        "no_event_mode": CLOCK_XML.replace('\n      hasEventMode="true"', ""),
    }
    units = "\n".join(
        f"  {k}: {{fmu: {build_fmu3(folder / k, 'sampler', xml, CLOCK_C)}, step: 0.01}}"
        for k, xml in variants.items()
    )
    grid = f"  grid: {{fmu: {fmus['sampler']}, step: 0.003}}"
    path = scenario(tmp_path, f"name: c\nstop_time: 0.1\nunits:\n{units}\n{grid}\n")
    code, _, err = cosim("validate", path)
    assert code == EXIT_USAGE
    for expected in (
        "units.triggered.fmu: sampler.fmu: clock sample: intervalVariability 'triggered' is "
        "not supported (this master activates time-based periodic input clocks: constant, "
        "fixed, tunable)",
        "units.countdown.fmu: sampler.fmu: clock sample: intervalVariability 'countdown'",
        "units.output.fmu: sampler.fmu: clock sample: output clocks are not supported",
        "units.no_event_mode.fmu: sampler.fmu has clocks (sample) but no Event Mode",
        "units.grid.step: sampler.fmu: clock sample ticks with interval 0.01 s, which is not "
        "a multiple of the unit's step 0.003 s",
    ):
        assert expected in err, (expected, err)


# ---- an FMU that ends the run, one that returns early, log messages ------------------------------


@pytest.mark.parametrize("engine", ["python", "native"])
def test_terminate_simulation_ends_the_run_cleanly(tmp_path, fmus, engine):
    """The stop FMU asks to end at its 4th step (terminateSimulation): the run ends there,
    status ok with the reason and time; its outputs equal fmpy's, which stops too; the
    FMI 2.0 counter (fmi2Discard with fmi2Terminated) in the same run as well."""
    path = scenario(
        tmp_path,
        f"""
name: stops
stop_time: 1.0
units:
  stop: {{fmu: {fmus["stop"]}, step: 0.1}}
""",
    )
    summary = run_scenario(path, tmp_path / "r.mcap", engine=engine, progress=False)
    assert summary.error is None
    assert summary.ended == "stop ended the simulation at t = 0.4 s (terminateSimulation)"
    reference = fmpy.simulate_fmu(str(fmus["stop"]), stop_time=1.0, output_interval=0.1)
    rows = decoded(tmp_path / "r.mcap")["/stop"]
    assert [t for t, _ in rows] == [round(t * 1e9) for t in reference["time"]]
    assert field(rows, "count") == reference["count"].tolist() == [0, 1, 2, 3, 4]
    run = metadata(tmp_path / "r.mcap")["run"]
    assert run["status"] == "ok" and run["simulated_s"] == "0.4"
    assert run["reason"] == "stop ended the simulation at t = 0.4 s (terminateSimulation)"


@pytest.mark.parametrize("engine", ["python", "native"])
def test_an_fmi2_unit_ends_the_run_with_discard_and_terminated(tmp_path, cosim, fmus, engine):
    path = scenario(
        tmp_path,
        f"""
name: counts
stop_time: 1.0
units:
  count: {{fmu: {fmus["counter2"]}, step: 0.1, parameters: {{limit: 3}}}}
  other: {{fmu: {fmus["stop"]}, step: 0.05, parameters: {{limit: 1000}}}}
""",
    )
    summary = run_scenario(path, tmp_path / "r.mcap", engine=engine, progress=False)
    assert summary.ended == (
        "count ended the simulation at t = 0.3 s (fmi2Discard with fmi2Terminated)"
    )
    reference = fmpy.simulate_fmu(
        str(fmus["counter2"]), stop_time=1.0, output_interval=0.1, start_values={"limit": 3}
    )
    rows = decoded(tmp_path / "r.mcap")["/count"]
    assert [t for t, _ in rows] == [round(t * 1e9) for t in reference["time"]]
    assert field(rows, "count") == reference["count"].tolist()
    # the run ends after the base step in which the counter ended it: other to 0.25 s
    assert field(decoded(tmp_path / "r.mcap")["/other"], "count")[-1] == 5
    code, out, err = cosim("run", path, "-o", tmp_path / "cli.mcap")
    assert code == EXIT_OK, err
    assert "the run ended before its stop time: count ended the simulation at t = 0.3 s" in out


@pytest.mark.parametrize("engine", ["python", "native"])
def test_an_early_return_is_refused_with_the_reason(tmp_path, fmus, engine):
    path = scenario(
        tmp_path, f"name: e\nstop_time: 1\nunits:\n  e: {{fmu: {fmus['early']}, step: 0.1}}\n"
    )
    with pytest.raises(Exception) as caught:
        run_scenario(path, tmp_path / "r.mcap", engine=engine, progress=False)
    assert str(caught.value) == (
        "e: fmi3DoStep returned early (earlyReturn, at t = 0.05 s), "
        "which this master does not allow (earlyReturnAllowed = false) "
        "at t = 0 s"
    )
    assert metadata(tmp_path / "r.mcap")["run"]["status"] == "failed"


def test_the_fmus_log_messages_are_shown_and_recorded(tmp_path, cosim, fmus):
    """As with FMI 2.0: with log on, the FMU's messages after the run and on /log, each with
    its status as the level; FMI 3.0's text is the message itself ('%' stays '%')."""
    path = scenario(
        tmp_path,
        f"name: l\nstop_time: 1\nunits:\n  stop: {{fmu: {fmus['stop']}, "
        "step: 0.1, parameters: {limit: 2}, log: [logEvents]}\n",
    )
    code, out, err = cosim("run", path, "-o", tmp_path / "r.mcap")
    assert code == EXIT_OK, err
    assert "t = 0 s stop fmi3OK [logEvents]: count = 1 at t = 0.1 (100% of a step)" in out + err
    assert "t = 0.1 s stop fmi3Warning [logStatusWarning]: limit 2 reached" in out + err
    logs = [(t, m.level, m.msg) for t, m in decoded(tmp_path / "r.mcap")["/log"]]
    assert logs == [
        (0, 20, "[logEvents] count = 1 at t = 0.1 (100% of a step)"),
        (100_000_000, 20, "[logEvents] count = 2 at t = 0.2 (100% of a step)"),
        (100_000_000, 30, "[logStatusWarning] limit 2 reached"),
    ]


# ---- SSP -----------------------------------------------------------------------------------------


def test_fmi3_components_go_through_ssp_and_back(tmp_path, cosim, fmus):
    """FMI 3.0 and FMI 2.0 components in one SSP 1.0 archive (valid against the SSP 1.0
    schemas): their connectors by SSP 1.0's types, an array's elements, a Binary parameter as
    ssv:Binary, an integer beyond 32 bits in the robot-cosim annotation; the archive runs to
    the same recording as the scenario it came from."""
    from lxml import etree
    from pathlib import Path
    import zipfile

    path = scenario(
        tmp_path,
        f"""
name: to_ssp
stop_time: 0.3
units:
  a:
    fmu: {fmus["types"]}
    step: 0.1
    parameters: {{u64_par: 18000000000000000000, i8_par: -7, bin_par: "ff00", f32_par: 0.5,
                  enum_par: middle, str_par: "!"}}
  b: {{fmu: {fmus["types"]}, step: 0.1}}
  arr: {{fmu: {fmus["arrays"]}, step: 0.1, inputs: {{u: [1, 2, 3]}}}}
  count: {{fmu: {fmus["counter2"]}, step: 0.1, parameters: {{limit: 1000}}}}
connections:
  - a.u64_out -> b.u64_in
  - a.bin_out -> b.bin_in
  - a.str_out -> b.str_in
  - "arr.m[1,2] -> arr.row[1]"
auto_connect: false
""",
    )
    code, _, err = cosim("export-ssp", path, "-o", tmp_path / "s.ssp")
    assert code == EXIT_OK, err
    schemas = Path(__file__).resolve().parent / "ssp1_schema"
    with zipfile.ZipFile(tmp_path / "s.ssp") as archive:
        for name, xsd in (
            ("SystemStructure.ssd", "SystemStructureDescription.xsd"),
            ("resources/a.ssv", "SystemStructureParameterValues.xsd"),
        ):
            schema = etree.XMLSchema(etree.parse(str(schemas / xsd)))
            assert schema.validate(etree.fromstring(archive.read(name))), schema.error_log
        ssd = archive.read("SystemStructure.ssd").decode()
        ssv = archive.read("resources/a.ssv").decode()
    assert '<ssv:Binary value="ff00" />' in ssv and '<ssv:Integer value="-7" />' in ssv
    assert "18000000000000000000" not in ssv and "18000000000000000000" in ssd
    assert '<ssd:Connector name="m[1,2]" kind="output">' in ssd
    for run in ("direct", "ssp"):
        source = path if run == "direct" else tmp_path / "s.ssp"
        code, _, err = cosim("run", source, "-o", tmp_path / f"{run}.mcap")
        assert code == EXIT_OK, err
    raw = {}
    for run in ("direct", "ssp"):
        with open(tmp_path / f"{run}.mcap", "rb") as handle:
            raw[run] = [
                (c.topic, m.log_time, m.data)
                for _, c, m in make_reader(handle).iter_messages(log_time_order=False)
            ]
    assert len(raw["direct"]) == 16 and raw["ssp"] == raw["direct"]
    direct = decoded(tmp_path / "direct.mcap")
    assert field(direct["/b"], "u64_out")[-1] == 18000000000000000000 + 5000000000
