"""Compile C++ kernels against the Pinocchio C++ library that the ``pin`` wheel installs.

The ``pin`` wheel (through ``libpinocchio``, ``cmeel-boost``) ships Pinocchio's headers and
``libpinocchio_default.so`` (explicit template instantiations for double) under
``site-packages/cmeel.prefix``; Eigen's headers come from ``cmeel-eigen``. A kernel is built as

    c++ -shared -fPIC -O2 -std=c++17 -DNDEBUG <Pinocchio's defines> -I... src.cpp
        -lpinocchio_default -Wl,-rpath,<cmeel.prefix/lib>

No ``-march=native``: the kernel calls into the prebuilt library, so it keeps its ABI.

Compiling Pinocchio code takes tens of seconds, so results are cached by content: the key is
the bytes of the sources and of the local headers they include (``#include "..."``), the
flags, the compiler's version and the Pinocchio and Eigen versions. Cache directory: ``$ROBOT_COSIM_CACHE``, else
``$XDG_CACHE_HOME/robot-cosim``, else ``~/.cache/robot-cosim`` (subdirectory ``cxx``).

API (used by fmu_sources/build.py and the units' kernels): :func:`compile_pinocchio_library`.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import os
import re
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from fmu_sources.build import BuildError
from master.stepper import CACHE_ENV, cache_root

PREFIX = "cmeel.prefix"
# Pinocchio's INTERFACE_COMPILE_DEFINITIONS (lib/cmake/pinocchio), without the collision ones
DEFINES = ("BOOST_MPL_LIMIT_LIST_SIZE=30", "BOOST_MPL_LIMIT_VECTOR_SIZE=30",
           "BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", "BOOST_FUSION_INVOKE_MAX_ARITY=12",
           "PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION")
FLAGS = ("-shared", "-fPIC", "-O2", "-std=c++17", "-DNDEBUG", "-g0", "-Wall",
         "-fvisibility=hidden")


@dataclass(frozen=True)
class PinocchioPaths:
    """Where the installed Pinocchio, Eigen and boost live."""

    include_dirs: tuple[Path, ...]
    lib_dir: Path
    pinocchio_version: str
    eigen_version: str


def _find(distribution: str, relative: str, what: str, install: str) -> tuple[Path, str]:
    """``<site-packages>/cmeel.prefix/<relative>`` of an installed distribution, and its
    version; BuildError naming the package to install when it is not there."""
    candidates = []
    version = "unknown"
    try:
        dist = importlib.metadata.distribution(distribution)
        version = dist.version
        candidates.append(Path(dist.locate_file(PREFIX)) / relative)
    except importlib.metadata.PackageNotFoundError:
        pass
    candidates += [Path(p) / PREFIX / relative for p in sys.path if p]
    for path in candidates:
        if path.exists():
            return path, version
    raise BuildError(f"{what} not found (looked for {PREFIX}/{relative} in the installed "
                     f"package {distribution!r} and on sys.path); install it with "
                     f"`{sys.executable} -m pip install {install}`")


@lru_cache(maxsize=None)
def pinocchio_paths() -> PinocchioPaths:
    """Include and library directories of the installed Pinocchio (BuildError if missing)."""
    pin_header, pin_version = _find("libpinocchio", "include/pinocchio/multibody.hpp",
                                    "Pinocchio's C++ headers", "pin")
    library, _ = _find("libpinocchio", "lib/libpinocchio_default.so",
                       "Pinocchio's C++ library libpinocchio_default.so", "pin")
    eigen, eigen_version = _find("cmeel-eigen", "include/eigen3/Eigen/Core",
                                 "Eigen's headers", "cmeel-eigen")
    boost, _ = _find("cmeel-boost", "include/boost/version.hpp", "boost's headers", "pin")
    include_dirs = (eigen.parents[1], pin_header.parents[1], boost.parents[1])
    return PinocchioPaths(tuple(dict.fromkeys(include_dirs)), library.parent, pin_version,
                          eigen_version)


def cxx_compiler() -> str:
    cxx = os.environ.get("CXX") or shutil.which("c++") or shutil.which("g++")
    if not cxx:
        raise BuildError("no C++ compiler found (install g++, e.g. `apt-get install g++`, or "
                         "set CXX)")
    return cxx


@lru_cache(maxsize=None)
def _compiler_version(cxx: str) -> str:
    try:
        result = subprocess.run([cxx, "--version"], capture_output=True, text=True)
    except OSError as exc:
        raise BuildError(f"C++ compiler {cxx!r} cannot run ({exc}); install g++ or set "
                         f"CXX") from None
    if result.returncode != 0:
        raise BuildError(f"{cxx} --version failed: {result.stderr.strip()}")
    return result.stdout


def cache_dir() -> Path:
    """Directory of compiled kernels (see the module docstring)."""
    return cache_root() / "cxx"


_QUOTED_INCLUDE = re.compile(rb'^\s*#\s*include\s*"([^"]+)"', re.MULTILINE)


def _local_headers(sources: list[Path], include_dirs: list[Path]) -> list[Path]:
    """The headers the sources include with ``#include "..."`` (recursively), found next to
    the including file or in ``include_dirs``: they are part of the cache key. Headers in
    <...> come from the installed packages, whose versions are in the key."""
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


def _command(sources: list[Path], output: Path, paths: PinocchioPaths,
             include_dirs: list[Path]) -> list[str]:
    return [cxx_compiler(), *FLAGS, *[f"-D{d}" for d in DEFINES],
            *[f"-I{p}" for p in include_dirs], *[f"-isystem{p}" for p in paths.include_dirs],
            *map(str, sources), "-o", str(output), f"-L{paths.lib_dir}", "-lpinocchio_default",
            f"-Wl,-rpath,{paths.lib_dir}"]


def cache_key(sources: list[Path], include_dirs: list[Path] = ()) -> str:
    """sha256 of everything the compiled library depends on: the compile command (with the
    file names, not their directories), the compiler's version, the Pinocchio and Eigen
    versions, and the bytes of the sources and of the local headers they include."""
    paths = pinocchio_paths()
    digest = hashlib.sha256()
    command = _command([Path(s.name) for s in sources], Path("out.so"), paths,
                       [Path(f"include{i}") for i in range(len(include_dirs))])
    for part in (*command, _compiler_version(cxx_compiler()), paths.pinocchio_version,
                 paths.eigen_version):
        digest.update(part.encode() + b"\0")
    for path in (*sources, *_local_headers(sources, include_dirs)):
        digest.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def compile_pinocchio_library(sources: list[Path], output: Path,
                              include_dirs: list[Path] = ()) -> None:
    """Compile C++ ``sources`` (and link them with libpinocchio_default) into the shared
    library ``output``, from the cache when the same inputs were compiled before.
    ``include_dirs``: extra -I directories for local headers (``#include "..."``)."""
    sources = [Path(s).resolve() for s in sources]
    include_dirs = [Path(d).resolve() for d in include_dirs]
    missing = [str(s) for s in sources if not s.is_file()]
    if missing:
        raise BuildError(f"C++ sources not found: {', '.join(missing)}")
    cached = cache_dir() / f"{cache_key(sources, include_dirs)}.so"
    if not cached.is_file():
        _compile_into_cache(sources, cached, include_dirs)
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(cached, output)


def _compile_into_cache(sources: list[Path], cached: Path, include_dirs: list[Path]) -> None:
    # compile next to the cache entry, then rename: concurrent builds never see a partial file
    try:
        cached.parent.mkdir(parents=True, exist_ok=True)
        fd, partial = tempfile.mkstemp(suffix=".so.part", dir=cached.parent)
    except OSError as exc:
        raise BuildError(f"cannot write the C++ build cache {cached.parent} ({exc}); set "
                         f"{CACHE_ENV} to a writable directory") from None
    os.close(fd)
    try:
        command = _command(sources, Path(partial), pinocchio_paths(), include_dirs)
        result = subprocess.run(command, capture_output=True, text=True)
        if result.returncode != 0:
            raise BuildError(f"compiling {', '.join(s.name for s in sources)} failed:\n"
                             f"{' '.join(command)}\n{result.stderr}")
        os.replace(partial, cached)
    finally:
        if os.path.exists(partial):
            os.remove(partial)
