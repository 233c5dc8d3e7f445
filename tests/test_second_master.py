"""The FMUs run in a second, independent FMI master (a small C program sharing no code with
fmpy or the project's master) and give the same results as through fmpy."""

from __future__ import annotations

import shutil
import subprocess
import sysconfig
import tempfile
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description

from fmu_helpers import Driven
from fmu_sources import controller, drives, drivetrain, mechanics
from fmu_sources.build import build_fmu


def _libpython() -> str:
    return str(Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("LDLIBRARY"))


def _run_cmaster(
    exe,
    fmu: Path,
    steps: int,
    h: float,
    outputs: list[str],
    reals: dict,
    strings: dict = None,
    python: bool = True,
) -> np.ndarray:
    """The C master's table; ``python``: with libpython loaded first (for Python units),
    else in an empty environment and an empty working folder."""
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipped = tempfile.mkdtemp(prefix="cmaster_")
    empty = tempfile.mkdtemp(prefix="cmaster_cwd_")
    try:
        extract(str(fmu), unzipped)
        args = [
            str(exe),
            unzipped,
            md.coSimulation.modelIdentifier,
            md.guid,
            str(steps),
            repr(h),
            ",".join(str(vr[n]) for n in outputs),
        ]
        if python:
            args += ["--libpython", _libpython()]
        for name, value in reals.items():
            args += ["--real", f"{vr[name]}={value!r}"]
        enumerations = {
            v.name: {item.name: item.value for item in v.declaredType.items}
            for v in md.modelVariables
            if v.type == "Enumeration"
        }
        for name, value in (strings or {}).items():  # an Enumeration by its item's name
            if name in enumerations:
                args += ["--integer", f"{vr[name]}={enumerations[name][value]}"]
            else:
                args += ["--string", f"{vr[name]}={value}"]
        result = subprocess.run(
            args,
            capture_output=True,
            text=True,
            timeout=120,
            env=None if python else {},
            cwd=None if python else empty,
        )
        assert result.returncode == 0, result.stderr
        return np.loadtxt(result.stdout.splitlines(), ndmin=2)
    finally:
        shutil.rmtree(unzipped, ignore_errors=True)
        shutil.rmtree(empty, ignore_errors=True)


def _fmpy_rows(unit: Driven, steps: int, outputs: list[str]) -> np.ndarray:
    """``outputs`` after each of ``steps`` steps of 1 ms through fmpy, a row a step (as the C
    master's table without its time column); the unit closed after."""
    rows = []
    for _ in range(steps):
        unit.step(1e-3)
        rows.append([unit.get(n) for n in outputs])
    unit.close()
    return np.array(rows)


def test_mechanics_in_a_c_master_matches_fmpy(cmaster, tmp_path):
    """The native mechanics in the C master without Python, in an empty environment: the
    same bits as through fmpy."""
    fmu = build_fmu(mechanics.unit_spec(), tmp_path)
    q0 = {f"q0[{i}]": 0.1 * i for i in range(1, 7)}
    outputs = [f"q[{i}]" for i in range(1, 7)] + ["e_pot"]
    table = _run_cmaster(cmaster, fmu, 200, 1e-3, outputs, q0, python=False)
    rows = _fmpy_rows(Driven(fmu, parameters=q0), 200, outputs)
    assert table.shape == (200, 8)
    assert np.array_equal(table[:, 1:], rows)
    assert np.abs(table[-1, 1:7] - table[0, 1:7]).max() > 1e-2  # it did move (it falls)


def test_drivetrain_in_a_c_master_matches_fmpy(cmaster, tmp_path):
    fmu = build_fmu(drivetrain.unit_spec(), tmp_path)
    inputs = {"tau_m[1]": 1.5, "qd[1]": 0.003, "tau_m[6]": -0.2, "qd[6]": -2.0}
    outputs = ["tau_j[1]", "tau_j[6]", "dtau_dqd[1]"]
    table = _run_cmaster(cmaster, fmu, 5, 1e-3, outputs, inputs, {"friction_model": "stribeck"})
    unit = Driven(fmu, parameters={"friction_model": "stribeck"}, inputs=inputs)
    unit.step(1e-3)
    expected = [unit.get(n) for n in outputs]
    unit.close()
    assert np.allclose(table[-1, 1:], expected, rtol=1e-14, atol=0)


def test_c_drives_in_a_c_master_match_fmpy(cmaster, tmp_path):
    """The C drives need no Python at all (no --libpython needed, but harmless)."""
    fmu = build_fmu(drives.unit_spec(), tmp_path)
    inputs = {"tau_m_ref[2]": 1.0, "omega_m[2]": 80.0, "tau_m_ref[5]": -0.3}
    outputs = ["i_q[2]", "tau_m[2]", "i_q[5]", "e_dc"]
    table = _run_cmaster(cmaster, fmu, 20, 1e-3, outputs, inputs, {"fidelity": "switching"})
    rows = _fmpy_rows(Driven(fmu, parameters={"fidelity": "switching", **inputs}), 20, outputs)
    assert np.array_equal(table[:, 1:], rows)
    assert table[-1, 1] > 0.5  # the current rose towards tau / k_t


def test_the_controller_runs_in_a_c_master_without_python(cmaster, tmp_path):
    """controller.fmu in the C master with no libpython, an empty environment and an empty
    working folder (what a host without our Python has): computed torque on the Eq. 23 motion
    with a measured angle held, the same numbers as through fmpy, bit for bit."""
    fmu = build_fmu(controller.unit_spec(), tmp_path)
    inputs = {f"q_meas[{i}]": 0.01 * i for i in range(1, 7)}
    inputs["kp[3]"] = 150.0
    outputs = ["tau_m_ref[1]", "tau_ref[3]", "q_ref[2]", "err[6]", "qd_est[4]"]
    table = _run_cmaster(cmaster, fmu, 300, 1e-3, outputs, inputs, python=False)
    unit = Driven(
        fmu,
        parameters={"kp[3]": 150.0},
        inputs={k: v for k, v in inputs.items() if k.startswith("q_meas")},
    )
    assert np.array_equal(table[:, 1:], _fmpy_rows(unit, 300, outputs))
    assert np.ptp(table[:, 3]) > 0.01  # rad: q_ref[2] moved, the Eq. 23 reference ran
