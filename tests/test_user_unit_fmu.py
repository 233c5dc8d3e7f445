"""A user unit's FMU (``cosim build --unit``, fmu_sources/user_fmu.py) travels: it carries its
code and its front end and no path of the machine it was built on; it runs in a fresh
environment that has fmpy and numpy alone, and in a C host that is not a Python process
(tests/cmaster/fmi2_cmaster.c, with an empty environment), where its loader finds libpython
itself; without a suitable Python, or without a package the unit needs, fmi2Instantiate fails
with a message saying what is missing and how to get it."""

from __future__ import annotations

import ast
import importlib.metadata
import json
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import textwrap
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.validation import validate_fmu

from cosim.app.cli import main
from support.toolchain import c_compiler

ROOT = Path(__file__).resolve().parents[1]
MINOR = sys.version_info[1]
K, U = 4.0, (1.0, -2.0, 0.5)  # the gain set and the inputs' start values: y = K u exactly

GAIN = '''
"""y = k u for three inputs, and the number of steps taken."""
import numpy as np

from fmu_sources.user_unit import Unit, Var, vector


class Gain(Unit):
    name = "gain"
    description = "y = k u"
    default_step = 1e-3
    variables = [
        Var("k", "parameter", "tunable", start=GAIN_START, unit="1"),
        *vector("u", 3, "input", start=[1.0, -2.0, 0.5], unit="N.m"),
        *vector("y", 3, "output", unit="N.m", initial_depends=("u", "k")),
        Var("steps", "output", type="Integer"),
    ]

    def setup(self):
        self["y"] = self["k"] * np.asarray(self["u"])
        self["steps"] = 0

    def step(self, t, h):
        self["y"] = self["k"] * np.asarray(self["u"])
        self["steps"] = self["steps"] + 1
'''


def _build(folder: Path, text: str, name: str = "unit.py") -> Path:
    """The FMU that `cosim build --unit` makes of ``text``, in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    source = folder / name
    source.write_text(textwrap.dedent(text))
    assert main(["build", "--unit", str(source), "--out", str(folder)]) == 0
    (fmu,) = folder.glob("*.fmu")
    return fmu


@pytest.fixture(scope="module")
def gain(tmp_path_factory) -> Path:
    return _build(tmp_path_factory.mktemp("gain"), GAIN.replace("GAIN_START", "2.0"))


@pytest.fixture(scope="module")
def unzipped(gain, tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("gain_unzipped")
    extract(str(gain), str(folder))
    return folder


# ---- what the archive holds ------------------------------------------------------------


def test_the_archive_holds_no_path_of_the_build_machine(gain):
    """Neither the checkout, the venv, the base Python, the home folder nor /tmp (where the
    test builds it) in any member, compressed or not, nor in its names."""
    paths = {
        str(ROOT),
        sys.prefix,
        sys.base_prefix,
        str(Path.home()),
        "/root",
        "/tmp",
        str(gain.parent),
    }
    with zipfile.ZipFile(gain) as fmu:
        members = {info.filename: fmu.read(info) for info in fmu.infolist()}
    for blob in [gain.read_bytes(), *members.values(), "\n".join(members).encode()]:
        for path in paths:
            assert path.encode() not in blob, path
    assert {
        "binaries/linux64/gain.so",
        "binaries/linux64/gain_cpython.so",
        "resources/unit.py",
        "resources/slave.py",
        "resources/requirements.json",
        "resources/unit_api/user_unit.py",
    } <= set(members)


def test_what_a_unit_fmu_is_made_of_ships_with_the_package():
    """The loader, the front end and the entry point are in the wheel's packages and not
    excluded from it (pyproject.toml's [tool.scikit-build]), so that cosim build --unit works
    from an installed wheel (.ci/test_install.py installs one)."""
    import fnmatch
    import tomllib

    from fmu_sources import user_fmu

    wheel = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["scikit-build"]["wheel"]
    for path in (
        user_fmu.LOADER,
        user_fmu.FRONT_END,
        user_fmu.FRONT_END_COMMON,
        user_fmu.ENTRY,
        user_fmu.FRONT_END_COMMON.with_suffix(".h"),
    ):
        relative = path.relative_to(ROOT).as_posix()
        assert relative.split("/")[0] in wheel["packages"], relative
        assert not any(fnmatch.fnmatch(relative, p) for p in wheel["exclude"]), relative


def test_the_same_unit_file_gives_the_same_fmu(gain, tmp_path):
    """Built again, in another folder, seconds later: the same archive byte for byte (fixed
    time stamps, the GUID a hash of the contents)."""
    import time

    time.sleep(2.1)  # a zip's time stamps have a resolution of 2 s
    again = _build(tmp_path / "again", GAIN.replace("GAIN_START", "2.0"))
    assert again.read_bytes() == gain.read_bytes()


def test_the_fmu_imports_nothing_of_robot_cosim(gain):
    """Its Python files import no fmu_sources or cosim module: the unit API is a package of its
    own (relative imports), the entry point uses the standard library."""
    with zipfile.ZipFile(gain) as fmu:
        sources = {
            n: fmu.read(n).decode()
            for n in fmu.namelist()
            if n.endswith(".py") and n != "resources/unit.py"
        }
    assert len(sources) == 5
    for name, text in sources.items():
        for node in ast.walk(ast.parse(text)):
            modules = (
                [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else [node.module]
                if isinstance(node, ast.ImportFrom) and not node.level
                else []
            )
            assert not [m for m in modules if m.split(".")[0] in ("fmu_sources", "cosim")], (
                name,
                node.lineno,
            )


def _elf(binary: Path, *options: str) -> str:
    return subprocess.run(
        ["readelf", "--wide", *options, str(binary)], capture_output=True, text=True, check=True
    ).stdout


def test_the_loader_needs_no_python_and_only_the_base_system(unzipped):
    """The loader's undefined symbols are glibc's (no Py*: a C host loads it), it needs no
    library beyond libc, libm, libpthread and libdl, and no glibc symbol version above 2.28;
    the front end beside it leaves only Python's C API undefined."""
    loader = unzipped / "binaries" / "linux64" / "gain.so"
    front_end = unzipped / "binaries" / "linux64" / "gain_cpython.so"
    base = {"libc.so.6", "libm.so.6", "libpthread.so.0", "libdl.so.2"}
    for binary in (loader, front_end):
        needed = set(re.findall(r"\(NEEDED\)\s+Shared library: \[(.+?)\]", _elf(binary, "-d")))
        assert needed <= base, (binary.name, needed - base)
        versions = {
            tuple(map(int, v.split(".")))
            for v in re.findall(r"@GLIBC_([0-9.]+)", _elf(binary, "--dyn-syms"))
        }
        assert max(versions) <= (2, 28), (binary.name, max(versions))
    undefined = lambda b: {
        line.split()[-1].split("@")[0]
        for line in _elf(b, "--dyn-syms").splitlines()  # noqa: E731
        if " UND " in line and line.split()[-1] != "UND"
    }
    assert not {s for s in undefined(loader) if s.startswith(("Py", "_Py"))}
    c_api = {s for s in undefined(front_end) if s.startswith(("Py", "_Py"))}
    assert "PyGILState_Ensure" in c_api and "PyObject_GetBuffer" in c_api
    assert "PyUnicode_AsUTF8" not in c_api and "PyRun_String" not in c_api  # not limited API


def test_the_model_description_says_which_python_and_packages(gain):
    """In its description and in a VendorAnnotations Tool element (fmpy's validation,
    against the FMI 2.0 schema, passes), and the same as resources/requirements.json."""
    assert validate_fmu(str(gain)) == []
    with zipfile.ZipFile(gain) as fmu:
        root = ElementTree.fromstring(fmu.read("modelDescription.xml"))
        needs = json.loads(fmu.read("resources/requirements.json"))
    numpy_minimum = ".".join(np.__version__.split(".")[:2])
    assert root.get("description") == (
        f"y = k u (needs Python >= 3.{MINOR} with numpy >= {numpy_minimum})"
    )
    python = root.find("VendorAnnotations/Tool[@name='robot-cosim']/Python")
    assert python.get("minimum") == f"3.{MINOR}" == needs["python"]["minimum"]
    assert python.get("builtWith") == ".".join(map(str, sys.version_info[:3]))
    (package,) = python.findall("Package")
    assert package.attrib == {
        "module": "numpy",
        "name": "numpy",
        "minimum": numpy_minimum,
        "builtWith": np.__version__,
    }
    assert needs["packages"] == [
        {
            "distribution": "numpy",
            "module": "numpy",
            "minimum": numpy_minimum,
            "built_with": np.__version__,
        }
    ]


# ---- in a C host -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def fake_pythons(tmp_path_factory) -> Path:
    """Libraries that are not a usable libpython: old.so says it is Python 3.10.0, new.so
    Python 3.98.0 (and that it is initialized), none.so has no Py_GetVersion."""
    folder = tmp_path_factory.mktemp("fake_pythons")
    source = folder / "fake.c"
    source.write_text(
        "const char *Py_GetVersion(void) { return VERSION; }\n"
        "int Py_IsInitialized(void) { return 1; }\n"
    )
    for name, version in (("old", "3.10.0 (fake)"), ("new", "3.98.0 (fake)")):
        subprocess.run(
            [
                c_compiler(),
                "-shared",
                "-fPIC",
                f'-DVERSION="{version}"',
                str(source),
                "-o",
                str(folder / f"{name}.so"),
            ],
            check=True,
            capture_output=True,
        )
    (folder / "none.c").write_text("int not_python(void) { return 0; }\n")
    subprocess.run(
        [c_compiler(), "-shared", "-fPIC", str(folder / "none.c"), "-o", str(folder / "none.so")],
        check=True,
        capture_output=True,
    )
    return folder


def _libpython() -> Path:
    """This interpreter's shared library (the project's Python is built with one)."""
    library = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("INSTSONAME")
    assert library.is_file(), f"{library}: the tests need a Python built with --enable-shared"
    return library


def _c_host(cmaster, unzipped, env: dict, *options: str):
    """The C master, in exactly the environment ``env`` (an empty one: env -i), three steps of
    1 ms with k = K, printing y[1..3]."""
    md = read_model_description(str(unzipped / "modelDescription.xml"))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    outputs = ",".join(str(vr[f"y[{i}]"]) for i in (1, 2, 3))
    return subprocess.run(
        [
            str(cmaster),
            str(unzipped),
            "gain",
            md.guid,
            "3",
            "0.001",
            outputs,
            "--real",
            f"{vr['k']}={K}",
            *options,
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )


def _steps_with_gain(result) -> None:
    assert result.returncode == 0, result.stderr
    table = np.loadtxt(result.stdout.splitlines(), ndmin=2)
    assert np.array_equal(table[:, 0], [0.001, 0.002, 0.003])
    assert np.array_equal(table[:, 1:], np.tile(K * np.array(U), (3, 1)))  # exact products


def test_a_c_host_finds_libpython_by_the_dynamic_linker_and_steps(cmaster, unzipped):
    """Nothing in the environment but where the dynamic linker finds this Python's library
    and where numpy is: the loader loads libpython3.<minor>.so.1.0 itself (no --libpython),
    starts Python and the unit steps: y = k u with the k the host set."""
    env = {
        "LD_LIBRARY_PATH": str(_libpython().parent),
        "PYTHONPATH": str(Path(np.__file__).parents[1]),
    }
    _steps_with_gain(_c_host(cmaster, unzipped, env))


@pytest.fixture(scope="module")
def no_libpython(fake_pythons, tmp_path_factory) -> Path:
    """A folder in which every libpython3.<minor>.so.1.0 the loader may ask the dynamic linker
    for (minor up to 99) is a library that says it is Python 3.10.0: put first in
    LD_LIBRARY_PATH, it hides every real one."""
    folder = tmp_path_factory.mktemp("no_libpython")
    for minor in range(MINOR, 100):
        (folder / f"libpython3.{minor}.so.1.0").symlink_to(fake_pythons / "old.so")
    return folder


def test_a_c_host_takes_the_libpython_the_variable_names(cmaster, unzipped, no_libpython):
    """COSIM_UNIT_LIBPYTHON names the library: it is taken (the search would find none),
    and said so at logging level."""
    env = {
        "COSIM_UNIT_LIBPYTHON": str(_libpython()),
        "LD_LIBRARY_PATH": str(no_libpython),
        "PYTHONPATH": str(Path(np.__file__).parents[1]),
    }
    _steps_with_gain(_c_host(cmaster, unzipped, env))
    noted = _c_host(cmaster, unzipped, env, "--logging", "1").stderr
    assert (
        f"[cmaster 0 logEvents] Python {sys.version.split()[0]} from {_libpython()} "
        f"(COSIM_UNIT_LIBPYTHON)" in noted
    ), noted


def test_a_c_host_with_an_empty_environment(cmaster, unzipped):
    """env -i: the unit steps if the dynamic linker finds a Python 3.<minor>+ that has numpy,
    else fmi2Instantiate fails saying which Python or package is missing and how to get it
    (this machine's system Python, in ld.so.cache, has no numpy) - never a crash or an
    unresolved symbol."""
    result = _c_host(cmaster, unzipped, {})
    if result.returncode == 0:
        _steps_with_gain(result)
        return
    assert result.returncode == 1 and "fmi2Instantiate failed" in result.stderr, result.stderr
    (message,) = [line for line in result.stderr.splitlines() if "logStatusError" in line]
    assert "undefined symbol" not in message
    assert re.search(
        r"needs numpy>=\S+ .* Python 3\.\d+\.\d+ at \S+ does not have: install it "
        r"into that Python \(python3\.\d+ -m pip install 'numpy>=\S+'\)",
        message,
    ) or re.search(
        rf"needs Python 3\.{MINOR} or later .* finds no libpython3\.{MINOR}\.so\.1\.0", message
    ), message


@pytest.mark.parametrize(
    "library, expected",
    [
        (
            "missing",
            r"COSIM_UNIT_LIBPYTHON=\S+/missing\.so cannot be loaded \(.*No such file.*\): "
            r"point it at the shared library of a CPython 3\.\d+ or later",
        ),
        (
            "none",
            r"COSIM_UNIT_LIBPYTHON=\S+/none\.so is not a libpython \(it has no Py_GetVersion\)",
        ),
        (
            "old",
            r"COSIM_UNIT_LIBPYTHON=\S+/old\.so is Python 3\.10\.0; this unit needs Python "
            r"3\.\d+ or later \(built with 3\.\d+\): install CPython",
        ),
    ],
)
def test_without_a_usable_libpython_instantiate_fails_saying_so(
    cmaster, unzipped, fake_pythons, library, expected
):
    result = _c_host(
        cmaster, unzipped, {"COSIM_UNIT_LIBPYTHON": str(fake_pythons / f"{library}.so")}
    )
    assert result.returncode == 1, result
    assert "fmi2Instantiate failed" in result.stderr
    assert re.search(r"\[cmaster 3 logStatusError\] fmi2Instantiate: " + expected, result.stderr), (
        result.stderr
    )


def test_no_libpython_on_the_dynamic_linkers_path(cmaster, unzipped, no_libpython):
    """Every libpython3.<minor>.so.1.0 the loader asks the dynamic linker for is found first
    in LD_LIBRARY_PATH, and is no Python of a usable version: none is taken."""
    result = _c_host(cmaster, unzipped, {"LD_LIBRARY_PATH": str(no_libpython)})
    assert result.returncode == 1, result
    assert re.search(
        rf"fmi2Instantiate: this unit needs Python 3\.{MINOR} or later \(built with "
        rf"3\.{MINOR}\), and the dynamic linker finds no "
        rf"libpython3\.{MINOR}\.so\.1\.0 to libpython3\.99\.so\.1\.0: install "
        rf"CPython 3\.{MINOR} or later with its shared library",
        result.stderr,
    ), result.stderr


def test_a_host_python_of_another_version_is_noted(cmaster, unzipped, fake_pythons):
    """A host whose own Python is of another minor version than the build's: a message at
    logging level says the unit runs in it (here a fake one, which then cannot run the front
    end: fmi2Instantiate fails cleanly)."""
    result = _c_host(
        cmaster, unzipped, {}, "--libpython", str(fake_pythons / "new.so"), "--logging", "1"
    )
    assert re.search(
        rf"\[cmaster 0 logEvents\] runs in the host process's Python 3\.98\.0 \(the "
        rf"unit was built with Python 3\.{MINOR}; its front end runs on Python "
        rf"3\.{MINOR} or later\)",
        result.stderr,
    ), result.stderr
    assert result.returncode == 1 and "cannot load the unit's Python front end" in result.stderr


# ---- in a Python host ---------------------------------------------------------------------


def _instantiate(folder: Path, logging: bool = False) -> tuple[FMU2Slave | None, list[str]]:
    """fmpy's FMU2Slave on an unzipped FMU: the instance (None when fmi2Instantiate failed)
    and the messages it logged."""
    md = read_model_description(str(folder / "modelDescription.xml"))
    messages: list[str] = []
    logger = fmi2CallbackLoggerTYPE(
        lambda env, name, status, category, message: messages.append(message.decode())
    )
    callbacks = fmi2CallbackFunctions(
        logger=logger,
        allocateMemory=defaultCallbacks.allocateMemory,
        freeMemory=defaultCallbacks.freeMemory,
    )
    fmu = FMU2Slave(
        guid=md.guid,
        unzipDirectory=str(folder),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="unit",
    )
    fmu._callbacks = callbacks  # kept alive with the instance
    try:
        fmu.instantiate(callbacks=callbacks, loggingOn=logging)
    except Exception:  # noqa: BLE001 - fmpy raises on a NULL instance
        fmu.freeLibrary()
        return None, messages
    return fmu, messages


def test_a_missing_or_old_package_fails_instantiate_saying_how_to_get_it(unzipped, tmp_path):
    """The unit needs (as its requirements.json says, edited here) numpy >= 999.0 and a
    package that is not installed: fmi2Instantiate fails with one message naming both, the
    version found and the pip command."""
    folder = tmp_path / "needs_more"
    shutil.copytree(unzipped, folder)
    needs = json.loads((folder / "resources" / "requirements.json").read_text())
    needs["packages"][0]["minimum"] = "999.0"
    needs["packages"].append(
        {
            "distribution": "no-such-dist",
            "module": "no_such_module_xyz",
            "minimum": "1.0",
            "built_with": "1.0.2",
        }
    )
    (folder / "resources" / "requirements.json").write_text(json.dumps(needs))
    fmu, messages = _instantiate(folder)
    assert fmu is None
    (message,) = messages
    python = f"python3.{MINOR}"
    assert re.fullmatch(
        rf"fmi2Instantiate: unit: this unit needs numpy>=999\.0; built with {np.__version__}, "
        rf"and Python 3\.{MINOR}\.\d+ at {re.escape(sys.prefix)} has {np.__version__}: install "
        rf"it into that Python \({python} -m pip install 'numpy>=999\.0'\) or add a folder that "
        rf"has it to PYTHONPATH; and no-such-dist>=1\.0 \(the module no_such_module_xyz; built "
        rf"with 1\.0\.2\), which Python .* does not have: install it into that Python "
        rf"\({python} -m pip install 'no-such-dist>=1\.0'\) or add a folder that has it to "
        rf"PYTHONPATH",
        message,
    ), message


def test_the_same_python_in_the_host_is_not_noted(unzipped):
    fmu, messages = _instantiate(unzipped, logging=True)
    try:
        assert fmu is not None, messages
        assert not [m for m in messages if "runs in the host" in m]
    finally:
        fmu.freeInstance()
        fmu.freeLibrary()


SECOND_GAIN = GAIN.replace("GAIN_START", "3.0")


def test_units_and_the_installed_api_never_share_a_module(tmp_path):
    """One process that has imported robot-cosim's own fmu_sources.user_unit runs two FMUs
    both named gain (defaults k = 2 and k = 3) side by side: each unit's class derives from
    its own FMU's copy of the API (not from the installed one, nor from the other's), each
    instance's modules have names of their own, and each gives its own y = k u."""
    first = _build(tmp_path / "first", GAIN.replace("GAIN_START", "2.0"))
    second = _build(tmp_path / "second", SECOND_GAIN)
    script = textwrap.dedent(f"""
        import json, sys
        import fmu_sources.user_unit as installed
        from fmpy import simulate_fmu
        results = [simulate_fmu(path, stop_time=0.002, step_size=1e-3, output=["y[1]"])["y[1]"]
                   .tolist() for path in ({str(first)!r}, {str(second)!r})]
        units = [m for n, m in sys.modules.items() if n.startswith("_fmu_slave_") and
                 n.endswith("_unit")]
        print(json.dumps({{
            "y": results,
            "bases": sorted(m.Unit.__module__ for m in units),
            "installed": sys.modules["fmu_sources.user_unit"] is installed,
            "packages": sorted(n for n in sys.modules if n.startswith("_cosim_unit_gain_")
                               and n.count(".") == 0)}}))
        """)
    result = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, cwd=tmp_path, timeout=120
    )
    assert result.returncode == 0, result.stderr
    found = json.loads(result.stdout.splitlines()[-1])
    assert found["y"] == [[2.0, 2.0, 2.0], [3.0, 3.0, 3.0]]  # y[1] = k u[1], u[1] = 1
    assert found["installed"]
    assert len(found["packages"]) == 2
    assert found["bases"] == sorted(f"{p}.user_unit" for p in found["packages"])


def _distributions(names: list[str]) -> list[importlib.metadata.Distribution]:
    """The installed distributions ``names`` and what they require, recursively (requirements
    with a marker that are not installed are left out: they do not apply here)."""
    found, todo = {}, list(names)
    while todo:
        requirement = todo.pop()
        name = re.match(r"[A-Za-z0-9._-]+", requirement).group().lower().replace("_", "-")
        if name in found or "extra ==" in requirement:
            continue
        try:
            found[name] = importlib.metadata.distribution(name)
        except importlib.metadata.PackageNotFoundError:
            assert ";" in requirement, requirement
            continue
        todo.extend(found[name].requires or [])
    return list(found.values())


@pytest.fixture(scope="session")
def fmpy_venv(tmp_path_factory) -> Path:
    """A fresh virtual environment with fmpy and numpy (and what they need) alone: their
    installed files linked into its site-packages, nothing of robot-cosim."""
    venv = tmp_path_factory.mktemp("fmpy_venv")
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    site = Path(
        subprocess.run(
            [
                str(venv / "bin" / "python"),
                "-c",
                "import sysconfig; print(sysconfig.get_paths()['purelib'])",
            ],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    )
    for dist in _distributions(["fmpy", "numpy"]):
        tops = {Path(f).parts[0] for f in dist.files if not str(f).startswith("..")}
        for top in tops:
            source = Path(dist.locate_file(top))
            if source.exists() and not (site / top).exists():
                (site / top).symlink_to(source)
    return venv / "bin" / "python"


def test_fmpy_in_a_fresh_venv_runs_a_unit_copied_into_an_empty_folder(gain, fmpy_venv, tmp_path):
    """fmpy.simulate_fmu in a venv that has no robot-cosim, in a folder that has nothing but
    the FMU: y = k u with the k it sets, the step count, and the venv indeed without
    fmu_sources or cosim."""
    folder = tmp_path / "elsewhere"
    folder.mkdir()
    shutil.copy(gain, folder / "gain.fmu")
    script = textwrap.dedent(f"""
        import importlib.util, json
        from fmpy import simulate_fmu
        missing = [m for m in ("fmu_sources", "cosim") if importlib.util.find_spec(m) is None]
        result = simulate_fmu("gain.fmu", stop_time=0.003, step_size=1e-3,
                              start_values={{"k": {K}}},
                              output=["y[1]", "y[2]", "y[3]", "steps"])
        print(json.dumps({{"missing": missing, "time": result["time"].tolist(),
                          "y": [result[f"y[{{i}}]"].tolist() for i in (1, 2, 3)],
                          "steps": result["steps"].tolist()}}))
        """)
    env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin")}
    result = subprocess.run(
        [str(fmpy_venv), "-c", script],
        capture_output=True,
        text=True,
        cwd=folder,
        env=env,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    found = json.loads(result.stdout.splitlines()[-1])
    assert found["missing"] == ["fmu_sources", "cosim"]
    assert found["time"] == [0.0, 0.001, 0.002, 0.003]
    assert found["y"] == [[K * u] * 4 for u in U]
    assert found["steps"] == [0, 1, 2, 3]
    assert sorted(p.name for p in folder.iterdir()) == ["gain.fmu"]  # fmpy unzips elsewhere


def test_a_string_output_that_is_not_utf8_is_an_error_not_a_null(tmp_path):
    """A String output holding a lone surrogate cannot be handed out as UTF-8: fmi2GetString
    returns fmi2Error naming it (it handed the host a NULL pointer)."""
    fmu_path = _build(
        tmp_path,
        """
        from fmu_sources.user_unit import Unit, Var

        class Text(Unit):
            name = "text"
            variables = [Var("text", "output", type="String")]

            def setup(self):
                self["text"] = "fine"

            def step(self, t, h):
                self["text"] = "\\udc80"
        """,
    )
    folder = tmp_path / "unzipped"
    extract(str(fmu_path), str(folder))
    fmu, messages = _instantiate(folder)
    try:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        assert fmu.getString([0]) == [b"fine"]
        fmu.doStep(0.0, 1e-3)
        with pytest.raises(Exception, match="fmi2GetString"):
            fmu.getString([0])
        assert messages[-1] == "fmi2GetString: String value reference 0 is not UTF-8 text"
    finally:
        fmu.freeInstance()
        fmu.freeLibrary()
