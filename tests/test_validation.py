"""Every validation message of the system checks, each at its file:line and key: events,
the time grid, parameters and inputs of the wrong kind, doubly driven inputs, element counts.
(The scenario schema's own messages are in tests/test_master.py.) The scenario is
tests/test_master.py's SMALL_CHAIN, of the small FMUs of tests/c_fmus.py."""

from __future__ import annotations

import pytest

from tests.test_master import SMALL_CHAIN, line_of, problems_of, write

EVENT = "events:\n  - {{time: {time}, set: {target}, value: {value}}}\n"


def _with_event(time="0.01", target='"plant.f_ext[1]"', value="5.0"):
    return lambda text: text + EVENT.format(time=time, target=target, value=value)


CASES = {
    "event on no unit": (
        _with_event(target="nowhere"),
        "set: nowhere",
        "events[0].set: expected 'unit.variable' of a unit in this scenario, got 'nowhere'",
    ),
    "event on an unknown variable": (
        _with_event(target="plant.f_xyz"),
        "f_xyz",
        "events[0].set: no scalar variable 'f_xyz' in plant (plant.fmu)",
    ),
    "event on an output": (
        _with_event(target='"plant.x[1]"'),
        "plant.x[1]",
        "events[0].set: plant.x[1] is a continuous output; events set inputs or tunable parameters",
    ),
    "event between communication points": (
        _with_event(time="0.0105"),
        "0.0105",
        "events[0].time: t = 0.0105 s is not a communication point of plant (step 0.001 s)",
    ),
    "event value of the wrong type": (
        _with_event(target='"regulator.kp[1]"', value="high"),
        "value: high",
        "events[0].value: regulator.kp[1]: expected a Real value, got 'high'",
    ),
    "stop time off the grid": (
        lambda t: t.replace("stop_time: 0.05", "stop_time: 0.0505\nbase_step: 1.0e-3"),
        "stop_time: 0.0505",
        "stop_time: stop_time 0.0505 s is not a multiple of the base step 0.001 s",
    ),
    "a step off the base step's grid": (
        lambda t: t.replace("stop_time: 0.05", "stop_time: 0.05\nbase_step: 1.0e-3").replace(
            "clock: {fmu: counter.fmu, step: 1.0e-3}",
            "clock: {fmu: counter.fmu, step: 1.5e-3}",
        ),
        "step: 1.5e-3",
        "units.clock.step: step 0.0015 s is not an integer multiple of the base step 0.001 s",
    ),
    "an input's element of the wrong type": (
        lambda t: t.replace("inputs: {f_ext: [0, 0]}", "inputs: {f_ext: [0, x]}"),
        "f_ext: [0, x",
        "units.plant.inputs.f_ext: f_ext[2]: expected a Real value, got 'x'",
    ),
    "a viewer of no unit": (
        lambda t: t + "viewer: {unit: nowhere}\n",
        "unit: nowhere",
        "viewer.unit: no unit 'nowhere'",
    ),
    "the second viewer of no unit": (
        lambda t: t + "viewer:\n  - {unit: plant, prefix: a}\n  - {unit: nowhere, prefix: b}\n",
        "unit: nowhere",
        "viewer[1].unit: no unit 'nowhere'",
    ),
    "a parameter that is an output": (
        lambda t: t.replace("parameters: {mode: pd}", "parameters: {mode: pd, err: 1.0}"),
        "err: 1.0",
        "units.regulator.parameters.err: err[1] is an output, not a parameter",
    ),
    "an input that is a parameter": (
        lambda t: t.replace("inputs: {f_ext: [0, 0]}", "inputs: {f_ext: [0, 0], x0: 0.1}"),
        "x0: 0.1",
        "units.plant.inputs.x0: x0[1] is not an input",
    ),
    "a parameter below its minimum": (
        lambda t: t.replace("parameters: {mode: pd}", "parameters: {mode: pd, kp: -1.0}"),
        "kp: -1.0",
        "units.regulator.parameters.kp: -1.0 is below its minimum 0",
    ),
    "an event's value above its maximum": (
        _with_event(target='"regulator.x_ref[2]"', value="1.5"),
        "value: 1.5",
        "events[0].value: regulator.x_ref[2]: 1.5 is above its maximum 1",
    ),
    "an input driven twice": (
        lambda t: t + "  - plant.x -> regulator.x_meas\n",
        "connections:",
        "connections: regulator.x_meas[1] is driven twice (by plant.x[1] and plant.x[1])",
    ),
    "element counts that differ": (
        lambda t: t.replace("plant.x -> regulator.x_meas", "plant.span -> regulator.x_meas"),
        "plant.span",
        "connections[0]: plant.span has 3 elements but regulator.x_meas has 2",
    ),
}


@pytest.mark.parametrize("case", CASES)
def test_each_system_problem_names_file_line_key(tmp_path, small_fmu_dir, case):
    edit, needle, expected = CASES[case]
    text = edit(SMALL_CHAIN)
    path = write(tmp_path, text)
    problems = problems_of(path, small_fmu_dir)
    line = line_of(text, needle)
    assert any(
        p == f"{path}:{line}: {expected}" or p.startswith(f"{path}:{line}: {expected}")
        for p in problems
    ), problems


def test_a_base_step_whose_grid_holds_every_step_and_the_stop_time_is_no_problem(
    tmp_path, small_fmu_dir
):
    """A given base step is checked, not refused: 1 ms steps and a 50 ms stop time are on
    the 1 ms grid (and the 0.5 ms one)."""
    for base in ("1.0e-3", "5.0e-4"):
        text = SMALL_CHAIN.replace("stop_time: 0.05", f"stop_time: 0.05\nbase_step: {base}")
        assert problems_of(write(tmp_path, text), small_fmu_dir) == [], base


def test_a_binary_value_is_hexadecimal_text():
    """FMI 3.0 Binary start values are hexadecimal text (xs:hexBinary); "666f6f" is the bytes
    of ASCII "foo" (f = 0x66, o = 0x6f), with or without 0x."""
    from master.system import binary_value

    assert binary_value("666f6f") == (b"foo", None)
    assert binary_value("0x666F6F") == (b"foo", None)
    assert binary_value(b"\x00\xff") == (b"\x00\xff", None)
    for bad in ("xyz", "666", 5):
        value, why = binary_value(bad)
        assert value is None and "hexadecimal" in why, bad


# A scenario with schema errors of every kind the schema knows (a top-level key, a unit's step,
# decimation and unknown key, an input value, a connection, an event time) and system errors
# behind them (a parameter's length, a connection's variable, an event's variable), and the
# same scenario with only its schema errors fixed.
SCHEMA_AND_SYSTEM = (
    SMALL_CHAIN.replace("stop_time: 0.05", "stop_time: 0.05\ncolour: red")
    .replace("parameters: {mode: pd}", "parameters: {mode: pd, kp: [1, 2, 3]}")
    .replace("drive: {fmu: drive.fmu, step: 1.0e-3}", "drive: {fmu: drive.fmu, step: fast}")
    .replace(
        "clock: {fmu: counter.fmu, step: 1.0e-3}",
        "clock: {fmu: counter.fmu, step: 1.0e-3, decimation: 0, size: 3}",
    )
    .replace("inputs: {f_ext: [0, 0]}", "inputs: {f_ext: high}")
    .replace(
        "  - plant.v -> regulator.v_meas\n",
        "  - plant.v -> regulator.v_meas\n  - plant.v -> regulator.nothing\n  - 5\n",
    )
    + """events:
  - {time: 0.01, set: regulator.nope, value: 3}
  - {time: -1, set: "regulator.kp[1]", value: 3}
"""
)
SCHEMA_FIXED = (
    SCHEMA_AND_SYSTEM.replace("\ncolour: red", "")
    .replace("step: fast", "step: 1.0e-3")
    .replace(", decimation: 0, size: 3", "")
    .replace("f_ext: high", "f_ext: [0, 0]")
    .replace("  - 5\n", "")
    .replace("time: -1", "time: 0.02")
)


def test_schema_errors_do_not_hide_the_system_errors(tmp_path, small_fmu_dir):
    """Every problem at once: the checks against the FMUs run on what the schema accepted, so
    fixing the schema's problems reveals no new one (each reported problem is at its line)."""
    from master.scenario import ScenarioError, load_scenario
    from master.system import scenario_problems

    bad = write(tmp_path, SCHEMA_AND_SYSTEM, "bad.yaml")
    with pytest.raises(ScenarioError) as info:
        load_scenario(bad)
    reported = {(p.line, p.key, p.message) for p in scenario_problems(info.value, [small_fmu_dir])}
    fixed = write(tmp_path, SCHEMA_FIXED, "bad.yaml")  # same lines: one file, two versions
    assert SCHEMA_FIXED.count("\n") == SCHEMA_AND_SYSTEM.count("\n") - 2  # colour, the 5
    remaining = problems_of(fixed, small_fmu_dir)
    assert len(remaining) == 3, remaining  # kp's length, regulator.nothing, regulator.nope
    shift = {"kp": 1, "nothing": 1, "nope": 2}  # lines removed above each in the fixed file
    for text in remaining:
        line, key, message = text.split(": ", 1)[0].rsplit(":", 1)[1], *text.split(": ", 2)[1:]
        word = next(w for w in shift if w in message)
        assert (int(line) + shift[word], key, message) in reported, (text, reported)
    schema_keys = {
        "colour",
        "units.drive.step",
        "units.clock.decimation",
        "units.clock.size",
        "units.plant.inputs.f_ext",
        "connections[3]",
        "events[1].time",
    }
    assert schema_keys <= {key for _, key, _ in reported}
    assert len(reported) == len(schema_keys) + 3  # nothing that follows from the drive left out


def test_every_event_on_no_unit_is_reported_not_only_the_first(tmp_path, small_fmu_dir):
    """Validation reports every problem at once: two events that name no unit are two."""
    text = SMALL_CHAIN + "events:\n  - {time: 0.01, set: nowhere, value: 1.0}\n"
    text += "  - {time: 0.02, set: elsewhere, value: 2.0}\n"
    path = write(tmp_path, text)
    problems = problems_of(path, small_fmu_dir)
    for index, target in enumerate(("nowhere", "elsewhere")):
        expected = (
            f"{path}:{line_of(text, target)}: events[{index}].set: expected 'unit.variable' "
            f"of a unit in this scenario, got {target!r}"
        )
        assert expected in problems, problems


def test_every_bad_input_of_a_unit_is_reported_not_only_the_first(tmp_path, small_fmu_dir):
    """Validation reports every problem at once: two inputs the FMU does not have are two
    problems, each at its own key and line."""
    text = SMALL_CHAIN.replace(
        "inputs: {f_ext: [0, 0]}",
        "inputs:\n      f_ext: [0, 0]\n      nothing: 1.0\n      nada: 2.0",
    )
    path = write(tmp_path, text)
    problems = problems_of(path, small_fmu_dir)
    for name in ("nothing", "nada"):
        expected = (
            f"{path}:{line_of(text, name)}: units.plant.inputs.{name}: no variable "
            f"{name!r} in plant.fmu"
        )
        assert expected in problems, problems


def test_a_robot_file_gives_no_value_to_what_is_no_parameter(tmp_path):
    """``robot_file`` stands for a unit's robot parameters (dh_alpha, link1_mass, ...). A unit
    whose variables of those names are outputs (the small drive, its force[1], force[2]
    renamed dh_alpha[1], dh_alpha[2]) gets that said at the robot_file's line, as a parameter
    given by name would, instead of its outputs being set."""
    import cosim.app  # noqa: F401 - registers robot_file (master.parameter_sources)
    from c_fmus import DRIVE_C, DRIVE_XML, build_fmu
    from fmu_sources.build import default_robot_file

    xml = DRIVE_XML.replace('name="force[1]"', 'name="dh_alpha[1]"').replace(
        'name="force[2]"', 'name="dh_alpha[2]"'
    )
    build_fmu(tmp_path, "drive", xml, DRIVE_C)
    text = (
        "name: arm\nstop_time: 0.01\nunits:\n"
        "  arm:\n    fmu: drive.fmu\n    step: 1.0e-3\n"
        f"    parameters: {{robot_file: {default_robot_file()}}}\n"
    )
    path = write(tmp_path, text)
    assert problems_of(path, tmp_path) == [
        f"{path}:{line_of(text, 'robot_file')}: units.arm.parameters.robot_file: "
        "dh_alpha[1] is an output, not a parameter"
    ]
