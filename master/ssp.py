"""SSP 1.0 (System Structure and Parameterization): a scenario out as an ``.ssp`` archive, and
an ``.ssp`` archive back in as a scenario.

The archive (SSP 1.0, chapter 3) holds ``SystemStructure.ssd`` at its root and the FMUs and
parameter sets in ``resources/``:

- one ``ssd:Component`` per unit instance, in the scenario's order, its ``source`` the FMU in
  ``resources/``; its ``ssd:Connectors`` are the FMU's inputs and outputs and the parameters
  the scenario gives values, each with its type (``ssc:Real unit=...``, ``ssc:Integer``, ...);
- the values of the scenario's parameters and constant inputs as a parameter set per
  component, ``resources/<instance>.ssv`` (``ssv:ParameterSet``), bound by
  ``ssd:ParameterBinding``;
- every connection, scalar by scalar (the ones ``auto_connect`` made included), as
  ``ssd:Connection``; the units of measure as ``ssd:Units``; the stop time as
  ``ssd:DefaultExperiment``;
- what SSP 1.0 has no element for - each unit's communication step and decimation (every unit
  key but ``fmu``, ``parameters`` and ``inputs``), the base step (every top-level key SSP does
  not hold), the events and the viewer - in ``ssc:Annotation`` elements of type
  ``org.robot-cosim.scenario`` (namespace :data:`NS_COSIM`), values as JSON text.

:func:`translate` reads such an archive back into the scenario file the master runs (it is the
YAML a scenario file would be), so ``cosim run system.ssp`` and ``cosim validate system.ssp``
are the scenario's run and checks.
"""

from __future__ import annotations

import atexit
import io
import json
import shutil
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from support.yamlsource import Problem

NS_SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
NS_SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
NS_SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
NS_COSIM = "https://github.com/robot-cosim/ssp/1.0"
ANNOTATION = "org.robot-cosim.scenario"
FMU_TYPE = "application/x-fmu-sharedlibrary"
SSD_NAME = "SystemStructure.ssd"
for _prefix, _uri in (("ssd", NS_SSD), ("ssc", NS_SSC), ("ssv", NS_SSV), ("cosim", NS_COSIM)):
    ET.register_namespace(_prefix, _uri)

# the scenario keys that SSP elements hold; every other key goes into the annotations
IN_SSP_UNIT = {"fmu", "parameters", "inputs"}
IN_SSP_SCENARIO = {"name", "description", "stop_time", "units", "connections", "auto_connect",
                   "events", "viewer"}
_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")
_BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


class SspError(ValueError):
    """An SSP archive that cannot be read as a scenario; ``problems`` lists every one."""

    def __init__(self, problems: list[Problem]):
        self.problems = problems
        super().__init__("\n".join(str(p) for p in problems))


def _q(ns: str, tag: str) -> str:
    return f"{{{ns}}}{tag}"


def _text(value) -> str:
    """An attribute value of xs:double / xs:int / xs:boolean / xs:string."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value) if isinstance(value, float) else str(value)


# ---- out: a system -> an archive --------------------------------------------------------------

def _annotation(parent: ET.Element, tag: str, values: dict) -> ET.Element:
    """``ssd:Annotations/ssc:Annotation[type=ANNOTATION]/cosim:<tag>`` with JSON attributes."""
    annotations = ET.SubElement(parent, _q(NS_SSD, "Annotations"))
    annotation = ET.SubElement(annotations, _q(NS_SSC, "Annotation"), {"type": ANNOTATION})
    return ET.SubElement(annotation, _q(NS_COSIM, tag),
                         {k: json.dumps(v) for k, v in values.items() if v is not None})


def _declared_type(desc, name: str):
    """The FMU's declared type (fmpy SimpleType) of variable ``name``, or None."""
    variable = next((v for v in desc.md.modelVariables if v.name == name), None)
    return variable.declaredType if variable is not None else None


def _connector_type(parent: ET.Element, variable, desc) -> None:
    type_ = variable.type if variable.type in _TYPES else "Real"
    attrs = {}
    if type_ == "Real" and variable.unit:
        attrs["unit"] = variable.unit
    if type_ == "Enumeration":  # names an ssd:Enumerations entry (see _enumerations)
        declared = _declared_type(desc, variable.name)
        attrs["name"] = declared.name if declared is not None else variable.name
    ET.SubElement(parent, _q(NS_SSC, type_), attrs)


def _enumerations(root: ET.Element, system) -> None:
    """The FMUs' enumeration types that connectors name, with their items."""
    found = {}
    for desc in system.descriptions.values():
        for variable in desc.variables.values():
            declared = _declared_type(desc, variable.name) if variable.type == "Enumeration" \
                else None
            if declared is not None and declared.items and declared.name not in found:
                found[declared.name] = declared.items
    if not found:
        return
    enumerations = ET.SubElement(root, _q(NS_SSD, "Enumerations"))
    for name, items in found.items():
        enumeration = ET.SubElement(enumerations, _q(NS_SSC, "Enumeration"), {"name": name})
        for item in items:
            ET.SubElement(enumeration, _q(NS_SSC, "Item"),
                          {"name": item.name, "value": str(int(item.value))})


def _parameter_set(instance: str, values: dict, desc) -> bytes:
    root = ET.Element(_q(NS_SSV, "ParameterSet"), {"version": "1.0", "name": instance})
    parameters = ET.SubElement(root, _q(NS_SSV, "Parameters"))
    for name, value in values.items():
        variable = desc.variables[name]
        element = ET.SubElement(parameters, _q(NS_SSV, "Parameter"), {"name": name})
        type_ = variable.type if variable.type in _TYPES else "Real"
        names = {v: item for item, v in variable.items}
        if type_ == "Real":
            value = float(value)
        elif type_ == "Enumeration" and not isinstance(value, str):  # by its item's name
            value, type_ = (names[value], type_) if value in names else (value, "Integer")
        ET.SubElement(element, _q(NS_SSV, type_), {"value": _text(value)})
    return _xml(root)


def _xml(root: ET.Element) -> bytes:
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
    used = {v.unit for d in system.descriptions.values() for v in d.variables.values()
            if v.unit}
    definitions = {}
    for desc in system.descriptions.values():
        for unit in desc.md.unitDefinitions:
            if unit.name in used and unit.name not in definitions:
                definitions[unit.name] = unit.baseUnit
    if not definitions:
        return
    units = ET.SubElement(root, _q(NS_SSD, "Units"))
    for name, base in definitions.items():
        unit = ET.SubElement(units, _q(NS_SSC, "Unit"), {"name": name})
        attrs = {}
        if base is not None:
            attrs = {k: str(getattr(base, k)) for k in _BASE_UNITS if getattr(base, k, 0)}
            if getattr(base, "factor", 1.0) != 1.0:
                attrs["factor"] = repr(float(base.factor))
            if getattr(base, "offset", 0.0) != 0.0:
                attrs["offset"] = repr(float(base.offset))
        ET.SubElement(unit, _q(NS_SSC, "BaseUnit"), attrs)


def system_structure(system, fmu_names: dict[str, str]) -> tuple[bytes, dict[str, bytes]]:
    """(SystemStructure.ssd, {resources/<instance>.ssv: parameter set}) of a checked system."""
    model = system.scenario.model
    root = ET.Element(_q(NS_SSD, "SystemStructureDescription"),
                      {"version": "1.0", "name": model.name, "generationTool": "robot-cosim"})
    ssd_system = ET.SubElement(root, _q(NS_SSD, "System"), {"name": model.name})
    if model.description:
        ssd_system.set("description", model.description)
    elements = ET.SubElement(ssd_system, _q(NS_SSD, "Elements"))
    parameter_sets = {}
    for instance, unit in model.units.items():
        desc = system.descriptions[instance]
        component = ET.SubElement(elements, _q(NS_SSD, "Component"), {
            "name": instance, "type": FMU_TYPE,
            "source": f"resources/{fmu_names[instance]}", "implementation": "CoSimulation"})
        values = {**system.parameters[instance], **system.input_values[instance]}
        connectors = ET.SubElement(component, _q(NS_SSD, "Connectors"))
        for variable in desc.variables.values():
            if variable.causality in ("input", "output") or (
                    variable.causality == "parameter" and variable.name in values):
                connector = ET.SubElement(connectors, _q(NS_SSD, "Connector"),
                                          {"name": variable.name, "kind": variable.causality})
                _connector_type(connector, variable, desc)
        if not len(connectors):
            component.remove(connectors)
        if values:
            source = f"resources/{instance}.ssv"
            parameter_sets[source] = _parameter_set(instance, values, desc)
            bindings = ET.SubElement(component, _q(NS_SSD, "ParameterBindings"))
            ET.SubElement(bindings, _q(NS_SSD, "ParameterBinding"), {"source": source})
        _annotation(component, "Unit", unit.model_dump(exclude=IN_SSP_UNIT))
    if system.links:
        connections = ET.SubElement(ssd_system, _q(NS_SSD, "Connections"))
        for link in system.links:
            ET.SubElement(connections, _q(NS_SSD, "Connection"), {
                "startElement": link.src_unit, "startConnector": link.src_var,
                "endElement": link.dst_unit, "endConnector": link.dst_var})
    scenario = _annotation(ssd_system, "Scenario", model.model_dump(exclude=IN_SSP_SCENARIO))
    for event in model.events:
        ET.SubElement(scenario, _q(NS_COSIM, "Event"),
                      {k: json.dumps(v) for k, v in event.model_dump().items()})
    several = isinstance(model.viewer, list)  # one Viewer per arm, numbered
    for i, viewer in enumerate(model.viewers):
        ET.SubElement(scenario, _q(NS_COSIM, "Viewer"),
                      {**{k: json.dumps(v) for k, v in viewer.model_dump().items()},
                       **({"index": str(i)} if several else {})})
    _enumerations(root, system)
    _units(root, system)
    ET.SubElement(root, _q(NS_SSD, "DefaultExperiment"),
                  {"startTime": "0.0", "stopTime": repr(float(model.stop_time))})
    return _xml(root), parameter_sets


def export_ssp(system, output: str | Path) -> Path:
    """Write the SSP archive of a checked system (:func:`master.system.require_system`)."""
    output = Path(output)
    fmu_names = _fmu_names(system)
    ssd, parameter_sets = system_structure(system, fmu_names)
    output.parent.mkdir(parents=True, exist_ok=True)
    partial = output.with_name(output.name + ".part")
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
    return output


# ---- in: an archive -> a scenario -----------------------------------------------------------

class _Reader:
    def __init__(self, archive: Path):
        self.archive = archive
        self.problems: list[Problem] = []

    def problem(self, where: str, message: str) -> None:
        self.problems.append(Problem(f"{self.archive}:{where}", None, "", message))

    def parse(self, zf: zipfile.ZipFile, name: str) -> ET.Element | None:
        try:
            return ET.fromstring(zf.read(name))
        except KeyError:
            self.problem(name, "no such file in the archive")
        except ET.ParseError as exc:
            self.problem(f"{name}:{exc.position[0]}", f"not well-formed XML: {exc}")
        return None


def _cosim(element: ET.Element, tag: str) -> dict:
    """The JSON attributes of this element's robot-cosim annotation ``tag`` ({} if none)."""
    path = f"{{{NS_SSD}}}Annotations/{{{NS_SSC}}}Annotation[@type='{ANNOTATION}']/" \
           f"{{{NS_COSIM}}}{tag}"
    found = element.find(path)
    return {} if found is None else {k: json.loads(v) for k, v in found.attrib.items()}


def _value(element: ET.Element):
    """An ssv:Parameter's value, typed."""
    for type_ in _TYPES:
        typed = element.find(_q(NS_SSV, type_))
        if typed is not None:
            text = typed.get("value", "")
            return {"Real": float, "Integer": int, "Boolean": lambda s: s in ("true", "1"),
                    "String": str, "Enumeration": str}[type_](text)
    raise ValueError("expected a Real, Integer, Boolean, String or Enumeration value")


def _component(reader: _Reader, zf, component: ET.Element, driven: set) -> tuple[str, dict]:
    name = component.get("name", "")
    where = f"{SSD_NAME}: Component {name!r}"
    unit = {"fmu": component.get("source", "")}
    unit.update(_cosim(component, "Unit"))
    if component.get("implementation", "any") == "ModelExchange" or \
            component.get("type", FMU_TYPE) != FMU_TYPE:
        reader.problem(where, f"expected an FMU for Co-Simulation (type {FMU_TYPE}), got "
                       f"type {component.get('type')!r}, implementation "
                       f"{component.get('implementation')!r}")
    kinds = {c.get("name"): c.get("kind") for c in
             component.iterfind(f"{{{NS_SSD}}}Connectors/{{{NS_SSD}}}Connector")}
    parameters, inputs = {}, {}
    for binding in component.iterfind(f"{{{NS_SSD}}}ParameterBindings/"
                                      f"{{{NS_SSD}}}ParameterBinding"):
        source = binding.get("source")
        if source is None:
            reader.problem(where, "a ParameterBinding without a source (inline values are not "
                           "supported)")
            continue
        parameter_set = reader.parse(zf, source)
        if parameter_set is None:
            continue
        for parameter in parameter_set.iterfind(f"{{{NS_SSV}}}Parameters/"
                                                f"{{{NS_SSV}}}Parameter"):
            key = binding.get("prefix", "") + parameter.get("name", "")
            try:
                value = _value(parameter)
            except ValueError as exc:
                reader.problem(f"{source}: Parameter {key!r}", str(exc))
                continue
            if kinds.get(key) == "input" and (name, key) not in driven:
                inputs[key] = value
            else:
                parameters[key] = value
    if parameters:
        unit["parameters"] = parameters
    if inputs:
        unit["inputs"] = inputs
    return name, unit


def scenario_data(archive: Path, zf: zipfile.ZipFile) -> tuple[dict, list[Problem]]:
    """The scenario (as the YAML's plain data) that an SSP archive describes."""
    reader = _Reader(archive)
    root = reader.parse(zf, SSD_NAME)
    if root is None:
        return {}, reader.problems
    if root.tag != _q(NS_SSD, "SystemStructureDescription") or \
            not root.get("version", "").startswith("1."):
        reader.problem(SSD_NAME, f"expected an SSP 1.0 SystemStructureDescription "
                       f"(namespace {NS_SSD}, version 1.x), got {root.tag} version "
                       f"{root.get('version')}")
        return {}, reader.problems
    system = root.find(_q(NS_SSD, "System"))
    experiment = root.find(_q(NS_SSD, "DefaultExperiment"))
    data = {"name": root.get("name", "")}
    if system is not None and system.get("description"):
        data["description"] = system.get("description")
    if experiment is None or experiment.get("stopTime") is None:
        reader.problem(SSD_NAME, "no DefaultExperiment stopTime (the run's stop time)")
    else:
        data["stop_time"] = float(experiment.get("stopTime"))
    if system is None:
        reader.problem(SSD_NAME, "no System")
        return data, reader.problems
    annotation = _cosim(system, "Scenario")
    data.update({k: v for k, v in annotation.items() if v is not None})
    connections = [(c.get("startElement"), c.get("startConnector"), c.get("endElement"),
                    c.get("endConnector")) for c in
                   system.iterfind(f"{{{NS_SSD}}}Connections/{{{NS_SSD}}}Connection")]
    driven = {(c[2], c[3]) for c in connections}
    data["units"] = dict(_component(reader, zf, c, driven) for c in
                         system.iterfind(f"{{{NS_SSD}}}Elements/{{{NS_SSD}}}Component"))
    for tag in ("System", "SignalDictionaryReference"):
        for nested in system.iterfind(f"{{{NS_SSD}}}Elements/{{{NS_SSD}}}{tag}"):
            reader.problem(f"{SSD_NAME}: {tag} {nested.get('name')!r}", f"a {tag} inside the "
                           "System is not supported (expected Components only)")
    for a, b, c, d in connections:
        if not (a and c):
            reader.problem(f"{SSD_NAME}: Connection {a}.{b} -> {c}.{d}", "a connection to a "
                           "connector of the System itself is not supported (expected "
                           "startElement and endElement)")
    data["connections"] = [f"{a}.{b} -> {c}.{d}" for a, b, c, d in connections]
    data["auto_connect"] = False  # the archive lists every connection
    scenario = system.find(f"{{{NS_SSD}}}Annotations/{{{NS_SSC}}}Annotation"
                           f"[@type='{ANNOTATION}']/{{{NS_COSIM}}}Scenario")
    if scenario is not None:
        events = [{k: json.loads(v) for k, v in e.attrib.items()}
                  for e in scenario.iterfind(_q(NS_COSIM, "Event"))]
        if events:
            data["events"] = events
        viewers = [{k: json.loads(v) for k, v in viewer.attrib.items()}
                   for viewer in scenario.iterfind(_q(NS_COSIM, "Viewer"))]
        if viewers and "index" in viewers[0]:  # a list of viewers, one per arm
            data["viewer"] = [{k: v for k, v in viewer.items() if k != "index"}
                              for viewer in sorted(viewers, key=lambda v: v["index"])]
        elif viewers:
            data["viewer"] = viewers[0]
    return data, reader.problems


def _default_steps(archive: Path, folder: Path, units: dict) -> None:
    """A component without the annotation's step (an archive another tool wrote) steps at
    its FMU's DefaultExperiment stepSize; SspError when it declares none."""
    from master.fmu import FmuDescription, FmuLoadError

    problems = []
    for name, unit in units.items():
        if "step" in unit:
            continue
        try:
            step = FmuDescription(folder / unit["fmu"], runnable=False).default_step
        except FmuLoadError as exc:
            step, reason = None, str(exc)
        else:
            reason = "its FMU declares no DefaultExperiment stepSize"
        if step:
            unit["step"] = step
        else:
            problems.append(Problem(f"{archive}:{SSD_NAME}: Component {name!r}", None, "",
                                    f"no communication step: neither the {ANNOTATION} "
                                    f"annotation gives one nor {reason}"))
    if problems:
        raise SspError(problems)


def translate(archive: str | Path) -> Path:
    """Unpack an SSP archive into a temporary folder (removed when the process ends) and write
    the scenario file it describes there, ``scenario.yaml``, with the FMUs in ``resources/``
    beside it; returns its path. SspError with every problem of the archive."""
    from ruamel.yaml import YAML

    archive = Path(archive)
    try:
        with zipfile.ZipFile(archive) as zf:
            data, problems = scenario_data(archive, zf)
            if problems:
                raise SspError(problems)
            folder = Path(tempfile.mkdtemp(prefix=f"cosim_ssp_{archive.stem}_"))
            atexit.register(shutil.rmtree, folder, True)
            zf.extractall(folder)
    except (zipfile.BadZipFile, OSError) as exc:
        raise SspError([Problem(str(archive), None, "", f"not a readable SSP archive "
                                     f"(a zip file): {exc}")]) from None
    _default_steps(archive, folder, data["units"])
    text = io.StringIO()
    yaml = YAML()
    yaml.default_flow_style = None
    yaml.width = 100
    text.write(f"# translated from the SSP archive {archive.resolve()}\n")
    yaml.dump(data, text)
    path = folder / "scenario.yaml"
    path.write_text(text.getvalue())
    return path
