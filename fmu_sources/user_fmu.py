"""A user's unit (fmu_sources/user_unit.py) as an FMU that travels (``cosim build --unit``).

The FMU needs nothing of the machine it was built on, nor robot-cosim where it runs, only a
CPython and the packages its unit imports:

- ``binaries/linux64/<name>.so``: the loader (shim/fmi2_python_loader.c), which uses no symbol
  of Python: it finds a libpython of a suitable version (the host's own in a Python process),
  starts the interpreter and loads
- ``binaries/linux64/<name>_cpython.so``: the C front end for Python units
  (shim/fmi2_python.c) built on CPython's limited API, so that it runs on the Python it was
  built with and any later one;
- ``resources/slave.py``: the entry point (shim/user_unit_entry.py), which checks the Python
  packages against ``resources/requirements.json`` before it imports any;
- ``resources/unit_api/``: fmu_sources.user_unit and the modules it imports (slave,
  variables), their imports made relative, loaded under a package name of this FMU alone
  (``_cosim_unit_<name>_<hash>``): two such FMUs, or one and an installed robot-cosim, never
  share a module in one process;
- ``resources/unit.py``: the user's file, byte for byte;
- ``modelDescription.xml``: what the unit needs, in its description and in a VendorAnnotations
  Tool element named robot-cosim.

No path of the build machine goes into the archive: the binaries are compiled with their
folders mapped away (support/toolchain.py), the texts hold none.
"""

from __future__ import annotations

import ast
import hashlib
import importlib.metadata
import importlib.util
import json
import re
import sys
import sysconfig
import urllib.parse
import uuid
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from xml.etree.ElementTree import Element, SubElement

from fmu_sources.user_unit import Unit, UnitFileError, load_unit
from fmu_sources.variables import model_description
from support.atomic import atomic_path
from support.toolchain import (
    C_FLAGS,
    GLIBC_COMPAT,
    PORTABLE_C_FLAGS,
    PORTABLE_LINK,
    ToolchainError,
    artifact,
    c_compiler,
    prefix_maps,
    run_compiler,
)

HERE = Path(__file__).resolve().parent
PLATFORM = "linux64"
LOADER = HERE / "shim" / "fmi2_python_loader.c"
FRONT_END = HERE / "shim" / "fmi2_python.c"
FRONT_END_COMMON = HERE / "native" / "fmi2_common.c"
ENTRY = HERE / "shim" / "user_unit_entry.py"
PART_SUFFIX = "_cpython.so"  # the loader's PART_SUFFIX
UNIT_FILE = "unit.py"  # the user's file in resources/
API_FOLDER = "unit_api"  # the unit API's copy in resources/
TOOL = "robot-cosim"  # the VendorAnnotations Tool's name
# the oldest Python whose limited API the front end needs (PyObject_GetBuffer)
LIMITED_API = (3, 11)


class UnitBuildError(ToolchainError):
    """The unit's FMU could not be made (a compiler failing, the API not packable)."""


@dataclass(frozen=True)
class Requirements:
    """What a unit's FMU needs of the Python it runs in (resources/requirements.json)."""

    package: str  # the unit API's package name in this FMU
    python_minimum: str  # "3.11"
    python_newest: str | None  # "3.10" when the front end is not on the stable ABI, else None
    python_built: str  # "3.11.7"
    packages: tuple[dict, ...]  # {distribution, module, minimum, built_with}

    def as_json(self) -> str:
        return (
            json.dumps(
                {
                    "package": self.package,
                    "python": {
                        "minimum": self.python_minimum,
                        "newest": self.python_newest,
                        "built_with": self.python_built,
                    },
                    "packages": list(self.packages),
                },
                indent=2,
            )
            + "\n"
        )

    def summary(self) -> str:
        """'Python >= 3.11 with numpy >= 2.4'"""
        python = (
            f"Python {self.python_minimum}"
            if self.python_newest
            else f"Python >= {self.python_minimum}"
        )
        packages = [
            f"{p['distribution'] or p['module']} >= {p['minimum']}"
            if p["minimum"]
            else p["distribution"] or p["module"]
            for p in self.packages
        ]
        return python + (" with " + ", ".join(packages) if packages else "")


# ---- the unit API's copy -------------------------------------------------------------------

_ABSOLUTE = re.compile(r"^from fmu_sources\.(\w+) import ", re.MULTILINE)


@lru_cache(maxsize=1)
def api_files() -> dict[str, bytes]:
    """resources/unit_api/: fmu_sources.user_unit and the fmu_sources modules it imports
    (recursively), each import of one of them made relative; UnitBuildError when one imports
    fmu_sources otherwise than ``from fmu_sources.X import ...``."""
    files, todo = {}, ["user_unit"]
    while todo:
        name = todo.pop()
        if f"{name}.py" in files:
            continue
        text = (HERE / f"{name}.py").read_text(encoding="utf-8")
        todo.extend(m.group(1) for m in _ABSOLUTE.finditer(text))
        relative = _ABSOLUTE.sub(r"from .\1 import ", text)
        for node in ast.walk(ast.parse(relative)):
            names = (
                [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else [node.module or ""]
                if isinstance(node, ast.ImportFrom) and not node.level
                else []
            )
            if any(n == "fmu_sources" or n.startswith("fmu_sources.") for n in names):
                raise UnitBuildError(
                    f"fmu_sources/{name}.py:{node.lineno}: imports "
                    "fmu_sources other than by 'from fmu_sources.X import': "
                    "a unit's FMU cannot carry it"
                )
        files[f"{name}.py"] = relative.encode("utf-8")
    files["__init__.py"] = (
        b'"""robot-cosim\'s unit API (fmu_sources.user_unit and what it '
        b'imports), this FMU\'s own copy."""\n'
    )
    return dict(sorted(files.items()))


def api_modules() -> tuple[str, ...]:
    """The fmu_sources modules a unit's file may import: those its FMU carries."""
    return (
        "fmu_sources",
        *(f"fmu_sources.{name[:-3]}" for name in api_files() if name != "__init__.py"),
    )


# ---- what the unit needs -----------------------------------------------------------------


def _statements(node: ast.AST):
    """The statements of a module, and those nested in theirs (not the expressions: an
    import is a statement, and a unit's table is a long expression)."""
    for name in ("body", "orelse", "finalbody", "handlers", "cases"):
        for child in getattr(node, name, None) or ():
            if isinstance(child, ast.AST):
                yield child
                yield from _statements(child)


def _imports(tree: ast.AST) -> list[tuple[str, int]]:
    """(module, line) of every absolute import in the tree."""
    found = []
    for node in _statements(tree):
        if isinstance(node, ast.Import):
            found.extend((a.name, node.lineno) for a in node.names)
        elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
            found.append((node.module, node.lineno))
            if node.module == "fmu_sources":  # from fmu_sources import user_unit
                found.extend((f"fmu_sources.{a.name}", node.lineno) for a in node.names)
    return found


def requirements(path: Path, source: str, package: str) -> Requirements:
    """What the unit in ``path`` needs: the Python it was built with or a later one, the
    packages its file and the unit API import (not the standard library's), each at least at
    the major.minor it was built with; UnitFileError for an import the FMU cannot satisfy (a
    module beside the file, or a part of fmu_sources it does not carry)."""
    tree = ast.parse(source)
    allowed = set(api_modules())
    modules: dict[str, int | None] = {}
    for module, line in _imports(tree):
        top = module.split(".")[0]
        if top == "fmu_sources":
            if module not in allowed:
                raise UnitFileError(
                    f"{path}:{line}: imports {module}, which a unit's FMU does "
                    "not carry: expected one of " + ", ".join(sorted(allowed))
                )
            continue
        modules.setdefault(top, line)
    for text in api_files().values():
        for module, _ in _imports(ast.parse(text)):
            modules.setdefault(module.split(".")[0], None)
    packages = []
    for top, line in sorted(modules.items()):
        if top in sys.stdlib_module_names or top == "__future__":
            continue
        needed = _package(top, line, path)
        if needed:
            packages.append(needed)
    oldest, newest = python_range()
    return Requirements(
        package=package,
        python_minimum=f"3.{oldest}",
        python_newest=None if newest > oldest else f"3.{newest}",
        python_built=".".join(map(str, sys.version_info[:3])),
        packages=tuple(packages),
    )


@lru_cache(maxsize=1)
def _distributions() -> dict[str, list[str]]:
    return importlib.metadata.packages_distributions()  # reads every RECORD: a second or so


def _distribution_names(top: str) -> list[str]:
    """The distributions that install the top-level module ``top``: the one of its own name
    if it has it (numpy), else from every distribution's files (cosim: robot-cosim)."""
    try:
        dist = importlib.metadata.distribution(top)
        if top in (dist.read_text("top_level.txt") or top).split():
            return [dist.metadata["Name"]]
    except importlib.metadata.PackageNotFoundError:
        pass
    return sorted(set(_distributions().get(top, ())))


def _editable_owner(origin: Path) -> list[str]:
    """The distribution installed editable (PEP 660: its direct_url.json) whose source folder
    holds ``origin``: an editable install's file list names its import hook, not the modules
    (robot-cosim from a checkout)."""
    for dist in importlib.metadata.distributions():
        try:
            info = json.loads(dist.read_text("direct_url.json") or "{}")
        except ValueError:
            continue
        url = info.get("url", "") if isinstance(info, dict) else ""
        if info.get("dir_info", {}).get("editable") and url.startswith("file://"):
            root = Path(urllib.parse.unquote(urllib.parse.urlparse(url).path)).resolve()
            if root in origin.resolve().parents:
                return [dist.metadata["Name"]]
    return []


def _package(top: str, line: int | None, path: Path) -> dict | None:
    """The requirement of the top-level module ``top`` the unit imports, or None for one
    not importable here (an optional import the unit went without)."""
    try:
        spec = importlib.util.find_spec(top)
    except (ImportError, ValueError):
        spec = None
    if spec is None:
        return None
    origin = Path(spec.origin or next(iter(spec.submodule_search_locations or []), "."))
    names = _distribution_names(top) or _editable_owner(origin)
    if not names:
        if line is not None and path.parent.resolve() in origin.resolve().parents:
            raise UnitFileError(
                f"{path}:{line}: imports {top} from {origin}, beside the unit "
                "file: its FMU carries only the unit's file (put that code "
                "into it, or install it as a package)"
            )
        return {"distribution": None, "module": top, "minimum": None, "built_with": None}
    version = importlib.metadata.version(names[0])
    release = re.match(r"\d+(\.\d+)?", version)
    return {
        "distribution": names[0],
        "module": top,
        "minimum": release.group() if release else None,
        "built_with": version,
    }


def tool_annotation(needs: Requirements) -> Element:
    """<Tool name="robot-cosim"><Python .../><Package .../>...</Tool> of VendorAnnotations."""
    tool = Element("Tool", {"name": TOOL})
    python = SubElement(
        tool,
        "Python",
        {
            "minimum": needs.python_minimum,
            "builtWith": needs.python_built,
            "libpython": "COSIM_UNIT_LIBPYTHON, else "
            "libpython3.<minor>.so.1.0 of the "
            "dynamic linker's search",
        },
    )
    if needs.python_newest:
        python.set("newest", needs.python_newest)
    for p in needs.packages:
        attrs = {"module": p["module"]}
        for key, name in (
            ("distribution", "name"),
            ("minimum", "minimum"),
            ("built_with", "builtWith"),
        ):
            if p[key]:
                attrs[name] = p[key]
        SubElement(python, "Package", attrs)
    return tool


# ---- the binaries ----------------------------------------------------------------------


def _fmi_headers() -> Path:
    from fmu_sources.build import fmi_headers

    return fmi_headers()


def python_range() -> tuple[int, int]:
    """The oldest and the newest Python 3 minor version that the front end compiled here runs
    on: this one and every later one on the stable ABI, else this one alone."""
    minor = sys.version_info[1]
    return (minor, 99) if sys.version_info[:2] >= LIMITED_API else (minor, minor)


def _python_words() -> str:
    """'3.11 or later', or '3.10' alone"""
    oldest, newest = python_range()
    return f"3.{oldest} or later" if newest > oldest else f"3.{oldest}"


def _compiled(stem: str, parts: list[str], files: list[Path], arguments: list[str]) -> Path:
    """The library the C compiler makes of ``arguments`` (without ``-o OUTPUT``): the one a
    wheel carries for the same sources and flags (support.toolchain.artifact), else from the
    cache, compiled when missing (the compiler is looked for only then)."""
    return artifact(
        stem,
        ".so",
        parts,
        files,
        lambda partial: run_compiler([c_compiler(), *arguments, "-o", str(partial)], files),
        c_compiler,
        subdir="user_units",
    )


def loader_library() -> Path:
    """binaries/linux64/<name>.so: the loader, with no Python symbol and nothing beyond the
    base system (support/toolchain.py's PORTABLE_LINK, and libdl for glibc before 2.34)."""
    sources = [LOADER, GLIBC_COMPAT]
    include = [_fmi_headers()]
    oldest, newest = python_range()
    flags = [
        *C_FLAGS,
        *PORTABLE_C_FLAGS,
        f"-DPYTHON_MINOR={oldest}",
        f"-DPYTHON_NEWEST_MINOR={newest}",
        f'-DPYTHON_NEEDED="{_python_words()}"',
        f'-DPYTHON_BUILT="3.{sys.version_info[1]}"',
        f"-DPYTHON_BUILT_MINOR={sys.version_info[1]}",
    ]
    link = ["-lm", *PORTABLE_LINK[:-1], "-l:libdl.so.2", PORTABLE_LINK[-1]]
    arguments = [
        *flags,
        *prefix_maps(sources, include),
        *[f"-I{p}" for p in include],
        *map(str, sources),
        *link,
    ]
    return _compiled("loader", [*flags, *link], [*sources, *_fmi_sources()], arguments)


def front_end_library() -> Path:
    """binaries/linux64/<name>_cpython.so: fmi2_python.c standalone, on the limited API of
    LIMITED_API (or, built on an older Python, on that Python's own API); its Python symbols
    are resolved in the libpython the loader made global."""
    sources = [FRONT_END, FRONT_END_COMMON, GLIBC_COMPAT]
    include = [_fmi_headers(), Path(sysconfig.get_paths()["include"]), FRONT_END_COMMON.parent]
    limited = (
        ["-DPy_LIMITED_API=0x%02X%02X0000" % LIMITED_API]
        if sys.version_info[:2] >= LIMITED_API
        else []
    )
    flags = [
        *C_FLAGS,
        *PORTABLE_C_FLAGS,
        "-DFMI2_PYTHON_STANDALONE",
        *limited,
        "-Werror=implicit-function-declaration",
    ]
    # -Bsymbolic: its own FMI functions are the ones it calls, whatever the host made global
    link = [
        "-lm",
        "-Wl,-Bsymbolic",
        "-Wl,--exclude-libs,ALL",
        "-Wl,--no-as-needed",
        "-l:libpthread.so.0",
        "-Wl,--as-needed",
    ]
    arguments = [
        *flags,
        *prefix_maps(sources, include),
        *[f"-I{p}" for p in include],
        *map(str, sources),
        *link,
    ]
    python = f"python{sys.version_info[0]}.{sys.version_info[1]}"  # its headers
    return _compiled(
        "front_end",
        [*flags, *link, python],
        [*sources, *_fmi_sources(), FRONT_END_COMMON.with_suffix(".h")],
        arguments,
    )


def _fmi_sources() -> list[Path]:
    return sorted(_fmi_headers().glob("fmi2*.h"))


# ---- the archive -----------------------------------------------------------------------


def _description(cls: type[Unit], needs: Requirements) -> str:
    text = cls.description or (cls.__doc__ or "").strip().split("\n")[0]
    return (f"{text} " if text else "") + f"(needs {needs.summary()})"


def _package_name(cls: type[Unit], unit_bytes: bytes, api: dict[str, bytes]) -> str:
    digest = hashlib.sha256(unit_bytes)
    for name, data in api.items():
        digest.update(name.encode() + b"\0" + data + b"\0")
    return f"_cosim_unit_{cls.name}_{digest.hexdigest()[:12]}"


@dataclass(frozen=True)
class CheckedUnit:
    """A unit file that can be packaged: its class, bytes, API copy and requirements."""

    path: Path
    cls: type[Unit]
    unit_bytes: bytes
    api: dict
    needs: Requirements


def check_unit(path: Path) -> CheckedUnit:
    """Everything about the unit file ``path`` that can be wrong, checked without writing
    anything: UnitFileError naming the file, line and what was expected."""
    path = Path(path).resolve()
    cls = load_unit(path)
    unit_bytes = path.read_bytes()
    api = api_files()
    needs = requirements(
        path, importlib.util.decode_source(unit_bytes), _package_name(cls, unit_bytes, api)
    )
    return CheckedUnit(path, cls, unit_bytes, api, needs)


def build_user_fmu(path: Path | CheckedUnit, out_dir: Path) -> Path:
    """``out_dir/<name>.fmu`` from the unit file ``path`` (or a unit check_unit checked):
    checked first (UnitFileError, nothing written), then compiled (UnitBuildError,
    ToolchainError) and written whole (a partial archive is removed, OSError)."""
    unit = path if isinstance(path, CheckedUnit) else check_unit(path)
    cls, needs = unit.cls, unit.needs
    binaries = {
        f"{cls.name}.so": loader_library().read_bytes(),
        f"{cls.name}{PART_SUFFIX}": front_end_library().read_bytes(),
    }
    resources = {
        "slave.py": ENTRY.read_bytes(),
        UNIT_FILE: unit.unit_bytes,
        "requirements.json": needs.as_json().encode(),
        **{f"{API_FOLDER}/{name}": data for name, data in unit.api.items()},
    }
    args = dict(
        table=cls.table,
        model_name=cls.name,
        model_identifier=cls.name,
        description=_description(cls, needs),
        default_step=cls.default_step,
        tool_annotation=tool_annotation(needs),
    )
    digest = hashlib.sha256(model_description(guid="-", **args).encode())
    for name, data in sorted({**binaries, **resources}.items()):
        digest.update(name.encode() + b"\0" + data)
    guid = "{" + str(uuid.UUID(digest.hexdigest()[:32])) + "}"
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / f"{cls.name}.fmu"
    from fmu_sources.build import write_archive

    members = {
        "modelDescription.xml": model_description(guid=guid, **args).encode(),
        **{f"binaries/{PLATFORM}/{name}": data for name, data in binaries.items()},
        **{f"resources/{name}": data for name, data in sorted(resources.items())},
    }
    with atomic_path(target) as partial:  # whole or not at all, also with two builds at once
        write_archive(partial, members)
    return target
