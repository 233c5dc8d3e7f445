"""The tree passes `ruff check` with the rules of pyproject.toml ([tool.ruff]): syntax errors,
undefined and unused names, and bugbear's likely defects are caught before review. Its Python is
as `ruff format` writes it and its C/C++ as `clang-format` (.clang-format) writes it; both
formatters are pinned in the test extra, since their output changes between versions."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
C_SUFFIXES = (".c", ".h", ".cpp", ".hpp")


def _run(*command: str) -> subprocess.CompletedProcess:
    return subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=120)


def test_ruff_check_passes_on_the_tree():
    done = _run(
        sys.executable, "-m", "ruff", "check", "--no-cache", "--output-format", "concise", "."
    )
    assert done.returncode == 0, done.stdout + done.stderr


def test_python_is_as_ruff_format_writes_it():
    done = _run(sys.executable, "-m", "ruff", "format", "--check", "--no-cache", ".")
    assert done.returncode == 0, "run `ruff format .`:\n" + done.stdout + done.stderr


def _c_sources() -> list[str]:
    files = _run("git", "ls-files", *(f"*{suffix}" for suffix in C_SUFFIXES)).stdout.split()
    return [f for f in files if (ROOT / f).is_file()]


def test_c_and_cpp_are_as_clang_format_writes_them():
    sources = _c_sources()
    assert len(sources) > 30  # every unit's native source, the kernels and the C master
    clang_format = Path(sys.executable).with_name("clang-format")
    done = _run(str(clang_format), "--dry-run", "--Werror", *sources)
    assert done.returncode == 0, "run `clang-format -i` on:\n" + done.stderr[-4000:]
