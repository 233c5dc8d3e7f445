"""A user's install: the binary wheel, checked by auditwheel, installed into a fresh virtual
environment and used from an empty folder on a machine with no C or C++ compiler.

The project's files are copied (as git sees them) and built into a wheel (scikit-build-core:
the shipped FMUs and the compiled kernels inside), which ``auditwheel repair`` tags
manylinux_2_28 and ``auditwheel show`` checks. The wheel is installed non-editable into a new
venv; the installed ``cosim`` runs with a PATH that holds no compiler and with CC/CXX naming a
program that fails loudly (and leaves a mark), a cache folder of its own and nothing of this
checkout. Nothing may be compiled and nothing written into site-packages. The proof that the
no-compiler set-up bites: the same run from the same wheel without its prebuilt parts fails,
saying which compiler it needs.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]  # the checkout (this file is in .ci/)
IGNORED = shutil.ignore_patterns(
    ".git",
    ".venv",
    "fmus",
    "runs",
    "build",
    "dist",
    "*.egg-info",
    "__pycache__",
    ".pytest_cache",
    "*.mcap",
)
PLATFORM = "manylinux_2_28_x86_64"
COMPILERS = re.compile(
    r"^(cc|c\+\+|cpp|gcc|g\+\+|clang|clang\+\+|x86_64-linux-gnu-(gcc|g\+\+|cpp)"
    r"|[a-z0-9_]*-?(gcc|g\+\+|clang)(-[0-9.]+)?)$"
)
PREBUILT = ("fmu_sources/prebuilt/", "support/prebuilt/")


def _source_copy(target: Path) -> Path:
    """The files a clean checkout has (tracked or new, not ignored), copied to ``target``."""
    listing = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=ROOT, capture_output=True
    )
    if listing.returncode != 0:  # not a git checkout: copy the tree without generated files
        shutil.copytree(ROOT, target, ignore=IGNORED)
        return target
    for name in filter(None, listing.stdout.decode().split("\0")):
        source = ROOT / name
        if source.is_file():
            (target / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, target / name)
    return target


def _run(command: list, cwd: Path, env: dict) -> subprocess.CompletedProcess:
    result = subprocess.run(
        [str(c) for c in command], cwd=cwd, env=env, capture_output=True, text=True
    )
    assert result.returncode == 0, (
        f"{' '.join(map(str, command))} exited "
        f"{result.returncode}:\n{result.stdout}\n{result.stderr}"
    )
    return result


def _files(folder: Path) -> dict[str, tuple[int, int]]:
    return {
        str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns)
        for p in folder.rglob("*")
        if p.is_file()
    }


def _no_compiler_bin(folder: Path) -> tuple[Path, Path]:
    """A bin folder with every program of the PATH but the compilers, and a 'compiler' that
    fails loudly and leaves a mark; returns (the folder, the mark's path)."""
    folder.mkdir()
    mark = folder.parent / "a-compiler-was-called"
    for entry in os.environ.get("PATH", "").split(os.pathsep):
        if not entry or not Path(entry).is_dir():
            continue
        for program in Path(entry).iterdir():
            if not COMPILERS.match(program.name) and not (folder / program.name).exists():
                (folder / program.name).symlink_to(program)
    failing = folder.parent / "failing-compiler"
    failing.write_text(
        f'#!/bin/sh\necho "$0 $*" >> {mark}\n'
        "echo 'no compiler on this machine (CI: the wheel must not compile)' >&2\n"
        "exit 97\n"
    )
    failing.chmod(0o755)
    return folder, mark


def _auditwheel_env() -> dict:
    """auditwheel finds patchelf (the PyPI package's program) on the PATH."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    return env


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """The repaired wheel (auditwheel repair --plat manylinux_2_28_x86_64)."""
    work = tmp_path_factory.mktemp("wheel")
    source = _source_copy(work / "source")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    # built by the pip of an empty venv: the build sees only what the backend asks for
    _run([sys.executable, "-m", "venv", work / "builder"], work, env)
    _run(
        [
            work / "builder" / "bin" / "python",
            "-m",
            "pip",
            "wheel",
            "-q",
            "--no-deps",
            "-w",
            work / "raw",
            source,
        ],
        work,
        env,
    )
    raw = next((work / "raw").glob("robot_cosim-*.whl"))
    _run(
        [
            sys.executable,
            "-m",
            "auditwheel",
            "repair",
            "--plat",
            PLATFORM,
            "-w",
            work / "repaired",
            raw,
        ],
        work,
        _auditwheel_env(),
    )
    return next((work / "repaired").glob("robot_cosim-*.whl"))


@pytest.fixture(scope="module")
def installed(wheel, tmp_path_factory):
    """(the venv's bin folder, its site-packages, the environment of a machine without a
    compiler, the mark a compiler call leaves, the install's wall time in s)."""
    work = tmp_path_factory.mktemp("install")
    bin_path, mark = _no_compiler_bin(work / "bin")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env.update(
        PATH=str(bin_path),
        CC=str(work / "failing-compiler"),
        CXX=str(work / "failing-compiler"),
        XDG_CACHE_HOME=str(work / "cache"),
        HOME=str(work / "home"),
    )
    (work / "home").mkdir()
    started = time.monotonic()
    _run([sys.executable, "-m", "venv", work / "venv"], work, env)
    venv_bin = work / "venv" / "bin"
    _run([venv_bin / "python", "-m", "pip", "install", "-q", wheel], work, env)
    install_s = time.monotonic() - started
    env["PATH"] = f"{venv_bin}{os.pathsep}{bin_path}"
    site = Path(
        _run(
            [
                venv_bin / "python",
                "-c",
                "import sysconfig; print(sysconfig.get_paths()['purelib'])",
            ],
            work,
            env,
        ).stdout.strip()
    )
    return venv_bin, site, env, mark, install_s


def test_auditwheel_accepts_the_wheel_with_no_outside_library(wheel, tmp_path):
    shown = subprocess.run(
        [sys.executable, "-m", "auditwheel", "show", str(wheel)],
        capture_output=True,
        text=True,
        env=_auditwheel_env(),
    )
    assert shown.returncode == 0, shown.stderr
    text = " ".join(shown.stdout.split())
    tag = re.search(r'consistent with the following platform tag: "manylinux_2_(\d+)_x86_64"', text)
    assert tag and int(tag.group(1)) <= 28, text
    assert "external shared libraries" not in text, text  # what it says of an outside library
    assert wheel.name.endswith(f"{PLATFORM}.whl"), wheel.name
    with zipfile.ZipFile(wheel) as archive:
        names = archive.namelist()
    assert not [n for n in names if ".libs/" in n], "auditwheel grafted outside libraries"
    assert any(n.startswith(PREBUILT[0]) and n.endswith(".fmu") for n in names)
    assert any(n.startswith(PREBUILT[1]) and n.endswith(".so") for n in names)


def test_the_installed_tool_runs_from_an_empty_folder_without_a_compiler(installed, tmp_path):
    venv_bin, site, env, mark, install_s = installed
    before = _files(site)
    cosim = venv_bin / "cosim"
    started = time.monotonic()
    _run([cosim, "run", "paper_ctc_twin", "--stop-time", "0.5"], tmp_path, env)
    first_run_s = time.monotonic() - started
    print(
        f"\npip install of the wheel into a fresh venv: {install_s:.1f} s; first "
        f"0.5 s run: {first_run_s:.1f} s; together {install_s + first_run_s:.1f} s"
    )
    _run([cosim, "validate", "twin_push"], tmp_path, env)
    _run(
        [
            cosim,
            "verify",
            "--scenario",
            "paper_ctc_model",
            "--stop-time",
            "0.05",
            "--factors",
            "1",
            "--json",
            "verify.json",
        ],
        tmp_path,
        env,
    )
    _run([cosim, "export-ssp", "paper_ctc_twin", "-o", "paper_ctc_twin.ssp"], tmp_path, env)
    assert (tmp_path / "runs" / "paper_ctc_twin.mcap").is_file()
    assert zipfile.is_zipfile(tmp_path / "paper_ctc_twin.ssp")
    assert json.loads((tmp_path / "verify.json").read_text())
    assert not (tmp_path / "fmus").exists()
    assert not mark.exists(), mark.read_text()
    assert _files(site) == before, "the installed tool wrote into site-packages"


def test_the_wheels_fmus_are_the_bytes_cosim_build_makes(wheel, tmp_path):
    """The checkout's builder (the code path of `cosim build` and `cosim build --fmi 3`) gives
    the same archives, FMI 2.0 and 3.0."""
    from fmu_sources.build import FMI_VERSIONS, build_all

    built = {
        p.name: hashlib.sha256(p.read_bytes()).hexdigest()
        for p in build_all(tmp_path / "built", fmi=FMI_VERSIONS)
    }
    with zipfile.ZipFile(wheel) as archive:
        carried = {
            Path(n).name: hashlib.sha256(archive.read(n)).hexdigest()
            for n in archive.namelist()
            if n.startswith(PREBUILT[0]) and n.endswith(".fmu")
        }
    assert carried == built


def test_the_installed_package_holds_its_data_and_not_the_checkouts_files(installed):
    venv_bin, site, env, _, _ = installed
    shipped = {p.name for p in (site / "cosim" / "app" / "scenarios").glob("*.yaml")}
    assert shipped == {p.name for p in (ROOT / "cosim" / "app" / "scenarios").glob("*.yaml")}
    assert (site / "cosim" / "app" / "foxglove" / "twin_layout.json").is_file()
    assert not (site / "fmus").exists() and not (site / "tests").exists()
    listed = _run([venv_bin / "cosim", "scenarios"], site.parent, env).stdout
    assert all(name.removesuffix(".yaml") in listed for name in shipped)


def test_without_its_prebuilt_parts_the_same_run_needs_the_compiler(wheel, installed, tmp_path):
    """The proof that the set-up above has no compiler: the wheel with its prebuilt FMUs and
    kernels taken out, installed over the same venv, cannot run and says what it needs in one
    line (it runs last: it replaces the installed package)."""
    venv_bin, site, env, mark, _ = installed
    stripped = tmp_path / wheel.name
    with zipfile.ZipFile(wheel) as source, zipfile.ZipFile(stripped, "w") as target:
        for info in source.infolist():
            if not info.filename.startswith(PREBUILT):
                target.writestr(info, source.read(info))
    _run(
        [
            venv_bin / "python",
            "-m",
            "pip",
            "install",
            "-q",
            "--no-deps",
            "--force-reinstall",
            stripped,
        ],
        tmp_path,
        env,
    )
    (tmp_path / "run").mkdir()
    result = subprocess.run(
        [str(venv_bin / "cosim"), "run", "paper_ctc_twin", "--stop-time", "0.5"],
        cwd=tmp_path / "run",
        env=env,
        capture_output=True,
        text=True,
    )
    assert result.returncode != 0
    message = result.stderr.strip()
    assert "Traceback" not in message and len(message.splitlines()) == 1, message
    assert "failing-compiler" in message, message
    assert mark.exists()  # the compiler was asked for, and failed
