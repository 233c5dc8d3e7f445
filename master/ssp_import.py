"""An SSP 1.0 archive in as a scenario: :func:`translate` checks the archive, unpacks the FMUs
its SSD references into a temporary folder (master/ssp_archive.py) and writes there the
scenario file it describes, ``scenario.yaml``, which ``cosim run`` and ``cosim validate`` then
take. Every problem names the archive, the entry (.ssd/.ssv), the line and the element; so do
the problems the scenario's checks find later (:class:`SourceMap`).

Values are read by their SSP types (xs:double, xs:int, xs:boolean); the robot-cosim annotation
holds JSON. Archives this project wrote before keep working: a unit's annotation may also sit
in its Component (where OMSimulator refuses it, so the export no longer puts it there).
"""

from __future__ import annotations

import io
import json
import re
from dataclasses import dataclass
from pathlib import Path

from master.ssp_archive import Archive, Document, member_name, new_folder
from master.ssp_names import (
    ANNOTATION,
    FMU_TYPE,
    NS_COSIM,
    NS_SSC,
    NS_SSD,
    NS_SSV,
    PARAMETER_SET_TYPE,
    SSD_NAME,
    TYPES,
    SspError,
    q,
)
from support.yamlsource import Problem

# XML Schema's digits are ASCII ones (\d would take any Unicode digit, which int() reads too)
_DOUBLE = re.compile(r"[+-]?([0-9]+(\.[0-9]*)?|\.[0-9]+)([eE][+-]?[0-9]+)?|-?INF|NaN")
_INT = re.compile(r"[+-]?[0-9]{1,10}")
_BOOLEAN = {"true": True, "1": True, "false": False, "0": False}
MAX_JSON_DEPTH = 16  # the deepest the annotation's values go is 3 (a viewer's frames)


def parse_double(text: str | None) -> float:
    """An xs:double; ValueError saying what was expected."""
    text = (text or "").strip()
    if not _DOUBLE.fullmatch(text):
        raise ValueError(f"expected a number (xs:double), got {text!r}")
    return float(text.replace("INF", "inf"))


def typed_value(type_: str, text: str | None):
    """An SSV value of type ``type_`` from its text; ValueError saying what was expected."""
    if text is None:
        raise ValueError("no value attribute")
    if type_ == "Real":
        return parse_double(text)
    if type_ == "Integer":
        if not _INT.fullmatch(text.strip()) or not -(2**31) <= int(text) < 2**31:
            raise ValueError(f"expected a 32-bit integer (xs:int), got {text!r}")
        return int(text)
    if type_ == "Boolean":
        if text.strip() not in _BOOLEAN:
            raise ValueError(f"expected true, false, 1 or 0 (xs:boolean), got {text!r}")
        return _BOOLEAN[text.strip()]
    return text  # String, an Enumeration's item name, or a Binary's hexadecimal text


def _depth(value) -> int:
    deepest, todo = 0, [(value, 1)]
    while todo:
        node, depth = todo.pop()
        deepest = max(deepest, depth)
        if isinstance(node, dict):
            todo.extend((v, depth + 1) for v in node.values())
        elif isinstance(node, list):
            todo.extend((v, depth + 1) for v in node)
    return deepest


def json_value(text: str):
    """An annotation attribute's JSON value; ValueError saying what is wrong."""
    try:
        value = json.loads(text)
    except (ValueError, RecursionError) as exc:
        raise ValueError(f"expected a JSON value, got {text[:60]!r} ({exc})") from None
    if _depth(value) > MAX_JSON_DEPTH:
        raise ValueError(f"a JSON value nested deeper than {MAX_JSON_DEPTH} levels")
    try:
        json.dumps(value, ensure_ascii=False).encode("utf-8")
    except UnicodeEncodeError:
        raise ValueError("a JSON value with text that is not valid Unicode") from None
    return value


class SourceMap:
    """Where each key of the translated scenario comes from in the archive: a problem the
    scenario's checks find (file scenario.yaml, a dotted key) is said at that place."""

    def __init__(self, archive: Path):
        self.archive = archive
        self.folder: Path | None = None  # where the archive is unpacked
        self.places: dict[str, tuple[str, int | None, str]] = {}

    def add(self, key: str, entry: str, line: int | None, label: str) -> None:
        self.places[key] = (f"{self.archive}:{entry}", line, label)

    def __call__(self, key: str) -> tuple[str, int | None, str]:
        """(file, line, element) of a dotted key: its own place or its nearest parent's."""
        found = key
        while found not in self.places:
            cut = max(found.rfind("."), found.rfind("["))
            if cut <= 0:
                return f"{self.archive}:{SSD_NAME}", None, key
            found = found[:cut]
        file, line, label = self.places[found]
        rest = key[len(found) :].lstrip(".")
        return file, line, f"{label} ({rest})" if rest else label

    def message(self, text: str) -> str:
        """A message with the unpacked files named as the archive's entries."""
        if self.folder is None:
            return text
        return text.replace(f"{self.folder}/", f"{self.archive}:")

    def relocate(self, problem: Problem, scenario_file: Path) -> Problem:
        if problem.file != str(scenario_file):
            return problem
        return Problem(*self(problem.key), self.message(problem.message))


@dataclass
class Translation:
    path: Path  # the scenario file in the temporary folder
    origin: SourceMap


class _Reader:
    def __init__(self, archive: Archive):
        self.archive = archive
        self.problems: list[Problem] = []
        self.places = SourceMap(archive.path)

    def problem(self, doc: Document | str, element, label: str, message: str) -> None:
        name = doc if isinstance(doc, str) else doc.name
        line = None if isinstance(doc, str) or element is None else doc.line(element)
        self.problems.append(Problem(f"{self.archive.path}:{name}", line, label, message))

    def place(self, key: str, doc: Document, element, label: str) -> None:
        self.places.add(key, doc.name, doc.line(element), label)

    def document(
        self, name: str, where: Document | None = None, element=None, label: str = ""
    ) -> Document | None:
        try:
            return self.archive.document(name)
        except ValueError as exc:
            line, _, reason = str(exc).partition(": ")
            if line.isdigit():
                self.problems.append(
                    Problem(f"{self.archive.path}:{name}", int(line), "document", reason)
                )
            elif where is not None:
                self.problem(where, element, label, f"{name}: {exc}")
            else:
                self.problem(name, None, "document", str(exc))
        return None

    def member(self, doc: Document, element, attribute: str, label: str) -> str | None:
        """The archive entry that ``element``'s attribute names (a problem when none)."""
        reference = element.get(attribute)
        if not reference:
            self.problem(
                doc,
                element,
                f"{label} @{attribute}",
                "missing: expected the path of a file inside the archive",
            )
            return None
        name, why = member_name(reference)
        if name is not None and name not in self.archive.infos:
            why = f"no file {name!r} in the archive (sources must be inside it)"
        if why:
            self.problem(doc, element, f"{label} @{attribute}", why)
            return None
        return name

    def json_attributes(
        self, doc: Document, element, label: str, key: str = "", skip: tuple = ()
    ) -> dict:
        values = {}
        for name, text in element.attrib.items():
            if name in skip:
                continue
            try:
                values[name] = json_value(text)
            except ValueError as exc:
                self.problem(doc, element, f"{label} @{name}", str(exc))
                continue
            if key:
                self.place(
                    f"{key}.{name}" if key != "." else name, doc, element, f"{label} @{name}"
                )
        return values


def _annotation(element, tag: str):
    """``element``'s robot-cosim annotation child ``tag`` (any position among annotations)."""
    return element.find(
        f"{q(NS_SSD, 'Annotations')}/{q(NS_SSC, 'Annotation')}"
        f"[@type='{ANNOTATION}']/{q(NS_COSIM, tag)}"
    )


def _parameter(r: _Reader, doc: Document, parameter, label: str):
    typed = [child for child in parameter if child.tag in {q(NS_SSV, t) for t in TYPES}]
    if len(typed) != 1:
        r.problem(
            doc,
            parameter,
            label,
            "expected one value: ssv:Real, ssv:Integer, "
            "ssv:Boolean, ssv:String, ssv:Enumeration or ssv:Binary",
        )
        return None
    type_ = typed[0].tag.split("}")[1]
    try:
        return typed_value(type_, typed[0].get("value"))
    except ValueError as exc:
        r.problem(doc, typed[0], f"{label} ssv:{type_} @value", str(exc))
        return None


def _parameter_set(r: _Reader, doc: Document, binding, label: str):
    """(the document, the ssv:ParameterSet element) a ParameterBinding binds, or None."""
    if binding.get("type", PARAMETER_SET_TYPE) != PARAMETER_SET_TYPE:
        r.problem(
            doc,
            binding,
            f"{label} @type",
            f"expected {PARAMETER_SET_TYPE}, got {binding.get('type')!r}",
        )
        return None
    if binding.find(q(NS_SSD, "ParameterMapping")) is not None:
        r.problem(
            doc,
            binding,
            label,
            "a ParameterMapping is not supported (expected the parameter set's names as they are)",
        )
        return None
    if binding.get("sourceBase", "SSD") != "SSD":
        r.problem(
            doc,
            binding,
            f"{label} @sourceBase",
            "expected SSD (a source inside the component is not supported)",
        )
        return None
    if binding.get("source") is None:  # the values inline
        found = binding.find(f"{q(NS_SSD, 'ParameterValues')}/{q(NS_SSV, 'ParameterSet')}")
        if found is None:
            r.problem(doc, binding, label, "expected a source or inline ParameterValues")
            return None
        return doc, found
    name = r.member(doc, binding, "source", label)
    parameter_set = r.document(name, doc, binding, f"{label} @source") if name else None
    if parameter_set is None:
        return None
    if parameter_set.root.tag != q(NS_SSV, "ParameterSet"):
        r.problem(
            parameter_set,
            parameter_set.root,
            "document",
            f"expected an ssv:ParameterSet (namespace {NS_SSV}), got {parameter_set.root.tag}",
        )
        return None
    return parameter_set, parameter_set.root


def _bindings(
    r: _Reader, doc: Document, component, name: str, driven: set, kinds: dict, unit: dict
) -> None:
    key = f"units.{name}"
    for binding in component.iterfind(
        f"{q(NS_SSD, 'ParameterBindings')}/{q(NS_SSD, 'ParameterBinding')}"
    ):
        found = _parameter_set(r, doc, binding, f"Component {name!r} ParameterBinding")
        if found is None:
            continue
        ssv, parameter_set = found
        for parameter in parameter_set.iterfind(
            f"{q(NS_SSV, 'Parameters')}/{q(NS_SSV, 'Parameter')}"
        ):
            label = f"Parameter {parameter.get('name')!r}"
            if not parameter.get("name"):
                r.problem(ssv, parameter, label, "missing name")
                continue
            value = _parameter(r, ssv, parameter, label)
            if value is None:
                continue
            scalar = binding.get("prefix", "") + parameter.get("name")
            kind = (
                "inputs"
                if kinds.get(scalar) == "input" and (name, scalar) not in driven
                else "parameters"
            )
            unit.setdefault(kind, {})[scalar] = value
            r.place(f"{key}.{kind}.{scalar}", ssv, parameter, label)


def _component(r: _Reader, doc: Document, component, driven: set, annotated: dict):
    name = component.get("name", "")
    label = f"Component {name!r}"
    key = f"units.{name}"
    r.place(key, doc, component, label)
    if (
        component.get("implementation", "any") == "ModelExchange"
        or component.get("type", FMU_TYPE) != FMU_TYPE
    ):
        r.problem(
            doc,
            component,
            label,
            f"expected an FMU for Co-Simulation (type {FMU_TYPE}),"
            f" got type {component.get('type')!r}, implementation "
            f"{component.get('implementation')!r}",
        )
    unit = {"fmu": r.member(doc, component, "source", label)}
    r.place(f"{key}.fmu", doc, component, f"{label} @source")
    legacy = _annotation(component, "Unit")  # archives written before the move
    if legacy is not None:
        unit.update(r.json_attributes(doc, legacy, f"{label} cosim:Unit", key))
    if name in annotated:
        element = annotated[name]
        unit.update(r.json_attributes(doc, element, f"cosim:Unit {name!r}", key, skip=("name",)))
    beyond = unit.pop("values", None)  # what SSP 1.0 cannot hold (FMI 3.0's big integers)
    kinds = {
        c.get("name"): c.get("kind")
        for c in component.iterfind(f"{q(NS_SSD, 'Connectors')}/{q(NS_SSD, 'Connector')}")
    }
    _bindings(r, doc, component, name, driven, kinds, unit)
    if isinstance(beyond, dict):
        unit.setdefault("parameters", {}).update(beyond)
    elif beyond is not None:
        r.problem(
            doc,
            annotated.get(name),
            f"cosim:Unit {name!r} @values",
            "expected a JSON object of variable names and values",
        )
    return name, unit


def _connections(r: _Reader, doc: Document, system) -> list[tuple[str, str, str, str]]:
    out = []
    element = system.find(q(NS_SSD, "Connections"))
    r.place("connections", doc, element if element is not None else system, "Connections")
    for i, c in enumerate(system.iterfind(f"{q(NS_SSD, 'Connections')}/{q(NS_SSD, 'Connection')}")):
        a, b, d, e = (
            c.get(k) or "" for k in ("startElement", "startConnector", "endElement", "endConnector")
        )
        label = f"Connection {a}.{b} -> {d}.{e}"
        if not (a and d):
            r.problem(
                doc,
                c,
                label,
                "a connection to a connector of the System itself is not "
                "supported (expected startElement and endElement)",
            )
        r.place(f"connections[{i}]", doc, c, label)
        out.append((a, b, d, e))
    return out


def _experiment(r: _Reader, doc: Document, root, data: dict) -> None:
    experiment = root.find(q(NS_SSD, "DefaultExperiment"))
    if experiment is None or experiment.get("stopTime") is None:
        r.problem(
            doc,
            experiment if experiment is not None else root,
            "DefaultExperiment",
            "no DefaultExperiment stopTime (the run's stop time)",
        )
        return
    r.place("stop_time", doc, experiment, "DefaultExperiment @stopTime")
    try:
        data["stop_time"] = parse_double(experiment.get("stopTime"))
    except ValueError as exc:
        r.problem(doc, experiment, "DefaultExperiment @stopTime", str(exc))
    try:
        start = parse_double(experiment.get("startTime", "0"))
    except ValueError as exc:
        r.problem(doc, experiment, "DefaultExperiment @startTime", str(exc))
        return
    if start != 0.0:
        r.problem(
            doc,
            experiment,
            "DefaultExperiment @startTime",
            f"expected 0 (runs start at t = 0), got {start!r}",
        )


def _scenario_annotation(r: _Reader, doc: Document, system, data: dict) -> dict:
    """The system's robot-cosim annotation into ``data``; its cosim:Unit elements by name."""
    scenario = _annotation(system, "Scenario")
    if scenario is None:
        return {}
    values = r.json_attributes(doc, scenario, "cosim:Scenario", ".")
    data.update({k: v for k, v in values.items() if v is not None})
    events = []
    for i, event in enumerate(scenario.iterfind(q(NS_COSIM, "Event"))):
        events.append(r.json_attributes(doc, event, f"cosim:Event #{i + 1}"))
        r.place(f"events[{i}]", doc, event, f"cosim:Event #{i + 1}")
    if events:
        data["events"] = events
    viewers = list(scenario.iterfind(q(NS_COSIM, "Viewer")))
    if viewers and viewers[0].get("index") is not None:  # a list of viewers, one per arm
        ordered = sorted(viewers, key=lambda v: v.get("index", ""))
        data["viewer"] = [
            r.json_attributes(doc, v, "cosim:Viewer", skip=("index",)) for v in ordered
        ]
        for i, viewer in enumerate(ordered):
            r.place(f"viewer[{i}]", doc, viewer, f"cosim:Viewer #{i + 1}")
    elif viewers:
        data["viewer"] = r.json_attributes(doc, viewers[0], "cosim:Viewer")
        r.place("viewer", doc, viewers[0], "cosim:Viewer")
    units = {}
    for unit in scenario.iterfind(q(NS_COSIM, "Unit")):
        if unit.get("name") in units:
            r.problem(
                doc, unit, f"cosim:Unit {unit.get('name')!r}", "a second cosim:Unit of this name"
            )
        units[unit.get("name")] = unit
    return units


def _elements(r: _Reader, doc: Document, system, driven: set, annotated: dict) -> dict:
    units = {}
    elements = system.find(q(NS_SSD, "Elements"))
    for element in elements if elements is not None else ():
        tag = element.tag.split("}")[-1]
        if element.tag != q(NS_SSD, "Component"):
            r.problem(
                doc,
                element,
                f"{tag} {element.get('name')!r}",
                f"a {tag} inside the System is not supported (expected Components only)",
            )
            continue
        name, unit = _component(r, doc, element, driven, annotated)
        if name in units:
            r.problem(doc, element, f"Component {name!r}", "a second Component of this name")
        units[name] = unit
    return units


def scenario_data(archive: Archive) -> tuple[dict, list[Problem], SourceMap]:
    """The scenario (as the YAML's plain data) that an SSP archive describes, the problems
    found, and where each key comes from."""
    r = _Reader(archive)
    doc = r.document(SSD_NAME)
    if doc is None:
        return {}, r.problems, r.places
    root = doc.root
    if root.tag != q(NS_SSD, "SystemStructureDescription") or not root.get(
        "version", ""
    ).startswith("1."):
        r.problem(
            doc,
            root,
            "document",
            f"expected an SSP 1.0 SystemStructureDescription "
            f"(namespace {NS_SSD}, version 1.x), got {root.tag} version "
            f"{root.get('version')}",
        )
        return {}, r.problems, r.places
    data = {"name": root.get("name", "")}
    r.place("name", doc, root, "SystemStructureDescription @name")
    _experiment(r, doc, root, data)
    system = root.find(q(NS_SSD, "System"))
    if system is None:
        r.problem(doc, root, "document", "no System")
        return data, r.problems, r.places
    if system.get("description"):
        data["description"] = system.get("description")
        r.place("description", doc, system, "System @description")
    annotated = _scenario_annotation(r, doc, system, data)
    r.place("units", doc, system, f"System {system.get('name')!r}")
    connections = _connections(r, doc, system)
    driven = {(d, e) for _, _, d, e in connections}
    data["units"] = _elements(r, doc, system, driven, annotated)
    data["connections"] = [f"{a}.{b} -> {d}.{e}" for a, b, d, e in connections]
    data["auto_connect"] = False  # the archive lists every connection
    r.place("auto_connect", doc, system, f"System {system.get('name')!r}")
    return data, r.problems, r.places


def _default_steps(archive: Path, units: dict, places: SourceMap) -> None:
    """A component without the annotation's step (an archive another tool wrote) steps at
    its FMU's DefaultExperiment stepSize; SspError when it declares none."""
    from master.fmu import FmuDescription, FmuLoadError

    problems = []
    for name, unit in units.items():
        if "step" in unit:
            continue
        try:
            step = FmuDescription(Path(unit["fmu"]), runnable=False).default_step
        except FmuLoadError as exc:
            step, reason = None, places.message(str(exc))
        else:
            reason = "its FMU declares no DefaultExperiment stepSize"
        if step:
            unit["step"] = step
        else:
            file, line, label = places(f"units.{name}")
            problems.append(
                Problem(
                    file,
                    line,
                    label,
                    f"no communication step: neither the "
                    f"{ANNOTATION} annotation gives one nor {reason}",
                )
            )
    if problems:
        raise SspError(problems)


def _unpack(archive: Archive, units: dict, places: SourceMap) -> None:
    """Unpack the FMUs the components name (each once) into a new temporary folder; each
    unit's fmu becomes the unpacked file's path."""
    places.folder = folder = new_folder(archive.path)
    unpacked: dict[str, Path] = {}
    problems = []
    for name, unit in units.items():
        member = unit["fmu"]
        if member not in unpacked:
            try:
                unpacked[member] = archive.extract(member, folder)
            except ValueError as exc:
                problems.append(Problem(*places(f"units.{name}.fmu"), f"{member}: {exc}"))
                continue
        unit["fmu"] = str(unpacked[member])
    if problems:
        raise SspError(problems)


def translate(path: str | Path) -> Translation:
    """Check an SSP archive, unpack the FMUs it references into a temporary folder
    (master/ssp_archive.py says when it is removed) and write the scenario file it describes
    there, ``scenario.yaml``. SspError with every problem of the archive, found before
    anything is unpacked."""
    from ruamel.yaml import YAML

    path = Path(path)
    archive = Archive(path)
    try:
        data, problems, places = scenario_data(archive)
        if problems:
            raise SspError(problems)
        _unpack(archive, data["units"], places)
    finally:
        archive.close()
    _default_steps(path, data["units"], places)
    text = io.StringIO()
    yaml = YAML()
    yaml.default_flow_style = None
    yaml.width = 100
    text.write(f"# translated from the SSP archive {path.resolve()}\n")
    yaml.dump(data, text)
    scenario = places.folder / "scenario.yaml"
    scenario.write_text(text.getvalue(), encoding="utf-8")
    return Translation(scenario, places)
