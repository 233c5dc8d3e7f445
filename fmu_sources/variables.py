"""One table of an FMU's variables, from which everything else is generated.

Each unit defines its variables once, as a list of :class:`Var`. From that list come the
``modelDescription.xml`` (units, start values, causality/variability/initial, and a
ModelStructure whose Outputs and InitialUnknowns list the true dependencies), the value
references the Python slave uses, and for C units a header with the value-reference enum.
(The Reference FMUs type these twice, and the two drift; here there is one source.)
"""

from __future__ import annotations

import math
import numbers
import re
import uuid
from functools import cached_property
from dataclasses import dataclass, field, replace
from xml.etree.ElementTree import Element, SubElement, indent, tostring

TYPES = ("Real", "Integer", "Enumeration", "Boolean", "String")
# the FMI 2.0 base type whose value references (and get/set functions) a type shares
BASE_TYPE = {
    "Real": "Real",
    "Integer": "Integer",
    "Enumeration": "Integer",
    "Boolean": "Boolean",
    "String": "String",
}

#: SI units used by the units, with their base-unit exponents (FMI 2.0 section 2.2.2).
UNITS = {
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "m/s2": {"m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1},
    "N.m/A": {"kg": 1, "m": 2, "s": -2, "A": -1},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "kg": {"kg": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "s": {"s": 1},
    "Hz": {"s": -1},
    "1/s": {"s": -1},  # a rate: the computed-torque law's derivative gain
    "1/s2": {"s": -2},  # its proportional gain
    "A": {"A": 1},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
    "W": {"kg": 1, "m": 2, "s": -3},
    "J": {"kg": 1, "m": 2, "s": -2},
    "Ohm": {"kg": 1, "m": 2, "s": -3, "A": -2},
    "H": {"kg": 1, "m": 2, "s": -2, "A": -2},
    "Wb": {"kg": 1, "m": 2, "s": -2, "A": -1},
    "1": {},
}

# FMI 2.0 (section 2.2.7): the variabilities each causality may have ("independent" is not
# one a Co-Simulation unit has), and per combination the values "initial" may take, its
# default first (None: no initial attribute at all)
VARIABILITIES = {
    "parameter": ("fixed", "tunable"),
    "calculatedParameter": ("fixed", "tunable"),
    "input": ("discrete", "continuous"),
    "output": ("constant", "discrete", "continuous"),
    "local": ("constant", "fixed", "tunable", "discrete", "continuous"),
}
_INITIALS = {
    ("parameter", "fixed"): ("exact",),
    ("parameter", "tunable"): ("exact",),
    ("calculatedParameter", "fixed"): ("calculated", "approx"),
    ("calculatedParameter", "tunable"): ("calculated", "approx"),
    ("input", "discrete"): (None,),
    ("input", "continuous"): (None,),
    ("output", "constant"): ("exact",),
    ("output", "discrete"): ("calculated", "exact", "approx"),
    ("output", "continuous"): ("calculated", "exact", "approx"),
    ("local", "constant"): ("exact",),
    ("local", "fixed"): ("calculated", "approx"),
    ("local", "tunable"): ("calculated", "approx"),
    ("local", "discrete"): ("calculated", "exact", "approx"),
    ("local", "continuous"): ("calculated", "exact", "approx"),
}

# FMI 2.0's structured variable names (section 2.2.9): identifiers (letters, digits and "_",
# or a quoted name) joined by "." and each optionally indexed ("[1]", "[2,3]")
_B_NAME = r"(?:[A-Za-z_][A-Za-z0-9_]*|'(?:[^'\\\x00-\x1f]|\\['\"?\\abfnrtv])+')"
_INDICES = r"(?:\[[0-9]+(?:,[0-9]+)*\])"
STRUCTURED_NAME = re.compile(rf"{_B_NAME}{_INDICES}?(?:\.{_B_NAME}{_INDICES}?)*")
INT32 = (-(2**31), 2**31 - 1)  # the range of an fmi2Integer
VECTOR_MAX = 1_000_000  # elements of one vector() (a table of a million takes minutes)
# the characters XML 1.0 cannot hold (a modelDescription with one is not well-formed), lone
# surrogates (not UTF-8) among them
_NOT_XML = re.compile("[^\t\n\r\x20-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")


class VariableError(ValueError):
    """A variable that FMI 2.0 or the table does not allow; the message begins with its name."""


def xml_text_problem(text) -> str | None:
    """Why ``text`` cannot be an attribute of the modelDescription, or None."""
    if not isinstance(text, str):
        return f"{text!r} is not text"
    bad = _NOT_XML.search(text)
    return f"{text[:60]!r} holds {bad.group()!r}, which XML cannot hold" if bad else None


def _number(value, what: str, name: str) -> float:
    """A finite Real from ``value`` (an int, float or numpy number; not a bool or text)."""
    if isinstance(value, (bool, str, bytes)) or not isinstance(value, numbers.Real):
        raise VariableError(f"{name}: {what} {value!r}: expected a finite number")
    try:
        result = float(value)
    except OverflowError:  # an int beyond the doubles
        result = math.inf
    if not math.isfinite(result):
        raise VariableError(f"{name}: {what} {value!r}: expected a finite number")
    return result


def _integer(value, what: str, name: str) -> int:
    """An fmi2Integer from ``value``: an integer, or a float with an integral value."""
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        integral = isinstance(value, numbers.Integral) or (
            math.isfinite(float(value)) and float(value).is_integer()
        )
        if integral and INT32[0] <= int(value) <= INT32[1]:
            return int(value)
    raise VariableError(
        f"{name}: {what} {value!r}: expected an integer in [{INT32[0]}, {INT32[1]}]"
    )


def _boolean(value, name: str) -> bool:
    """True or False from a bool, a numpy bool or the numbers 0 and 1."""
    if not isinstance(value, (str, bytes)):
        try:
            if value is True or value is False or bool(value == 0 or value == 1):
                return bool(value)
        except (TypeError, ValueError):  # an array, or an object that does not compare
            pass
    raise VariableError(f"{name}: start {value!r}: expected True or False")


def _names(value, what: str, name: str) -> tuple[str, ...]:
    """A tuple of variable names from a tuple or list of them."""
    if isinstance(value, (list, tuple)) and all(isinstance(n, str) for n in value):
        return tuple(value)
    raise VariableError(
        f'{name}: {what}={value!r}: expected a tuple of variable names, e.g. {what}=("u",)'
    )


@dataclass(frozen=True)
class Var:
    """One scalar variable.

    ``depends`` (outputs only) names the inputs the output depends on *directly* (changing
    the input changes the output without a doStep); ``()`` means no direct feedthrough.
    ``initial_depends`` names the inputs and parameters the output's initial value depends
    on in Initialization Mode.
    ``min``/``max``: the physically meaningful range of a Real, Integer (or, for an
    Enumeration, its items' values), emitted as FMI ``min``/``max``; the C units' front end
    refuses a value set outside it, and ``cosim validate`` reports one at its line.
    An Enumeration has ``items`` (item names, values 1..n) and a ``declared_type`` (the name
    of its SimpleType); its ``start`` may be given as an item name.
    """

    name: str
    causality: str  # parameter | calculatedParameter | input | output | local
    variability: str = "continuous"  # constant | fixed | tunable | discrete | continuous
    type: str = "Real"
    start: float | int | bool | str | None = None
    unit: str | None = None
    description: str = ""
    depends: tuple[str, ...] = ()
    initial_depends: tuple[str, ...] = ()
    initial: str | None = field(default=None)
    min: float | None = None
    max: float | None = None
    items: tuple[str, ...] = ()
    declared_type: str | None = None
    # (base name, description) of the vector() it is an element of: an FMI 3.0 array
    array: tuple[str, str] | None = field(default=None, compare=False, repr=False)

    def __post_init__(self):
        self._check_declaration()
        if self.type == "Enumeration":
            self._enumeration_post_init()
        elif self.items or self.declared_type is not None:
            raise VariableError(f"{self.name}: only an Enumeration has items and a declared type")
        if self.start is not None:  # plain Python values (numpy scalars would leak into XML)
            object.__setattr__(self, "start", self._start_value(self.start))
        self._check_range()
        if self.type != "Real" and self.variability == "continuous":
            object.__setattr__(self, "variability", "discrete")
        self._check_causality()
        needs_start = self.causality in ("parameter", "input") or self.initial in (
            "exact",
            "approx",
        )
        if needs_start and self.start is None:
            kind = f"an {self.causality}" if self.causality[0] in "aeiou" else f"a {self.causality}"
            initial = f" of initial {self.initial!r}" if self.causality == "output" else ""
            raise VariableError(f"{self.name}: {kind}{initial} needs a start value (start=...)")

    def _check_declaration(self) -> None:
        """The name (FMI 2.0 structured), type, unit, description and dependency lists."""
        if not isinstance(self.name, str) or not STRUCTURED_NAME.fullmatch(self.name):
            raise VariableError(
                f"{self.name!r}: not an FMI 2.0 structured name: expected "
                "letters, digits and _ (not first a digit), parts joined by "
                "'.', each with an optional index, e.g. 'q[3]' or 'arm.q[3]'"
            )
        if not isinstance(self.type, str) or self.type not in TYPES:
            raise VariableError(f"{self.name}: type must be one of {TYPES}, got {self.type!r}")
        if self.unit is not None and (not isinstance(self.unit, str) or self.unit not in UNITS):
            raise VariableError(
                f"{self.name}: unit {self.unit!r}: expected one of "
                f"fmu_sources.variables.UNITS ({', '.join(UNITS)})"
            )
        problem = xml_text_problem(self.description)
        if problem:
            raise VariableError(f"{self.name}: description {problem}")
        object.__setattr__(self, "depends", _names(self.depends, "depends", self.name))
        object.__setattr__(
            self, "initial_depends", _names(self.initial_depends, "initial_depends", self.name)
        )

    def _check_causality(self) -> None:
        """Causality, variability and initial: a combination FMI 2.0 allows; the
        combination's default initial when none is given."""
        variabilities = (
            VARIABILITIES.get(self.causality) if isinstance(self.causality, str) else None
        )
        if variabilities is None:
            raise VariableError(
                f"{self.name}: causality {self.causality!r}: expected one of "
                + ", ".join(VARIABILITIES)
            )
        if self.variability not in variabilities:
            allowed = [v for v in variabilities if self.type == "Real" or v != "continuous"]
            raise VariableError(
                f"{self.name}: variability {self.variability!r} for a "
                f"{self.type} {self.causality}: expected one of " + ", ".join(allowed)
            )
        initials = _INITIALS[(self.causality, self.variability)]
        if self.initial is None:
            object.__setattr__(self, "initial", initials[0])
        elif self.initial not in initials:
            expected = " or ".join(repr(i) for i in initials if i) or "none (leave it out)"
            raise VariableError(
                f"{self.name}: initial {self.initial!r} for a {self.causality} "
                f"of variability {self.variability}: expected {expected}"
            )

    def _start_value(self, start):
        """The start value as the plain Python value of the type; VariableError for one that
        is not a value of the type (no lossy conversion: 2.5 is not an Integer)."""
        if self.type == "Real":
            return _number(start, "start", self.name)
        if self.type in ("Integer", "Enumeration"):
            return _integer(start, "start", self.name)
        if self.type == "Boolean":
            return _boolean(start, self.name)
        problem = xml_text_problem(start)
        if problem:
            raise VariableError(f"{self.name}: start {problem}: expected text (a String)")
        return start

    def _enumeration_post_init(self) -> None:
        if not self.items or not isinstance(self.declared_type, str):
            raise VariableError(f"{self.name}: an Enumeration needs items and a declared type")
        if not isinstance(self.items, (list, tuple)) or not all(
            isinstance(i, str) and i and not xml_text_problem(i) for i in self.items
        ):
            raise VariableError(
                f"{self.name}: items {self.items!r}: expected a tuple of non-empty names"
            )
        object.__setattr__(self, "items", tuple(self.items))
        if not STRUCTURED_NAME.fullmatch(self.declared_type):
            raise VariableError(
                f"{self.name}: declared type {self.declared_type!r}: expected "
                "a name such as 'FrictionModel'"
            )
        if len(set(self.items)) != len(self.items):
            raise VariableError(f"{self.name}: duplicate items in {self.items}")
        if isinstance(self.start, str):
            if self.start not in self.items:
                raise VariableError(
                    f"{self.name}: start {self.start!r} is not one of its "
                    f"items {', '.join(self.items)}"
                )
            object.__setattr__(self, "start", self.items.index(self.start) + 1)
        object.__setattr__(self, "min", 1 if self.min is None else self.min)
        object.__setattr__(self, "max", len(self.items) if self.max is None else self.max)

    def _check_range(self) -> None:
        if self.min is None and self.max is None:
            return
        if self.type not in ("Real", "Integer", "Enumeration"):
            raise VariableError(f"{self.name}: a {self.type} has no min/max")
        bound = _number if self.type == "Real" else _integer
        for key in ("min", "max"):
            if getattr(self, key) is not None:
                object.__setattr__(self, key, bound(getattr(self, key), key, self.name))
        low = -math.inf if self.min is None else self.min
        high = math.inf if self.max is None else self.max
        if not low <= high:
            raise VariableError(f"{self.name}: min {self.min} is above max {self.max}")
        if self.start is not None and not low <= self.start <= high:
            raise VariableError(f"{self.name}: start {self.start} outside [{low}, {high}]")

    @property
    def base_name(self) -> str:
        """``q`` for ``q[3]``."""
        return self.name.split("[", 1)[0]

    def item(self, value: int) -> str:
        """An Enumeration's item name of ``value`` (1-based)."""
        return self.items[int(value) - 1]


def bound_problem(v: Var, value) -> str | None:
    """Why ``value`` of ``v`` (a Real or Integer) is outside the table's range, in the words the
    C units' front end logs when it refuses such a set; None inside (or without bounds)."""
    low = -math.inf if v.min is None else v.min
    high = math.inf if v.max is None else v.max
    if low <= value <= high:
        return None
    if v.type != "Real":
        return f"{v.name} = {value}: expected {int(low)}..{int(high)}"
    if not value >= low:
        return f"{v.name} = {value:.17g}: expected >= {low:.17g} (its min)"
    return f"{v.name} = {value:.17g}: expected <= {high:.17g} (its max)"


def vector(
    name: str,
    n: int,
    causality: str,
    start=0.0,
    description: str = "",
    depends=(),
    initial_depends=(),
    **kw,
) -> list[Var]:
    """``name[1] .. name[n]`` (FMI array notation, 1-based); ``start`` may be a sequence.

    ``depends`` / ``initial_depends`` may contain ``"x[i]"`` patterns: ``{i}`` is replaced by
    the element's own index, so ``depends=("tau_m[{i}]",)`` makes element i depend on
    ``tau_m[i]`` only. In FMI 3.0 the elements are one array ``name`` (variables_fmi3.py).
    """
    if isinstance(n, bool) or not isinstance(n, numbers.Integral) or not 0 <= n <= VECTOR_MAX:
        raise VariableError(
            f"{name}: vector of {n!r} elements: expected a whole number from 0 to {VECTOR_MAX}"
        )
    n = int(n)
    starts = list(start) if isinstance(start, (list, tuple)) else [start] * n
    if len(starts) != n:
        raise VariableError(
            f"{name}: start has {len(starts)} values for {name}[1..{n}]: "
            f"expected {n}, or one for all"
        )
    out = []
    for i in range(1, n + 1):
        fill = lambda names: tuple(s.replace("{i}", str(i)) for s in names)  # noqa: E731
        out.append(
            Var(
                f"{name}[{i}]",
                causality,
                start=starts[i - 1],
                description=f"{description} (joint {i})" if description else "",
                depends=fill(depends),
                initial_depends=fill(initial_depends),
                array=(name, description),
                **kw,
            )
        )
    return out


def expand(names: tuple[str, ...], variables: list[Var]) -> list[str]:
    """Dependency names -> variable names; a bare array name stands for all its elements."""
    return _expand(names, {v.name for v in variables}, _members(variables))


def _members(variables) -> dict[str, list[str]]:
    """Base name -> the names of its elements, in table order."""
    members: dict[str, list[str]] = {}
    for v in variables:
        members.setdefault(v.base_name, []).append(v.name)
    return members


def _expand(names, known, members) -> list[str]:
    out = []
    for name in names:
        if name in known:
            out.append(name)
        elif name in members:
            out.extend(members[name])
        else:
            raise VariableError(f"dependency {name!r} is not a variable")
    return out


@dataclass(frozen=True)
class Table:
    """All variables of one FMU, with value references assigned per base type in table order
    (an Enumeration shares the Integer references, as FMI 2.0 says)."""

    variables: tuple[Var, ...]

    def __post_init__(self):
        for k, v in enumerate(self.variables):
            if not isinstance(v, Var):
                raise VariableError(f"variables[{k}] is {v!r}: expected a Var")
        self._check_names()
        for v in self.variables:
            if v.depends and v.causality != "output":
                raise VariableError(f"{v.name}: only outputs have dependencies (depends)")
            for dep in self._dependencies(v, v.depends, "depends"):
                if self.by_name(dep).causality != "input":
                    raise VariableError(f"{v.name}: depends on {dep}, which is not an input")
            if v.initial_depends and not (
                v.causality == "output" or v.causality == "calculatedParameter"
            ):
                raise VariableError(
                    f"{v.name}: only outputs have initial dependencies (initial_depends)"
                )
            for dep in self._dependencies(v, v.initial_depends, "initial_depends"):
                if self.by_name(dep).causality not in ("input", "parameter"):
                    raise VariableError(
                        f"{v.name}: initial_depends names {dep}, which is "
                        "neither an input nor a parameter"
                    )
        types: dict[str, tuple] = {}
        for v in self.of_type("Enumeration"):
            if types.setdefault(v.declared_type, v.items) != v.items:
                raise VariableError(
                    f"{v.name}: declared type {v.declared_type} has other items in another variable"
                )

    def _check_names(self) -> None:
        """No name twice, and no two array or scalar names that differ only in case (a
        recording's fields are the names lower-cased, for ROS 2)."""
        seen: set[str] = set()
        bases: dict[str, str] = {}
        for v in self.variables:
            if v.name in seen:
                raise VariableError(f"{v.name}: declared twice: expected each name once")
            seen.add(v.name)
            other = bases.setdefault(v.base_name.lower(), v.base_name)
            if other != v.base_name:
                raise VariableError(
                    f"{v.name}: differs from {other} only in case: expected "
                    "names that differ otherwise too (a recording's fields "
                    "are lower-cased names, for ROS 2)"
                )

    def _dependencies(self, v: Var, names: tuple[str, ...], what: str) -> list[str]:
        try:
            return self.expand(names)
        except ValueError as exc:
            raise VariableError(f"{v.name}: {what}: {exc}") from None

    @cached_property
    def _by_name(self) -> dict[str, Var]:
        return {v.name: v for v in self.variables}

    @cached_property
    def _positions(self) -> dict[str, int]:
        return {v.name: k + 1 for k, v in enumerate(self.variables)}

    @cached_property
    def _members(self) -> dict[str, list[str]]:
        return _members(self.variables)

    def by_name(self, name: str) -> Var:
        return self._by_name[name]  # KeyError for an unknown name

    def expand(self, names: tuple[str, ...]) -> list[str]:
        """:func:`expand` over this table's variables (in time linear in the names)."""
        return _expand(names, self._by_name, self._members)

    def value_references(self) -> dict[str, int]:
        counters = dict.fromkeys(BASE_TYPE.values(), 0)
        refs = {}
        for v in self.variables:
            refs[v.name] = counters[BASE_TYPE[v.type]]
            counters[BASE_TYPE[v.type]] += 1
        return refs

    def of_type(self, type_: str) -> list[Var]:
        return [v for v in self.variables if v.type == type_]

    def of_base_type(self, base: str) -> list[Var]:
        """The variables of an FMI base type (Integer: Integers and Enumerations), in value
        reference order."""
        return [v for v in self.variables if BASE_TYPE[v.type] == base]

    def enumerations(self) -> dict[str, tuple[str, ...]]:
        """Declared type -> its items, in table order."""
        return {v.declared_type: v.items for v in self.of_type("Enumeration")}

    def index(self, name: str) -> int:
        """1-based position in ModelVariables (what ModelStructure refers to)."""
        return self._positions[name]


@dataclass(frozen=True)
class Capabilities:
    """What the FMU honestly supports (the CoSimulation element's attributes)."""

    can_handle_variable_step: bool = True
    can_get_and_set_state: bool = False
    needs_execution_tool: bool = False
    can_be_instantiated_only_once: bool = False


NO_SPECIAL_CAPABILITIES = Capabilities()  # the defaults (frozen: one instance serves all)


def _format(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def model_description(
    table: Table,
    model_name: str,
    model_identifier: str,
    description: str,
    capabilities: Capabilities = NO_SPECIAL_CAPABILITIES,
    guid: str | None = None,
    generation_tool: str = "robot-cosim fmu_sources",
    default_step: float | None = None,
    version: str = "0.1.0",
    tool_annotation: Element | None = None,
) -> str:
    """The ``modelDescription.xml`` text of an FMI 2.0 Co-Simulation FMU; ``tool_annotation``:
    a ``Tool`` element for its VendorAnnotations."""
    guid = guid or "{" + str(uuid.uuid4()) + "}"
    root = Element(
        "fmiModelDescription",
        {
            "fmiVersion": "2.0",
            "modelName": model_name,
            "guid": guid,
            "description": description,
            "generationTool": generation_tool,
            "version": version,
            "variableNamingConvention": "structured",
            "numberOfEventIndicators": "0",
        },
    )
    SubElement(
        root,
        "CoSimulation",
        {
            "modelIdentifier": model_identifier,
            "needsExecutionTool": _format(capabilities.needs_execution_tool),
            "canHandleVariableCommunicationStepSize": _format(
                capabilities.can_handle_variable_step
            ),
            "canInterpolateInputs": "false",
            "maxOutputDerivativeOrder": "0",
            "canRunAsynchronuously": "false",
            "canBeInstantiatedOnlyOncePerProcess": _format(
                capabilities.can_be_instantiated_only_once
            ),
            "canNotUseMemoryManagementFunctions": "true",
            "canGetAndSetFMUstate": _format(capabilities.can_get_and_set_state),
            "canSerializeFMUstate": "false",
            "providesDirectionalDerivative": "false",
        },
    )
    unit_definitions(root, table)
    _type_definitions(root, table)
    log_categories_and_experiment(root, default_step)
    if tool_annotation is not None:
        SubElement(root, "VendorAnnotations").append(tool_annotation)

    refs = table.value_references()
    variables = SubElement(root, "ModelVariables")
    for v in table.variables:
        attrs = {
            "name": v.name,
            "valueReference": str(refs[v.name]),
            "causality": v.causality,
            "variability": v.variability,
        }
        if v.description:
            attrs["description"] = v.description
        if v.initial and not (v.causality in ("parameter",) and v.initial == "exact"):
            attrs["initial"] = v.initial
        element = SubElement(variables, "ScalarVariable", attrs)
        SubElement(element, v.type, _type_attributes(v))

    structure = SubElement(root, "ModelStructure")
    outputs = [v for v in table.variables if v.causality == "output"]
    if outputs:
        node = SubElement(structure, "Outputs")
        for v in outputs:
            deps = " ".join(str(table.index(d)) for d in table.expand(v.depends))
            SubElement(node, "Unknown", {"index": str(table.index(v.name)), "dependencies": deps})
    initial_unknowns = [
        v
        for v in table.variables
        if (v.causality == "output" and v.initial in ("approx", "calculated"))
        or v.causality == "calculatedParameter"
    ]
    if initial_unknowns:
        node = SubElement(structure, "InitialUnknowns")
        for v in sorted(initial_unknowns, key=lambda v: table.index(v.name)):
            names = table.expand(v.depends + v.initial_depends)
            deps = " ".join(str(i) for i in sorted({table.index(d) for d in names}))
            SubElement(node, "Unknown", {"index": str(table.index(v.name)), "dependencies": deps})
    indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root, encoding="unicode") + "\n"


def unit_definitions(root: Element, table: Table) -> None:
    """UnitDefinitions: the units the table's variables use, each with its SI base units (the
    same element in FMI 2.0 and 3.0)."""
    used_units = sorted({v.unit for v in table.variables if v.unit})
    if used_units:
        units = SubElement(root, "UnitDefinitions")
        for name in used_units:
            unit = SubElement(units, "Unit", {"name": name})
            SubElement(unit, "BaseUnit", {k: str(e) for k, e in UNITS[name].items()})


def log_categories_and_experiment(root: Element, default_step: float | None) -> None:
    """The log categories the front ends use and, with ``default_step``, the DefaultExperiment
    (the same elements in FMI 2.0 and 3.0)."""
    categories = SubElement(root, "LogCategories")
    for name, text in (
        ("logStatusError", "errors"),
        ("logStatusWarning", "warnings"),
        ("logEvents", "informational messages"),
    ):
        SubElement(categories, "Category", {"name": name, "description": text})
    if default_step:
        SubElement(root, "DefaultExperiment", {"stepSize": _format(float(default_step))})


def _type_definitions(root: Element, table: Table) -> None:
    """One SimpleType per declared Enumeration type, its items valued 1..n."""
    enumerations = table.enumerations()
    if not enumerations:
        return
    definitions = SubElement(root, "TypeDefinitions")
    for name, items in enumerations.items():
        enumeration = SubElement(
            SubElement(definitions, "SimpleType", {"name": name}), "Enumeration"
        )
        for value, item in enumerate(items, start=1):
            SubElement(enumeration, "Item", {"name": item, "value": str(value)})


def _type_attributes(v: Var) -> dict[str, str]:
    """The attributes of a ScalarVariable's type element (Real, Integer, ...)."""
    attrs = {}
    if v.declared_type:
        attrs["declaredType"] = v.declared_type
    if v.unit:
        attrs["unit"] = v.unit
    if v.type != "Enumeration":  # an Enumeration's range is its items'
        for key in ("min", "max"):
            if getattr(v, key) is not None:
                attrs[key] = _format(getattr(v, key))
    if v.start is not None and v.initial != "calculated":
        attrs["start"] = _format(v.start)
    return attrs


def c_identifier(name: str) -> str:
    """``q[3]`` -> ``q_3`` (for C enums)."""
    return re.sub(r"\W", "_", name.replace("[", "_").replace("]", "")).strip("_")


KIND_FIXED, KIND_TUNABLE, KIND_INPUT, KIND_OTHER = 0, 1, 2, 3


def _kind(v: Var) -> int:
    if v.causality == "parameter":
        return KIND_TUNABLE if v.variability == "tunable" else KIND_FIXED
    return KIND_INPUT if v.causality == "input" else KIND_OTHER


def _c_literal(v: Var) -> str:
    if v.type == "String":
        return '"' + str(v.start or "").replace("\\", "\\\\").replace('"', '\\"') + '"'
    if v.type == "Real":
        return repr(float(v.start or 0.0))
    return str(int(v.start or 0))


def _c_bound(v: Var, key: str) -> str:
    value = getattr(v, key)
    if value is None:
        if v.type == "Real":
            return "-INFINITY" if key == "min" else "INFINITY"
        return "INT_MIN" if key == "min" else "INT_MAX"
    return repr(float(value)) if v.type == "Real" else str(int(value))


def _c_array(c_type: str, name: str, values) -> str:
    return f"static {c_type} const {name}[] = {{" + ", ".join(values) + "};"


def c_header(table: Table, prefix: str) -> str:
    """A C header generated from the table: one ``#define VR_<name>`` per value reference, and
    per FMI base type (Real, Integer with the Enumerations, Boolean, String) the arrays of
    names, start values, kinds (fixed parameter, tunable parameter, input, other) and, for
    Reals and Integers, the bounds (min, max) that a C unit's front end checks on set; per
    Enumeration type its items as ``<TYPE>_<ITEM>`` constants and a name array (item k at
    index k, index 0 empty)."""
    refs = table.value_references()
    up = prefix.upper()
    lines = [
        f"/* Generated from fmu_sources (the {prefix} variable table); do not edit. */",
        f"#ifndef {up}_VARS_H",
        f"#define {up}_VARS_H",
        "",
        "#include <limits.h>",
        "#include <math.h>",
        "",
        "enum { KIND_FIXED = 0, KIND_TUNABLE = 1, KIND_INPUT = 2, KIND_OTHER = 3 };",
        "",
    ]
    for base in dict.fromkeys(BASE_TYPE.values()):
        members = table.of_base_type(base)
        T = base.upper()
        lines.append(f"#define {up}_N_{T} {len(members)}")
        for v in members:
            lines.append(f"#define VR_{c_identifier(v.name)} {refs[v.name]}")
        if not members:
            continue
        c_type = {"Real": "double", "Integer": "int", "Boolean": "int", "String": "const char *"}[
            base
        ]
        lines.append(_c_array("const char *", f"{up}_{T}_NAMES", [f'"{v.name}"' for v in members]))
        lines.append(_c_array(c_type, f"{up}_{T}_START", [_c_literal(v) for v in members]))
        lines.append(_c_array("int", f"{up}_{T}_KIND", [str(_kind(v)) for v in members]))
        if base in ("Real", "Integer"):
            for key in ("min", "max"):
                lines.append(
                    _c_array(c_type, f"{up}_{T}_{key.upper()}", [_c_bound(v, key) for v in members])
                )
        lines.append("")
    for name, items in table.enumerations().items():
        E = c_identifier(name).upper()
        for value, item in enumerate(items, start=1):
            lines.append(f"#define {E}_{c_identifier(item).upper()} {value}")
        lines.append(f"#define {E}_N_ITEMS {len(items)}")
        lines.append(_c_array("const char *", f"{E}_ITEMS", ['""', *(f'"{i}"' for i in items)]))
        lines.append("")
    lines += [
        "/* the CUnitVariables of native/fmi2_cunit.h */",
        f"#define {up}_CUNIT_VARIABLES {{ \\",
        _cunit_variables(table, up) + " }",
        "",
        f"#endif /* {up}_VARS_H */",
        "",
    ]
    return "\n".join(lines)


def _cunit_variables(table: Table, up: str) -> str:
    """The designated initializer of a CUnitVariables (its members' order, as C++20 needs)."""
    fields = [
        f".n_{b.lower()} = {up}_N_{b.upper()}" for b in ("Real", "Integer", "Boolean", "String")
    ]
    arrays = {
        "Real": ("names", "start", "kind", "min", "max"),
        "Integer": ("names", "start", "kind", "min", "max"),
        "Boolean": ("names", "start", "kind"),
        "String": ("names", "start", "kind"),
    }
    for base, members in arrays.items():
        present = bool(table.of_base_type(base))
        for member in members:
            fields.append(
                f".{base.lower()}_{member} = "
                + (f"{up}_{base.upper()}_{member.upper()}" if present else "NULL")
            )
    return ", \\\n    ".join(fields)


def with_start(variables: list[Var], starts: dict[str, object]) -> list[Var]:
    """A copy of ``variables`` with other start values (e.g. from a robot file)."""
    return [replace(v, start=starts[v.name]) if v.name in starts else v for v in variables]
