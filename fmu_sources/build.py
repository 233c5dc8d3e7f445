"""Package the units as FMI 2.0 Co-Simulation FMUs, and the native ones as FMI 3.0 too
(``cosim build``).

A Python unit's FMU holds the compiled front end ``shim/fmi2_python.c`` (as
``binaries/linux64/<id>.so``), ``resources/slave.py`` (which creates the unit's slave class from
the installed ``fmu_sources`` and ``cosim`` packages), the robot file, ``pythonpath.txt`` (the
build environment's sys.path, for non-Python hosts) and the generated modelDescription.xml.
A C unit's FMU holds its compiled sources only; it needs no Python at run time.
A user's unit (``cosim build --unit``) is packaged by ``fmu_sources.user_fmu`` as an FMU that
carries its own code and front end.
"""

from __future__ import annotations

import hashlib
import importlib
import os
import sys
import sysconfig
import tempfile
import uuid
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from fmu_sources.variables import Capabilities, Table, c_header, model_description
from support.atomic import atomic_path
from support.toolchain import (
    C_FLAGS,
    GLIBC_COMPAT,
    PORTABLE_C_FLAGS,
    PORTABLE_CXX_LINK,
    PORTABLE_LINK,
    ToolchainError,
    c_compiler,
    compile_c,
    content_key,
    cxx_compiler,
    prefix_maps,
    run_compiler,
)

HERE = Path(__file__).resolve().parent
PLATFORM = "linux64"


class BuildError(ToolchainError):
    """A unit could not be built (compiler missing or failing, bad table)."""


@dataclass(frozen=True)
class UnitSpec:
    """What ``cosim build`` needs to know to package one unit."""

    name: str  # file name fmus/<name>.fmu and the modelIdentifier
    table: Table
    description: str
    slave: str | None = None  # "module:Class" of a Python unit
    # a C unit's own sources, relative to fmu_sources/ or absolute (the controller compiles
    # cosim/native/kinematics.c); the build adds its front end
    c_sources: tuple[str, ...] = ()
    default_step: float | None = None
    capabilities: Capabilities = Capabilities()
    resource_files: dict[str, Path] = field(default_factory=dict)  # name in resources/ -> file
    resource_texts: dict[str, str] = field(default_factory=dict)  # name in resources/ -> text
    # compiled helpers a Python unit loads with ctypes: name in resources/ -> C sources, or
    # C++ sources (.cpp) built against Pinocchio's C++ library (fmu_sources/cxx.py)
    resource_libraries: dict[str, tuple[str, ...]] = field(default_factory=dict)


# the project's units: a 1 ms default step (s); the native ones handle any step size and get
# and set their state (the C front end)
PROJECT_STEP = 1e-3
NATIVE_CAPABILITIES = Capabilities(can_handle_variable_step=True, can_get_and_set_state=True)


def native_unit(name: str, table: Table, c_sources, description: str, **more) -> UnitSpec:
    """One of the project's native units (C/C++ on the C front end)."""
    return UnitSpec(
        name,
        table,
        description,
        c_sources=tuple(c_sources),
        default_step=PROJECT_STEP,
        capabilities=NATIVE_CAPABILITIES,
        **more,
    )


def reference_unit(name: str, table: Table, slave: str, description: str, **more) -> UnitSpec:
    """One of the project's Python reference slaves (``module:Class``) as a unit: the readable
    reference the tests and benchmarks hold the native unit to."""
    return UnitSpec(name, table, description, slave=slave, default_step=PROJECT_STEP, **more)


def default_robot_file() -> Path:
    """The robot file packaged into the FMUs' resources."""
    from cosim.robot import default_robot_path

    return default_robot_path()


def fmi_headers() -> Path:
    """The FMI 2.0 headers that ship with fmpy."""
    import fmpy

    path = Path(fmpy.__file__).parent / "c-code"
    if not (path / "fmi2Functions.h").exists():
        raise BuildError(f"FMI 2.0 headers not found in {path} (fmpy installation)")
    return path


def compile_library(sources: list[Path], output: Path) -> None:
    """A helper library of a Python unit: C sources with the C compiler, C++ sources (.cpp)
    against Pinocchio's C++ library (fmu_sources/cxx.py, cached)."""
    cpp = [s for s in sources if s.suffix == ".cpp"]
    if not cpp:
        compile_c(sources, output, libs=("-lm",))
        return
    if len(cpp) != len(sources):
        names = ", ".join(s.name for s in sources)
        raise BuildError(
            f"{output.name}: mixed C and C++ sources ({names}); expected all .c or all .cpp"
        )
    from fmu_sources.cxx import compile_pinocchio_library

    compile_pinocchio_library(cpp, output)


def _guid(spec: UnitSpec, description_without_guid: str, binary: bytes) -> str:
    """Deterministic GUID: the same sources and table give the same GUID."""
    digest = hashlib.sha256(description_without_guid.encode() + binary).hexdigest()
    return "{" + str(uuid.UUID(digest[:32])) + "}"


# what both front ends share (the calling sequence's checks, the logging, the FMI functions
# they define alike): compiled into every FMU binary, with its header's folder to include
FRONT_END_COMMON = HERE / "native" / "fmi2_common.c"
# the C units' front ends (FMI 2.0, FMI 3.0) on their shared core, compiled with every C
# unit's own sources
C_FRONT_END = HERE / "native" / "fmi2_cunit.c"
C_FRONT_END_3 = HERE / "native" / "fmi3_cunit.c"
C_CORE = HERE / "native" / "cunit_core.c"
FMI3_PLATFORM = "x86_64-linux"
FMI_VERSIONS = (2, 3)


def fmu_file_name(unit: str, fmi: int = 2) -> str:
    """The file name of a unit's FMU: ``<unit>.fmu`` (FMI 2.0), ``<unit>_fmi3.fmu``."""
    return f"{unit}.fmu" if fmi == 2 else f"{unit}_fmi3.fmu"


def has_fmi3(spec: "UnitSpec") -> bool:
    """Whether the unit is built as FMI 3.0 too: a native unit (C/C++ on the C front end)."""
    return bool(spec.c_sources) and not spec.slave and not spec.resource_libraries


def _python_binary(workdir: Path) -> Path:
    output = workdir / "fmi2_python.so"
    include = [fmi_headers(), Path(sysconfig.get_paths()["include"]), FRONT_END_COMMON.parent]
    compile_c([HERE / "shim" / "fmi2_python.c", FRONT_END_COMMON], output, include, libs=("-lm",))
    return output


def _c_binary(spec: UnitSpec, workdir: Path, fmi: int = 2) -> Path:
    """A native unit's binary: its sources (C, or C++ on Pinocchio's headers) with the C front
    end of FMI ``fmi`` (2 or 3), linked so that it needs nothing but the base system
    (support/toolchain.py, PORTABLE_LINK)."""
    header_dir = workdir / "include"
    header_dir.mkdir()
    (header_dir / f"{spec.name}_vars.h").write_text(c_header(spec.table, spec.name))
    front_end = [C_FRONT_END, C_CORE] if fmi == 2 else [C_FRONT_END_3, C_CORE]
    defines = {} if fmi == 2 else {"CUNIT_FMI3": "1"}  # fmi2_common.c without FMI 2.0's API
    if fmi == 3:
        from fmu_sources.variables_fmi3 import c_header_fmi3

        (header_dir / "cunit_fmi3_vars.h").write_text(c_header_fmi3(spec.table))
    output = workdir / f"{spec.name}.so"
    sources = [*(HERE / s for s in spec.c_sources), *front_end, FRONT_END_COMMON]
    include_dirs = [fmi_headers(), header_dir, *{s.parent for s in sources}]
    cxx = [s for s in sources if s.suffix == ".cpp"]
    if not cxx:
        compile_c(sources, output, include_dirs, defines, libs=("-lm",), portable=True)
        return output
    objects = _cxx_objects(cxx, include_dirs)
    for source in [s for s in sources if s.suffix == ".c"] + [GLIBC_COMPAT]:
        objects.append(workdir / f"{source.stem}.o")
        run_compiler(
            [
                c_compiler(),
                *[f for f in C_FLAGS if f != "-shared"],
                "-c",
                *PORTABLE_C_FLAGS,
                *prefix_maps([source], include_dirs),
                *[f"-D{k}={v}" for k, v in defines.items()],
                *[f"-I{p}" for p in include_dirs],
                str(source),
                "-o",
                str(objects[-1]),
            ],
            [source],
        )
    run_compiler(
        [
            cxx_compiler(),
            "-shared",
            *map(str, objects),
            "-o",
            str(output),
            *PORTABLE_CXX_LINK,
            *PORTABLE_LINK,
        ],
        cxx,
    )
    return output


def _cxx_objects(sources: list[Path], include_dirs: list[Path]) -> list[Path]:
    """The cached objects of a unit's C++ sources, compiled in parallel (one per core)."""
    from concurrent.futures import ThreadPoolExecutor

    from fmu_sources.cxx import compile_unit_object

    with ThreadPoolExecutor(max_workers=max(1, min(len(sources), os.cpu_count() or 1))) as pool:
        return list(pool.map(lambda s: compile_unit_object(s, include_dirs), sources))


def _slave_py(spec: UnitSpec) -> str:
    module, cls = spec.slave.split(":")
    return (
        f'"""Entry point of the {spec.name} FMU: the front end calls create()."""\n'
        f"from {module} import {cls}\n\n\n"
        f"def create(instance_name, resources):\n"
        f"    return {cls}(instance_name, resources)\n"
    )


def build_fmu(
    spec: UnitSpec, out_dir: Path, python_binary: bytes | None = None, fmi: int = 2
) -> Path:
    """Write ``out_dir/<name>.fmu`` (``fmi`` 2), or ``<name>_fmi3.fmu`` (3: a native unit);
    returns its path. ``python_binary``: the compiled front end for Python units, when
    already at hand (build_all compiles it once)."""
    if fmi == 3:
        return _build_fmi3(spec, out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f"fmu_{spec.name}_") as tmp:
        workdir = Path(tmp)
        if spec.slave:
            binary_bytes = python_binary or _python_binary(workdir).read_bytes()
        else:
            binary_bytes = _c_binary(spec, workdir).read_bytes()
        args = _description_args(spec)
        resources = dict(spec.resource_texts)
        guid = _guid(spec, model_description(guid="-", **args), binary_bytes)
        if spec.slave:
            resources["slave.py"] = _slave_py(spec)
            resources["pythonpath.txt"] = "\n".join(p for p in sys.path if p) + "\n"
        libraries = {}
        for name, sources in spec.resource_libraries.items():
            compile_library([HERE / s for s in sources], workdir / name)
            libraries[name] = (workdir / name).read_bytes()
        target = out_dir / f"{spec.name}.fmu"
        members = {
            "modelDescription.xml": model_description(guid=guid, **args).encode(),
            f"binaries/{PLATFORM}/{spec.name}.so": binary_bytes,
        }
        members.update(
            {f"resources/{name}": text.encode() for name, text in sorted(resources.items())}
        )
        members.update(
            {
                f"resources/{name}": path.read_bytes()
                for name, path in sorted(spec.resource_files.items())
            }
        )
        members.update({f"resources/{name}": data for name, data in sorted(libraries.items())})
        with atomic_path(target) as partial:  # another command may build the same FMU now
            write_archive(partial, members)
    return target


def _description_args(spec: UnitSpec) -> dict:
    """What the unit's modelDescription is written from (FMI 2.0 and 3.0 alike), but its GUID
    or instantiation token."""
    return dict(
        table=spec.table,
        model_name=spec.name,
        model_identifier=spec.name,
        description=spec.description,
        capabilities=spec.capabilities,
        default_step=spec.default_step,
    )


def _build_fmi3(spec: UnitSpec, out_dir: Path) -> Path:
    """``out_dir/<name>_fmi3.fmu``: the native unit on the FMI 3.0 front end, its
    modelDescription from the same table (fmu_sources/variables_fmi3.py)."""
    from fmu_sources.variables_fmi3 import model_description_fmi3

    if not has_fmi3(spec):
        raise BuildError(
            f"{spec.name}: only a native unit (C/C++ on the C front end) is built as FMI 3.0"
        )
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f"fmu3_{spec.name}_") as tmp:
        binary_bytes = _c_binary(spec, Path(tmp), fmi=3).read_bytes()
    args = _description_args(spec)
    token = _guid(spec, model_description_fmi3(**args), binary_bytes)
    members = {
        "modelDescription.xml": model_description_fmi3(instantiation_token=token, **args).encode(),
        f"binaries/{FMI3_PLATFORM}/{spec.name}.so": binary_bytes,
    }
    members.update(
        {f"resources/{name}": text.encode() for name, text in sorted(spec.resource_texts.items())}
    )
    members.update(
        {
            f"resources/{name}": path.read_bytes()
            for name, path in sorted(spec.resource_files.items())
        }
    )
    target = out_dir / fmu_file_name(spec.name, 3)
    partial = target.with_suffix(".fmu.part")
    write_archive(partial, members)
    partial.replace(target)
    return target


def write_archive(path: Path, members: dict[str, bytes]) -> None:
    """A zip archive that is a function of its members alone (in this order, each with the
    same fixed time stamp and permissions): the same sources give the same FMU, byte for byte,
    on any machine and day."""
    with zipfile.ZipFile(path, "w") as archive:
        for name, data in members.items():
            info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = (0o755 if name.startswith("binaries/") else 0o644) << 16
            archive.writestr(info, data, compresslevel=9)


# ---- the project's units -------------------------------------------------------------------

UNIT_MODULES = (
    "fmu_sources.mechanics",
    "fmu_sources.drivetrain",
    "fmu_sources.drives",
    "fmu_sources.controller",
    "fmu_sources.ideal_drives",
    "fmu_sources.playback",
)


def project_units() -> list[UnitSpec]:
    """The UnitSpec of every unit module that is present."""
    specs = []
    for name in UNIT_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:
                continue
            raise
        specs.extend(module.unit_specs() if hasattr(module, "unit_specs") else [module.unit_spec()])
    return specs


def source_files() -> list[Path]:
    """Everything an FMU is built from: fmu_sources/, the cosim physics (not the application
    in cosim/app) and the support tools."""
    import cosim
    import support

    physics = Path(cosim.__file__).resolve().parent
    roots = [HERE, physics, Path(support.__file__).resolve().parent]
    suffixes = {".py", ".c", ".cpp", ".h", ".hpp", ".yaml", ".csv"}  # .csv: packaged tables
    return [
        p
        for root in roots
        for p in root.rglob("*")
        if p.suffix in suffixes
        and "__pycache__" not in p.parts
        and "prebuilt" not in p.relative_to(root).parts
        and (physics / "app") not in p.parents
    ]


def sources_key() -> str:
    """The sha256 of every file the FMUs are built from, by its path relative to its package
    and its bytes (the same in a checkout, a wheel's build and an installed wheel)."""
    files = sorted(source_files())
    tops = [
        Path(__import__(top).__file__).resolve().parents[1]
        for top in ("fmu_sources", "cosim", "support")
    ]
    relative = [str(next(p.relative_to(t) for t in tops if t in p.parents)) for p in files]
    return content_key(relative, files)


def stale(fmu: Path) -> bool:
    """True when ``fmu`` is missing or older than any of its sources."""
    if not fmu.exists():
        return True
    built = fmu.stat().st_mtime
    return any(p.stat().st_mtime > built for p in source_files())


def build_all(
    out_dir: Path,
    only_stale: bool = False,
    names: list[str] | None = None,
    fmi: tuple[int, ...] = (2,),
) -> list[Path]:
    """Build the project's FMUs into ``out_dir`` (all, or those missing or out of date), of
    the FMI versions ``fmi``: FMI 2.0 (``<unit>.fmu``) and, for the native units, FMI 3.0
    (``<unit>_fmi3.fmu``). ``cosim build`` and the build before ``cosim run`` ask for both
    (FMI_VERSIONS)."""
    todo = [
        (spec, version)
        for spec in project_units()
        for version in fmi
        if (not names or spec.name in names)
        and (version == 2 or has_fmi3(spec))
        and not (only_stale and not stale(out_dir / fmu_file_name(spec.name, version)))
    ]
    shim = None
    if any(spec.slave for spec, _ in todo):
        with tempfile.TemporaryDirectory(prefix="fmu_shim_") as tmp:
            shim = _python_binary(Path(tmp)).read_bytes()
    return [build_fmu(spec, out_dir, shim, version) for spec, version in todo]
