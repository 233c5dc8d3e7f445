"""The documentation: docs/units.md is current and matches the built FMUs, the scenario and
sweep pages document every key of their schemas, the README stays a front door, every relative
link resolves, and nothing points outside the repository."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest
from fmpy import read_model_description

from fmu_helpers import build_fmus
from fmu_sources import units_doc
from fmu_sources.build import project_units

ROOT = Path(__file__).resolve().parents[1]
UNITS_MD = ROOT / "docs" / "units.md"
README_MAX_BYTES = 12 * 1024

_ROW_NAME = re.compile(r"^\| `(?P<name>[^`]+)` \|")
_ARRAY = re.compile(r"^(?P<base>.+)\[1\.\.(?P<n>\d+)\]$")
_LINK = re.compile(r"\[[^\]]*\]\((?P<target>[^)\s]+)\)")
# written in pieces so that this file does not match itself
_OUTSIDE = re.compile(r"\.\./" + r"shared\b|/work/" + r"shared\b|\bDESIGN" + r"(\.md| section)")


def _documented_names(text: str) -> dict[str, set[str]]:
    """unit -> the scalar names its section of units.md lists (arrays expanded)."""
    names: dict[str, set[str]] = {}
    unit = None
    for line in text.splitlines():
        if line.startswith("## "):
            unit = line[3:].strip()
            names[unit] = set()
        elif unit and (match := _ROW_NAME.match(line)):
            array = _ARRAY.match(match["name"])
            if array:
                names[unit] |= {f"{array['base']}[{i}]" for i in range(1, int(array["n"]) + 1)}
            else:
                names[unit].add(match["name"])
    return names


@pytest.fixture(scope="module")
def built_fmus(tmp_path_factory) -> Path:
    return build_fmus(tmp_path_factory.mktemp("fmus"), project_units())


def test_units_md_is_generated_from_the_tables():
    assert UNITS_MD.read_text() == units_doc.render(), (
        f"docs/units.md is out of date with the variable tables; run `{units_doc.COMMAND}`"
    )


def test_units_md_lists_every_variable_of_the_built_fmus(built_fmus):
    documented = _documented_names(UNITS_MD.read_text())
    fmus = sorted(built_fmus.glob("*.fmu"))
    assert {f.stem for f in fmus} == set(documented)
    for fmu in fmus:
        in_fmu = {v.name for v in read_model_description(str(fmu)).modelVariables}
        assert documented[fmu.stem] == in_fmu, (
            f"{fmu.name}: missing from docs/units.md: {sorted(in_fmu - documented[fmu.stem])}; "
            f"documented but not in the FMU: {sorted(documented[fmu.stem] - in_fmu)}"
        )


def _documented_keys(page: Path) -> set[str]:
    """The keys a page's tables document: the first cell of each row, one or more `key`s."""
    keys = set()
    for line in page.read_text().splitlines():
        if line.startswith("| `"):
            keys |= set(re.findall(r"`([a-z_]+)`", line.split("|")[1]))
    return keys


def test_scenarios_md_documents_every_key_of_the_schema():
    from master.scenario import EventConfig, ScenarioModel, UnitConfig, ViewerConfig

    documented = _documented_keys(ROOT / "docs" / "scenarios.md")
    for model in (ScenarioModel, UnitConfig, EventConfig, ViewerConfig):
        missing = set(model.model_fields) - documented
        assert not missing, f"docs/scenarios.md lacks {model.__name__} keys {sorted(missing)}"


def test_sweeps_md_documents_every_key_of_the_schema():
    from cosim.app.sweep import AxisModel, SweepModel

    documented = _documented_keys(ROOT / "docs" / "sweeps.md")
    for model in (SweepModel, AxisModel):
        missing = set(model.model_fields) - documented
        assert not missing, f"docs/sweeps.md lacks {model.__name__} keys {sorted(missing)}"


def test_readme_is_a_front_door():
    size = (ROOT / "README.md").stat().st_size
    assert size <= README_MAX_BYTES, (
        f"README.md is {size} bytes, more than {README_MAX_BYTES}: move details to docs/"
    )


def _tracked_text_files() -> list[Path]:
    listed = (
        subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True)
        .stdout.decode()
        .split("\0")
    )
    files = []
    for name in filter(None, listed):
        path = ROOT / name
        if path.is_file() and b"\0" not in path.read_bytes()[:8192]:
            files.append(path)
    return files


def test_no_file_refers_outside_the_repository():
    files = _tracked_text_files()
    assert ROOT / "README.md" in files
    offenders = [
        f"{path.relative_to(ROOT)}:{i}: {line.strip()}"
        for path in files
        for i, line in enumerate(path.read_text(errors="replace").splitlines(), 1)
        if _OUTSIDE.search(line)
    ]
    assert not offenders, (
        "references to files outside the repository (cite "
        "docs/architecture.md instead):\n" + "\n".join(offenders)
    )


def test_relative_links_of_the_docs_resolve():
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    broken = []
    for page in pages:
        for i, line in enumerate(page.read_text().splitlines(), 1):
            for match in _LINK.finditer(line):
                target = match["target"].split("#", 1)[0]
                if not target or re.match(r"^[a-z]+:", target):
                    continue  # an anchor on the same page, or https:, mailto:
                if not (page.parent / target).exists():
                    broken.append(f"{page.relative_to(ROOT)}:{i}: {match['target']}")
    assert not broken, "links to files that do not exist:\n" + "\n".join(broken)
