"""An FMI 3.0 modelDescription as the master's scalars (master/fmu.py :class:`Variable`): each
array as its elements ``name[i]`` / ``name[i,j]`` (1-based, row-major), its dimensions from
their ``start`` or from the structural parameters that size it; the time-based input clocks
and the clocked variables; the direct dependencies element by element; and what the master
cannot run, as problems (``cosim validate`` reports them).

fmpy reads the modelDescription; what it does not keep (a clock's interval and shift, the
start values of a String or Binary array) is read from the XML here.
"""

from __future__ import annotations

import itertools
import math
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree as ET

from master.fmi_types import FMI3_TYPES
from master.fmu_base import Variable

MAX_ELEMENTS = 1_000_000  # of one array (a scenario names each element)
EXACT_IN_DOUBLE = 2**53  # an Enumeration item's value must fit a double exactly
SUPPORTED_CLOCKS = ("constant", "fixed", "tunable")  # periodic, time-based input clocks


@dataclass(frozen=True)
class Clock:
    """A time-based periodic input clock: ticks at shift + k * interval (s); interval None
    when the FMU says it only in Initialization Mode (fmi3GetIntervalDecimal)."""

    name: str
    vr: int
    variability: str  # intervalVariability
    interval: float | None
    shift: float


def element_names(name: str, shape: tuple[int, ...]) -> list[str]:
    """``name`` for a scalar, else its elements in row-major order, 1-based."""
    if not shape:
        return [name]
    return [
        f"{name}[{','.join(str(i + 1) for i in index)}]"
        for index in itertools.product(*(range(n) for n in shape))
    ]


def _xml_variables(path: Path) -> dict[str, ET.Element]:
    """name -> the ModelVariables element of each variable, from the archive's XML."""
    try:
        with zipfile.ZipFile(path) as archive:
            root = ET.fromstring(archive.read("modelDescription.xml"))
    except (OSError, KeyError, zipfile.BadZipFile, ET.ParseError):
        return {}
    variables = root.find("ModelVariables")
    return {} if variables is None else {e.get("name"): e for e in variables}


def _number(text, kind=float):
    return None if text is None else kind(text)


class Fmi3Variables:
    """The scalars of an FMI 3.0 FMU's modelDescription ``md`` (fmpy), its arrays sized by the
    structural parameters ``structure`` (name -> value; the others at their start)."""

    def __init__(self, md, path: Path, structure: dict[str, int]):
        self.problems: list[str] = []
        self.variables: dict[str, Variable] = {}
        self.arrays: dict[str, list[str]] = {}  # FMI variable -> its scalars
        self.clocks: dict[str, Clock] = {}
        self.structural: dict[str, Variable] = {}
        self._xml = _xml_variables(path) if path.is_file() else {}
        by_vr = {v.valueReference: v for v in md.modelVariables}
        for v in md.modelVariables:
            if v.causality == "independent":
                continue
            if v.type == "Clock":
                self._clock(v)
                continue
            if v.type not in FMI3_TYPES:
                self.problems.append(f"variable {v.name}: type {v.type} is not supported")
                continue
            shape = self._shape(v, by_vr, structure)
            if shape is None:
                continue
            self._add(v, shape)
        self.direct = self._dependencies(md.outputs, md)
        self.initial_deps = self._dependencies(md.initialUnknowns, md)

    # ---- variables -----------------------------------------------------------------------

    def _shape(self, v, by_vr: dict, structure: dict) -> tuple[int, ...] | None:
        shape = []
        for dimension in v.dimensions:
            if dimension.start is not None:
                shape.append(int(dimension.start))
                continue
            sizer = by_vr.get(dimension.valueReference)
            if sizer is None:
                self.problems.append(
                    f"variable {v.name}: its dimension names value reference "
                    f"{dimension.valueReference}, which no variable has"
                )
                return None
            value = structure.get(sizer.name, sizer.start)
            try:
                shape.append(int(value))
            except (TypeError, ValueError):
                self.problems.append(
                    f"variable {v.name}: its dimension {sizer.name} has no integer value"
                )
                return None
        if math.prod(shape) > MAX_ELEMENTS:
            self.problems.append(
                f"variable {v.name}: {math.prod(shape)} elements "
                f"(dimensions {shape}); expected at most {MAX_ELEMENTS}"
            )
            return None
        return tuple(shape)

    def _starts(self, v, n: int) -> list[str | None]:
        """The start value of each of the n elements (None for every one when the FMU gives
        none, or not one per element: an array resized by a structural parameter)."""
        if v.type in ("String", "Binary"):
            element = self._xml.get(v.name)
            starts = (
                [s.get("value") for s in element.findall("Start")] if element is not None else []
            )
            if not starts and v.start is not None:
                starts = [v.start]
        else:
            starts = v.start.split() if v.start is not None else []
        if len(starts) == n:
            return starts
        if len(starts) == 1 and v.dimensions == []:
            return starts
        return [None] * n

    def _add(self, v, shape: tuple[int, ...]) -> None:
        declared = v.declaredType
        unit = v.unit or (declared.unit if declared is not None else None)
        items = tuple(
            (item.name, int(item.value))
            for item in (declared.items if declared is not None else [])
        )
        if any(abs(value) > EXACT_IN_DOUBLE for _, value in items):
            self.problems.append(
                f"variable {v.name}: an Enumeration item's value beyond 2**53 is not supported"
            )
        low, high = (self._bound(v, declared, key) for key in ("min", "max"))
        names = element_names(v.name, shape)
        starts = self._starts(v, len(names))
        clocks = tuple(
            int(getattr(c, "valueReference", c))
            for c in (v.clocks.split() if isinstance(v.clocks, str) else v.clocks or ())
        )
        for index, (name, start) in enumerate(zip(names, starts)):
            self.variables[name] = Variable(
                name,
                v.valueReference,
                v.type,
                v.causality,
                v.variability or "",
                unit,
                start,
                v.description or "",
                items,
                low,
                high,
                fmi=3,
                base=v.name if shape else None,
                index=index,
                size=len(names),
                shape=shape,
                clocks=clocks,
            )
        self.arrays[v.name] = names
        if v.causality == "structuralParameter" and not shape:
            self.structural[v.name] = self.variables[v.name]

    @staticmethod
    def _bound(v, declared, key: str):
        value = getattr(v, key, None)
        if value is None and declared is not None:
            value = getattr(declared, key, None)
        if value is None or v.type in ("Boolean", "String", "Binary", "Enumeration"):
            return None
        return float(value) if v.type.startswith("Float") else int(value)

    # ---- clocks --------------------------------------------------------------------------

    def _clock(self, v) -> None:
        element = self._xml.get(v.name)
        attrs = element.attrib if element is not None else {}
        variability = attrs.get("intervalVariability", v.intervalVariability)
        if v.causality != "input":
            if v.causality == "output":
                self.problems.append(
                    f"clock {v.name}: output clocks are not supported (this "
                    "master activates time-based periodic input clocks only)"
                )
            return
        if variability not in SUPPORTED_CLOCKS:
            self.problems.append(
                f"clock {v.name}: intervalVariability {variability!r} is not "
                "supported (this master activates time-based periodic input "
                f"clocks: {', '.join(SUPPORTED_CLOCKS)})"
            )
            return
        interval = _number(attrs.get("intervalDecimal"))
        shift = _number(attrs.get("shiftDecimal"), float) or 0.0
        resolution = _number(attrs.get("resolution"), int)
        if interval is None and attrs.get("intervalCounter") is not None and resolution:
            interval = int(attrs["intervalCounter"]) / resolution
            shift = int(attrs.get("shiftCounter", 0)) / resolution
        if interval is None and variability == "constant":
            self.problems.append(f"clock {v.name}: a constant clock without intervalDecimal")
            return
        self.clocks[v.name] = Clock(v.name, v.valueReference, variability, interval, shift)

    # ---- dependencies --------------------------------------------------------------------

    def _dependencies(self, unknowns, md) -> dict[str, set[str]]:
        """Element name of each listed unknown -> the input elements it depends on (all
        inputs when the modelDescription lists no dependencies)."""
        inputs = [
            n
            for name, names in self.arrays.items()
            for n in names
            if self.variables[n].causality == "input"
        ]
        out: dict[str, set[str]] = {}
        for unknown in unknowns:
            variable = unknown.variable
            if variable is None or variable.name not in self.arrays:
                continue
            if unknown.dependencies is None:
                deps = set(inputs)
            else:
                deps = {
                    n
                    for d in unknown.dependencies
                    if d.causality == "input"
                    for n in self.arrays.get(d.name, ())
                }
            for name in self.arrays[variable.name]:
                out[name] = deps
        return out
