"""A unit's variable table as a data file, ``fmu_sources/<unit>/variables.yaml``, read into the
list of :class:`~fmu_sources.variables.Var` its :class:`~fmu_sources.variables.Table` is made of.

A file has named ``bounds`` and one or more named sections, each a list of rows in table order::

    bounds:                        # a number, or a range [low, high]
      FRICTION_TORQUE_N_M: 1.0e5
      EFFICIENCY: [0.01, 1.0]
    variants: [rigid, elastic]     # optional: the variants the file describes
    variables:                     # a section
      - name: n                    # with size: the vector n[1] .. n[6], one row
        size: 6
        causality: parameter
        variability: fixed
        start: {robot: gear_ratio}
        unit: "1"
        range: robot_parameters.GEAR_RATIO
        description: gear ratio theta_m/q
      - insert: robot_parameters   # the variables the caller hands in under this name
      - section: signals           # the rows of another section of the file

A row's keys are the keywords of ``Var`` (``vector`` with ``size``), and:

- ``start``, ``items``, ``size`` (any value) may be a reference ``{SOURCE: path}``: ``path``
  (dotted attributes or keys) of an object the unit's code hands the loader under the name
  ``SOURCE`` (``robot``: the robot, ``code``: named Python values, ``body``: one body of the
  robot parameters); ``from: deg`` beside it turns degrees into radians;
- ``min``/``max`` may name a number of ``bounds`` (``NAME``, ``-NAME``; ``file.NAME``: a bound
  of ``fmu_sources/file.yaml``); ``range: NAME`` sets both from a range, ``range: +-NAME``
  from a number, symmetric about 0; a bound's own numbers may name other bounds;
- in a file with ``variants``, a value ``{rigid: x, elastic: y}`` is the variant's, and
  ``only: elastic`` keeps a row in that variant only;
- ``{KEY}`` in a name or description is the caller's ``fill`` value of KEY; ``{items}`` in an
  Enumeration's description is its items, joined by ", ".

Each bound is written once; Python code that needs one reads it with :meth:`VariableFile.bound`.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from ruamel.yaml import YAML

from fmu_sources.variables import Var, VariableError, vector

HERE = Path(__file__).resolve().parent
_VAR_KEYS = {
    "name",
    "causality",
    "variability",
    "type",
    "start",
    "unit",
    "description",
    "depends",
    "initial_depends",
    "initial",
    "min",
    "max",
    "items",
    "declared_type",
}
_ROW_KEYS = _VAR_KEYS | {"size", "range", "only"}
_FILE_KEYS = {"bounds", "variants"}  # every other top-level key is a section


class VariableFile:
    """One parsed ``variables.yaml`` (see the module docstring)."""

    def __init__(self, path: Path):
        self.path = Path(path)
        data = YAML(typ="safe").load(self.path.read_text())
        if not isinstance(data, dict):
            raise VariableError(f"{self.path}: expected a mapping of bounds and sections")
        self._bounds = dict(data.get("bounds") or {})
        self.variants = tuple(data.get("variants") or ())
        self.sections = {k: v for k, v in data.items() if k not in _FILE_KEYS}

    def bound(self, name: str):
        """A bound of this file (or ``file.NAME`` of another): a number, or (low, high)."""
        owner, _, own = name.rpartition(".")
        if owner:
            return variable_file(HERE / f"{owner}.yaml").bound(own)
        if name not in self._bounds:
            raise VariableError(f"{self.path}: no bound {name!r} in its bounds")
        value = self._bounds[name]
        if isinstance(value, list):
            if len(value) != 2:
                raise VariableError(f"{self.path}: bound {name}: expected a number or [low, high]")
            return tuple(self._number(x) for x in value)
        return self._number(value)

    def _number(self, value):
        """A number, or the number a bound's name (``NAME``, ``-NAME``) stands for."""
        if not isinstance(value, str):
            return value
        negative = value.startswith("-")
        number = self.bound(value[1:] if negative else value)
        if isinstance(number, tuple):
            raise VariableError(f"{self.path}: {value}: a range where a number is expected")
        return -number if negative else number

    def variables(
        self,
        section: str = "variables",
        *,
        sources: Mapping[str, object] | None = None,
        inserts: Mapping[str, list[Var]] | None = None,
        variant: str | None = None,
        fill: Mapping[str, str] | None = None,
        prefix: str = "",
    ) -> list[Var]:
        """The variables of ``section``, in its order (``prefix`` before every name)."""
        if section not in self.sections:
            raise VariableError(f"{self.path}: no section {section!r}")
        if (variant is None) != (not self.variants) or (variant and variant not in self.variants):
            raise VariableError(
                f"{self.path}: variant {variant!r}: expected one of {self.variants}"
            )
        out: list[Var] = []
        for row in self.sections[section]:
            if "insert" in row:
                if row["insert"] not in (inserts or {}):
                    raise VariableError(f"{self.path}: insert {row['insert']}: not handed in")
                out += inserts[row["insert"]]
            elif "section" in row:
                out += self.variables(
                    row["section"],
                    sources=sources,
                    inserts=inserts,
                    variant=variant,
                    fill=fill,
                    prefix=prefix,
                )
            else:
                out += self._row(row, sources or {}, variant, fill or {}, prefix)
        return out

    def _row(self, row: dict, sources, variant, fill, prefix) -> list[Var]:
        name = row.get("name", "?")
        unknown = set(row) - _ROW_KEYS
        if unknown:
            raise VariableError(f"{self.path}: {name}: unknown keys {', '.join(sorted(unknown))}")
        row = {k: self._value(v, sources, variant, name) for k, v in row.items()}
        if row.pop("only", variant) != variant:
            return []
        for key in ("min", "max"):
            if key in row:
                row[key] = self._number(row[key])
        if "range" in row:
            row["min"], row["max"] = self._range(row.pop("range"))
        for key in ("name", "description"):
            for k, text in fill.items():
                if key in row:
                    row[key] = row[key].replace("{" + k + "}", text)
        if row.get("type") == "Enumeration" and "description" in row:
            row["description"] = row["description"].replace("{items}", ", ".join(row["items"]))
        row["name"] = prefix + row["name"]
        if "size" in row:
            size = row.pop("size")
            return vector(row.pop("name"), size, row.pop("causality"), **row)
        return [Var(**row)]

    def _range(self, text: str) -> tuple:
        if text.startswith("+-"):
            bound = self._number(text[2:])
            return -bound, bound
        bound = self.bound(text)
        if not isinstance(bound, tuple):
            raise VariableError(f"{self.path}: range {text}: a number, expected [low, high]")
        return bound

    def _value(self, value, sources, variant, name):
        """A row's value with its variant chosen and its reference resolved."""
        if not isinstance(value, dict):
            return value
        if self.variants and set(value) == set(self.variants):
            return self._value(value[variant], sources, variant, name)
        keys = [k for k in value if k != "from"]
        if len(keys) != 1 or keys[0] not in sources:
            raise VariableError(
                f"{self.path}: {name}: {value!r}: expected a reference "
                f"{{SOURCE: path}} with SOURCE one of {', '.join(sources) or '(none given)'}"
            )
        result = sources[keys[0]]
        for part in str(value[keys[0]]).split("."):
            try:
                result = result[part] if isinstance(result, Mapping) else getattr(result, part)
            except (KeyError, AttributeError):
                raise VariableError(f"{self.path}: {name}: {value!r}: no {part!r}") from None
        if value.get("from") == "deg":
            result = np.deg2rad(result)
        elif "from" in value:
            raise VariableError(f"{self.path}: {name}: from {value['from']!r}: expected deg")
        return list(result) if isinstance(result, (np.ndarray, tuple)) else result


@functools.lru_cache(maxsize=None)
def variable_file(path: Path) -> VariableFile:
    """The parsed file at ``path`` (read once)."""
    return VariableFile(path)
