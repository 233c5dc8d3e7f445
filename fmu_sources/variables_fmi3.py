"""A unit's variable table (fmu_sources/variables.py) as FMI 3.0: the modelDescription.xml of
its FMI 3.0 Co-Simulation FMU and the C header that maps the FMI 3.0 value references to the
table's (``cunit_fmi3_vars.h``, read by native/fmi3_cunit.c).

Each vector() group is one FMI 3.0 array (``q[1]`` .. ``q[6]`` -> ``q`` with a Dimension of
6, its start values one list), every other variable a scalar (``f_ext[1]`` stays a scalar of
that name: its elements have other units). Types: Real -> Float64, Integer -> Int32,
Enumeration (values through fmi3Get/SetInt64), Boolean, String. Value references: 0 is the
independent variable ``time`` (FMI 3.0 asks for one), then 1.. in the table's order.
ModelStructure lists the true dependencies by value reference, an array's as the union of
its elements'.
"""

from __future__ import annotations

from dataclasses import dataclass
from xml.etree.ElementTree import Element, SubElement, indent, tostring

from fmu_sources.variables import (
    BASE_TYPE,
    NO_SPECIAL_CAPABILITIES,
    Capabilities,
    Table,
    Var,
    VariableError,
    log_categories_and_experiment,
    unit_definitions,
)

FMI3_TYPE = {
    "Real": "Float64",
    "Integer": "Int32",
    "Enumeration": "Enumeration",
    "Boolean": "Boolean",
    "String": "String",
}
_C_BASE = {
    "Real": "BASE_REAL",
    "Integer": "BASE_INTEGER",
    "Boolean": "BASE_BOOLEAN",
    "String": "BASE_STRING",
}
_C_TYPE = {
    "Float64": "T_FLOAT64",
    "Int32": "T_INT32",
    "Enumeration": "T_ENUMERATION",
    "Boolean": "T_BOOLEAN",
    "String": "T_STRING",
}
# what every element of one array has alike
_SHARED = (
    "type",
    "causality",
    "variability",
    "unit",
    "min",
    "max",
    "initial",
    "items",
    "declared_type",
)


@dataclass(frozen=True)
class Variable3:
    """One FMI 3.0 variable: a scalar of the table, or a vector() group as an array."""

    name: str
    vr: int
    members: tuple[Var, ...]
    array: bool
    description: str

    @property
    def first(self) -> Var:
        return self.members[0]

    @property
    def type(self) -> str:
        return FMI3_TYPE[self.first.type]


def fmi3_variables(table: Table) -> list[Variable3]:
    """The table's variables as FMI 3.0 variables (value references from 1, time is 0)."""
    out: list[Variable3] = []
    k, variables = 0, table.variables
    while k < len(variables):
        v = variables[k]
        if v.array is None:
            out.append(Variable3(v.name, len(out) + 1, (v,), False, v.description))
            k += 1
            continue
        base, description = v.array
        members = [v]
        while k + len(members) < len(variables) and variables[k + len(members)].array == v.array:
            members.append(variables[k + len(members)])
        for m in members:
            if any(getattr(m, a) != getattr(v, a) for a in _SHARED):
                differs = next(a for a in _SHARED if getattr(m, a) != getattr(v, a))
                raise VariableError(
                    f"{m.name}: its {differs} differs from {v.name}'s; the "
                    f"elements of an FMI 3.0 array {base} share it"
                )
        out.append(Variable3(base, len(out) + 1, tuple(members), True, description))
        k += len(members)
    names = [x.name for x in out]
    if len(set(names)) != len(names):
        twice = next(n for n in names if names.count(n) > 1)
        raise VariableError(
            f"{twice}: an FMI 3.0 variable of this name twice (a vector() and "
            "another variable, or a vector() split by others)"
        )
    return out


def _format(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value) if isinstance(value, float) else str(value)


def _variable_element(parent: Element, x: Variable3) -> None:
    v = x.first
    attrs = {"name": x.name, "valueReference": str(x.vr)}
    if x.description:
        attrs["description"] = x.description
    attrs.update({"causality": v.causality, "variability": v.variability})
    if v.declared_type:
        attrs["declaredType"] = v.declared_type
    if (
        v.initial
        and not (v.causality == "parameter" and v.initial == "exact")
        and v.causality != "input"
    ):
        attrs["initial"] = v.initial
    if v.unit:
        attrs["unit"] = v.unit
    for key in ("min", "max"):
        if getattr(v, key) is not None:
            attrs[key] = _format(getattr(v, key))
    has_start = v.start is not None and v.initial != "calculated"
    if has_start and v.type != "String":
        attrs["start"] = " ".join(_format(m.start) for m in x.members)
    element = SubElement(parent, x.type, attrs)
    if has_start and v.type == "String":
        for m in x.members:
            SubElement(element, "Start", {"value": str(m.start)})
    if x.array:
        SubElement(element, "Dimension", {"start": str(len(x.members))})


def _structure(root: Element, table: Table, variables: list[Variable3]) -> None:
    of = {m.name: x.vr for x in variables for m in x.members}  # element -> its FMI 3.0 vr
    structure = SubElement(root, "ModelStructure")

    def dependencies(x: Variable3, initial: bool) -> str:
        names = set()
        for m in x.members:
            names.update(table.expand(m.depends + (m.initial_depends if initial else ())))
        return " ".join(str(vr) for vr in sorted({of[n] for n in names}))

    for x in variables:
        if x.first.causality == "output":
            SubElement(
                structure,
                "Output",
                {"valueReference": str(x.vr), "dependencies": dependencies(x, False)},
            )
    for x in variables:
        v = x.first
        if (
            v.causality == "output" and v.initial in ("approx", "calculated")
        ) or v.causality == "calculatedParameter":
            SubElement(
                structure,
                "InitialUnknown",
                {"valueReference": str(x.vr), "dependencies": dependencies(x, True)},
            )


def model_description_fmi3(
    table: Table,
    model_name: str,
    model_identifier: str,
    description: str,
    capabilities: Capabilities = NO_SPECIAL_CAPABILITIES,
    instantiation_token: str = "-",
    generation_tool: str = "robot-cosim fmu_sources",
    default_step: float | None = None,
    version: str = "0.1.0",
) -> str:
    """The ``modelDescription.xml`` text of the table's FMI 3.0 Co-Simulation FMU."""
    variables = fmi3_variables(table)
    root = Element(
        "fmiModelDescription",
        {
            "fmiVersion": "3.0",
            "modelName": model_name,
            "instantiationToken": instantiation_token,
            "description": description,
            "generationTool": generation_tool,
            "version": version,
            "variableNamingConvention": "structured",
        },
    )
    SubElement(
        root,
        "CoSimulation",
        {
            "modelIdentifier": model_identifier,
            "needsExecutionTool": _format(capabilities.needs_execution_tool),
            "canBeInstantiatedOnlyOncePerProcess": _format(
                capabilities.can_be_instantiated_only_once
            ),
            "canGetAndSetFMUState": _format(capabilities.can_get_and_set_state),
            "canSerializeFMUState": "false",
            "canHandleVariableCommunicationStepSize": _format(
                capabilities.can_handle_variable_step
            ),
            "providesIntermediateUpdate": "false",
            "canReturnEarlyAfterIntermediateUpdate": "false",
            # no events of its own; a master may use Event Mode to read its outputs again after
            # it set inputs between steps (a unit with direct feedthrough), which Step Mode forbids
            "hasEventMode": "true",
        },
    )
    unit_definitions(root, table)
    enumerations = table.enumerations()
    if enumerations:
        definitions = SubElement(root, "TypeDefinitions")
        for name, items in enumerations.items():
            enumeration = SubElement(definitions, "EnumerationType", {"name": name})
            for value, item in enumerate(items, start=1):
                SubElement(enumeration, "Item", {"name": item, "value": str(value)})
    log_categories_and_experiment(root, default_step)
    model_variables = SubElement(root, "ModelVariables")
    SubElement(
        model_variables,
        "Float64",
        {
            "name": "time",
            "valueReference": "0",
            "causality": "independent",
            "variability": "continuous",
            "description": "simulation time",
        },
    )
    for x in variables:
        _variable_element(model_variables, x)
    _structure(root, table, variables)
    indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root, encoding="unicode") + "\n"


def c_header_fmi3(table: Table) -> str:
    """``cunit_fmi3_vars.h``: per FMI 3.0 variable (value reference k at index k - 1) its base
    type in the table, its FMI 3.0 type, its number of elements and the position of their
    table value references in CUNIT3_INDEX."""
    refs = table.value_references()
    variables = fmi3_variables(table)
    rows, index = [], []
    for x in variables:
        base = BASE_TYPE[x.first.type]
        rows.append(
            f"    {{{_C_BASE[base]}, {_C_TYPE[x.type]}, {len(x.members)}, "
            f"{len(index)}}}, /* {x.vr}: {x.name} */"
        )
        index.extend(refs[m.name] for m in x.members)
    return "\n".join(
        [
            "/* Generated from fmu_sources (the unit's variable table, FMI 3.0); do not edit. */",
            "#ifndef CUNIT_FMI3_VARS_H",
            "#define CUNIT_FMI3_VARS_H",
            "",
            f"#define CUNIT3_N_VARS {len(variables)}u",
            "static const CUnit3Var CUNIT3_VARS[] = {",
            *rows,
            "};",
            "static const int CUNIT3_INDEX[] = {" + ", ".join(map(str, index or [0])) + "};",
            "",
            "#endif /* CUNIT_FMI3_VARS_H */",
            "",
        ]
    )
