"""Base class of the Python units behind the C front end ``shim/fmi2_python.c``.

The front end owns the FMI state machine; a slave holds the variables and the physics:

- ``self.reals``: one float64 array, indexed by value reference, holding every Real variable.
  The front end reads and writes it directly (fmi2GetReal/fmi2SetReal never call Python), so a
  slave keeps outputs there and reads inputs from there. ``self.view("q")`` is a numpy view of
  the array variable ``q[1..n]``.
- Integer, Boolean and String variables go through :meth:`get_values` / :meth:`set_values`.
- Hooks the front end calls: ``setup_experiment``, ``enter_initialization_mode``,
  ``exit_initialization_mode``, ``do_step``, ``terminate``, and ``update_outputs`` when an input
  that some output depends on directly (ModelStructure) was set since the last get.
- A compiled step: ``native_step()``, asked after ``exit_initialization_mode``, returns None
  (doStep calls ``do_step``) or ``(function address, handle address, owner)`` of a C function
  ``int step(void *handle, double t, double h)`` that does the whole step on the Real array
  without Python (it runs without the GIL; ``owner`` keeps the handle alive). A non-zero
  result makes the front end call ``native_step_failed(status, t, h)``, which raises the
  error to report. It may return ``(function, handle, owner, outputs function, [value
  references])`` instead: the step then leaves those Real outputs to ``int outputs(void
  *handle)``, which the front end calls (without the GIL) at the first fmi2GetReal of one of
  them after a step, so outputs no one reads are not computed.
  Raising :class:`FmuError` (or any
  exception) makes the FMI call return fmi2Error with the message sent through the FMI logger.
"""

from __future__ import annotations

import traceback
from pathlib import Path

import numpy as np

from fmu_sources.variables import BASE_TYPE, Table, bound_problem

# front-end states (must match shim/fmi2_python.c)
INSTANTIATED, INIT_MODE, STEP_COMPLETE = 1, 2, 4
OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3

_SETTABLE = {
    ("parameter", "fixed"): INSTANTIATED | INIT_MODE,
    ("parameter", "tunable"): INSTANTIATED | INIT_MODE | STEP_COMPLETE,
    ("input", "continuous"): INSTANTIATED | INIT_MODE | STEP_COMPLETE,
    ("input", "discrete"): INSTANTIATED | INIT_MODE | STEP_COMPLETE,
}
_KINDS = {"i": "Integer", "b": "Boolean", "s": "String"}


class FmuError(Exception):
    """A problem reported to the importer as fmi2Error, with this message."""


def format_error(exc_type, value, tb) -> str:
    """Message for the FMI logger: FmuError as it is, anything else with where it happened."""
    if isinstance(value, FmuError):
        return str(value)
    frames = traceback.extract_tb(tb) if tb is not None else []
    where = (
        f" (at {Path(frames[-1].filename).name}:{frames[-1].lineno} in {frames[-1].name})"
        if frames
        else ""
    )
    return f"{exc_type.__name__}: {value}{where}"


class Slave:
    """One FMU instance. Subclasses set ``table`` and implement the hooks they need."""

    table: Table

    def __init__(self, instance_name: str, resources: str):
        self.instance_name = instance_name
        self.resources = Path(resources)
        self._messages: list[tuple[int, str, str]] = []
        self._refs = self.table.value_references()
        reals = self.table.of_type("Real")
        self.reals = np.array([float(v.start) if v.start is not None else 0.0 for v in reals])
        self._real_names = [v.name for v in reals]
        self._real_masks = [_SETTABLE.get((v.causality, v.variability), 0) for v in reals]
        fed = {
            d
            for v in self.table.variables
            if v.causality == "output"
            for d in self.table.expand(v.depends)
        }
        self._real_feeds = [int(v.name in fed) for v in reals]
        self._others = {
            kind: [v.start for v in self.table.of_base_type(type_)]
            for kind, type_ in _KINDS.items()
        }
        self._other_vars = {kind: self.table.of_base_type(type_) for kind, type_ in _KINDS.items()}
        groups: dict[str, list[int]] = {}
        for v in reals:
            groups.setdefault(v.base_name, []).append(self._refs[v.name])
        self._views: dict[str, np.ndarray] = {}
        for base, refs in groups.items():  # vector() keeps an array's elements contiguous
            if max(refs) - min(refs) + 1 != len(refs):
                raise ValueError(f"{base}: array elements must have consecutive references")
            self._views[base] = self.reals[min(refs) : max(refs) + 1]
        self._kind_of = {
            v.name: {t: k for k, t in _KINDS.items()}[BASE_TYPE[v.type]]
            for v in self.table.variables
            if v.type != "Real"
        }
        self.t_start = 0.0

    # ---- used by the front end -------------------------------------------------------------

    def real_info(self):
        return self.reals, list(self._real_names), list(self._real_masks), list(self._real_feeds)

    def drain_log(self) -> list[tuple[int, str, str]]:
        messages, self._messages = self._messages, []
        return messages

    def get_values(self, kind: str, vrs: list[int]) -> list:
        values = self._others[kind]
        return [values[vr] for vr in vrs]

    def set_values(self, kind: str, vrs: list[int], values: list, state: int) -> None:
        variables = self._others[kind]
        for vr, value in zip(vrs, values):
            if vr >= len(variables):
                raise FmuError(f"unknown {_KINDS[kind]} value reference {vr}")
            var = self._other_vars[kind][vr]
            if not _SETTABLE.get((var.causality, var.variability), 0) & state:
                raise FmuError(
                    f"{var.name} cannot be set now (causality {var.causality}, "
                    f"variability {var.variability})"
                )
            variables[vr] = value

    def setup_experiment(self, t_start: float, t_stop: float, tolerance: float) -> None:
        self.t_start = t_start

    def enter_initialization_mode(self) -> None:
        pass

    def exit_initialization_mode(self, t: float) -> None:
        pass

    def do_step(self, t: float, h: float) -> None:
        raise NotImplementedError

    def terminate(self) -> None:
        pass

    def native_step(self):
        """None, or the compiled step (see the module's docstring)."""
        return None

    def native_step_failed(self, status: int, t: float, h: float) -> None:
        raise FmuError(
            f"{self.instance_name}: the compiled step from t = {t:.9g} s failed (status {status})"
        )

    def update_outputs(self) -> None:
        """Recompute outputs that depend directly on inputs (called on a get after such an
        input was set). Units with direct feedthrough override it."""

    # ---- for subclasses ----------------------------------------------------------------------

    def log(self, text: str, status: int = OK, category: str = "logEvents") -> None:
        self._messages.append((status, category, text))

    def view(self, base: str) -> np.ndarray:
        """Writable view of the Real array variable ``base[1..n]`` (or a scalar, as shape (1,))."""
        try:
            return self._views[base]
        except KeyError:
            raise KeyError(f"no Real variable {base!r}") from None

    def real(self, name: str) -> float:
        return float(self.reals[self._refs[name]])

    def param(self, name: str):
        """Value of a non-Real scalar variable."""
        return self._others[self._kind_of[name]][self._refs[name]]

    def choice(self, name: str) -> str:
        """The item name of Enumeration variable ``name``; FmuError for a value that is not one
        of its items."""
        var, value = self.table.by_name(name), self.param(name)
        if not 1 <= value <= len(var.items):
            raise FmuError(
                f"{self.instance_name}: {name} = {value}: expected one of "
                + ", ".join(f"{k} ({item})" for k, item in enumerate(var.items, 1))
            )
        return var.item(value)

    def check_bounds(self) -> None:
        """FmuError naming the first parameter outside its range in the table (min, max): the
        check the C units' front end makes on set, made here at the exit of initialization."""
        for v in self.table.variables:
            if v.causality != "parameter" or v.type not in ("Real", "Integer"):
                continue
            value = self.real(v.name) if v.type == "Real" else self.param(v.name)
            problem = bound_problem(v, value)
            if problem:
                raise FmuError(f"{self.instance_name}: {problem}")

    def require_finite(self, t: float, *names: str) -> None:
        """fmi2Error naming the first non-finite input (inputs are checked on set too)."""
        for base in names:
            values = self.view(base)
            bad = np.flatnonzero(~np.isfinite(values))
            if bad.size:
                raise FmuError(
                    f"{self.instance_name}: {base}[{bad[0] + 1}] = {values[bad[0]]} at "
                    f"t = {t:.9g} s: expected a finite number"
                )
