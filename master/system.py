"""Units + connections -> a checked system: scalar connections, step order, algebraic loops.

Everything here works from the FMUs' modelDescription alone (no instantiation), so
``cosim validate`` reports every problem before anything runs.
"""

from __future__ import annotations

import math
import re
from collections.abc import Collection
from dataclasses import dataclass, field
from pathlib import Path

from master.external import ExternalDescription
from master.fmi_types import FLOATS, fmi_type
from master.fmu import FmuDescription, FmuLoadError, UnitDescription, describe, fits_type
from master.parameter_sources import PARAMETER_SOURCES
from master.ros2msg import field_collisions
from master.scenario import Problem, Scenario, ScenarioError, base_step_ns, to_ns
from master.viewer import plan_viewer


@dataclass(frozen=True)
class Link:
    """One scalar connection: src_unit.src_var (an output) -> dst_unit.dst_var (an input)."""

    src_unit: str
    src_var: str
    dst_unit: str
    dst_var: str


@dataclass
class System:
    scenario: Scenario
    descriptions: dict[str, UnitDescription]  # FMUs and external units
    links: list[Link]
    order: list[str]  # Gauss-Seidel order of the units
    steps_ns: dict[str, int]
    base_ns: int
    parameters: dict[str, dict[str, object]]  # unit -> scalar name -> value
    input_values: dict[str, dict[str, object]]  # unit -> scalar input -> constant value
    events: list[tuple[int, str, str, object]] = field(default_factory=list)  # (t_ns, unit, var, v)
    notes: list[Problem] = field(default_factory=list)  # not wrong, worth knowing (validate)

    def links_into(self, unit: str) -> list[Link]:
        return [link for link in self.links if link.dst_unit == unit]


def expand_name(desc: UnitDescription, name: str) -> list[str]:
    """'q' -> ['q[1]', ..., 'q[6]'] when q is an array; 'f_ext[3]' or a scalar as itself."""
    return scalar_names(desc.variables, name)


_INDEX = re.compile(r"\d+(,\d+)*")


def scalar_names(variables: Collection[str], name: str) -> list[str]:
    """:func:`expand_name` on a collection of an FMU's scalar variable names (an FMI 3.0
    array's elements ``A[i,j]`` in row-major order)."""
    if name in variables:
        return [name]
    members = [
        v
        for v in variables
        if v.startswith(name + "[") and v.endswith("]") and _INDEX.fullmatch(v[len(name) + 1 : -1])
    ]
    return sorted(members, key=lambda v: tuple(int(i) for i in v[len(name) + 1 : -1].split(",")))


def expand_values(
    variables: Collection[str], name: str, value, fmu: str
) -> list[tuple[str, object]] | str:
    """A scenario's ``name: value`` as (scalar name, value) pairs, the way the master sets
    them: a scalar sets every element of an array, a list sets each element, ``name[i]`` one
    element. ``variables``: the scalar names of the FMU file ``fmu``. Returns a message saying
    what is wrong instead when the name or the list's length does not fit."""
    names = scalar_names(variables, name)
    if not names:
        return f"no variable {name!r} in {fmu}"
    if isinstance(value, list):
        if len(value) != len(names):
            return f"{name} has {len(names)} elements, got a list of {len(value)}"
        return list(zip(names, value))
    return [(n, value) for n in names]


def _article(word: str) -> str:
    return "an" if word[0] in "aeio" else "a"


def _shape(desc, name: str, names: list[str]) -> tuple[int, ...]:
    """The dimensions of a connection's end: an FMI 3.0 array named whole has its own, any
    other end (a scalar, an element, FMI 2.0's q[1..n]) is a vector of its scalars."""
    var = desc.variables.get(names[0])
    if var is not None and var.base == name and len(var.shape) > 1:
        return var.shape
    return (len(names),) if len(names) > 1 or name != names[0] else ()


def _shape_text(shape: tuple[int, ...]) -> str:
    return "a scalar" if not shape else "x".join(map(str, shape))


def _parse_endpoint(text: str) -> tuple[str, str] | None:
    unit, _, var = text.strip().partition(".")
    return (unit, var) if unit and var else None


SETTABLE = ("parameter", "structuralParameter", "input")  # what a scenario gives values


def _not_settable(scalar: str, var) -> str | None:
    """Why a scenario's parameters cannot give ``var`` (named ``scalar``) a value, or None."""
    if var.causality in SETTABLE:
        return None
    return f"{scalar} is {_article(var.causality)} {var.causality}, not a parameter"


def typed_value(var, value) -> tuple[object, str | None]:
    """A scenario's value for the FMI variable ``var``: (the value to set, None), or (None,
    why it does not fit). An Enumeration also takes the name of one of its items, a Binary
    (FMI 3.0) its bytes as hexadecimal text."""
    items = dict(var.items)
    if var.type == "Enumeration" and isinstance(value, str):
        if value in items:
            return items[value], None
        return None, (
            f"expected an Enumeration item ({', '.join(items) or 'none declared'}) "
            f"or its value, got {value!r}"
        )
    if var.type == "Binary":
        return binary_value(value)
    problem = value_type_problem(var.type, value, var.fmi) or range_problem(var, value)
    return (None, problem) if problem else (value, None)


def binary_value(value) -> tuple[bytes | None, str | None]:
    """A Binary value from hexadecimal text (as a modelDescription's start value, e.g.
    "666f6f"; a leading 0x is allowed): (bytes, None) or (None, why not)."""
    if isinstance(value, (bytes, bytearray)):
        return bytes(value), None
    text = value[2:] if isinstance(value, str) and value[:2] in ("0x", "0X") else value
    try:
        if not isinstance(text, str):
            raise ValueError
        return bytes.fromhex(text), None
    except ValueError:
        return None, f'expected a Binary value as hexadecimal text (e.g. "666f6f"), got {value!r}'


def range_problem(var, value) -> str | None:
    """Why ``value`` is outside the FMU's range for ``var`` (its min and max, or for an
    Enumeration its items' values); None inside."""
    if var.type == "Enumeration" and var.items:
        values = [v for _, v in var.items]
        if value not in values:
            return f"{value} is not one of its items' values " + ", ".join(
                f"{v} ({name})" for name, v in var.items
            )
        return None
    if var.type in ("Enumeration", "Boolean", "String", "Binary") or isinstance(value, bool):
        return None
    if var.min is not None and value < var.min:
        return f"{value!r} is below its minimum {var.min:g}"
    if var.max is not None and value > var.max:
        return f"{value!r} is above its maximum {var.max:g}"
    return None


def value_type_problem(type_: str, value, version: int = 2) -> str | None:
    """Why a scenario's value does not fit an FMI variable of type ``type_`` of an FMU of FMI
    ``version`` (FMI 2.0: Real, Integer, Enumeration, Boolean, String; FMI 3.0: Float32/64,
    Int8..UInt64, Boolean, String, Enumeration); None when it fits."""
    info = fmi_type(version, type_)
    if info is None:
        return f"a variable of type {type_} takes no value here"
    if type_ in FLOATS:
        allowed = (int, float)
    else:
        allowed = {"Boolean": (bool,), "String": (str,)}.get(type_, (int,))
    article = "an" if type_.startswith(("I", "E")) else "a"  # an Int8, a UInt8
    expected = "an Enumeration (integer)" if type_ == "Enumeration" else f"{article} {type_}"
    if isinstance(value, bool) and type_ != "Boolean" or not isinstance(value, allowed):
        return f"expected {expected} value, got {value!r}"
    if type_ == "Float32" and not (math.isfinite(value) and abs(value) <= info.high):
        return (
            f"expected a Float32 value (finite, at most {info.high:g} in magnitude), got {value!r}"
        )
    if info.low is not None and type_ not in FLOATS and not info.low <= value <= info.high:
        if version == 2:
            return f"expected {expected} value in the 32-bit range, got {value!r}"
        return f"expected {expected} value in [{info.low}, {info.high}], got {value!r}"
    return None


class _Builder:
    def __init__(self, scenario: Scenario, fmu_search: list[Path]):
        self.s = scenario
        self.search = fmu_search
        self.problems: list[Problem] = []
        self.notes: list[Problem] = []
        self.desc: dict[str, UnitDescription] = {}

    def problem(self, loc: tuple, message: str) -> None:
        self.problems.append(self.s.problem(loc, message))

    # -- units ---------------------------------------------------------------------------------

    def load_units(self) -> None:
        for name, unit in self.s.model.units.items():
            if unit.is_external:  # its declared signals (docs/external.md)
                self.desc[name] = ExternalDescription(name, unit)
                continue
            path = self.s.fmu_path(name, self.search)
            if path is None:
                looked = [str(self.s.path.parent)] + [str(p) for p in self.search]
                self.problem(
                    ("units", name, "fmu"),
                    f"FMU {unit.fmu!r} not found (looked in "
                    f"{', '.join(looked)}); run `cosim build` to build the project's "
                    "FMUs",
                )
                continue
            try:
                desc = describe(path)
            except FmuLoadError as exc:
                self.problem(("units", name, "fmu"), str(exc))
                continue
            self.desc[name] = self._configured(name, desc)
            for problem in self.desc[name].problems:
                self.problem(("units", name, "fmu"), f"{path.name}: {problem}")
            outputs = [
                v for v, var in self.desc[name].variables.items() if var.causality == "output"
            ]
            for ros_field, bases in field_collisions(outputs):
                self.problem(
                    ("units", name, "fmu"),
                    f"{path.name}: outputs "
                    f"{' and '.join(bases)} would both be the ROS 2 field "
                    f"{ros_field!r} "
                    "of the recording (field names are the FMI names lower-cased, "
                    "other characters as _): the unit cannot be recorded",
                )

    def _configured(self, name: str, desc: FmuDescription) -> FmuDescription:
        """The FMU with the structural parameters (FMI 3.0) the scenario gives: its arrays
        sized by them (a bad value is reported where it is given, and the start is kept)."""
        given = self.s.model.units[name].parameters
        structure = {}
        for key, var in desc.structural.items():
            if key in given:
                value, message = typed_value(var, given[key])
                if message is None:
                    structure[key] = value
        return desc.configured(structure)

    def steps(self) -> tuple[int, dict[str, int]]:
        base = base_step_ns(self.s.model)
        steps = {}
        for name, unit in self.s.model.units.items():
            ns = to_ns(unit.step)
            steps[name] = ns
            if ns % base:
                self.problem(
                    ("units", name, "step"),
                    f"step {unit.step:g} s is not an integer "
                    f"multiple of the base step {base / 1e9:g} s",
                )
        if self.s.model.base_step is not None and to_ns(self.s.model.stop_time) % base:
            self.problem(
                ("stop_time",),
                f"stop_time {self.s.model.stop_time:g} s is not a "
                f"multiple of the base step {base / 1e9:g} s",
            )
        return base, steps

    def parameters(self) -> tuple[dict, dict]:
        params, inputs = {}, {}
        for name, unit in self.s.model.units.items():
            desc = self.desc.get(name)
            params[name], inputs[name] = {}, {}
            if desc is None:
                continue
            given = dict(unit.parameters)
            for key in [k for k in given if k in PARAMETER_SOURCES and k not in desc.variables]:
                loc = ("units", name, "parameters", key)
                values = PARAMETER_SOURCES[key](desc.variables, given.pop(key))
                if isinstance(values, str):
                    self.problem(loc, values)
                    continue
                for scalar, v in values.items():  # what the unit's parameters say instead
                    var = desc.variables[scalar]
                    problem = _not_settable(scalar, var)
                    if problem is None:
                        v, message = typed_value(var, v)
                        problem = message and f"{scalar}: {message}"
                    if problem:
                        self.problem(loc, problem)
                        break
                    params[name][scalar] = v
            for key, value in given.items():
                loc = ("units", name, "parameters", key)
                expanded = expand_values(desc.variables, key, value, desc.label)
                if isinstance(expanded, str):
                    self.problem(loc, expanded)
                    continue
                for scalar, v in expanded:  # one problem per key, not one per element
                    var = desc.variables[scalar]
                    if problem := _not_settable(scalar, var):
                        self.problem(loc, problem)
                        break
                    v, message = typed_value(var, v)
                    if message is not None:
                        self.problem(loc, message)
                        break
                    # an input given as a parameter (--set) is that input's constant value
                    (inputs if var.causality == "input" else params)[name][scalar] = v
            for key, value in unit.inputs.items():
                loc = ("units", name, "inputs", key)
                expanded = expand_values(desc.variables, key, value, desc.label)
                if isinstance(expanded, str):
                    self.problem(loc, expanded)
                    continue
                for scalar, v in expanded:
                    var = desc.variables[scalar]
                    if var.causality != "input":
                        self.problem(loc, f"{scalar} is not an input")
                        break
                    v, message = typed_value(var, v)
                    if message is not None:  # (an array's key: which element)
                        self.problem(loc, message if scalar == key else f"{scalar}: {message}")
                        break
                    inputs[name][scalar] = v
            self._whole_arrays(name, desc, params[name])
        return params, inputs

    def _whole_arrays(self, name: str, desc: FmuDescription, given: dict) -> None:
        """An FMI 3.0 array is set whole: elements the scenario leaves out take their start
        values, so each must have one (an array resized by a structural parameter has none)."""
        for fmi_name in dict.fromkeys(desc.variables[n].fmi_name for n in given):
            missing = [
                n
                for n in desc.arrays.get(fmi_name, ())
                if n not in given and desc.variables[n].start is None
            ]
            if missing:
                self.problem(
                    ("units", name, "parameters"),
                    f"{fmi_name}: {missing[0]} is not "
                    f"given and has no start value; an FMI 3.0 array is set whole: "
                    f"give all {len(desc.arrays[fmi_name])} elements of {fmi_name}",
                )

    # -- connections ---------------------------------------------------------------------------

    def connections(self) -> list[Link]:
        links: list[Link] = []
        for i, text in enumerate(self.s.model.connections):
            loc = ("connections", i)
            src_text, arrow, dst_text = text.partition("->")
            src, dst = _parse_endpoint(src_text), _parse_endpoint(dst_text)
            if not arrow or src is None or dst is None:
                self.problem(loc, f"expected 'unit.output -> unit.input', got {text!r}")
                continue
            new = self._link(loc, src, dst)
            links.extend(new)
        if self.s.model.auto_connect:
            links.extend(self._auto_links(links))
        return links

    def _link(self, loc, src: tuple[str, str], dst: tuple[str, str]) -> list[Link]:
        ends = []
        for (unit, var), role in ((src, "output"), (dst, "input")):
            if unit not in self.s.model.units:
                self.problem(loc, f"no unit {unit!r}; units are {', '.join(self.s.model.units)}")
                return []
            desc = self.desc.get(unit)
            if desc is None:
                return []
            if var in desc.clocks:
                self.problem(
                    loc,
                    f"{unit}.{var} is a clock: connections of clocks are not "
                    "supported (the master activates a unit's time-based input "
                    "clocks itself)",
                )
                return []
            names = expand_name(desc, var)
            if not names:
                self.problem(loc, f"no variable {var!r} in {unit} ({desc.label})")
                return []
            wrong = [n for n in names if desc.variables[n].causality != role]
            if wrong:
                causality = desc.variables[wrong[0]].causality
                self.problem(
                    loc,
                    f"{unit}.{wrong[0]} is {_article(causality)} {causality}; a "
                    "connection goes from an output to an input",
                )
                return []
            ends.append((unit, names, desc))
        (su, snames, sd), (du, dnames, dd) = ends
        if len(snames) != len(dnames):
            self.problem(
                loc, f"{su}.{src[1]} has {len(snames)} elements but {du}.{dst[1]} has {len(dnames)}"
            )
            return []
        shapes = [_shape(d, v, n) for d, v, n in ((sd, src[1], snames), (dd, dst[1], dnames))]
        if shapes[0] != shapes[1]:
            self.problem(
                loc,
                f"shape mismatch: {su}.{src[1]} is {_shape_text(shapes[0])}, "
                f"{du}.{dst[1]} is {_shape_text(shapes[1])}; a connection joins "
                "arrays of the same dimensions",
            )
            return []
        links = []
        for s_name, d_name in zip(snames, dnames):
            s_type, d_type = sd.variables[s_name].type, dd.variables[d_name].type
            if not fits_type(s_type, d_type):
                self.problem(
                    loc,
                    f"type mismatch: {su}.{s_name} is {s_type}, {du}.{d_name} "
                    f"is {d_type}; a connection joins the same types (or Integer "
                    "and Enumeration)",
                )
                return []
            s_unit, d_unit = sd.variables[s_name].unit, dd.variables[d_name].unit
            if s_unit != d_unit:
                self.problem(
                    loc,
                    f"unit mismatch: {su}.{s_name} is in {s_unit or 'no unit'}, "
                    f"{du}.{d_name} expects {d_unit or 'no unit'}",
                )
                return []
            links.append(Link(su, s_name, du, d_name))
        return links

    def _auto_links(self, explicit: list[Link]) -> list[Link]:
        """Connect each still-open input to the single output of the same name elsewhere
        (in the unit's own group, when it has one)."""
        taken = {(l.dst_unit, l.dst_var) for l in explicit}
        group = {name: unit.group for name, unit in self.s.model.units.items()}
        producers: dict[str, list[str]] = {}
        for unit, desc in self.desc.items():
            for v in desc.of_causality("output", None):
                producers.setdefault(v.name, []).append(unit)
        links = []
        for unit, desc in self.desc.items():
            for v in desc.of_causality("input", None):
                if (unit, v.name) in taken or unit in producers.get(v.name, []):
                    continue
                sources = [
                    p
                    for p in producers.get(v.name, [])
                    if p != unit and (group[unit] is None or group[p] == group[unit])
                ]
                if len(sources) == 1:
                    src_var = self.desc[sources[0]].variables[v.name]
                    if src_var.unit == v.unit and fits_type(src_var.type, v.type):
                        links.append(Link(sources[0], v.name, unit, v.name))
        return links

    def check_inputs(self, links: list[Link], inputs: dict) -> None:
        driven = {}
        for link in links:
            key = (link.dst_unit, link.dst_var)
            if key in driven:
                first = driven[key]
                self.problem(
                    ("connections",),
                    f"{link.dst_unit}.{link.dst_var} is driven twice "
                    f"(by {first.src_unit}.{first.src_var} and {link.src_unit}."
                    f"{link.src_var})",
                )
            driven[key] = link
        for unit, desc in self.desc.items():
            for v in desc.of_causality("input", None):
                if (unit, v.name) in driven or v.name in inputs.get(unit, {}):
                    continue
                if v.start is None:
                    self.problem(
                        ("units", unit),
                        f"input {v.name} is not connected and has no "
                        "start value; connect it under connections, or give it a "
                        f"value under units.{unit}.inputs",
                    )
                else:
                    self.notes.append(
                        self.s.problem(
                            ("units", unit),
                            f"input {v.name} is not connected: it keeps the "
                            f"FMU's start value {v.start}",
                        )
                    )

    def fmu_flags(self, steps: dict[str, int]) -> None:
        """What the FMUs' capability flags ask of the master: a fixed communication step
        (canHandleVariableCommunicationStepSize false with a declared step), one instance
        per process, known log categories."""
        first_of: dict[str, str] = {}
        for name, unit in self.s.model.units.items():
            desc = self.desc.get(name)
            if desc is None or unit.is_external:
                continue
            if (
                not desc.variable_step
                and desc.default_step
                and to_ns(desc.default_step) != steps[name]
            ):
                self.problem(
                    ("units", name, "step"),
                    f"{desc.label} cannot change its "
                    "communication step (canHandleVariableCommunicationStepSize="
                    f"false) and declares a step of {desc.default_step:g} s; expected "
                    f"step: {desc.default_step:g}, got {unit.step:g}",
                )
            key = desc.guid  # the same FMU, also as a copy under another name
            if desc.only_once and key in first_of:
                self.problem(
                    ("units", name, "fmu"),
                    f"{desc.label} can be instantiated "
                    "only once per process (canBeInstantiatedOnlyOncePerProcess="
                    f"true) and {first_of[key]} already uses it",
                )
            first_of.setdefault(key, name)
            self._clocks(name, desc, steps[name])
            categories = unit.log if isinstance(unit.log, list) else []
            unknown = [c for c in categories if c not in desc.log_categories]
            if unknown:
                self.problem(
                    ("units", name, "log"),
                    f"no log category {unknown[0]!r} in "
                    f"{desc.label}; it has "
                    f"{', '.join(desc.log_categories) or 'none'}",
                )

    def _clocks(self, name: str, desc: FmuDescription, step_ns: int) -> None:
        """An FMU's input clocks (FMI 3.0) need Event Mode and tick on the unit's grid."""
        if not desc.clocks:
            return
        from master.fmi3 import clock_grid_problem

        if not desc.has_event_mode:
            self.problem(
                ("units", name, "fmu"),
                f"{desc.path.name} has clocks "
                f"({', '.join(desc.clocks)}) but no Event Mode (hasEventMode is not "
                "true); clocks need it",
            )
        for clock in desc.clocks.values():
            if clock.interval is not None:
                problem = clock_grid_problem(clock.name, clock.interval, clock.shift, step_ns)
                if problem:
                    self.problem(("units", name, "step"), f"{desc.path.name}: {problem}")

    # -- order and loops -----------------------------------------------------------------------

    def algebraic_loops(self, links: list[Link]) -> None:
        """A cycle through direct feedthrough (input -> output inside units, output -> input
        along connections) has no causal order: report the units and variables on it."""
        graph: dict[tuple[str, str], list[tuple[str, str]]] = {}
        for link in links:
            graph.setdefault((link.src_unit, link.src_var), []).append(
                (link.dst_unit, link.dst_var)
            )
        for unit, desc in self.desc.items():
            for out, ins in desc.direct.items():
                for i in ins:
                    graph.setdefault((unit, i), []).append((unit, out))
        state: dict = {}
        stack: list = []

        def visit(node) -> list | None:
            state[node] = 1
            stack.append(node)
            for nxt in graph.get(node, []):
                if state.get(nxt) == 1:
                    return stack[stack.index(nxt) :] + [nxt]
                if nxt not in state:
                    cycle = visit(nxt)
                    if cycle:
                        return cycle
            stack.pop()
            state[node] = 2
            return None

        for node in list(graph):
            if node not in state:
                cycle = visit(node)
                if cycle:
                    path = " -> ".join(f"{u}.{v}" for u, v in cycle)
                    units = sorted({u for u, _ in cycle})
                    self.problem(
                        ("connections",),
                        f"algebraic loop through {', '.join(units)}: "
                        f"{path} (every step of it is direct feedthrough); break it "
                        "with a unit that has no direct feedthrough",
                    )
                    return

    def order(self, links: list[Link]) -> list[str]:
        """Gauss-Seidel order: producers before consumers (Kahn's algorithm on the unit
        graph). Where the graph is cyclic (feedback), the unit with the fewest inputs from
        units not yet placed goes next (ties: scenario order); it reads those inputs from the
        previous step. A unit with direct feedthrough is also refreshed whenever a source of
        its direct inputs has stepped (see :mod:`master.schedule`), so e.g. a rigid
        drivetrain placed between the drives and the mechanics hands the mechanics a torque
        made from the drives' newest output and the mechanics' state at the step's start."""
        listed = list(self.s.model.units)
        edges = {(l.src_unit, l.dst_unit) for l in links if l.src_unit != l.dst_unit}
        remaining, order = list(listed), []
        while remaining:
            waiting = {
                u: sum(1 for s, d in edges if d == u and s in remaining and s != u)
                for u in remaining
            }
            pick = min(remaining, key=lambda u: (waiting[u], remaining.index(u)))
            order.append(pick)
            remaining.remove(pick)
        return order

    def events(self, steps) -> list[tuple[int, str, str, object]]:
        out = []
        for i, event in enumerate(self.s.model.events):
            loc = ("events", i, "set")
            target = _parse_endpoint(event.set)
            if target is None or target[0] not in self.s.model.units:
                self.problem(
                    loc, f"expected 'unit.variable' of a unit in this scenario, got {event.set!r}"
                )
                continue
            unit, var = target
            desc = self.desc.get(unit)
            if desc is None:
                continue
            if var not in desc.variables:
                self.problem(loc, f"no scalar variable {var!r} in {unit} ({desc.label})")
                continue
            v = desc.variables[var]
            if v.causality not in ("input", "parameter") or (
                v.causality == "parameter" and v.variability != "tunable"
            ):
                self.problem(
                    loc,
                    f"{unit}.{var} is a {v.variability} {v.causality}; events set "
                    "inputs or tunable parameters",
                )
                continue
            value, message = typed_value(v, event.value)
            if message is not None:
                self.problem(("events", i, "value"), f"{unit}.{var}: {message}")
                continue
            t_ns = to_ns(event.time)
            if t_ns % steps[unit]:
                self.problem(
                    ("events", i, "time"),
                    f"t = {event.time:g} s is not a "
                    f"communication point of {unit} (step {steps[unit] / 1e9:g} s)",
                )
            out.append((t_ns, unit, var, value))
        return sorted(out, key=lambda e: e[0])


def build_system(
    scenario: Scenario, fmu_search: list[Path], strict: bool = False
) -> tuple[System | None, list[Problem]]:
    """Check a scenario against its FMUs. Returns (system or None, every problem); the
    system's ``notes`` say what is worth knowing (an input left at its start value), and with
    ``strict`` every note is a problem."""
    b = _Builder(scenario, fmu_search)
    b.load_units()
    base, steps = b.steps()
    b.fmu_flags(steps)
    params, inputs = b.parameters()
    links = b.connections()
    if len(b.desc) == len(scenario.model.units):
        b.check_inputs(links, inputs)
        b.algebraic_loops(links)
    events = b.events(steps)
    if strict:
        b.problems += b.notes
    single = not isinstance(scenario.model.viewer, list)
    for i, viewer in enumerate(scenario.model.viewers):
        if viewer.unit and viewer.unit not in scenario.model.units:
            b.problem(
                ("viewer", "unit") if single else ("viewer", i, "unit"), f"no unit {viewer.unit!r}"
            )
    if b.problems:
        return None, b.problems
    system = System(
        scenario, b.desc, links, b.order(links), steps, base, params, inputs, events, b.notes
    )
    _, viewer_problems = plan_viewer(system)
    return (None, viewer_problems) if viewer_problems else (system, [])


def require_system(scenario: Scenario, fmu_search: list[Path], problems=()) -> System:
    """The system of a scenario, or ScenarioError with its problems and ``problems`` (those the
    caller found, e.g. of the output file) all at once, each once."""
    system, found = build_system(scenario, fmu_search)
    if found or problems:
        raise ScenarioError(list(dict.fromkeys([*problems, *found])))
    return system


def scenario_problems(error: ScenarioError, fmu_search: list[Path]) -> list[Problem]:
    """Every problem of a scenario the schema refused: the schema's, then those the checks
    against the FMUs find in what it accepted (``error.salvaged``), so that fixing the first
    does not reveal more. Problems that only follow from a unit left out (a connection to it,
    an input it fed) are not repeated."""
    problems = list(error.problems)
    if error.salvaged is None:
        return problems
    _, found = build_system(error.salvaged, fmu_search)
    lost = error.dropped_units

    def follows_from_a_lost_unit(problem: Problem) -> bool:
        text = f" {problem.message}"
        return bool(lost) and (
            "is not connected" in text
            or any(mark in text for u in lost for mark in (f"no unit {u!r}", f" {u}.", f"'{u}."))
        )

    problems += [p for p in found if not follows_from_a_lost_unit(p)]
    return sorted(problems, key=lambda p: (p.line is None, p.line or 0))
