"""Compile C++ kernels against the Pinocchio C++ library that the ``pin`` wheel installs.

The ``pin`` wheel (through ``libpinocchio``, ``cmeel-boost``) ships Pinocchio's headers and
``libpinocchio_default.so`` (explicit template instantiations for double) under
``site-packages/cmeel.prefix``; Eigen's headers come from ``cmeel-eigen``. A kernel is built as

    c++ -shared -fPIC -O2 -std=c++17 -DNDEBUG <Pinocchio's defines> -I... src.cpp
        -lpinocchio_default -Wl,-rpath,<cmeel.prefix/lib>

No ``-march=native``: the kernel calls into the prebuilt library, so it keeps its ABI.

Compiling Pinocchio code takes tens of seconds, so results are cached by content
(``support.toolchain``, subdirectory ``cxx``): the key is the bytes of the sources and of the
local headers they include (``#include "..."``), the flags, the compiler's version and the
Pinocchio and Eigen versions.

API (used by fmu_sources/build.py and the units' kernels): :func:`compile_pinocchio_library`.
"""

from __future__ import annotations

import importlib.metadata
import sys
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from support.toolchain import (
    CXX_FLAGS,
    PORTABLE_CXX_FLAGS,
    ToolchainError,
    cached,
    compiler_version,
    content_key,
    cxx_compiler,
    local_headers,
    prefix_maps,
    run_compiler,
)

PREFIX = "cmeel.prefix"
# Pinocchio's INTERFACE_COMPILE_DEFINITIONS (lib/cmake/pinocchio), without the collision ones
DEFINES = (
    "BOOST_MPL_LIMIT_LIST_SIZE=30",
    "BOOST_MPL_LIMIT_VECTOR_SIZE=30",
    "BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS",
    "BOOST_FUSION_INVOKE_MAX_ARITY=12",
    "PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION",
)


@dataclass(frozen=True)
class PinocchioPaths:
    """Where the installed Pinocchio, Eigen and boost live."""

    include_dirs: tuple[Path, ...]
    lib_dir: Path
    pinocchio_version: str
    eigen_version: str


def _find(distribution: str, relative: str, what: str, install: str) -> tuple[Path, str]:
    """``<site-packages>/cmeel.prefix/<relative>`` of an installed distribution, and its
    version; ToolchainError naming the package to install when it is not there."""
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
    raise ToolchainError(
        f"{what} not found (looked for {PREFIX}/{relative} in the installed "
        f"package {distribution!r} and on sys.path); install it with "
        f"`{sys.executable} -m pip install {install}`"
    )


@lru_cache(maxsize=None)
def pinocchio_paths() -> PinocchioPaths:
    """Include and library directories of the installed Pinocchio (ToolchainError if missing)."""
    pin_header, pin_version = _find(
        "libpinocchio", "include/pinocchio/multibody.hpp", "Pinocchio's C++ headers", "pin"
    )
    library, _ = _find(
        "libpinocchio",
        "lib/libpinocchio_default.so",
        "Pinocchio's C++ library libpinocchio_default.so",
        "pin",
    )
    eigen, eigen_version = _find(
        "cmeel-eigen", "include/eigen3/Eigen/Core", "Eigen's headers", "cmeel-eigen"
    )
    boost, _ = _find("cmeel-boost", "include/boost/version.hpp", "boost's headers", "pin")
    include_dirs = (eigen.parents[1], pin_header.parents[1], boost.parents[1])
    return PinocchioPaths(
        tuple(dict.fromkeys(include_dirs)), library.parent, pin_version, eigen_version
    )


def _command(
    sources: list[Path], output: Path, paths: PinocchioPaths, include_dirs: list[Path]
) -> list[str]:
    return [
        cxx_compiler(),
        *CXX_FLAGS,
        *[f"-D{d}" for d in DEFINES],
        *[f"-I{p}" for p in include_dirs],
        *[f"-isystem{p}" for p in paths.include_dirs],
        *map(str, sources),
        "-o",
        str(output),
        f"-L{paths.lib_dir}",
        "-lpinocchio_default",
        f"-Wl,-rpath,{paths.lib_dir}",
    ]


def cache_key(sources: list[Path], include_dirs: list[Path] = ()) -> str:
    """sha256 of everything the compiled library depends on: the compile command (with the
    file names, not their directories), the compiler's version, the Pinocchio and Eigen
    versions, and the bytes of the sources and of the local headers they include."""
    paths = pinocchio_paths()
    command = _command(
        [Path(s.name) for s in sources],
        Path("out.so"),
        paths,
        [Path(f"include{i}") for i in range(len(include_dirs))],
    )
    parts = (
        *command,
        compiler_version(cxx_compiler()),
        paths.pinocchio_version,
        paths.eigen_version,
    )
    return content_key(parts, (*sources, *local_headers(sources, include_dirs)))


def compile_pinocchio_library(
    sources: list[Path], output: Path, include_dirs: list[Path] = ()
) -> None:
    """Compile C++ ``sources`` (and link them with libpinocchio_default) into the shared
    library ``output``, from the cache when the same inputs were compiled before.
    ``include_dirs``: extra -I directories for local headers (``#include "..."``)."""
    sources = [Path(s).resolve() for s in sources]
    include_dirs = [Path(d).resolve() for d in include_dirs]
    missing = [str(s) for s in sources if not s.is_file()]
    if missing:
        raise ToolchainError(f"C++ sources not found: {', '.join(missing)}")

    def build(partial: Path) -> None:
        run_compiler(_command(sources, partial, pinocchio_paths(), include_dirs), sources)

    library = cached(f"{cache_key(sources, include_dirs)}.so", build, subdir="cxx")
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    output.write_bytes(library.read_bytes())


# ---- the C++ units' objects: Pinocchio header-only, nothing to load at run time ----------------

# an FMU's C++ code is compiled against Pinocchio's headers alone (its templates instantiated
# in the unit's own binary, hidden), so the FMU needs no libpinocchio, boost or Eigen library;
# -O3: the mechanics' doStep at -O2 took 7 % more CPU time than with libpinocchio_default
# (10.25/9.67 us against 9.57/9.05 on paper_ctc_model's steps), at -O3 9.43/8.88, and the
# controller's RNEA 7400 instructions a call instead of 5900 (the same bits: GCC reorders no
# floating-point operation without -ffast-math)
UNIT_CXX_FLAGS = (
    "-c",
    "-fPIC",
    "-O3",
    "-std=c++20",
    "-DNDEBUG",
    "-g0",
    "-Wall",
    "-fvisibility=hidden",
    *PORTABLE_CXX_FLAGS,
)
HEADER_ONLY_DEFINES = tuple(d for d in DEFINES if d != "PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION")


def _object_command(source: Path, output: Path, include_dirs: list[Path]) -> list[str]:
    paths = pinocchio_paths()
    return [
        cxx_compiler(),
        *UNIT_CXX_FLAGS,
        *prefix_maps([source], [*include_dirs, *paths.include_dirs]),
        *[f"-D{d}" for d in HEADER_ONLY_DEFINES],
        *[f"-I{p}" for p in include_dirs],
        *[f"-isystem{p}" for p in paths.include_dirs],
        str(source),
        "-o",
        str(output),
    ]


def compile_unit_object(source: Path, include_dirs: list[Path] = ()) -> Path:
    """The object file of one C++ source of a unit (header-only Pinocchio, position
    independent, hidden symbols), from the cache when the same inputs were compiled before
    (the key: the command without folders, the compiler's version, the Pinocchio and Eigen
    versions, the bytes of the source and of its local headers)."""
    source = Path(source).resolve()
    include_dirs = [Path(d).resolve() for d in include_dirs]
    if not source.is_file():
        raise ToolchainError(f"C++ source not found: {source}")
    paths = pinocchio_paths()
    key_command = [*UNIT_CXX_FLAGS, *HEADER_ONLY_DEFINES, source.name]
    parts = (
        *key_command,
        compiler_version(cxx_compiler()),
        paths.pinocchio_version,
        paths.eigen_version,
    )
    key = content_key(parts, (source, *local_headers([source], include_dirs)))
    return cached(
        f"{key}.o",
        lambda partial: run_compiler(_object_command(source, partial, include_dirs), [source]),
        subdir="cxx",
    )
