"""A checked system out as an SSP 1.0 archive (``cosim export-ssp``), written so that other
tools' masters run it unmodified (docs/ssp.md, "Other tools"):

- parameter bindings of the standard type, ``application/x-ssp-parameter-set``;
- annotations only in the System and the DefaultExperiment, none in a Component (OMSimulator
  3.0 refuses a component's ``ssd:Annotations``); the System's first annotation is
  OMSimulator's ``org.openmodelica`` one naming its fixed-step master (it reads only the first,
  and adds no system without it), the DefaultExperiment's is libcosim's
  ``com.opensimulationplatform`` fixed-step algorithm; this project's own data (steps,
  decimation, events, viewer) is the System's second annotation, ``org.robot-cosim.scenario``;
- connectors: every Real, Integer and Boolean input, output and parameter given a value; a
  String or Enumeration variable only where a connection uses it (OMSimulator 3.0 refuses String
  connectors, libcosim aborts on Enumeration ones); the values stay in the parameter sets;
- an Enumeration's value as ``ssv:Integer``, the item's value (as FMI 2.0 sets it,
  fmi2SetInteger): OMSimulator 3.0 sets no ``ssv:Enumeration`` and libcosim aborts on one;
- FMI 3.0 components as any other (SSP 1.0 names no FMI version): their connectors and
  values by SSP 1.0's types (Float32/64 as Real, the integers as Integer, an array's elements
  as ``q[1]`` ...), a Binary as ``ssv:Binary``; an integer beyond 32 bits, which
  ``ssv:Integer`` cannot hold, in the unit's ``cosim:Unit`` annotation (``values``).
"""

from __future__ import annotations

import json
from pathlib import Path
from xml.etree import ElementTree as ET

from master.ssp_names import (
    ANNOTATION,
    FMU_TYPE,
    NS_COSIM,
    NS_OMS,
    NS_OSP,
    NS_SSC,
    NS_SSD,
    NS_SSV,
    OMS_ANNOTATION,
    OSP_ANNOTATION,
    PARAMETER_SET_TYPE,
    SSD_NAME,
    SSP_TYPE,
    q,
)

# the scenario keys that SSP elements hold; every other key goes into the annotation
IN_SSP_UNIT = {"fmu", "parameters", "inputs"}
IN_SSP_SCENARIO = {
    "name",
    "description",
    "stop_time",
    "units",
    "connections",
    "auto_connect",
    "events",
    "viewer",
}
_BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
# connectors only where a connection uses them
CONNECTED_ONLY = ("String", "Enumeration", "Binary")
INT32 = (-(2**31), 2**31 - 1)  # xs:int, ssv:Integer's values
OMS_TOLERANCE = "0.0001"  # OMSimulator's default; its fixed-step master does not use it


def _text(value) -> str:
    """An attribute value of xs:double / xs:int / xs:boolean / xs:string / xs:hexBinary."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, bytes):
        return value.hex()
    return repr(value) if isinstance(value, float) else str(value)


def ssv_holds(variable, value) -> bool:
    """Whether an SSP 1.0 parameter value holds ``value`` of ``variable``: not an integer
    beyond 32 bits (FMI 3.0's Int64, UInt64, UInt32)."""
    return (
        SSP_TYPE.get(variable.type) != "Integer"
        or isinstance(value, str)
        or INT32[0] <= int(value) <= INT32[1]
    )


def _json_attributes(values: dict) -> dict[str, str]:
    return {k: json.dumps(v) for k, v in values.items() if v is not None}


def _declared_type(desc, name: str):
    """The FMU's declared type (fmpy SimpleType) of variable ``name``, or None."""
    variable = next((v for v in desc.md.modelVariables if v.name == name), None)
    return variable.declaredType if variable is not None else None


def _connector_type(parent: ET.Element, variable, desc) -> None:
    type_ = SSP_TYPE.get(variable.type, "Real")
    attrs = {}
    if type_ == "Real" and variable.unit:
        attrs["unit"] = variable.unit
    if type_ == "Enumeration":  # names an ssd:Enumerations entry (see _enumerations)
        declared = _declared_type(desc, variable.fmi_name)
        attrs["name"] = declared.name if declared is not None else variable.fmi_name
    ET.SubElement(parent, q(NS_SSC, type_), attrs)


def _named_elements(root: ET.Element, section: str, kind: str, found: dict) -> list:
    """ssd:<section> with an ssc:<kind name="..."> per name of ``found`` (nothing when it is
    empty): the (element, its value in ``found``) pairs, for their content."""
    if not found:
        return []
    parent = ET.SubElement(root, q(NS_SSD, section))
    return [
        (ET.SubElement(parent, q(NS_SSC, kind), {"name": name}), value)
        for name, value in found.items()
    ]


def _enumerations(root: ET.Element, system) -> None:
    """The FMUs' enumeration types that connectors name, with their items."""
    found = {}
    for desc in system.descriptions.values():
        for variable in desc.variables.values():
            declared = (
                _declared_type(desc, variable.fmi_name) if variable.type == "Enumeration" else None
            )
            if declared is not None and declared.items and declared.name not in found:
                found[declared.name] = declared.items
    for enumeration, items in _named_elements(root, "Enumerations", "Enumeration", found):
        for item in items:
            ET.SubElement(
                enumeration, q(NS_SSC, "Item"), {"name": item.name, "value": str(int(item.value))}
            )


def _parameter_set(instance: str, values: dict, desc) -> bytes:
    """The ssv:ParameterSet of the values SSP 1.0 holds (see ssv_holds)."""
    root = ET.Element(q(NS_SSV, "ParameterSet"), {"version": "1.0", "name": instance})
    parameters = ET.SubElement(root, q(NS_SSV, "Parameters"))
    for name, value in values.items():
        variable = desc.variables[name]
        if not ssv_holds(variable, value):
            continue
        element = ET.SubElement(parameters, q(NS_SSV, "Parameter"), {"name": name})
        type_ = SSP_TYPE.get(variable.type, "Real")
        if type_ == "Real":
            value = float(value)
        elif type_ == "Enumeration":  # the item's value (the system holds Enumerations so)
            type_ = "Integer"
        ET.SubElement(element, q(NS_SSV, type_), {"value": _text(value)})
    return xml_bytes(root)


def beyond_ssv(system, instance: str) -> dict:
    """A unit's values SSP 1.0 does not hold (FMI 3.0's 64-bit integers beyond 32 bits):
    they go to the robot-cosim annotation (its cosim:Unit's values)."""
    desc = system.descriptions[instance]
    values = {**system.parameters[instance], **system.input_values[instance]}
    return {n: v for n, v in values.items() if not ssv_holds(desc.variables[n], v)}


def xml_bytes(root: ET.Element) -> bytes:
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"


def _fmu_names(system) -> dict[str, str]:
    """instance -> its FMU's name in resources/ (one copy per FMU file)."""
    by_path: dict[Path, str] = {}
    names: dict[str, str] = {}
    for instance, desc in system.descriptions.items():
        path = desc.path.resolve()
        if path not in by_path:
            name = desc.path.name
            if name in by_path.values():
                name = f"{instance}_{name}"
            by_path[path] = name
        names[instance] = by_path[path]
    return names


def _units(root: ET.Element, system) -> None:
    used = {v.unit for d in system.descriptions.values() for v in d.variables.values() if v.unit}
    definitions = {}
    for desc in system.descriptions.values():
        for unit in desc.md.unitDefinitions:
            if unit.name in used and unit.name not in definitions:
                definitions[unit.name] = unit.baseUnit
    for unit, base in _named_elements(root, "Units", "Unit", definitions):
        attrs = {}
        if base is not None:
            attrs = {k: str(getattr(base, k)) for k in _BASE_UNITS if getattr(base, k, 0)}
            if getattr(base, "factor", 1.0) != 1.0:
                attrs["factor"] = repr(float(base.factor))
            if getattr(base, "offset", 0.0) != 0.0:
                attrs["offset"] = repr(float(base.offset))
        ET.SubElement(unit, q(NS_SSC, "BaseUnit"), attrs)


def _connectors(component: ET.Element, desc, values: dict, connected: set) -> None:
    connectors = ET.SubElement(component, q(NS_SSD, "Connectors"))
    for variable in desc.variables.values():
        if variable.type in CONNECTED_ONLY and variable.name not in connected:
            continue
        if variable.causality in ("input", "output") or (
            variable.causality == "parameter" and variable.name in values
        ):
            connector = ET.SubElement(
                connectors,
                q(NS_SSD, "Connector"),
                {"name": variable.name, "kind": variable.causality},
            )
            _connector_type(connector, variable, desc)
    if not len(connectors):
        component.remove(connectors)


def _system_annotations(
    ssd_system: ET.Element, model, base_step_s: float, beyond: dict[str, dict]
) -> None:
    """OMSimulator's annotation first (the only one it reads), then this project's."""
    annotations = ET.SubElement(ssd_system, q(NS_SSD, "Annotations"))
    oms = ET.SubElement(annotations, q(NS_SSC, "Annotation"), {"type": OMS_ANNOTATION})
    information = ET.SubElement(
        ET.SubElement(oms, q(NS_OMS, "Annotations")), q(NS_OMS, "SimulationInformation")
    )
    ET.SubElement(
        information,
        q(NS_OMS, "FixedStepMaster"),
        {
            "description": "oms-ma",
            "stepSize": repr(base_step_s),
            "absoluteTolerance": OMS_TOLERANCE,
            "relativeTolerance": OMS_TOLERANCE,
        },
    )
    ours = ET.SubElement(annotations, q(NS_SSC, "Annotation"), {"type": ANNOTATION})
    scenario = ET.SubElement(
        ours, q(NS_COSIM, "Scenario"), _json_attributes(model.model_dump(exclude=IN_SSP_SCENARIO))
    )
    for instance, unit in model.units.items():
        extra = {"values": beyond[instance]} if beyond.get(instance) else {}
        ET.SubElement(
            scenario,
            q(NS_COSIM, "Unit"),
            {
                "name": instance,
                # an archive holds FMUs only (external units are refused): none of an
                # external unit's keys, which an FMU's unit may not have, defaults too
                **_json_attributes(
                    {**unit.model_dump(exclude=IN_SSP_UNIT | unit.external_only_keys()), **extra}
                ),
            },
        )
    for event in model.events:
        ET.SubElement(scenario, q(NS_COSIM, "Event"), _json_attributes(event.model_dump()))
    several = isinstance(model.viewer, list)  # one Viewer per arm, numbered
    for i, viewer in enumerate(model.viewers):
        ET.SubElement(
            scenario,
            q(NS_COSIM, "Viewer"),
            {**_json_attributes(viewer.model_dump()), **({"index": str(i)} if several else {})},
        )


def _default_experiment(root: ET.Element, model, base_step_s: float) -> None:
    """The stop time, and libcosim's fixed-step algorithm at the base step."""
    experiment = ET.SubElement(
        root,
        q(NS_SSD, "DefaultExperiment"),
        {"startTime": "0.0", "stopTime": repr(float(model.stop_time))},
    )
    annotation = ET.SubElement(
        ET.SubElement(experiment, q(NS_SSD, "Annotations")),
        q(NS_SSC, "Annotation"),
        {"type": OSP_ANNOTATION},
    )
    ET.SubElement(
        ET.SubElement(annotation, q(NS_OSP, "Algorithm")),
        q(NS_OSP, "FixedStepAlgorithm"),
        {"baseStepSize": repr(base_step_s)},
    )


def system_structure(system, fmu_names: dict[str, str]) -> tuple[bytes, dict[str, bytes]]:
    """(SystemStructure.ssd, {resources/<instance>.ssv: parameter set}) of a checked system."""
    model = system.scenario.model
    base_step_s = system.base_ns / 1e9
    root = ET.Element(
        q(NS_SSD, "SystemStructureDescription"),
        {"version": "1.0", "name": model.name, "generationTool": "robot-cosim"},
    )
    ssd_system = ET.SubElement(root, q(NS_SSD, "System"), {"name": model.name})
    if model.description:
        ssd_system.set("description", model.description)
    elements = ET.SubElement(ssd_system, q(NS_SSD, "Elements"))
    connected = {(link.src_unit, link.src_var) for link in system.links} | {
        (link.dst_unit, link.dst_var) for link in system.links
    }
    parameter_sets = {}
    for instance in model.units:
        desc = system.descriptions[instance]
        component = ET.SubElement(
            elements,
            q(NS_SSD, "Component"),
            {
                "name": instance,
                "type": FMU_TYPE,
                "source": f"resources/{fmu_names[instance]}",
                "implementation": "CoSimulation",
            },
        )
        values = {**system.parameters[instance], **system.input_values[instance]}
        _connectors(component, desc, values, {var for unit, var in connected if unit == instance})
        if values:
            source = f"resources/{instance}.ssv"
            parameter_sets[source] = _parameter_set(instance, values, desc)
            bindings = ET.SubElement(component, q(NS_SSD, "ParameterBindings"))
            ET.SubElement(
                bindings,
                q(NS_SSD, "ParameterBinding"),
                {"type": PARAMETER_SET_TYPE, "source": source},
            )
    if system.links:
        connections = ET.SubElement(ssd_system, q(NS_SSD, "Connections"))
        for link in system.links:
            ET.SubElement(
                connections,
                q(NS_SSD, "Connection"),
                {
                    "startElement": link.src_unit,
                    "startConnector": link.src_var,
                    "endElement": link.dst_unit,
                    "endConnector": link.dst_var,
                },
            )
    _system_annotations(
        ssd_system,
        model,
        base_step_s,
        {instance: beyond_ssv(system, instance) for instance in model.units},
    )
    _enumerations(root, system)
    _units(root, system)
    _default_experiment(root, model, base_step_s)
    return xml_bytes(root), parameter_sets


def export_ssp(system, output: str | Path) -> Path:
    """Write the SSP archive of a checked system (:func:`master.system.require_system`)."""
    import zipfile

    output = Path(output)
    fmu_names = _fmu_names(system)
    ssd, parameter_sets = system_structure(system, fmu_names)
    output.parent.mkdir(parents=True, exist_ok=True)
    partial = output.with_name(output.name + ".part")
    try:
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as archive:
            archive.writestr(SSD_NAME, ssd)
            for source, data in parameter_sets.items():
                archive.writestr(source, data)
            written = set()
            for instance, name in fmu_names.items():
                if name not in written:
                    archive.write(system.descriptions[instance].path, f"resources/{name}")
                    written.add(name)
        partial.replace(output)
    finally:
        partial.unlink(missing_ok=True)
    return output
