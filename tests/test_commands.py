"""`cosim build`, the rebuild of stale FMUs before `cosim run`, `cosim verify` and `cosim bench`,
each run for real on FMUs built from this checkout's sources into a temporary folder."""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
from pathlib import Path

import pytest
from fmpy.validation import validate_fmu

from cosim.app import cli, locations
from fmu_sources.build import has_fmi3, project_units

EXIT_OK = 0


def _cosim(*argv) -> tuple[int, str, str]:
    """cli.main with its stdout and stderr captured (usable in module-scoped fixtures)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> tuple[Path, str]:
    """`cosim build --out DIR`: (DIR, what it printed)."""
    out = tmp_path_factory.mktemp("fmus")
    code, printed, err = _cosim("build", "--out", out)
    assert code == EXIT_OK, err
    return out, printed


@pytest.fixture
def project_fmus(built, monkeypatch) -> Path:
    """The commands look for FMUs only in the folder built above."""
    monkeypatch.setattr(locations, "fmu_search", lambda: [built[0]])
    monkeypatch.setattr(locations, "build_stale_fmus", lambda *_: [])
    return built[0]


def _fmu_stems() -> list[str]:
    """Every unit as FMI 2.0 (<unit>), the native ones as FMI 3.0 too (<unit>_fmi3)."""
    return sorted(
        [spec.name for spec in project_units()]
        + [f"{spec.name}_fmi3" for spec in project_units() if has_fmi3(spec)]
    )


def test_build_writes_every_unit_as_a_valid_fmu(built):
    out, printed = built
    names = _fmu_stems()
    assert [n for n in names if n.endswith("_fmi3")]  # the native units, also as FMI 3.0
    assert sorted(p.stem for p in out.glob("*.fmu")) == names
    for name in names:
        fmu = out / f"{name}.fmu"
        assert f"built {fmu}" in printed.splitlines()
        assert validate_fmu(str(fmu)) == [], name  # fmpy's schema and consistency checks
    code, again, _ = _cosim("build", "--out", out)
    assert code == EXIT_OK and again.startswith("cosim build: every FMU in ")


def test_a_run_rebuilds_the_stale_fmus_first(tmp_path, monkeypatch):
    """build_stale_fmus into fmu_dir(): all when the folder is empty, none when up to date,
    and before `cosim run`, exactly the FMU made older than its sources."""
    folder = tmp_path / "fmus"
    monkeypatch.setattr(locations, "fmu_dir", lambda: folder)
    monkeypatch.setattr(locations, "fmu_search", lambda: [folder])
    assert sorted(p.stem for p in locations.build_stale_fmus()) == _fmu_stems()
    assert locations.build_stale_fmus() == []
    old = folder / "mechanics.fmu"
    os.utime(old, (1_000_000_000, 1_000_000_000))  # 2001: older than every source
    scenario = tmp_path / "falling.yaml"
    scenario.write_text(
        "name: falling\nstop_time: 0.01\nunits:\n  mechanics:\n"
        "    fmu: mechanics.fmu\n    step: 1.0e-3\n"
        "    inputs: {tau_j: 0, dtau_dq: 0, dtau_dqd: 0, "
        "f_ext: [0, 0, 0, 0, 0, 0]}\n"
    )
    code, _, err = _cosim("run", scenario, "-o", tmp_path / "falling.mcap")
    assert code == EXIT_OK, err
    assert f"cosim: built mechanics.fmu in {folder}" in err
    assert old.stat().st_mtime > 1_000_000_000
    assert locations.build_stale_fmus() == []


def test_verify_writes_the_error_bound_and_a_shrinking_coupling_error(project_fmus, tmp_path):
    """A short `cosim verify`: the JSON holds the bound and the check against it, the energy
    balance within its bound, and halving every step at least halves the coupling error
    (measured against the held-speed reference over 0.05 s: 1.31e-6 -> 3.71e-7 rad, 3.5x; a
    first-order coupling gives 2x)."""
    out = tmp_path / "verify.json"
    code, printed, err = _cosim(
        "verify",
        "--scenario",
        "paper_ctc_twin",
        "--stop-time",
        "0.05",
        "--factors",
        "1,2",
        "--json",
        out,
    )
    assert code == EXIT_OK, err
    (result,) = json.loads(out.read_text())["scenarios"]
    one, two = result["rows"]
    assert (one["factor"], two["factor"]) == (1, 2)
    assert result["error_bound_rad"] == 1e-3
    assert result["error_ok"] is True and one["max_err_rad"] <= result["error_bound_rad"]
    for row in (one, two):
        assert row["max_err_rad"] == max(row["max_err_per_joint_rad"]) > 0
    assert two["held_err_rad"] <= one["held_err_rad"] / 2
    assert two["held_shrink"] == pytest.approx(one["held_err_rad"] / two["held_err_rad"])
    assert result["energy"]["ok"] is True and abs(result["energy"]["relative"]) <= 0.01
    assert "verify: passed" in printed


def _numbers(value, path=""):
    """(path, number) of every number in a JSON document."""
    if isinstance(value, dict):
        for key, item in value.items():
            yield from _numbers(item, f"{path}.{key}")
    elif isinstance(value, list):
        for i, item in enumerate(value):
            yield from _numbers(item, f"{path}[{i}]")
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        yield path, value


def test_bench_quick_times_are_finite_and_positive(project_fmus, tmp_path):
    out = tmp_path / "bench.json"
    code, _, err = _cosim(
        "bench", "--quick", "--repeats", "1", "--stop-time", "0.05", "--json", out
    )
    assert code == EXIT_OK, err
    results = json.loads(out.read_text())
    numbers = dict(_numbers(results))
    assert len(numbers) > 50
    bad = {p: v for p, v in numbers.items() if not (math.isfinite(v) and v > 0)}
    assert not bad
    for row in results["paper"]:
        assert row["ratio"] == pytest.approx(row["ours_s"] / row["paper_s"], rel=1e-12)
    for run in results["twin"]:
        assert run["real_time_factor"] == pytest.approx(
            run["simulated_s"] / run["wall_loop_s"], rel=1e-12
        )
