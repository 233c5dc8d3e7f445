"""A parameter's bounds live once, in its unit's variable table: change one there and the
modelDescription (read by fmpy), the native unit's own check (the C front end, called through
fmpy) and `cosim validate` (at the scenario's line) all follow. And an out-of-range
drivetrain.T_C in a scenario is reported at its line with the shipped FMU."""

from __future__ import annotations

from dataclasses import replace

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

from cosim.app.cli import EXIT_USAGE, main
from fmu_sources import drivetrain
from fmu_sources.build import UnitSpec, build_fmu
from fmu_sources.drivetrain import FRICTION_TORQUE_N_M
from fmu_sources.variables import Table

SCENARIO = """\
name: bounds
stop_time: 0.01
units:
  drivetrain:
    fmu: {fmu}
    step: 1.0e-3
    parameters:
      friction_model: coulomb_viscous
      T_C[1]: {value!r}
"""


def _narrowed(bound: float) -> UnitSpec:
    """The rigid drivetrain with the T_C entries' maximum set to ``bound`` in its table."""
    spec = drivetrain.unit_spec()
    table = Table(
        tuple(
            replace(v, max=bound) if v.name.startswith("T_C[") else v for v in spec.table.variables
        )
    )
    return replace(spec, table=table)


def _validate(tmp_path, fmu, value, capsys) -> tuple[int, str]:
    scenario = tmp_path / f"bounds_{value:g}.yaml"
    scenario.write_text(SCENARIO.format(fmu=fmu, value=value))
    code = main(["validate", str(scenario)])
    return code, capsys.readouterr().err


@pytest.fixture(scope="module")
def narrowed(tmp_path_factory):
    """(the FMU built with T_C's maximum at 2x its largest start, that bound)."""
    starts = [v.start for v in drivetrain.unit_spec().table.variables if v.name.startswith("T_C[")]
    bound = 2.0 * max(starts)
    assert bound < FRICTION_TORQUE_N_M  # a bound of this test's own, not the shipped one
    out = tmp_path_factory.mktemp("narrowed")
    return build_fmu(_narrowed(bound), out), bound


def test_the_model_description_carries_the_tables_bound(narrowed):
    fmu, bound = narrowed
    variables = {v.name: v for v in read_model_description(str(fmu)).modelVariables}
    assert float(variables["T_C[1]"].max) == bound
    assert float(variables["T_C[1]"].min) == 0.0


def test_the_native_unit_refuses_a_value_beyond_the_tables_bound(narrowed, tmp_path):
    fmu, bound = narrowed
    md = read_model_description(str(fmu))
    vr = next(v.valueReference for v in md.modelVariables if v.name == "T_C[1]")
    slave = FMU2Slave(
        guid=md.guid,
        unzipDirectory=extract(str(fmu), str(tmp_path / "x")),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="d",
    )
    slave.instantiate()
    try:
        slave.setReal([vr], [0.9 * bound])  # inside: taken
        with pytest.raises(FMICallException):
            slave.setReal([vr], [1.1 * bound])
    finally:
        slave.freeInstance()


def test_validate_reports_a_value_beyond_the_tables_bound_at_its_line(narrowed, tmp_path, capsys):
    fmu, bound = narrowed
    code, err = _validate(tmp_path, fmu, 1.1 * bound, capsys)
    assert code == EXIT_USAGE, err
    assert f"bounds_{1.1 * bound:g}.yaml:9: units.drivetrain.parameters.T_C[1]: " in err, err
    assert f"is above its maximum {bound:g}" in err, err
    assert _validate(tmp_path, fmu, 0.9 * bound, capsys)[0] == 0


def test_an_out_of_range_coulomb_torque_is_reported_at_its_line(fmu_dir, tmp_path, capsys):
    code, err = _validate(tmp_path, fmu_dir / "drivetrain.fmu", 2.0 * FRICTION_TORQUE_N_M, capsys)
    assert code == EXIT_USAGE, err
    assert ":9: units.drivetrain.parameters.T_C[1]: " in err, err
    assert f"is above its maximum {FRICTION_TORQUE_N_M:g}" in err, err
