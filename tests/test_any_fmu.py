"""FMUs that the project's builder did not make (tests/c_fmus.py: hand-written
modelDescription.xml and C, compiled here) run through ``cosim run``: every FMI variable type
as parameter, input, --set value, event, connection and recorded output; start values of
unconnected inputs; what other exporters' flags ask (fixed step, one instance per process,
outputs without dependencies, fmi2Discard, log categories, resources, needsExecutionTool).
Recorded outputs are checked against fmpy's own ``simulate_fmu`` for the same step, exactly,
and every channel is decoded with mcap-ros2-support and mcap-protobuf-support."""

from __future__ import annotations

import re
import zipfile

import fmpy
import numpy as np
import pytest
from mcap.reader import make_reader

from c_fmus import COUNTER_C, COUNTER_XML, FEEDTHROUGH_C, FEEDTHROUGH_XML, SINK_C, build_fmu
from fmu_helpers import Driven
from helpers_mcap import decoded, metadata, scenario
from fmpy.fmi1 import FMICallException
from cosim.app.cli import EXIT_FAILED, EXIT_OK, EXIT_USAGE


def field(messages, name: str) -> np.ndarray:
    return np.array([getattr(value, name) for _, value in messages])


def run_ok(cosim, path, out, *settings: str) -> dict:
    """`cosim run path -o out --set setting ...` exits 0: the recording, decoded."""
    code, _, err = cosim("run", path, "-o", out, *[w for s in settings for w in ("--set", s)])
    assert code == EXIT_OK, err
    return decoded(out)


def counts_as_fmpy(tmp_path, cosim, name: str, fmu, unit: str, step: float) -> str:
    """A scenario ``name`` of one counter ``unit`` (``fmu``) over 0.5 s at ``step`` runs and
    records the counts fmpy computes; its text (the unit on line 5)."""
    text = f"""
name: {name}
stop_time: 0.5
units:
  {unit}: {{fmu: {fmu}, step: {step}}}
"""
    topics = run_ok(cosim, scenario(tmp_path, text), tmp_path / "r.mcap")
    reference = fmpy.simulate_fmu(str(fmu), stop_time=0.5, step_size=step, output_interval=step)
    assert np.array_equal(field(topics[f"/{unit}"], "count"), reference["count"])
    return text


def test_integer_and_boolean_outputs_equal_fmpy_with_parameters_from_yaml_and_set(
    tmp_path, cosim, small_fmus
):
    path = scenario(
        tmp_path,
        f"""
name: counter
stop_time: 1.0
units:
  counter: {{fmu: {small_fmus["counter"]}, step: 0.1, parameters: {{limit: 20}}}}
""",
    )
    topics = run_ok(cosim, path, tmp_path / "r.mcap", "counter.increment=3")
    assert set(topics) == {"/counter"}
    reference = fmpy.simulate_fmu(
        str(small_fmus["counter"]),
        stop_time=1.0,
        step_size=0.1,
        output_interval=0.1,
        start_values={"increment": 3, "limit": 20},
    )
    counter = topics["/counter"]
    assert [t for t, _ in counter] == [round(t * 1e9) for t in reference["time"]]
    assert np.array_equal(field(counter, "count"), reference["count"])
    assert np.array_equal(field(counter, "at_limit"), reference["at_limit"])
    assert reference["at_limit"].any() and not reference["at_limit"].all()  # both values seen
    with open(tmp_path / "r.mcap", "rb") as handle:
        summary = make_reader(handle).get_summary()
    schema = next(iter(summary.schemas.values())).data.decode()
    assert schema.splitlines() == ["int32 count", "bool at_limit"]


def test_boolean_string_enumeration_inputs_keep_start_values_take_values_and_events(
    tmp_path, cosim, small_fmus
):
    text = f"""
name: through
stop_time: 1.0
units:
  through: {{fmu: {small_fmus["feedthrough"]}, step: 0.1, inputs: {{n_in: 4}}}}
events:
  - {{time: 0.5, set: through.label_in, value: hello}}
  - {{time: 0.5, set: through.flag_in, value: false}}
  - {{time: 0.5, set: through.mode_in, value: fast}}   # an Enumeration by its item
  - {{time: 0.5, set: through.n_in, value: -12}}
"""
    path = scenario(tmp_path, text)
    code, _, err = cosim("validate", path)
    assert code == EXIT_OK, err
    notes = [line for line in err.splitlines() if line.startswith("note: ")]
    assert [re.search(r"input (\w+) is not connected", n).group(1) for n in notes] == [
        "flag_in",
        "label_in",
        "mode_in",
        "x_in",
    ]
    assert "keeps the FMU's start value start label" in err
    code, _, err = cosim("validate", path, "--strict")
    assert code == EXIT_USAGE and err.count("is not connected: it keeps") == 4
    code, _, err = cosim("validate", path, "--set", "through.mode_in=medium")
    assert code == EXIT_USAGE
    assert (
        "units.through.parameters.mode_in: expected an Enumeration item (off, slow, fast) "
        "or its value, got 'medium'"
    ) in err
    out = tmp_path / "r.mcap"
    through = run_ok(cosim, path, out, "through.x_in=2.0", "through.mode_in=1")["/through"]
    times = np.array([t for t, _ in through]) / 1e9
    before, after = times < 0.55, times > 0.55  # the events act on the step from 0.5 s
    reference = fmpy.simulate_fmu(
        str(small_fmus["feedthrough"]),
        stop_time=1.0,
        step_size=0.1,
        output_interval=0.1,
        start_values={"n_in": 4, "x_in": 2.0, "mode_in": 1},
    )
    for name in ("y", "gain", "mode_out", "n_out", "steps", "flag_out"):
        assert np.array_equal(field(through, name)[before], reference[name][: before.sum()]), name
    assert np.array_equal(field(through, "steps"), reference["steps"])
    assert reference["gain"][0] == 1.5  # read by the FMU from its resources/ folder
    assert reference["flag_out"].all()  # the start value true, kept
    assert list(field(through, "label_out")[before]) == ["got start label"] * before.sum()
    assert list(field(through, "label_out")[after]) == ["got hello"] * after.sum()
    assert not field(through, "flag_out")[after].any()
    assert (field(through, "mode_out")[after] == 3).all()
    assert (field(through, "n_out")[after] == -12).all()


def test_typed_connections_fit_or_are_errors_naming_both_ends(tmp_path, cosim, small_fmus):
    path = scenario(
        tmp_path,
        f"""
name: chain
stop_time: 1.0
units:
  counter: {{fmu: {small_fmus["counter"]}, step: 0.1, parameters: {{increment: 2}}}}
  a: {{fmu: {small_fmus["feedthrough"]}, step: 0.1}}
  b: {{fmu: {small_fmus["feedthrough"]}, step: 0.1}}
connections:
  - counter.count -> a.mode_in      # Integer -> Enumeration
  - a.mode_out -> b.n_in            # Enumeration -> Integer
  - counter.at_limit -> a.flag_in
  - a.label_out -> b.label_in
  - a.y -> b.x_in
""",
    )
    topics = run_ok(cosim, path, tmp_path / "r.mcap")
    count = fmpy.simulate_fmu(
        str(small_fmus["counter"]),
        stop_time=1.0,
        step_size=0.1,
        output_interval=0.1,
        start_values={"increment": 2},
    )["count"]
    # outputs listed without dependencies depend on every input: a and b are refreshed after
    # the counter steps, so they hand on its count of the same step
    assert np.array_equal(field(topics["/a"], "mode_out"), count)
    assert np.array_equal(field(topics["/b"], "n_out"), count)
    assert set(field(topics["/b"], "label_out")) == {"got got start label"}
    assert np.array_equal(field(topics["/b"], "y"), np.full(len(count), 1.5 * 1.5 * 0.25))

    bad = (
        path.read_text()
        .replace("a.y -> b.x_in", "a.y -> b.flag_in")
        .replace("a.label_out -> b.label_in", "a.label_out -> b.n_in")
        .replace("a.mode_out -> b.n_in", "a.mode_out -> b.mode_in")
    )
    code, _, err = cosim("validate", scenario(tmp_path, bad, "bad.yaml"))
    assert code == EXIT_USAGE
    assert "type mismatch: a.y is Real, b.flag_in is Boolean" in err
    assert "type mismatch: a.label_out is String, b.n_in is Integer" in err
    loop = path.read_text().replace("a.y -> b.x_in", "a.y -> b.x_in\n  - b.y -> a.x_in")
    code, _, err = cosim("validate", scenario(tmp_path, loop, "loop.yaml"))
    assert code == EXIT_USAGE and "algebraic loop through a, b" in err


def test_a_unit_without_outputs_gets_no_channel(tmp_path, cosim, small_fmus):
    path = scenario(
        tmp_path,
        f"""
name: sink
stop_time: 0.3
units:
  counter: {{fmu: {small_fmus["counter"]}, step: 0.1}}
  sink: {{fmu: {small_fmus["sink"]}, step: 0.1}}
connections: [counter.count -> sink.u]
""",
    )
    assert set(run_ok(cosim, path, tmp_path / "r.mcap")) == {"/counter"}


def _auto_connect_fmus(folder) -> dict:
    """Units whose outputs share names with inputs elsewhere (docs/scenarios.md, auto_connect):
    ``maker``: the counter with its outputs renamed u (Integer) and v (Boolean); ``metres``:
    the feedthrough with x_in in m; ``real_s`` / ``real_m``: the feedthrough with its input
    renamed x_own and its output y renamed x_in, in s / in m."""
    units = '<UnitDefinitions><Unit name="m"/><Unit name="s"/></UnitDefinitions>\n  '
    maker = COUNTER_XML.replace('name="count"', 'name="u"').replace('name="at_limit"', 'name="v"')
    through = FEEDTHROUGH_XML.replace("<TypeDefinitions>", units + "<TypeDefinitions>")
    metres = through.replace('<Real start="0.25"/>', '<Real start="0.25" unit="m"/>')
    real = through.replace('name="x_in"', 'name="x_own"').replace('name="y"', 'name="x_in"')
    out = {"maker": build_fmu(folder / "maker", "counter", maker, COUNTER_C)}
    out["metres"] = build_fmu(folder / "metres", "feedthrough", metres, FEEDTHROUGH_C)
    for unit in ("s", "m"):
        xml = real.replace(
            'name="x_in" valueReference="1" causality="output" '
            'variability="continuous">\n      <Real/>',
            'name="x_in" valueReference="1" causality="output" '
            f'variability="continuous">\n      <Real unit="{unit}"/>',
        )
        assert xml != real
        out[f"real_{unit}"] = build_fmu(folder / f"real_{unit}", "feedthrough", xml, FEEDTHROUGH_C)
    return out


def test_auto_connect_joins_only_one_fitting_output_of_the_same_name(tmp_path, small_fmus):
    """auto_connect drives a still-open input from the one output of its name elsewhere, of a
    type that fits and in the same unit, inside the unit's group; never an input a listed
    connection drives. Ambiguous (two makers of u), a Boolean v for an Integer input, an
    x_in in s for one in m: left open."""
    from master.scenario import load_scenario
    from master.system import require_system

    fmus = _auto_connect_fmus(tmp_path)

    def links(units: str, connections: str = "[]") -> set[str]:
        path = scenario(
            tmp_path,
            f"name: auto\nstop_time: 0.3\nunits:\n{units}connections: {connections}\n",
            f"s{len(list(tmp_path.glob('s*.yaml')))}.yaml",
        )
        system = require_system(load_scenario(path), [])
        return {f"{l.src_unit}.{l.src_var} -> {l.dst_unit}.{l.dst_var}" for l in system.links}

    def unit(name, fmu, group=None):
        extra = f", group: {group}" if group else ""
        return f"  {name}: {{fmu: {fmus.get(fmu) or small_fmus[fmu]}, step: 0.1{extra}}}\n"

    two_makers = unit("a", "maker") + unit("b", "maker") + unit("echo", "echo")
    assert links(two_makers) == set()  # u ambiguous; v a Boolean, echo.v an Integer
    assert links(unit("a", "maker") + unit("echo", "echo")) == {"a.u -> echo.u"}
    grouped = unit("a", "maker", "left") + unit("b", "maker", "right")
    assert links(grouped + unit("echo", "echo", "left")) == {"a.u -> echo.u"}
    assert links(grouped + unit("echo", "echo", "right")) == {"b.u -> echo.u"}
    # a listed connection: the same group's a.u would drive echo.u too, and is not made
    assert links(grouped + unit("echo", "echo", "left"), "[b.u -> echo.u]") == {"b.u -> echo.u"}
    assert links(unit("src", "real_s") + unit("dst", "metres")) == set()
    assert links(unit("src", "real_m") + unit("dst", "metres")) == {"src.x_in -> dst.x_in"}


def test_the_step_order_puts_each_producer_before_its_consumers(tmp_path, small_fmus):
    """Gauss-Seidel order (docs: producers before consumers), whatever order the scenario
    lists the units in: counter.count drives sink.u, so counter steps first; units without
    connections between them keep the scenario's order."""
    from master.scenario import load_scenario
    from master.system import require_system

    def order(units: list[str], connections: str) -> list[str]:
        listed = "".join(
            f"  {name}: {{fmu: {small_fmus[name.rstrip('2')]}, step: 0.1}}\n" for name in units
        )
        path = scenario(
            tmp_path,
            f"name: order\nstop_time: 0.3\nunits:\n{listed}connections: {connections}\n",
            f"o{len(list(tmp_path.glob('o*.yaml')))}.yaml",
        )
        return require_system(load_scenario(path), []).order

    assert order(["sink", "counter"], "[counter.count -> sink.u]") == ["counter", "sink"]
    assert order(
        ["sink", "sink2", "counter"], "[counter.count -> sink2.u, counter.count -> sink.u]"
    ) == [
        "counter",
        "sink",
        "sink2",
    ]


def test_a_declared_fixed_step_must_be_the_step(tmp_path, cosim, small_fmus):
    text = counts_as_fmpy(tmp_path, cosim, "fixed", small_fmus["fixed"], "counter", 0.05)
    unit = Driven(small_fmus["fixed"])
    with pytest.raises(FMICallException):  # the FMU itself refuses another step
        unit.step(0.1)
    assert unit.messages == ["step 0.1 s: this FMU steps by 0.05 s only"]
    unit.close()
    path = scenario(tmp_path, text.replace("step: 0.05", "step: 0.1"), "other.yaml")
    for command in ("validate", "run"):
        code, _, err = cosim(
            command, path, *(["-o", tmp_path / "x.mcap"] if command == "run" else [])
        )
        assert code == EXIT_USAGE
        assert (
            "other.yaml:5: units.counter.step: counter_fixed.fmu cannot change its "
            "communication step (canHandleVariableCommunicationStepSize=false) and declares "
            "a step of 0.05 s; expected step: 0.05, got 0.1"
        ) in err, err
    assert not (tmp_path / "x.mcap").exists()


def test_a_fixed_step_after_a_unit_not_found_is_checked_too(tmp_path, cosim, small_fmus):
    """Each unit's capability flags are checked, also those after a unit whose FMU is not
    found: both problems are reported at once."""
    text = f"""
name: two
stop_time: 0.5
units:
  lost: {{fmu: nowhere.fmu, step: 0.1}}
  counter: {{fmu: {small_fmus["fixed"]}, step: 0.1}}
"""
    code, _, err = cosim("validate", scenario(tmp_path, text))
    assert code == EXIT_USAGE
    assert "units.lost.fmu: FMU 'nowhere.fmu' not found" in err, err
    assert "units.counter.step: counter_fixed.fmu cannot change its communication step" in err


def test_discard_from_do_step_ends_the_run_with_its_reason_and_a_finished_recording(
    tmp_path, cosim, small_fmus
):
    path = scenario(
        tmp_path,
        f"""
name: discard
stop_time: 1.0
units:
  counter: {{fmu: {small_fmus["discard"]}, step: 0.1}}
""",
    )
    code, _, err = cosim("run", path, "-o", tmp_path / "r.mcap")
    assert code == EXIT_FAILED
    assert "counter: fmi2DoStep returned fmi2Discard at t = 0.3 s" in err
    assert "cannot step past t = 0.35 s (asked for 0.4 s)" in err
    assert not (tmp_path / "r.mcap.part").exists()
    run = metadata(tmp_path / "r.mcap")["run"]
    assert run["status"] == "failed" and "fmi2Discard" in run["reason"]
    assert run["failed_unit"] == "counter" and run["failed_time_s"] == "0.3"
    topics = decoded(tmp_path / "r.mcap")
    reference = fmpy.simulate_fmu(
        str(small_fmus["discard"]), stop_time=0.3, step_size=0.1, output_interval=0.1
    )
    assert np.array_equal(field(topics["/counter"], "count"), reference["count"])
    ((t, log),) = topics["/log"]  # logged with the FMU's status even with logging off
    assert (t, log.level, log.name) == (300_000_000, 30, "counter")
    assert (log.stamp.sec, log.stamp.nanosec) == (0, 300_000_000)  # the message's own time
    assert log.msg == "[logStatusError] cannot step past t = 0.35 s (asked for 0.4 s)"


def test_an_fmu_instantiable_once_per_process_refuses_a_second_instance(
    tmp_path, cosim, small_fmus
):
    one = counts_as_fmpy(tmp_path, cosim, "once", small_fmus["once"], "first", 0.1)
    two = one + f"  second: {{fmu: {small_fmus['once']}, step: 0.1}}\n"
    code, _, err = cosim("validate", scenario(tmp_path, two, "two.yaml"))
    assert code == EXIT_USAGE
    assert (
        "two.yaml:6: units.second.fmu: counter_once.fmu can be instantiated only once per "
        "process (canBeInstantiatedOnlyOncePerProcess=true) and first already uses it"
    ) in err


def test_log_categories_are_shown_and_stored(tmp_path, cosim, small_fmus):
    text = f"""
name: log
stop_time: 1.5
units:
  counter: {{fmu: {small_fmus["counter"]}, step: 0.5, log: [logEvents]}}
"""
    code, _, err = cosim("run", scenario(tmp_path, text), "-o", tmp_path / "r.mcap")
    assert code == EXIT_OK, err
    lines = [line for line in err.splitlines() if line.startswith("FMU log: ")]
    assert lines == [
        f"FMU log: t = {t:g} s counter fmi2OK [logEvents]: count = {k + 1} at t = {(k + 1) / 2:g}"
        for k, t in enumerate([0, 0.5, 1.0])
    ]
    log = decoded(tmp_path / "r.mcap")["/log"]
    # each message at its step's start, to the nanosecond: 0, 0.5 s, 1 s
    assert [(t, m.msg, m.level) for t, m in log] == [
        (k * 500_000_000, f"[logEvents] count = {k + 1} at t = {(k + 1) / 2:g}", 20)
        for k in range(3)
    ]
    code, _, err = cosim(
        "run",
        scenario(tmp_path, text.replace(", log: [logEvents]", ""), "quiet.yaml"),
        "-o",
        tmp_path / "q.mcap",
    )
    assert code == EXIT_OK and "FMU log" not in err
    assert "/log" not in decoded(tmp_path / "q.mcap")
    code, _, err = cosim(
        "validate", scenario(tmp_path, text.replace("logEvents", "logNothing"), "bad.yaml")
    )
    assert code == EXIT_USAGE
    assert (
        "units.counter.log: no log category 'logNothing' in counter.fmu; it has "
        "logStatusError, logEvents"
    ) in err
    two_unknown = text.replace("log: [logEvents]", "log: [logEvents, logNothing, logNeither]")
    code, _, err = cosim("validate", scenario(tmp_path, two_unknown, "two.yaml"))
    assert code == EXIT_USAGE
    assert "no log category 'logNothing' in counter.fmu" in err  # the first unknown one


def _edited(source, target, edit=None, binary=None):
    with zipfile.ZipFile(source) as src, zipfile.ZipFile(target, "w") as dst:
        for name in src.namelist():
            data = src.read(name)
            if name == "modelDescription.xml" and edit:
                data = edit(data.decode()).encode()
            if name.startswith("binaries/") and binary is not None:
                data = binary(data)
            dst.writestr(name, data)
    return target


@pytest.mark.parametrize(
    "edit, binary, expected",
    [
        (
            lambda t: t.replace(
                'modelIdentifier="counter"', 'modelIdentifier="counter" needsExecutionTool="true"'
            ),
            None,
            'it needs its exporting tool to run (needsExecutionTool="true"), which this master '
            "cannot start",
        ),
        (
            lambda t: t.replace('modelIdentifier="counter"', 'modelIdentifier="counter2"'),
            None,
            f"no binary for this platform (binaries/{fmpy.platform}/counter2"
            f"{fmpy.sharedLibraryExtension}); it has {fmpy.platform}",
        ),
        (
            None,
            lambda data: b"not a library" + data[:100],
            f"binaries/{fmpy.platform}/counter{fmpy.sharedLibraryExtension} is not a shared library",
        ),
        (
            None,
            lambda data: data.replace(b"fmi2DoStep", b"fmi2DoStop"),
            f"binaries/{fmpy.platform}/counter{fmpy.sharedLibraryExtension} does not export "
            "fmi2DoStep",
        ),
    ],
)
def test_an_fmu_that_cannot_run_is_refused_before_the_run(
    tmp_path, cosim, small_fmus, edit, binary, expected
):
    fmu = _edited(small_fmus["counter"], tmp_path / "edited.fmu", edit, binary)
    path = scenario(tmp_path, f"name: x\nstop_time: 0.3\nunits:\n  c: {{fmu: {fmu}, step: 0.1}}\n")
    for command in ("validate", "run"):
        code, _, err = cosim(
            command, path, *(["-o", tmp_path / "r.mcap"] if command == "run" else [])
        )
        assert code == EXIT_USAGE
        assert f"s.yaml:4: units.c.fmu: {fmu}: {expected}" in err, err
    assert not (tmp_path / "r.mcap").exists()


def test_the_hand_written_fmus_are_valid_fmi_2(small_fmus):
    """fmpy's validator (schema, ModelStructure, start values) finds nothing in them: what the
    tests run is what another exporter may ship."""
    from fmpy.validation import validate_fmu

    assert {name: validate_fmu(str(path)) for name, path in small_fmus.items()} == {
        name: [] for name in small_fmus
    }


def _messages(path) -> list[tuple]:
    with open(path, "rb") as handle:
        return [
            (c.topic, m.log_time, m.publish_time, bytes(m.data))
            for _, c, m in make_reader(handle).iter_messages(log_time_order=False)
        ]


@pytest.mark.parametrize("failing", [False, True])
def test_the_compiled_loop_moves_integers_and_booleans_as_the_python_loop(
    tmp_path, small_fmus, failing
):
    """Integer and Boolean inputs and outputs in the native loop (master/_stepper.c): the
    same recording, byte for byte, as the Python reference loop, with several rates,
    decimation and a connection Integer -> Integer; and the same failure."""
    from master.run import run_scenario
    from master.schedule import SimulationError

    path = scenario(
        tmp_path,
        f"""
name: native
stop_time: 1.0
units:
  counter: {{fmu: {small_fmus["counter"]}, step: 0.1, parameters: {{increment: 3, limit: 20}}}}
  fast: {{fmu: {small_fmus["fixed"]}, step: 0.05, decimation: 3}}
  sink: {{fmu: {small_fmus["sink"]}, step: 0.1}}
  {"late: {fmu: " + str(small_fmus["discard"]) + ", step: 0.05}" if failing else ""}
connections: [counter.count -> sink.u]
""",
    )
    results = {}
    for engine in ("python", "native"):
        out = tmp_path / f"{engine}.mcap"
        try:
            summary = run_scenario(path, out, engine=engine, progress=False)
            outcome = (summary.fmi_calls, summary.steps)
        except SimulationError as exc:
            outcome = (str(exc), exc.unit, exc.t)
        results[engine] = (outcome, _messages(out))
    assert results["native"] == results["python"]
    messages = results["python"][1]
    assert {m[0] for m in messages} == {"/counter", "/fast"} | (
        {"/late", "/log"} if failing else set()
    )


def test_an_output_that_overflows_with_fmi2ok_stops_the_run_naming_it(tmp_path, small_fmus):
    """A unit that does not check its own outputs (the feedthrough's y = 1.5 x_in, fmi2OK):
    x_in = 1.5e308 from t = 0.5 s gives y = 2.25e308 = inf (above DBL_MAX = 1.8e308) on the
    step 0.5 -> 0.6 s. The Python loop (the feedthrough's Strings keep it off the compiled
    one) must stop there naming the unit, the output, its value and the time, with a failed
    recording that holds the steps before."""
    from master.run import run_scenario
    from master.schedule import SimulationError

    path = scenario(
        tmp_path,
        f"""
name: overflow
stop_time: 1.0
units:
  through: {{fmu: {small_fmus["feedthrough"]}, step: 0.1}}
events:
  - {{time: 0.5, set: through.x_in, value: 1.5e+308}}
""",
    )
    out = tmp_path / "overflow.mcap"
    with pytest.raises(SimulationError) as info:
        run_scenario(path, out, progress=False)
    assert "through: output y = inf at t = 0.6 s is not finite" in str(info.value)
    assert (info.value.unit, info.value.t) == ("through", pytest.approx(0.6))
    times = [t for topic, t, _, _ in _messages(out) if topic == "/through"]
    assert max(times) == pytest.approx(0.5e9)  # the steps before the overflow, not after


@pytest.mark.parametrize("engine", ["python", "native"])
def test_a_receiving_unit_shows_the_integers_and_booleans_it_was_given(
    tmp_path, small_fmus, engine
):
    """The echo unit copies its Integer and Boolean inputs to outputs at each step: what the
    loop set is seen. The counter counts 0, 3, ..., 18 (increment 3, limit 20) and is at its
    limit from 18 on; Gauss-Seidel feeds echo the counter's output of the same communication
    point. v holds int32's extremes: its scenario value -2**31, then 2**31 - 1 from the event
    at t = 0.5 s, which acts on the step that starts there (seen from t = 0.6 s on)."""
    from master.run import run_scenario

    path = scenario(
        tmp_path,
        f"""
name: echo
stop_time: 1.0
auto_connect: false
units:
  counter: {{fmu: {small_fmus["counter"]}, step: 0.1, parameters: {{increment: 3, limit: 20}}}}
  echo: {{fmu: {small_fmus["echo"]}, step: 0.1, inputs: {{v: -2147483648}}}}
connections: [counter.count -> echo.u, counter.at_limit -> echo.flag]
events:
  - {{time: 0.5, set: echo.v, value: 2147483647}}
""",
    )
    out = tmp_path / f"{engine}.mcap"
    run_scenario(path, out, engine=engine, progress=False)
    echo = decoded(out)["/echo"]
    counts = [min(3 * k, 18) for k in range(11)]
    assert [t for t, _ in echo] == [round(k * 1e8) for k in range(11)]
    assert field(echo, "seen_u").tolist() == counts
    assert field(echo, "seen_flag").tolist() == [c + 3 > 20 for c in counts]
    assert field(echo, "seen_v").tolist() == [-(2**31)] * 6 + [2**31 - 1] * 5


def test_boolean_and_string_inputs_from_the_command_line(tmp_path, cosim, small_fmus):
    path = scenario(
        tmp_path,
        f"""
name: set
stop_time: 0.3
units:
  through: {{fmu: {small_fmus["feedthrough"]}, step: 0.1}}
""",
    )
    settings = ("through.flag_in=false", "through.label_in=from the command line")
    through = run_ok(cosim, path, tmp_path / "r.mcap", *settings)["/through"]
    assert set(field(through, "label_out")) == {"got from the command line"}
    assert not field(through, "flag_out").any()  # its start value is true
    code, _, err = cosim("validate", path, "--set", "through.flag_in=1")
    assert code == EXIT_USAGE and "expected a Boolean value, got 1" in err


def test_outputs_that_would_share_a_ros2_field_are_refused_at_validate(tmp_path, cosim):
    """ROS 2 field names are the FMI names lower-cased (ROS 2 requires it): an FMU with the
    outputs `count` and `Count` cannot be recorded, and validate says so before any run."""
    xml = COUNTER_XML.replace('name="at_limit"', 'name="Count"')
    fmu = build_fmu(tmp_path / "fmu", "counter", xml, COUNTER_C)
    path = scenario(
        tmp_path,
        f"""
name: clash
stop_time: 1.0
units:
  counter: {{fmu: {fmu}, step: 0.1}}
""",
    )
    code, _, err = cosim("validate", path)
    assert code == EXIT_USAGE
    assert (
        "s.yaml:5: units.counter.fmu: counter.fmu: outputs count and Count would both be "
        "the ROS 2 field 'count'"
    ) in err


def test_the_recording_states_each_channel_step_and_the_time_simulated(tmp_path, cosim, small_fmus):
    """A channel's metadata names its unit's step (s) and decimation as the scenario gives
    them; the run's metadata the simulated time, the stop time for a run that ended there."""
    path = scenario(
        tmp_path,
        f"""
name: steps
stop_time: 0.5
units:
  counter: {{fmu: {small_fmus["counter"]}, step: 0.1, decimation: 2}}
""",
    )
    run_ok(cosim, path, tmp_path / "r.mcap")
    assert metadata(tmp_path / "r.mcap")["run"]["simulated_s"] == "0.5"
    with open(tmp_path / "r.mcap", "rb") as stream:
        channels = make_reader(stream).get_summary().channels.values()
    (counter,) = [c for c in channels if c.topic == "/counter"]
    assert (counter.metadata["step"], counter.metadata["decimation"]) == ("0.1", "2")


def _vector_fmu(folder, n: int):
    """An FMI 2.0 FMU of two Real vectors of ``n`` elements (FMI 2.0's structured naming,
    section 2.2.9: y[1] .. y[n] and u[1] .. u[n]): outputs y, inputs u (start 0)."""
    variables = [
        f'    <ScalarVariable name="y[{k}]" valueReference="{k - 1}" causality="output" '
        'variability="discrete" initial="exact">\n      <Real start="0"/>\n    </ScalarVariable>'
        for k in range(1, n + 1)
    ] + [
        f'    <ScalarVariable name="u[{k}]" valueReference="{n + k - 1}" causality="input" '
        'variability="discrete">\n      <Real start="0"/>\n    </ScalarVariable>'
        for k in range(1, n + 1)
    ]
    outputs = "".join(f'<Unknown index="{k}" dependencies=""/>' for k in range(1, n + 1))
    xml = f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Vectors" guid="{{0b5e0000-1111-4222-8333-000000000300}}"
    variableNamingConvention="structured">
  <CoSimulation modelIdentifier="sink"/>
  <ModelVariables>
{chr(10).join(variables)}
  </ModelVariables>
  <ModelStructure><Outputs>{outputs}</Outputs></ModelStructure>
</fmiModelDescription>
"""
    c = SINK_C.replace(
        "{0b5e0000-1111-4222-8333-444455556666}", "{0b5e0000-1111-4222-8333-000000000300}"
    )
    c = c.replace("#define N_REAL 0", f"#define N_REAL {2 * n}").replace(
        "#define N_INT 1", "#define N_INT 0"
    )
    return build_fmu(folder, "sink", xml, c)


def test_vectors_longer_than_256_elements_connect_element_by_element(tmp_path):
    """Two vectors of 300 elements each (docs/scenarios.md: naming two arrays connects them
    element by element, and the lengths must match): 300 links, y[k] -> u[k], no problem.
    (300 is past CPython's cached small ints, -5 .. 256: equal counts, distinct objects.)"""
    from master.scenario import load_scenario
    from master.system import require_system

    fmu = _vector_fmu(tmp_path / "vectors", 300)
    path = scenario(
        tmp_path,
        f"name: long\nstop_time: 0.3\nunits:\n  a: {{fmu: {fmu}, step: 0.1}}\n"
        f"  b: {{fmu: {fmu}, step: 0.1}}\nconnections: [a.y -> b.u]\n",
    )
    system = require_system(load_scenario(path), [])
    links = {(l.src_unit, l.src_var, l.dst_unit, l.dst_var) for l in system.links}
    assert links == {("a", f"y[{k}]", "b", f"u[{k}]") for k in range(1, 301)}
