"""A user's install: the wheel in a fresh virtual environment, used from an empty folder.

The project's files are copied (as git sees them), built into a wheel, installed non-editable
into a new venv, and the installed ``cosim`` runs, validates and verifies shipped scenarios by
name from an empty folder. Nothing may be written into site-packages: built FMUs go to the
per-user cache, recordings to the working folder.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]  # the checkout (this file is in .ci/)
IGNORED = shutil.ignore_patterns(".git", ".venv", "fmus", "runs", "build", "dist", "*.egg-info",
                                 "__pycache__", ".pytest_cache", "*.mcap")


def _source_copy(target: Path) -> Path:
    """The files a clean checkout has (tracked or new, not ignored), copied to ``target``."""
    listing = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=ROOT,
                             capture_output=True)
    if listing.returncode != 0:  # not a git checkout: copy the tree without generated files
        shutil.copytree(ROOT, target, ignore=IGNORED)
        return target
    for name in filter(None, listing.stdout.decode().split("\0")):
        source = ROOT / name
        if source.is_file():
            (target / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, target / name)
    return target


def _run(command: list[str], cwd: Path, env: dict) -> subprocess.CompletedProcess:
    result = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True)
    assert result.returncode == 0, (f"{' '.join(map(str, command))} exited "
                                    f"{result.returncode}:\n{result.stdout}\n{result.stderr}")
    return result


def _files(folder: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in folder.rglob("*") if p.is_file()}


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(the venv's bin folder, its site-packages, an environment without this checkout)."""
    work = tmp_path_factory.mktemp("install")
    source = _source_copy(work / "source")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    _run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(work / "wheel"),
          str(source)], work, env)
    wheel = next((work / "wheel").glob("robot_cosim-*.whl"))
    _run([sys.executable, "-m", "venv", str(work / "venv")], work, env)
    bin_dir = work / "venv" / "bin"
    _run([str(bin_dir / "python"), "-m", "pip", "install", "-q", str(wheel)], work, env)
    site = Path(_run([str(bin_dir / "python"), "-c", "import sysconfig; "
                      "print(sysconfig.get_paths()['purelib'])"], work, env).stdout.strip())
    fmus = Path(_run([str(bin_dir / "python"), "-c", "from cosim.app.locations import fmu_dir; "
                      "print(fmu_dir())"], work, env).stdout.strip())
    assert site not in fmus.parents
    yield bin_dir, site, env
    shutil.rmtree(fmus, ignore_errors=True)  # this venv's FMUs: no other run will use them


def test_the_installed_tool_runs_shipped_scenarios_from_an_empty_folder(installed,
                                                                        tmp_path):
    bin_dir, site, env = installed
    before = _files(site)
    cosim = str(bin_dir / "cosim")
    _run([cosim, "run", "paper_ctc_twin", "--stop-time", "0.05"], tmp_path, env)
    _run([cosim, "validate", "paper_ctc_twin"], tmp_path, env)
    _run([cosim, "verify", "--scenario", "twin_ctc_scaled_friction", "--stop-time", "0.05",
          "--factors", "1", "--json", "verify.json"], tmp_path, env)
    assert (tmp_path / "runs" / "paper_ctc_twin.mcap").is_file()
    assert not (tmp_path / "fmus").exists()  # the FMUs went to the per-user cache
    assert _files(site) == before, "the installed tool wrote into site-packages"


def test_the_installed_package_holds_its_data_and_not_the_checkouts_files(installed):
    bin_dir, site, env = installed
    shipped = {p.name for p in (site / "cosim" / "app" / "scenarios").glob("*.yaml")}
    assert shipped == {p.name for p in (ROOT / "cosim" / "app" / "scenarios").glob("*.yaml")}
    assert (site / "cosim" / "app" / "foxglove" / "twin_layout.json").is_file()
    assert not (site / "fmus").exists() and not (site / "tests").exists()
    listed = _run([str(bin_dir / "cosim"), "scenarios"], site.parent, env).stdout
    assert all(name.removesuffix(".yaml") in listed for name in shipped)
