"""Every shipped FMU travels: it runs in a process that cannot see the project (a C master in an
empty environment, from a folder that holds nothing else), its binaries need no library beyond
the base system and no glibc newer than manylinux_2_28's, and no archive holds a path of the
machine that built it.

The checks use binutils (readelf, objdump), not the project's own build code: they are what a
user's machine and auditwheel's manylinux_2_28 policy ask."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description

from helpers_host import BASE_SYSTEM
from fmu_sources.build import build_fmu, project_units

UNITS = [spec.name for spec in project_units()]
# the newest symbol versions manylinux_2_28 allows (auditwheel's policy: glibc 2.28, gcc 8)
NEWEST = {"GLIBC": (2, 28), "GLIBCXX": (3, 4, 24), "CXXABI": (1, 3, 11), "GCC": (7, 0, 0)}
SIMULATED_S = 1.0  # of each FMU's default experiment


@pytest.fixture(scope="module")
def shipped(tmp_path_factory) -> dict[str, Path]:
    """Every shipped FMU, built from the sources into a folder of its own."""
    out = tmp_path_factory.mktemp("shipped")
    return {spec.name: build_fmu(spec, out) for spec in project_units()}


def _binaries(fmu: Path, into: Path) -> list[Path]:
    """The ELF files of an FMU archive, extracted into ``into``."""
    found = []
    with zipfile.ZipFile(fmu) as archive:
        for info in archive.infolist():
            data = archive.read(info)
            if data.startswith(b"\x7fELF"):
                path = into / info.filename
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_bytes(data)
                found.append(path)
    return found


def _versions(binary: Path) -> dict[str, tuple[int, ...]]:
    """The newest version of each versioned namespace (GLIBC, GLIBCXX, CXXABI, GCC) that the
    binary's dynamic symbols need (objdump -T)."""
    text = subprocess.run(
        ["objdump", "-T", str(binary)], capture_output=True, text=True, check=True
    ).stdout
    newest: dict[str, tuple[int, ...]] = {}
    for space, version in re.findall(r"\b(GLIBC|GLIBCXX|CXXABI|GCC)_([0-9][0-9.]*)", text):
        numbers = tuple(int(p) for p in version.split("."))
        newest[space] = max(newest.get(space, numbers), numbers)
    return newest


@pytest.mark.parametrize("unit", UNITS)
def test_an_fmu_runs_in_an_empty_environment(unit, shipped, cmaster, tmp_path):
    """Copied alone into an empty folder and run by a C master with no environment at all (no
    PATH, no PYTHONPATH, no LD_LIBRARY_PATH, no libpython loaded): it instantiates,
    initialises and steps one second of its default experiment."""
    alone = tmp_path / "alone"
    alone.mkdir()
    fmu = Path(shutil.copy(shipped[unit], alone))
    with zipfile.ZipFile(fmu) as archive:
        archive.extractall(alone / "unzipped")
    md = read_model_description(str(fmu))
    step = md.defaultExperiment.stepSize if md.defaultExperiment else None
    h = float(step) if step else 1e-3
    outputs = [
        v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"
    ][:4]
    result = subprocess.run(
        [
            str(cmaster),
            str(alone / "unzipped"),
            md.coSimulation.modelIdentifier,
            md.guid,
            str(round(SIMULATED_S / h)),
            repr(h),
            ",".join(map(str, outputs)),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        env={},
        cwd=alone,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    last = result.stdout.splitlines()[-1].split()
    assert float(last[0]) == pytest.approx(SIMULATED_S)
    assert len(last) == 1 + len(outputs)


@pytest.mark.parametrize("unit", UNITS)
def test_an_fmu_needs_only_the_base_system(unit, shipped, tmp_path):
    """Every binary in the archive needs only base-system libraries or others in the archive,
    found through $ORIGIN if at all, and no symbol version newer than manylinux_2_28's."""
    binaries = _binaries(shipped[unit], tmp_path)
    assert binaries, "no binary in the archive"
    carried = {b.name for b in binaries}
    for binary in binaries:
        dynamic = subprocess.run(
            ["readelf", "-d", str(binary)], capture_output=True, text=True, check=True
        ).stdout
        needed = set(re.findall(r"\(NEEDED\).*\[(.+)\]", dynamic))
        assert needed <= BASE_SYSTEM | carried, (binary.name, needed - BASE_SYSTEM - carried)
        for path in re.findall(r"\((?:RPATH|RUNPATH)\).*\[(.+)\]", dynamic):
            assert all(p.startswith("$ORIGIN") for p in path.split(":")), (binary.name, path)
        for space, version in _versions(binary).items():
            assert version <= NEWEST[space], (binary.name, space, version)


def _build_paths() -> set[bytes]:
    """Paths of this machine that a build could leave in an archive: the checkout, the Python
    environment, the home and temporary folders."""
    checkout = Path(__file__).resolve().parents[1]
    paths = {
        checkout,
        Path(sys.prefix),
        Path(sysconfig.get_paths()["purelib"]),
        Path.home(),
        Path(tempfile.gettempdir()),
    }
    return {str(p).encode() for p in paths if len(str(p)) > 1}


@pytest.mark.parametrize("unit", UNITS)
def test_an_archive_holds_no_build_path(unit, shipped):
    """No file of the archive (binaries, modelDescription, resources) names a folder of the
    machine that built it."""
    paths = _build_paths()
    with zipfile.ZipFile(shipped[unit]) as archive:
        for info in archive.infolist():
            data = archive.read(info)
            found = [p.decode() for p in paths if p in data]
            assert not found, (info.filename, found)
