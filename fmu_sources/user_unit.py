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
fmi2Error with the message through the FMI logger, as for the project's own units: the FMU runs
behind the same C front end (``fmu_sources/shim/fmi2_python.c``).
"""

from __future__ import annotations

import importlib.util
import inspect
import re
import sys
import traceback
from pathlib import Path

from fmu_sources.slave import FmuError, Slave
from fmu_sources.variables import Table, Var, vector

__all__ = ["FmuError", "Unit", "UnitFileError", "Var", "load_unit", "vector"]

_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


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
            raise FmuError(f"{self.instance_name}: no variable {name!r} in "
                           f"{type(self).__name__}") from None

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
    module_name = module_name or f"_cosim_user_unit_{path.stem}"
    spec = importlib.util.spec_from_file_location(module_name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[module_name] = module
    try:
        spec.loader.exec_module(module)
    except SyntaxError as exc:
        raise UnitFileError(f"{path}:{exc.lineno}: syntax error: {exc.msg}") from None
    except Exception as exc:  # noqa: BLE001 - any error of the user's file, with its line
        line = next((f.lineno for f in reversed(traceback.extract_tb(exc.__traceback__))
                     if Path(f.filename) == path), None)
        where = f"{path}:{line}" if line else str(path)
        raise UnitFileError(f"{where}: {type(exc).__name__}: {exc}") from None
    units = [c for _, c in inspect.getmembers(module, inspect.isclass)
             if issubclass(c, Unit) and c is not Unit and c.__module__ == module_name]
    if len(units) != 1:
        found = ", ".join(c.__name__ for c in units) or "none"
        raise UnitFileError(f"{path}: expected exactly one subclass of "
                            f"fmu_sources.user_unit.Unit, found {found}")
    return _checked(units[0], path)


def _checked(cls: type[Unit], path: Path) -> type[Unit]:
    line = inspect.getsourcelines(cls)[1]
    where = f"{path}:{line}: {cls.__name__}"
    if not isinstance(cls.name, str) or not _IDENTIFIER.fullmatch(cls.name):
        raise UnitFileError(f"{where}: name = {cls.name!r}: expected an identifier (the FMU's "
                            "file name and modelIdentifier), e.g. name = \"my_unit\"")
    if not cls.variables or "variables" not in cls.__dict__:
        raise UnitFileError(f"{where}: declares no variables (a list of Var)")
    step = cls.default_step
    if step is not None and not (isinstance(step, (int, float)) and step > 0):
        raise UnitFileError(f"{where}: default_step = {step!r}: expected a step > 0 s or None")
    if cls.step is Unit.step:
        raise UnitFileError(f"{where}: does not implement step(self, t, h)")
    return cls

