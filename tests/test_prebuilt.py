"""Compiled code a wheel carries is found by its sources alone: with it in support/prebuilt/ no
compiler is asked for (a failing one is set), without it the same call compiles (and fails)."""

from __future__ import annotations

import stat

import pytest

import support.toolchain as toolchain
from cosim import kinematics_compiled
from fmu_sources import user_fmu
from master import stepper


@pytest.fixture
def failing_compiler(tmp_path, monkeypatch):
    """CC and CXX that fail loudly, and an empty cache: any compile fails."""
    program = tmp_path / "no-compiler"
    program.write_text("#!/bin/sh\necho 'a compiler was called' >&2\nexit 1\n")
    program.chmod(program.stat().st_mode | stat.S_IEXEC)
    monkeypatch.setenv("CC", str(program))
    monkeypatch.setenv("CXX", str(program))
    monkeypatch.setenv(toolchain.CACHE_ENV, str(tmp_path / "empty_cache"))
    toolchain.compiler_version.cache_clear()
    yield
    toolchain.compiler_version.cache_clear()


@pytest.mark.parametrize(
    "build",
    [
        kinematics_compiled.build_library,
        stepper.build_library,
        user_fmu.loader_library,
        user_fmu.front_end_library,
    ],
    ids=["kinematics", "stepper", "unit loader", "unit front end"],
)
def test_a_prebuilt_library_needs_no_compiler(build, tmp_path, monkeypatch, failing_compiler):
    prebuilt = tmp_path / "prebuilt"
    with monkeypatch.context() as build_env:  # the wheel's build: a real compiler, copied out
        build_env.delenv("CC")
        build_env.delenv("CXX")
        build_env.setenv(toolchain.PREBUILT_OUT_ENV, str(prebuilt))
        toolchain.compiler_version.cache_clear()
        built = build()
    copied = list(prebuilt.rglob("*"))
    assert [p.read_bytes() for p in copied if p.is_file()] == [built.read_bytes()]

    toolchain.compiler_version.cache_clear()
    monkeypatch.setattr(toolchain, "PREBUILT_DIR", prebuilt)  # installed from that wheel
    found = build()
    assert prebuilt in found.parents and found.read_bytes() == built.read_bytes()

    monkeypatch.setattr(toolchain, "PREBUILT_DIR", tmp_path / "none")  # a wheel without it
    with pytest.raises(
        toolchain.ToolchainError,
        match=r"no-compiler does not work \(`--version` "
        r"exited 1: a compiler was called\): compiling needs a C(\+\+)? compiler",
    ):
        build()


@pytest.mark.parametrize(
    "find, needed",
    [
        (toolchain.c_compiler, "C compiler (install gcc"),
        (toolchain.cxx_compiler, "C++ compiler (install g++"),
    ],
)
def test_no_compiler_is_one_line_naming_what_is_needed(find, needed, tmp_path, monkeypatch):
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.delenv("CXX", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path))  # a PATH with no compiler on it
    with pytest.raises(toolchain.ToolchainError) as raised:
        find()
    assert "\n" not in str(raised.value) and needed in str(raised.value), str(raised.value)


def test_an_fmu_is_the_same_bytes_from_the_same_sources(tmp_path):
    """Two builds of one unit, in other folders and seconds apart: the same archive, byte for
    byte (what a wheel carries is what `cosim build` makes)."""
    import time

    from fmu_sources import drives
    from fmu_sources.build import build_fmu

    first = build_fmu(drives.unit_spec(), tmp_path / "one").read_bytes()
    time.sleep(2.1)  # a zip's time stamps have a resolution of 2 s
    assert build_fmu(drives.unit_spec(), tmp_path / "two").read_bytes() == first


def test_cosim_build_without_a_compiler_says_so_in_one_line(tmp_path, failing_compiler, capsys):
    from cosim.app.cli import EXIT_FAILED, main

    assert main(["build", "--force", "--out", str(tmp_path / "fmus"), "drives"]) == EXIT_FAILED
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("cosim build: the compiler "), err
    assert "compiling needs a C compiler (install gcc" in err, err
