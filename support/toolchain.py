"""The one place that finds the C and C++ compilers, holds the compile flags and caches compiled
code by content.

Three things are compiled on the user's machine: the C units and the C front end of the Python
units (``fmu_sources.build``), the C++ kernels against Pinocchio (``fmu_sources.cxx``) and the
master's stepping loop (``master.stepper``). All of them come through here.

Cache: ``$ROBOT_COSIM_CACHE``, else ``$XDG_CACHE_HOME/robot-cosim``, else
``~/.cache/robot-cosim``; an entry's name is the sha256 of everything its bytes depend on
(sources, local headers, the command, the compiler's version), so an edited source is
rebuilt and an unchanged one never is. Entries are written to a temporary file beside their
final name and renamed, so parallel builds never see a partial library.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import sys
import tempfile
from functools import lru_cache
from pathlib import Path
from typing import Callable, Iterable

CACHE_ENV = "ROBOT_COSIM_CACHE"
# Compiled code that a binary wheel carries (support/prebuilt/<subdir>/, absent in a checkout):
# found by the key of its sources alone, so an installed wheel needs no compiler; an artifact
# built while $ROBOT_COSIM_PREBUILT_OUT is set is also copied there (the wheel's build).
PREBUILT_DIR = Path(__file__).resolve().parent / "prebuilt"
PREBUILT_OUT_ENV = "ROBOT_COSIM_PREBUILT_OUT"
SHARED_SUFFIX = (
    ".dll" if sys.platform == "win32" else ".dylib" if sys.platform == "darwin" else ".so"
)
C_FLAGS = ("-shared", "-fPIC", "-O2", "-std=c11", "-Wall", "-Wno-unused-function")
CXX_FLAGS = (
    "-shared",
    "-fPIC",
    "-O2",
    "-std=c++17",
    "-DNDEBUG",
    "-g0",
    "-Wall",
    "-fvisibility=hidden",
)
# A binary that travels (an FMU's, a shipped kernel): no symbol exported but the API, no glibc
# symbol version above 2.28 (GLIBC_COMPAT), no library needed beyond the base system (libc,
# libm, libpthread; C++: libstdc++ linked in, libgcc_s), no undefined symbol left (-z defs:
# a unit that needs its host's Python or a library of the build machine fails to link), and
# no path of the build machine inside (PORTABLE_PREFIX_MAPS).
GLIBC_COMPAT = Path(__file__).resolve().parent / "native" / "glibc_compat.c"
PORTABLE_C_FLAGS = ("-g0", "-fvisibility=hidden")
PORTABLE_CXX_FLAGS = ("-fvisibility-inlines-hidden",)
# (libpthread by its file name: on a glibc before 2.34 it holds pthread_once, which
# GLIBC_COMPAT binds to its old version)
PORTABLE_LINK = (
    "-Wl,-z,defs",
    "-Wl,--exclude-libs,ALL",
    "-lm",
    "-Wl,--no-as-needed",
    "-l:libpthread.so.0",
    "-Wl,--as-needed",
)
PORTABLE_CXX_LINK = ("-static-libstdc++",)


class ToolchainError(RuntimeError):
    """Code could not be compiled: no compiler, a failing compile, or no writable cache."""


def cache_root() -> Path:
    """The project's cache of compiled code and built FMUs (see the module docstring)."""
    root = os.environ.get(CACHE_ENV)
    if root:
        return Path(root)
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "robot-cosim"


def c_compiler() -> str:
    """``$CC``, else cc, gcc or clang on the PATH; one that runs (ToolchainError in one line
    naming what is needed, else)."""
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    return _working("C", cc, "gcc", "CC")


def cxx_compiler() -> str:
    """``$CXX``, else c++ or g++ on the PATH; one that runs (as c_compiler)."""
    cxx = os.environ.get("CXX") or shutil.which("c++") or shutil.which("g++")
    return _working("C++", cxx, "g++", "CXX")


def _working(language: str, compiler: str | None, package: str, variable: str) -> str:
    need = (
        f"compiling needs a {language} compiler (install {package}, e.g. "
        f"`apt-get install {package}`, or set {variable})"
    )
    if not compiler:
        raise ToolchainError(f"no {language} compiler found: {need}")
    try:
        compiler_version(compiler)
    except ToolchainError as exc:
        raise ToolchainError(f"{exc}: {need}") from None
    return compiler


@lru_cache(maxsize=None)
def compiler_version(compiler: str) -> str:
    """``compiler --version`` (part of every cache key)."""
    try:
        result = subprocess.run([compiler, "--version"], capture_output=True, text=True)
    except OSError as exc:
        raise ToolchainError(f"the compiler {compiler} cannot run ({exc.strerror})") from None
    if result.returncode != 0:
        said = result.stderr.strip().splitlines()
        raise ToolchainError(
            f"the compiler {compiler} does not work (`--version` exited "
            f"{result.returncode}{': ' + said[0] if said else ''})"
        )
    return result.stdout


def run_compiler(command: list[str], sources: Iterable[Path]) -> None:
    """Run one compile command; ToolchainError with the command and the compiler's output."""
    try:
        result = subprocess.run(command, capture_output=True, text=True)
    except OSError as exc:
        raise ToolchainError(f"{command[0]} cannot run ({exc})") from None
    if result.returncode != 0:
        names = ", ".join(Path(s).name for s in sources)
        raise ToolchainError(f"compiling {names} failed:\n{' '.join(command)}\n{result.stderr}")


def compile_c(
    sources: list[Path],
    output: Path,
    include_dirs: Iterable[Path] = (),
    defines: dict[str, str] | None = None,
    libs: Iterable[str] = (),
    portable: bool = False,
) -> None:
    """cc <C_FLAGS> -I.. -D.. sources -o output libs (symbols left undefined are resolved at
    load time); not cached: FMU binaries are cached as whole FMUs. ``portable``: a binary
    that travels (see PORTABLE_LINK)."""
    include_dirs = list(include_dirs)
    sources = [*sources, GLIBC_COMPAT] if portable else list(sources)
    command = [
        c_compiler(),
        *C_FLAGS,
        *(PORTABLE_C_FLAGS + prefix_maps(sources, include_dirs) if portable else ()),
        *[f"-I{p}" for p in include_dirs],
        *[f"-D{k}={v}" for k, v in (defines or {}).items()],
        *map(str, sources),
        "-o",
        str(output),
        *libs,
        *(PORTABLE_LINK if portable else ()),
    ]
    run_compiler(command, sources)


def prefix_maps(sources: Iterable[Path], include_dirs: Iterable[Path]) -> tuple[str, ...]:
    """-ffile-prefix-map options that write each source's folder and each include folder as
    its last component only (__FILE__, debug info): no path of the build machine in a binary."""
    folders = {Path(p).resolve().parent for p in sources} | {
        Path(p).resolve() for p in include_dirs
    }
    # longest first: a folder inside another is mapped by its own entry
    return tuple(
        f"-ffile-prefix-map={f}={f.name}"
        for f in sorted(folders, key=lambda f: len(str(f)), reverse=True)
    )


_QUOTED_INCLUDE = re.compile(rb'^\s*#\s*include\s*"([^"]+)"', re.MULTILINE)


def local_headers(sources: list[Path], include_dirs: Iterable[Path] = ()) -> list[Path]:
    """The headers the sources include with ``#include "..."`` (recursively), found next to
    the including file or in ``include_dirs``: they belong in a cache key. Headers in <...>
    come from installed packages, whose versions the caller puts in the key."""
    include_dirs = list(include_dirs)
    seen: dict[Path, None] = {}
    todo = list(sources)
    while todo:
        path = todo.pop()
        for name in _QUOTED_INCLUDE.findall(path.read_bytes()):
            name = name.decode()
            for base in (path.parent, *include_dirs):
                header = (base / name).resolve()
                if header.is_file():
                    if header not in seen and header not in sources:
                        seen[header] = None
                        todo.append(header)
                    break
    return sorted(seen)


def content_key(parts: Iterable[str], files: Iterable[Path]) -> str:
    """sha256 of text ``parts`` (commands, versions) and of the names and bytes of ``files``."""
    digest = hashlib.sha256()
    for part in parts:
        digest.update(part.encode() + b"\0")
    for path in files:
        digest.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def cached(name: str, build: Callable[[Path], None], subdir: str = "") -> Path:
    """The cache entry ``<cache>/<subdir>/<name>``, made by ``build(partial_path)`` when it is
    missing. Falls back to the system's temporary folder when the cache is not writable."""
    last_error = None
    for root in (cache_root(), Path(tempfile.gettempdir()) / "robot-cosim"):
        target = root / subdir / name
        if target.is_file():
            return target
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            fd, partial = tempfile.mkstemp(suffix=f"{target.suffix}.part", dir=target.parent)
        except OSError as exc:
            last_error = exc
            continue
        os.close(fd)
        try:
            build(Path(partial))
            os.replace(partial, target)  # atomic: parallel builds never see a partial file
        finally:
            if os.path.exists(partial):
                os.remove(partial)
        return target
    raise ToolchainError(
        f"no writable folder for compiled code ({last_error}); set "
        f"{CACHE_ENV} to a writable directory"
    )


def artifact(
    stem: str,
    suffix: str,
    parts: Iterable[str],
    files: Iterable[Path],
    build: Callable[[Path], None],
    compiler: Callable[[], str] | None,
    subdir: str = "",
) -> Path:
    """A compiled (or generated) file: the prebuilt one a wheel carries when the sources are the
    same (``parts``: the flags and versions that shape it - no compiler, no folder; ``files``:
    what it is made from) - no compiler needed then -, else the cache entry keyed also by the
    version of ``compiler()``, made by ``build(partial_path)`` when missing (see the module
    docstring)."""
    files = list(files)
    source_key = content_key(parts, files)[:24]
    prebuilt = PREBUILT_DIR / subdir / f"{stem}_{source_key}{suffix}"
    if prebuilt.is_file():
        return prebuilt
    version = compiler_version(compiler()) if compiler else ""
    path = cached(f"{stem}_{content_key([source_key, version], [])[:24]}{suffix}", build, subdir)
    out = os.environ.get(PREBUILT_OUT_ENV)
    if out:
        target = Path(out) / subdir / prebuilt.name
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(path, target)
    return path


def shared_library(
    stem: str,
    flags: Iterable[str],
    sources: Iterable[Path],
    headers: Iterable[Path] = (),
    include_dirs: Iterable[Path] = (),
    subdir: str = "",
) -> Path:
    """A portable shared library of the C ``sources`` (with GLIBC_COMPAT, -lm, PORTABLE_LINK)
    compiled with ``flags``, by :func:`artifact` (keyed by the flags, the sources' names and
    the contents of the sources and the ``headers`` they include; ``include_dirs`` are -I)."""
    flags, sources = list(flags), list(sources)
    command = [
        *flags,
        *(f"-I{folder}" for folder in include_dirs),
        *map(str, sources),
        str(GLIBC_COMPAT),
    ]
    return artifact(
        stem,
        SHARED_SUFFIX,
        [
            *flags,
            *(s.name for s in sources),
            GLIBC_COMPAT.name,
            "-lm",
            *PORTABLE_LINK,
            sys.platform,
        ],
        [*sources, *headers, GLIBC_COMPAT],
        lambda partial: run_compiler(
            [c_compiler(), *command, "-o", str(partial), "-lm", *PORTABLE_LINK], sources
        ),
        c_compiler,
        subdir=subdir,
    )
