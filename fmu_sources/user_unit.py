"""Your own unit in Python, packaged as an FMI 2.0 Co-Simulation FMU by ``cosim build --unit``.

Write a subclass of :class:`Unit` in a file of its own::

    from fmu_sources.user_unit import Unit, Var, vector

    class Gain(Unit):
        name = "gain"                    # the FMU's file name and modelIdentifier
        description = "y = k u"
        default_step = 1e-3              # the communication step it is made for [s]
        variables = [
            Var("k", "parameter", "tunable", start=2.0, unit="1"),
            Var("u", "input", start=0.0, unit="N.m"),
            Var("y", "output", unit="N.m", initial_depends=("u",)),
        ]

        def setup(self):                 # once, after parameters and start values are set
            self["y"] = self["k"] * self["u"]

        def step(self, t, h):            # every communication step, from t to t + h
            self["y"] = self["k"] * self["u"]

and run ``cosim build --unit gain.py``. Each :class:`Var` declares a scalar's name, causality
(parameter, input, output, local), variability (fixed, tunable, discrete, continuous), type
(Real, Integer, Boolean, String), start value and unit of measure (one of
``fmu_sources.variables.UNITS``); :func:`vector` declares an array ``u[1..n]``. An output that
changes with an input without a doStep lists it in ``depends`` and the unit implements
:meth:`Unit.outputs`, which the front end calls when such an input was set.

``self["x"]`` reads a variable: a float for a Real scalar, a writable numpy view for a Real
array's base name (``self["q"]`` is ``q[1..n]``), the value for the other types; assigning
writes it. Raising :class:`FmuError` (or any exception) in a hook makes that FMI call return
fmi2Error with the message through the FMI logger: the FMU runs behind the project's C front end
for Python units (``fmu_sources/shim/fmi2_python.c``, behind its loader).

The FMU carries this module, ``slave`` and ``variables`` as a package of its own
(``fmu_sources/user_fmu.py``): in the FMU, ``import fmu_sources...`` in the unit's file imports
that copy, never a robot-cosim installed where the FMU runs.
"""

from __future__ import annotations

import ast
import builtins
import importlib.util
import inspect
import math
import numbers
import re
import sys
import traceback
from pathlib import Path

from fmu_sources.slave import FmuError, Slave
from fmu_sources.variables import Table, Var, VariableError, vector, xml_text_problem

__all__ = ["FmuError", "Unit", "UnitFileError", "Var", "load_unit", "vector"]

_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
NAME_MAX = 100  # characters of a unit name (its files: <name>_cpython.so, .<name>.*.part.fmu)
# what a unit's variable may be: FMI 2.0 allows more, the front end's slaves hold these
CAUSALITIES = {
    "parameter": ("fixed", "tunable"),
    "input": ("continuous", "discrete"),
    "output": ("continuous", "discrete"),
    "local": ("continuous", "discrete"),
}
_ELEMENT = re.compile(r"(.+)\[([1-9][0-9]*)\]")  # an array element, base[k]


class UnitFileError(ValueError):
    """A unit file that cannot be packaged: the message names the file (and line)."""


class Unit(Slave):
    """Base class of a unit written by a user (see the module docstring)."""

    name: str = ""
    description: str = ""
    default_step: float | None = None
    variables: list[Var] = []

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if "variables" in cls.__dict__:
            if not isinstance(cls.variables, (list, tuple)):
                raise VariableError(f"variables = {cls.variables!r}: expected a list of Var")
            cls.table = Table(tuple(cls.variables))

    # ---- what a unit implements ---------------------------------------------------------

    def setup(self) -> None:
        """Check the parameters, prepare, and compute the initial outputs."""

    def step(self, t: float, h: float) -> None:
        """Advance from ``t`` to ``t + h`` and write the outputs."""
        raise NotImplementedError(f"{type(self).__name__} does not implement step(t, h)")

    def outputs(self) -> None:
        """Recompute the outputs that depend directly on inputs (``depends``)."""

    # ---- reading and writing variables ----------------------------------------------------

    def __getitem__(self, name: str):
        if name in self._views and name not in self._refs:
            return self._views[name]
        var = self._variable(name)
        if var.type == "Real":
            return float(self.reals[self._refs[name]])
        return self.param(name)

    def __setitem__(self, name: str, value) -> None:
        if name in self._views and name not in self._refs:
            self._views[name][:] = value
            return
        var = self._variable(name)
        if var.type == "Real":
            self.reals[self._refs[name]] = float(value)
        else:
            cast = {"Integer": int, "Boolean": bool, "String": str}[var.type]
            self._others[self._kind_of[name]][self._refs[name]] = cast(value)

    def _variable(self, name: str) -> Var:
        try:
            return self.table.by_name(name)
        except KeyError:
            raise FmuError(
                f"{self.instance_name}: no variable {name!r} in {type(self).__name__}"
            ) from None

    # ---- the front end's hooks, mapped onto the unit's methods ------------------------------

    def exit_initialization_mode(self, t: float) -> None:
        self.setup()

    def do_step(self, t: float, h: float) -> None:
        self.step(t, h)  # a non-finite output: the front end's fmi2GetReal refuses it

    def update_outputs(self) -> None:
        self.outputs()


def load_unit(path: str | Path, module_name: str | None = None) -> type[Unit]:
    """The one :class:`Unit` subclass defined in the file ``path`` (UnitFileError otherwise,
    naming the file and line of what went wrong)."""
    path = Path(path)
    if not path.is_file():
        raise UnitFileError(f"{path}: no such file (expected a Python file with a Unit class)")
    source = _source_text(path)
    module_name = module_name or f"_cosim_user_unit_{path.stem}"
    spec = importlib.util.spec_from_file_location(module_name, path)
    module = importlib.util.module_from_spec(spec)
    own_builtins = _unit_builtins()
    if own_builtins is not None:
        module.__builtins__ = own_builtins
    try:
        code = compile(source, str(path), "exec", dont_inherit=True)
    except SyntaxError as exc:
        raise UnitFileError(f"{path}:{exc.lineno}: syntax error: {exc.msg}") from None
    except (ValueError, MemoryError, RecursionError) as exc:  # too deep to compile
        raise UnitFileError(
            f"{path}: cannot be compiled: {type(exc).__name__}: {_one_line(exc)}"
        ) from None
    sys.modules[module_name] = module
    try:
        exec(code, module.__dict__)  # noqa: S102 - the user's unit file, as an import would
    except (Exception, SystemExit) as exc:  # noqa: BLE001 - any error of the user's file
        del sys.modules[module_name]
        line = next(
            (
                f.lineno
                for f in reversed(traceback.extract_tb(exc.__traceback__))
                if f.filename == str(path)
            ),
            None,
        )
        if isinstance(exc, VariableError) and line:  # a table's check: at the class statement
            line = _name_line(
                source, str(exc).split(": ", 1)[0], line, again="declared twice" in str(exc)
            )
        where = f"{path}:{line}" if line else str(path)
        what = "" if isinstance(exc, VariableError) else f"{type(exc).__name__}: "
        raise UnitFileError(f"{where}: {what}{_one_line(exc)}") from None
    units = [
        c
        for c in vars(module).values()
        if isinstance(c, type)
        and issubclass(c, Unit)
        and c is not Unit
        and c.__module__ == module_name
    ]
    if len(units) != 1:
        del sys.modules[module_name]
        found = ", ".join(sorted(c.__name__ for c in units)) or "none"
        raise UnitFileError(
            f"{path}: expected exactly one subclass of fmu_sources.user_unit.Unit, found {found}"
        )
    try:
        return _checked(units[0], path, source)
    except UnitFileError:
        del sys.modules[module_name]
        raise


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or repr(exc)


def _source_text(path: Path) -> str:
    """The unit file as text: UTF-8, or the encoding its first lines declare (PEP 263)."""
    data = path.read_bytes()
    try:
        text = importlib.util.decode_source(data)
    except UnicodeDecodeError as exc:
        raise _not_utf8(path, data, exc.start) from None
    except (SyntaxError, LookupError) as exc:  # a coding declaration Python does not know,
        try:  # or bytes in the first two lines that are not UTF-8
            data.decode("utf-8")
        except UnicodeDecodeError as not_utf8:
            raise _not_utf8(path, data, not_utf8.start) from None
        raise UnitFileError(f"{path}: {_one_line(exc)}") from None
    if "\0" in text:
        line = text.count("\n", 0, text.index("\0")) + 1
        raise UnitFileError(f"{path}:{line}: a NUL character: expected Python source text")
    return text


def _not_utf8(path: Path, data: bytes, at: int) -> UnitFileError:
    line = data.count(b"\n", 0, at) + 1
    column = at - data.rfind(b"\n", 0, at)
    return UnitFileError(
        f"{path}:{line}: byte 0x{data[at]:02x} (column {column}) is not UTF-8 "
        "text: save the file as UTF-8 (or declare its encoding in its first "
        "line, e.g. # -*- coding: latin-1 -*-)"
    )


def _unit_builtins() -> dict | None:
    """The builtins of a unit's module inside its FMU: Python's, but with an ``__import__``
    that takes ``fmu_sources`` and ``fmu_sources.*`` from the FMU's own copy of this package
    (the package this module is in there); None where this module is ``fmu_sources``'s own."""
    package = __name__.rpartition(".")[0]
    if package == "fmu_sources":
        return None

    def __import__(name, globals=None, locals=None, fromlist=(), level=0):  # noqa: A001
        if level == 0 and (name == "fmu_sources" or name.startswith("fmu_sources.")):
            name = package + name[len("fmu_sources") :]
        return builtins.__import__(name, globals, locals, fromlist, level)

    return {**vars(builtins), "__import__": __import__}


def _checked(cls: type[Unit], path: Path, source: str) -> type[Unit]:
    """The class, or UnitFileError naming the file, line and what was expected."""
    problem = _class_problem(cls)
    if problem:
        raise UnitFileError(f"{path}:{_class_line(source, cls)}: {cls.__name__}: {problem}")
    for name, problem in _variable_problems(cls.table):
        raise UnitFileError(
            f"{path}:{_name_line(source, name, _class_line(source, cls))}: {problem}"
        )
    return cls


def _class_problem(cls: type[Unit]) -> str | None:
    if (
        not isinstance(cls.name, str)
        or not _IDENTIFIER.fullmatch(cls.name)
        or len(cls.name) > NAME_MAX
    ):
        return (
            f"name = {cls.name!r}: expected an identifier of at most {NAME_MAX} "
            'characters (the FMU\'s file name and modelIdentifier), e.g. name = "my_unit"'
        )
    if (
        not isinstance(cls.description, str)
        or "\n" in cls.description
        or xml_text_problem(cls.description)
    ):
        return f"description = {cls.description!r}: expected one line of text"
    if not cls.variables or "variables" not in cls.__dict__:
        return "declares no variables (a list of Var)"
    step = cls.default_step
    if step is not None and (
        isinstance(step, bool)
        or not isinstance(step, numbers.Real)
        or not math.isfinite(step)
        or not step > 0
    ):
        return f"default_step = {step!r}: expected a step > 0 s or None"
    if cls.step is Unit.step:
        return "does not implement step(self, t, h)"
    for hook in ("setup", "step", "outputs"):
        if not inspect.isfunction(getattr(cls, hook)):
            return f"{hook} = {getattr(cls, hook)!r}: expected a method, def {hook}(self, ...)"
    return None


def _variable_problems(table: Table):
    """(name, problem) for each variable a unit cannot have: the causalities and
    variabilities of CAUSALITIES, names without quotes and with at most one index at the end,
    arrays declared element by element as vector() does (base[1] .. base[n], one after
    another, of one type, causality and variability; no scalar of the same name)."""
    arrays: dict[str, list[Var]] = {}
    scalars = set()
    previous = None
    for v in table.variables:
        variabilities = CAUSALITIES.get(v.causality)
        if variabilities is None:
            yield (
                v.name,
                (f"{v.name}: causality {v.causality!r}: expected one of " + ", ".join(CAUSALITIES)),
            )
            return
        if v.variability not in variabilities:
            yield (
                v.name,
                (
                    f"{v.name}: variability {v.variability!r} for a {v.causality}: "
                    "expected " + " or ".join(variabilities)
                ),
            )
            return
        match = _ELEMENT.fullmatch(v.name)
        base = match.group(1) if match else v.name
        if "'" in v.name or "[" in base:
            yield (
                v.name,
                (
                    f"{v.name}: expected a name of letters, digits, _ and '.', with at "
                    "most one index [k] (k >= 1) at its end"
                ),
            )
            return
        if not match:
            scalars.add(v.name)
        else:
            elements = arrays.setdefault(base, [])
            first = elements[0] if elements else v
            if int(match.group(2)) != len(elements) + 1:
                yield (
                    v.name,
                    (
                        f"{v.name}: expected {base}[{len(elements) + 1}] next: an "
                        f"array's elements are declared in order from {base}[1] (as "
                        "vector() does)"
                    ),
                )
                return
            if elements and previous is not elements[-1]:
                yield (
                    v.name,
                    (
                        f"{v.name}: expected right after {elements[-1].name}: an "
                        "array's elements are declared one after another (as vector() "
                        "does)"
                    ),
                )
                return
            if (v.type, v.causality, v.variability) != (
                first.type,
                first.causality,
                first.variability,
            ):
                article = "an" if v.type[0] in "AEIOU" else "a"
                yield (
                    v.name,
                    (
                        f"{v.name}: {article} {v.type} {v.causality} ({v.variability}) in an "
                        f"array of {first.type} {first.causality}s "
                        f"({first.variability}): expected one kind for all of "
                        f"{base}[1..n]"
                    ),
                )
                return
            elements.append(v)
        if base in scalars and base in arrays:
            yield (
                v.name,
                (
                    f"{v.name}: {base} is declared both as a scalar and as an array: "
                    "expected one of them"
                ),
            )
            return
        previous = v


def _tree(source: str) -> ast.AST | None:
    try:
        return ast.parse(source)
    except (SyntaxError, ValueError, MemoryError, RecursionError):
        return None


def _class_line(source: str, cls: type) -> int:
    tree = _tree(source)
    lines = (
        [n.lineno for n in ast.walk(tree) if isinstance(n, ast.ClassDef) and n.name == cls.__name__]
        if tree
        else []
    )
    return min(lines, default=1)


def _name_line(source: str, name: str, line: int, again: bool = False) -> int:
    """The line that declares the variable ``name`` (``again``: a second time): the first
    (second) string of its name, or of its array's base name, from ``line`` on (the class
    statement's, or the Var's), else ``line``."""
    tree = _tree(source)
    wanted = {name, name.split("[", 1)[0]}
    lines = (
        sorted(
            n.lineno
            for n in ast.walk(tree)
            if isinstance(n, ast.Constant)
            and isinstance(n.value, str)
            and n.value in wanted
            and n.lineno >= line
        )
        if tree
        else []
    )
    return lines[1] if again and len(lines) > 1 else lines[0] if lines else line
