"""The entry point of a user unit's FMU (``cosim build --unit``; fmu_sources/user_fmu.py packs
this file as resources/slave.py): the C front end loads it once per instance, under a module
name of the instance's own, and calls create().

It imports only the standard library until it has checked that the Python it runs in has
what the unit needs (resources/requirements.json); then it loads the FMU's own copy of
robot-cosim's unit API (resources/unit_api/, under the package name the requirements file
gives, which is this FMU's alone) and the unit's file (resources/unit.py) with it.
"""

import importlib.metadata
import importlib.util
import json
import re
import sys
from pathlib import Path


_formatter = None  # the unit API's format_error, once it is loaded


class MissingRequirement(Exception):
    """The Python this FMU runs in lacks what its unit needs; the message says how to get it."""


def _release(text):
    """(2, 4, 6) from '2.4.6', '2.4.6rc1' or '2.4.6.post1'."""
    return tuple(int(part) for part in re.findall(r"\d+", re.match(r"[\d.]*", text).group()))


def problems(requirements, python=sys.version_info):
    """What the running Python lacks of ``requirements`` (resources/requirements.json), one
    text per missing item."""
    found = []
    needed = _release(requirements["python"]["minimum"])
    here = f"Python {python[0]}.{python[1]}.{python[2]} ({sys.prefix})"
    if tuple(python[: len(needed)]) < needed:
        found.append(
            f"Python {requirements['python']['minimum']} or later (built with "
            f"{requirements['python']['built_with']}); this is {here}"
        )
    for package in requirements["packages"]:
        problem = _package_problem(package)
        if problem:
            found.append(problem)
    return found


def _package_problem(package):
    module, distribution = package["module"], package.get("distribution")
    minimum, built = package.get("minimum"), package.get("built_with")
    wanted = f"{distribution or module}>={minimum}" if minimum else distribution or module
    python = f"python{sys.version_info[0]}.{sys.version_info[1]}"
    install = (
        f"install it into that Python ({python} -m pip install '{wanted}') or add a "
        "folder that has it to PYTHONPATH"
        if distribution
        else "add a folder that has it to PYTHONPATH"
    )
    built_with = f"; built with {built}" if built else ""
    here = f"Python {'.'.join(map(str, sys.version_info[:3]))} at {sys.prefix}"
    try:
        spec = importlib.util.find_spec(module)
    except (ImportError, ValueError):
        spec = None
    if spec is None:
        return f"{wanted} (the module {module}{built_with}), which {here} does not have: {install}"
    if not (distribution and minimum):
        return None
    try:
        version = importlib.metadata.version(distribution)
    except importlib.metadata.PackageNotFoundError:
        return None  # importable without metadata (a source tree on PYTHONPATH): let it be
    if _release(version) < _release(minimum):
        return f"{wanted}{built_with}, and {here} has {version}: {install}"
    return None


def _requirements(resources):
    return json.loads((Path(resources) / "requirements.json").read_text(encoding="utf-8"))


def api(resources, package):
    """The FMU's own copy of the unit API, loaded as ``package`` (once per process)."""
    if package not in sys.modules:
        folder = Path(resources) / "unit_api"
        spec = importlib.util.spec_from_file_location(
            package, folder / "__init__.py", submodule_search_locations=[str(folder)]
        )
        module = importlib.util.module_from_spec(spec)
        sys.modules[package] = module
        try:
            spec.loader.exec_module(module)
            importlib.import_module(f"{package}.user_unit")
        except BaseException:
            for name in [n for n in sys.modules if n == package or n.startswith(package + ".")]:
                del sys.modules[name]
            raise
    return sys.modules[package]


def create(instance_name, resources):
    requirements = _requirements(resources)
    missing = problems(requirements)
    if missing:
        raise MissingRequirement(f"{instance_name}: this unit needs " + "; and ".join(missing))
    global _formatter
    unit_api = api(resources, requirements["package"])
    _formatter = unit_api.slave.format_error
    unit = unit_api.user_unit.load_unit(Path(resources) / "unit.py", __name__ + "_unit")
    return unit(instance_name, resources)


def format_error(exc_type, value, tb):
    """The message of an exception for the FMI logger (the front end asks this module)."""
    if isinstance(value, MissingRequirement) or _formatter is None:
        return (
            str(value) if isinstance(value, MissingRequirement) else f"{exc_type.__name__}: {value}"
        )
    return _formatter(exc_type, value, tb)
