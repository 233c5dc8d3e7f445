"""A variable's range is written once, in its unit's table (Var min/max), and everything
follows it: the modelDescription's min/max, the C front end's check on set, the Python
reference's check, ``cosim validate`` at the scenario's line, and the changes of a live run or
an --events-from replay."""

from __future__ import annotations

import re
from dataclasses import replace

import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException

from cosim.app.cli import main
from cosim.app.locations import SCENARIO_DIR, build_stale_fmus, fmu_dir
from fmu_helpers import Driven, initialized_slave
from fmu_sources import drivetrain
from fmu_sources.build import build_fmu
from fmu_sources.drivetrain.reference import RigidSlave
from fmu_sources.slave import FmuError
from fmu_sources.variables import Table
from master.scenario import load_scenario
from master.steering import check_change, settable
from master.system import build_system

NARROW_T_C = 10.0  # N m: the test's own bound for the Coulomb torques (their start: 10)


def narrowed(table: Table) -> Table:
    """The rigid drivetrain's table with T_C[1..6] at most NARROW_T_C."""
    return Table(
        tuple(replace(v, max=NARROW_T_C) if v.base_name == "T_C" else v for v in table.variables)
    )


@pytest.fixture(scope="module")
def shipped():
    build_stale_fmus()
    return fmu_dir()


def scenario_with(folder, text_edit) -> tuple:
    """paper_ctc_twin edited, in ``folder``: (path, text)."""
    text = text_edit((SCENARIO_DIR / "paper_ctc_twin.yaml").read_text())
    path = folder / "scenario.yaml"
    path.write_text(text)
    return path, text


def line_of(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if needle in line)


def refused_at(path, text: str, needle: str, message: str, capsys) -> str:
    """`cosim validate path` exits 2 saying ``message`` at the line of ``text`` that holds
    ``needle``; its stderr."""
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"{path}:{line_of(text, needle)}: {message}" in err, err
    return err


def set_t_c(value: str):
    def edit(text: str) -> str:
        old = "    parameters: {friction_model: stribeck}"
        assert text.count(old) == 1
        return text.replace(
            old, f"    parameters: {{friction_model: stribeck,\n                 T_C: {value}}}"
        )

    return edit


def test_a_bound_changed_in_the_table_is_followed_everywhere(shipped, tmp_path, capsys):
    """T_C's max narrowed to 10 N m in the table alone: the built modelDescription says 10,
    the C unit refuses 10.5 N m on set naming it, the Python reference on the same table
    refuses it at the exit of initialization, and `cosim validate` reports a scenario's 10.5
    at its line; the shipped table takes 10.5 N m everywhere."""
    spec = replace(drivetrain.unit_spec(), table=narrowed(drivetrain.TABLE))
    fmu = build_fmu(spec, tmp_path)
    md = read_model_description(str(fmu))
    assert {float(v.max) for v in md.modelVariables if v.name.startswith("T_C[")} == {10.0}
    message = "T_C[1] = 10.5: expected <= 10 (its max)"

    unit = Driven(fmu, init=False)
    with pytest.raises(FMICallException):
        unit.set("T_C[1]", 10.5)
    assert unit.messages[-1] == f"fmi2SetReal: {message}"
    unit.set("T_C[1]", 4.0)  # inside
    unit.fmu.freeInstance()
    shipped_unit = Driven(shipped / "drivetrain.fmu", parameters={"T_C[1]": 10.5})
    shipped_unit.close()

    class NarrowReference(RigidSlave):
        table = narrowed(drivetrain.TABLE)

    with pytest.raises(FmuError, match="^ref: " + re.escape(message)):
        initialized_slave(NarrowReference, "ref", tmp_path, {"T_C": 10.5}, {})
    initialized_slave(RigidSlave, "ref", tmp_path, {"T_C": 10.5}, {})

    path, text = scenario_with(tmp_path, set_t_c("[10.5, 6.0, 6.0, 1.2, 1.2, 0.3]"))
    # drivetrain.fmu found next to the scenario
    message = "units.drivetrain.parameters.T_C: 10.5 is above its maximum 10"
    refused_at(path, text, "T_C:", message, capsys)
    (tmp_path / "drivetrain.fmu").unlink()
    assert main(["validate", str(path)]) == 0  # the shipped one


def test_an_out_of_range_value_is_reported_at_its_line(shipped, tmp_path, capsys):
    """A Coulomb torque of 1e9 N m in a scenario, a --set gear efficiency of 0.1 % and an
    event's Coulomb torque of 1e30 N m: each one line naming the file, line and key."""
    path, text = scenario_with(tmp_path, set_t_c("1.0e9"))
    message = "units.drivetrain.parameters.T_C: 1000000000.0 is above its maximum 100000"
    assert "Traceback" not in refused_at(path, text, "T_C:", message, capsys)
    assert main(["validate", "paper_ctc_twin", "--set", "drivetrain.eta=0.001"]) == 2
    assert (
        "units.drivetrain.parameters.eta: 0.001 is below its minimum 0.01"
        in capsys.readouterr().err
    )
    path, text = scenario_with(
        tmp_path,
        lambda t: t + 'events:\n  - {time: 0.5, set: "drivetrain.T_C[1]", value: 1.0e30}\n',
    )
    message = "events[0].value: drivetrain.T_C[1]: 1e+30 is above its maximum 100000"
    refused_at(path, text, "1.0e30", message, capsys)


def test_a_live_or_replayed_change_outside_the_range_is_refused(shipped, tmp_path):
    """The changes a live client or an --events-from file sends are checked against the same
    ranges before they reach a unit (a tunable friction torque here; the mechanics' f_ext in
    test_a_flange_force_of_1e12_newton_is_refused_before_any_step): a clear refusal, the run
    goes on."""
    path, _ = scenario_with(tmp_path, lambda t: t)
    system, problems = build_system(load_scenario(path), [shipped])
    assert not problems
    targets = settable(system)
    assert check_change(targets, "drivetrain.T_C[1]", 12.0) == ("drivetrain", "T_C[1]", 12.0)
    with pytest.raises(ValueError, match=r"drivetrain.T_C\[1\]: -1.0 is below its minimum 0"):
        check_change(targets, "drivetrain.T_C[1]", -1.0)
    with pytest.raises(ValueError, match=r"w_brk\[3\]: 5000.0 is above its maximum 1000"):
        check_change(targets, "drivetrain.w_brk[3]", 5000.0)


def test_a_flange_force_of_1e12_newton_is_refused_before_any_step(shipped, tmp_path, capsys):
    """Issue 29: mechanics.f_ext[1] = 1e12 N by --set, by an event or by a live client was
    taken as finite and the mechanics' next step never returned. The mechanics' table bounds
    the flange forces at 1e5 N (docs/architecture.md, Bounded steps): validate and run refuse
    the --set and the event at their line with exit 2 and write nothing; a live change is
    refused with the same bound."""
    out = tmp_path / "out.mcap"
    expected = "f_ext[1]: 1000000000000.0 is above its maximum 100000"
    for command in (["validate", "paper_ctc_twin"], ["run", "paper_ctc_twin", "-o", str(out)]):
        assert main([*command, "--set", "mechanics.f_ext[1]=1e12"]) == 2
        err = capsys.readouterr().err
        # at the unit's inputs: line, where f_ext is given (a --set of an input sets it there)
        assert f"paper_ctc_twin.yaml:26: units.mechanics.inputs.{expected}" in err, err
        assert "Traceback" not in err
    assert not out.exists()
    path, text = scenario_with(
        tmp_path,
        lambda t: t + 'events:\n  - {time: 0.5, set: "mechanics.f_ext[1]", value: 1.0e12}\n',
    )
    for command in (["validate", str(path)], ["run", str(path), "-o", str(out)]):
        assert main(command) == 2
        err = capsys.readouterr().err
        assert f"{path}:{line_of(text, '1.0e12')}: events[0].value: mechanics.{expected}" in err, (
            err
        )
        assert "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scenario.yaml"]
    system, problems = build_system(load_scenario(SCENARIO_DIR / "paper_ctc_twin.yaml"), [shipped])
    assert not problems
    targets = settable(system)
    assert check_change(targets, "mechanics.f_ext[1]", 5e4) == ("mechanics", "f_ext[1]", 5e4)
    with pytest.raises(
        ValueError,
        match=r"mechanics.f_ext\[1\]: 1000000000000.0 is above its "
        r"maximum 100000",
    ):
        check_change(targets, "mechanics.f_ext[1]", 1e12)
