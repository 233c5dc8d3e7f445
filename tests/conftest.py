"""Fixtures shared by the test modules: FMUs built once a session.

``fmu_dir``: the shipped FMUs (what `cosim build` makes), in one folder that no test writes
into; a module that needs other FMUs beside them (a Python variant, a faulty unit) defines its
own ``fmu_dir``, which takes precedence in that module.
``small_fmus``: the hand-written FMUs of tests/c_fmus.py (another exporter's units), for the
master's generic behaviour without the robot's units; ``small_fmu_dir``: their folder.
``faulty_dir``: a folder with faulty.fmu (tests/faulty_slave.py), a unit that fails on purpose.
``cosim``: the command line in the test's process, main(args) -> (exit code, stdout, stderr),
with the twin's FMUs not built (for scenarios of other FMUs).
``cmaster``: tests/cmaster/fmi2_cmaster.c compiled, a second FMI 2.0 master that shares no code
with fmpy or the project's master.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from c_fmus import (
    COUNTER_C,
    COUNTER_XML,
    DRIVE_C,
    DRIVE_XML,
    ECHO_C,
    ECHO_XML,
    FEEDTHROUGH_C,
    FEEDTHROUGH_XML,
    PLANT_C,
    PLANT_XML,
    REGULATOR_C,
    REGULATOR_XML,
    SINK_C,
    SINK_XML,
    build_fmu,
    counter_variant,
)
from fmu_sources.build import UnitSpec, build_all, fmi_headers
from fmu_sources.build import build_fmu as build_unit_fmu
from support.toolchain import c_compiler

import faulty_slave


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("fmus")
    build_all(out)
    return out


@pytest.fixture(scope="session")
def small_fmus(tmp_path_factory) -> dict:
    """name -> path: counter, feedthrough (gain 1.5 from its resources), sink, echo, the
    counter's variants fixed, discard and once (c_fmus.counter_variant), and the small chain
    regulator, drive and plant; all in one folder (``small_fmu_dir``)."""
    folder = tmp_path_factory.mktemp("c_fmus")
    built = {
        "counter": build_fmu(folder, "counter", COUNTER_XML, COUNTER_C),
        "feedthrough": build_fmu(
            folder, "feedthrough", FEEDTHROUGH_XML, FEEDTHROUGH_C, {"gain.txt": "1.5\n"}
        ),
        "sink": build_fmu(folder, "sink", SINK_XML, SINK_C),
        "echo": build_fmu(folder, "echo", ECHO_XML, ECHO_C),
        "regulator": build_fmu(folder, "regulator", REGULATOR_XML, REGULATOR_C),
        "drive": build_fmu(folder, "drive", DRIVE_XML, DRIVE_C),
        "plant": build_fmu(folder, "plant", PLANT_XML, PLANT_C),
    }
    for kind in ("fixed", "discard", "once"):
        identifier, xml, c = counter_variant(kind)
        built[kind] = build_fmu(folder, identifier, xml, c)
    return built


@pytest.fixture(scope="session")
def faulty_dir(tmp_path_factory) -> Path:
    """A folder with faulty.fmu, a unit that fails on purpose (tests/faulty_slave.py, a
    Python FMU), alone: none of the robot's FMUs."""
    out = tmp_path_factory.mktemp("faulty")
    spec = UnitSpec(
        "faulty",
        faulty_slave.FaultySlave.table,
        "fails on purpose",
        slave="faulty_slave:FaultySlave",
    )
    build_unit_fmu(spec, out)
    return out


@pytest.fixture(scope="session")
def small_fmu_dir(small_fmus) -> Path:
    """The folder of the ``small_fmus``, to search for them by file name (plant.fmu)."""
    return small_fmus["counter"].parent


@pytest.fixture(scope="session")
def cmaster(tmp_path_factory) -> Path:
    exe = tmp_path_factory.mktemp("cmaster") / "fmi2_cmaster"
    subprocess.run(
        [
            c_compiler(),
            "-O1",
            "-std=c11",
            f"-I{fmi_headers()}",
            str(Path(__file__).parent / "cmaster" / "fmi2_cmaster.c"),
            "-o",
            str(exe),
            "-ldl",
        ],
        check=True,
        capture_output=True,
    )
    return exe


@pytest.fixture
def cosim(monkeypatch, capsys):
    """main(args) -> (exit code, stdout, stderr); the twin's FMUs are not built."""
    from cosim.app import locations
    from cosim.app.cli import main

    monkeypatch.setattr(locations, "build_stale_fmus", lambda *_: [])

    def run(*args):
        code = main([str(a) for a in args])
        out, err = capsys.readouterr()
        assert "Traceback" not in err
        return code, out, err

    return run
