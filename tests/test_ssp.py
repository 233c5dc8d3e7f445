"""SSP 1.0 out and in (master/ssp.py): the archive of every shipped scenario validates against
the SSP 1.0 XML schemas of the Modelica Association (tests/ssp1_schema, SSP 1.0.1, BSD 2-Clause)
and runs back to the same recorded messages as the scenario file."""

from __future__ import annotations

import zipfile
from pathlib import Path

import pytest
from lxml import etree
from mcap.reader import make_reader

from cosim.app.cli import main
from cosim.app.locations import SCENARIO_DIR
from master.run import run_scenario
from master.scenario import load_scenario
from master.ssp import NS_SSD, NS_SSV, export_ssp
from master.ssp_names import NS_OMS, NS_OSP
from master.system import require_system

SCHEMA_DIR = Path(__file__).resolve().parent / "ssp1_schema"
SCENARIOS = sorted(SCENARIO_DIR.glob("*.yaml"))


@pytest.fixture(scope="module")
def schemas():
    return {
        suffix: etree.XMLSchema(etree.parse(str(SCHEMA_DIR / name)))
        for suffix, name in (
            (".ssd", "SystemStructureDescription.xsd"),
            (".ssv", "SystemStructureParameterValues.xsd"),
        )
    }


def _export(scenario: Path, fmu_dir: Path, output: Path) -> Path:
    system = require_system(load_scenario(scenario), [fmu_dir])
    return export_ssp(system, output)


def _messages(mcap: Path) -> list[tuple]:
    with open(mcap, "rb") as f:
        return [
            (channel.topic, message.log_time, message.publish_time, message.data)
            for _, channel, message in make_reader(f).iter_messages()
        ]


def _stop_time(scenario: Path) -> float:
    """Short, but past every event (so that the events run too)."""
    events = [e.time for e in load_scenario(scenario).model.events]
    return max([0.03] + [t + 0.01 for t in events])


@pytest.mark.parametrize("scenario", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_exported_ssp_validates_and_runs_back_to_the_same_messages(
    scenario, fmu_dir, schemas, tmp_path
):
    archive = _export(scenario, fmu_dir, tmp_path / "system.ssp")
    with zipfile.ZipFile(archive) as zf:
        names = zf.namelist()
        assert "SystemStructure.ssd" in names
        documents = [n for n in names if n.endswith((".ssd", ".ssv"))]
        assert any(n.endswith(".ssv") for n in documents)
        for name in documents:
            document = etree.fromstring(zf.read(name))
            schema = schemas[Path(name).suffix]
            assert schema.validate(document), f"{name}: {schema.error_log}"
        ssd = etree.fromstring(zf.read("SystemStructure.ssd"))
        sources = ssd.xpath("//ssd:Component/@source", namespaces={"ssd": NS_SSD})
        assert sources and all(s in names for s in sources)  # the FMUs are in resources/
        assert all(s.startswith("resources/") for s in sources)
        bindings = ssd.xpath("//ssd:ParameterBinding/@source", namespaces={"ssd": NS_SSD})
        assert bindings and all(b in names for b in bindings)
        _assert_other_tools_read_it(ssd, load_scenario(scenario).model)
    stop = _stop_time(scenario)
    from_yaml, from_ssp = tmp_path / "yaml.mcap", tmp_path / "ssp.mcap"
    run_scenario(scenario, from_yaml, stop_time=stop, fmu_search=[fmu_dir], progress=False)
    run_scenario(archive, from_ssp, stop_time=stop, fmu_search=[], progress=False)
    expected = _messages(from_yaml)
    assert len(expected) > 10
    assert _messages(from_ssp) == expected


def _assert_other_tools_read_it(ssd, model) -> None:
    """What OMSimulator 3.0 and libcosim need beyond the schema (docs/ssp.md, "Other tools"):
    every ParameterBinding of the standard type; no annotations in a Component; the System's
    first annotation OMSimulator's fixed-step master at the base step, the DefaultExperiment's
    libcosim's fixed-step algorithm at the base step; no String connector."""
    from master.scenario import base_step_ns
    from master.ssp import NS_SSC

    ns = {"ssd": NS_SSD, "ssc": NS_SSC, "oms": NS_OMS, "osp": NS_OSP}
    assert set(ssd.xpath("//ssd:ParameterBinding/@type", namespaces=ns)) == {
        "application/x-ssp-parameter-set"
    }
    assert len(ssd.xpath("//ssd:ParameterBinding", namespaces=ns)) == len(
        ssd.xpath("//ssd:ParameterBinding[@type]", namespaces=ns)
    )
    assert ssd.xpath("//ssd:Component/ssd:Annotations", namespaces=ns) == []
    assert ssd.xpath("//ssd:Connector[ssc:String]", namespaces=ns) == []
    base_step = base_step_ns(model) / 1e9
    first = ssd.xpath("ssd:System/ssd:Annotations/ssc:Annotation[1]", namespaces=ns)[0]
    assert first.get("type") == "org.openmodelica"
    master = first.xpath(
        "oms:Annotations/oms:SimulationInformation/oms:FixedStepMaster", namespaces=ns
    )[0]
    assert master.get("description") == "oms-ma"
    assert float(master.get("stepSize")) == base_step
    assert [
        float(s)
        for s in ssd.xpath(
            "ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation[@type="
            "'com.opensimulationplatform']/osp:Algorithm/osp:FixedStepAlgorithm/@baseStepSize",
            namespaces=ns,
        )
    ] == [base_step]


def test_parameter_values_are_the_scenario_values(fmu_dir, tmp_path):
    """The parameter sets hold what the YAML gives, read back with lxml: twin_push's
    drivetrain friction and the mechanics' constant f_ext."""
    archive = _export(SCENARIO_DIR / "twin_push.yaml", fmu_dir, tmp_path / "push.ssp")
    ns = {"ssv": NS_SSV}
    with zipfile.ZipFile(archive) as zf:
        gear = etree.fromstring(zf.read("resources/drivetrain.ssv"))
        mech = etree.fromstring(zf.read("resources/mechanics.ssv"))
    t_c = [
        float(gear.xpath(f"//ssv:Parameter[@name='T_C[{i}]']/ssv:Real/@value", namespaces=ns)[0])
        for i in range(1, 7)
    ]
    assert t_c == [10.0, 10.0, 6.0, 1.2, 1.2, 0.3]
    # an Enumeration, by its item's value (as OMSimulator and libcosim set one: ssv:Integer)
    assert gear.xpath(
        "//ssv:Parameter[@name='friction_model']/ssv:Integer/@value", namespaces=ns
    ) == ["3"]  # stribeck, the third item
    assert [
        float(v)
        for v in mech.xpath(
            "//ssv:Parameter[starts-with(@name, 'f_ext')]/ssv:Real/@value", namespaces=ns
        )
    ] == [0.0] * 6


def test_cli_export_and_validate(fmu_dir, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)  # ./fmus of the working folder is searched first
    (tmp_path / "fmus").symlink_to(fmu_dir)
    monkeypatch.setattr("cosim.app.locations.build_stale_fmus", lambda *a: [])
    assert main(["export-ssp", "paper_id", "-o", "id.ssp"]) == 0
    assert "4 components" in capsys.readouterr().out
    assert main(["validate", "id.ssp"]) == 0
    assert main(["run", "id.ssp", "--stop-time", "0.01", "-o", "id.mcap"]) == 0
    assert "paper_id: 0.01 s simulated" in capsys.readouterr().out


def _without_annotations(data: bytes) -> bytes:
    """An SSD as a tool that knows nothing of robot-cosim might leave it."""
    root = etree.fromstring(data)
    for annotation in root.xpath("//ssd:Annotations", namespaces={"ssd": NS_SSD}):
        annotation.getparent().remove(annotation)
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8")


def test_an_archive_without_our_annotations_steps_at_the_fmus_default_steps(fmu_dir, tmp_path):
    """paper_id's units all step at 1 ms, their FMUs' DefaultExperiment stepSize: without
    the robot-cosim annotations (no steps, no viewer) its units record the same messages."""
    archive = _export(SCENARIO_DIR / "paper_id.yaml", fmu_dir, tmp_path / "id.ssp")
    foreign = _rewrite(
        archive, tmp_path / "foreign.ssp", "SystemStructure.ssd", _without_annotations
    )
    with zipfile.ZipFile(foreign) as zf:
        assert b"robot-cosim.scenario" not in zf.read("SystemStructure.ssd")
    from_yaml, from_ssp = tmp_path / "yaml.mcap", tmp_path / "ssp.mcap"
    run_scenario(
        SCENARIO_DIR / "paper_id.yaml",
        from_yaml,
        stop_time=0.03,
        fmu_search=[fmu_dir],
        progress=False,
    )
    run_scenario(foreign, from_ssp, stop_time=0.03, progress=False)
    units = {"/controller", "/drives", "/drivetrain", "/mechanics"}
    expected = [m for m in _messages(from_yaml) if m[0] in units]
    assert {m[0] for m in _messages(from_ssp)} == units  # no viewer channels
    assert _messages(from_ssp) == expected


def _rewrite(archive: Path, out: Path, name: str, edit) -> Path:
    with zipfile.ZipFile(archive) as src, zipfile.ZipFile(out, "w") as dst:
        for item in src.namelist():
            data = src.read(item)
            dst.writestr(item, edit(data) if item == name else data)
    return out


def test_a_broken_archive_is_a_clear_error(fmu_dir, tmp_path, capsys):
    archive = _export(SCENARIO_DIR / "paper_id.yaml", fmu_dir, tmp_path / "id.ssp")
    not_zip = tmp_path / "not.ssp"
    not_zip.write_text("hello")
    assert main(["validate", str(not_zip)]) == 2
    assert "not a readable SSP archive" in capsys.readouterr().err
    no_stop = _rewrite(
        archive,
        tmp_path / "no_stop.ssp",
        "SystemStructure.ssd",
        lambda d: d.replace(b'stopTime="2.0"', b""),
    )
    assert main(["validate", str(no_stop)]) == 2
    assert "no DefaultExperiment stopTime" in capsys.readouterr().err
    broken = _rewrite(
        archive, tmp_path / "broken.ssp", "resources/controller.ssv", lambda d: d[: len(d) // 2]
    )
    assert main(["validate", str(broken)]) == 2
    err = capsys.readouterr().err
    assert "broken.ssp:resources/controller.ssv:" in err and "not well-formed XML" in err
    assert "Traceback" not in err


ENUM_MODEL = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="selector" guid="{8c4e810f-3df3-4a00-8276-176fa3c9f000}">
  <CoSimulation modelIdentifier="selector"/>
  <TypeDefinitions>
    <SimpleType name="Gear"><Enumeration><Item name="park" value="1"/><Item name="drive" value="2"/></Enumeration></SimpleType>
    <SimpleType name="Lamp"><Enumeration><Item name="off" value="0"/><Item name="on" value="1"/></Enumeration></SimpleType>
  </TypeDefinitions>
  <ModelVariables>
    <ScalarVariable name="gear" valueReference="0" causality="output" variability="discrete" initial="exact">
      <Enumeration declaredType="Gear" start="1"/>
    </ScalarVariable>
    <ScalarVariable name="gear_in" valueReference="1" causality="input" variability="discrete">
      <Enumeration declaredType="Gear" start="1"/>
    </ScalarVariable>
    <ScalarVariable name="spare" valueReference="2" causality="output" variability="discrete" initial="exact">
      <Enumeration declaredType="Gear" start="1"/>
    </ScalarVariable>
    <ScalarVariable name="mode" valueReference="3" causality="parameter" variability="fixed">
      <Enumeration declaredType="Gear" start="1"/>
    </ScalarVariable>
    <ScalarVariable name="label" valueReference="4" causality="parameter" variability="fixed">
      <String start="x"/>
    </ScalarVariable>
    <ScalarVariable name="k" valueReference="5" causality="parameter" variability="fixed">
      <Real start="1"/>
    </ScalarVariable>
    <ScalarVariable name="lamp" valueReference="6" causality="output" variability="discrete" initial="exact">
      <Enumeration declaredType="Lamp" start="0"/>
    </ScalarVariable>
    <ScalarVariable name="lamp_in" valueReference="7" causality="input" variability="discrete">
      <Enumeration declaredType="Lamp" start="0"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure><Outputs><Unknown index="1" dependencies=""/><Unknown index="3" dependencies=""/><Unknown index="7" dependencies=""/></Outputs></ModelStructure>
</fmiModelDescription>
"""


def test_enumeration_and_string_connectors_only_where_connected(tmp_path, schemas):
    """An FMU's Enumeration variables (modelDescription only, written here): the connected
    outputs and inputs (two of type Gear, two of Lamp) are ssc:Enumeration connectors each
    naming its own type's ssd:Enumerations entry with the FMU's items; the unconnected output and the valued Enumeration and String parameters
    have no connector (libcosim aborts on an Enumeration connector, OMSimulator refuses a
    String one), their values stay in the parameter set, the Enumeration's as ssv:Integer
    with the item's value, beside the Real parameter's connector. A second instance of the
    FMU, "idle" (named before "sel"), connected to nothing, has the valued Real one only."""
    from types import SimpleNamespace

    from master.fmu import FmuDescription
    from master.scenario import ScenarioModel
    from master.ssp import NS_SSC, system_structure

    fmu = tmp_path / "selector.fmu"
    with zipfile.ZipFile(fmu, "w") as zf:
        zf.writestr("modelDescription.xml", ENUM_MODEL)
    unit = {"fmu": "selector.fmu", "step": 0.1}
    model = ScenarioModel.model_validate(
        {"name": "enum", "stop_time": 1.0, "units": {"sel": unit, "idle": unit}}
    )
    links = [
        SimpleNamespace(src_unit="sel", src_var=name, dst_unit="sel", dst_var=f"{name}_in")
        for name in ("gear", "lamp")
    ]
    system = SimpleNamespace(
        scenario=SimpleNamespace(model=model),
        links=links,
        base_ns=10**8,
        descriptions={name: FmuDescription(fmu, runnable=False) for name in ("sel", "idle")},
        parameters={"sel": {"mode": 2, "label": "y", "k": 3.0}, "idle": {"k": 2.0}},
        input_values={"sel": {}, "idle": {}},
    )
    ssd, sets = system_structure(system, {"sel": "selector.fmu", "idle": "selector.fmu"})
    root = etree.fromstring(ssd)
    assert schemas[".ssd"].validate(root), schemas[".ssd"].error_log
    ns = {"ssd": NS_SSD, "ssc": NS_SSC, "ssv": NS_SSV}
    connectors = {
        c.get("name"): c.xpath("ssd:Connectors/ssd:Connector/@name", namespaces=ns)
        for c in root.xpath("//ssd:Component", namespaces=ns)
    }
    assert connectors == {"sel": ["gear", "gear_in", "k", "lamp", "lamp_in"], "idle": ["k"]}
    for connector, declared in (("gear", "Gear"), ("gear_in", "Gear"), ("lamp", "Lamp")):
        path = f"//ssd:Connector[@name='{connector}']/ssc:Enumeration/@name"
        assert root.xpath(path, namespaces=ns) == [declared]
    for declared, expected in (
        ("Gear", [("park", "1"), ("drive", "2")]),
        ("Lamp", [("off", "0"), ("on", "1")]),
    ):
        path = f"//ssd:Enumerations/ssc:Enumeration[@name='{declared}']/ssc:Item"
        items = root.xpath(path, namespaces=ns)
        assert [(i.get("name"), i.get("value")) for i in items] == expected
    ssv = etree.fromstring(sets["resources/sel.ssv"])
    assert schemas[".ssv"].validate(ssv), schemas[".ssv"].error_log
    assert ssv.xpath("//ssv:Parameter[@name='mode']/ssv:Integer/@value", namespaces=ns) == ["2"]
    assert ssv.xpath("//ssv:Parameter[@name='label']/ssv:String/@value", namespaces=ns) == ["y"]


def test_base_step_and_decimation_survive_the_round_trip(fmu_dir, tmp_path):
    """No shipped scenario sets them: paper_id with a base step of half the unit steps and
    the mechanics recorded every 5th point, out and back, records the same messages."""
    text = (SCENARIO_DIR / "paper_id.yaml").read_text()
    text = text.replace("stop_time: 2.0", "stop_time: 2.0\nbase_step: 5.0e-4")
    text = text.replace("  mechanics:\n", "  mechanics:\n    decimation: 5\n")
    scenario = tmp_path / "paper_id_decimated.yaml"
    scenario.write_text(text)
    model = load_scenario(scenario).model
    assert model.base_step == 5e-4 and model.units["mechanics"].decimation == 5
    archive = _export(scenario, fmu_dir, tmp_path / "decimated.ssp")
    with zipfile.ZipFile(archive) as zf:
        ssd = etree.fromstring(zf.read("SystemStructure.ssd"))
    # what libcosim steps at: the OSP algorithm's baseStepSize, in seconds (the YAML's 5.0e-4)
    steps = ssd.xpath("//osp:FixedStepAlgorithm/@baseStepSize", namespaces={"osp": NS_OSP})
    assert [float(s) for s in steps] == [5e-4]
    from_yaml, from_ssp = tmp_path / "yaml.mcap", tmp_path / "ssp.mcap"
    run_scenario(scenario, from_yaml, stop_time=0.03, fmu_search=[fmu_dir], progress=False)
    run_scenario(archive, from_ssp, stop_time=0.03, progress=False)
    expected = _messages(from_yaml)
    assert sum(m[0] == "/mechanics" for m in expected) == 7  # t = 0, 5, ..., 30 ms
    assert _messages(from_ssp) == expected


def _fmi_variables(fmu_bytes: bytes) -> dict[str, tuple[str, str, str | None]]:
    """name -> (causality, type element, unit) of an FMU's modelDescription.xml, read here
    with lxml (FMI 2.0: causality defaults to local, a Real's unit may come from its
    declaredType's SimpleType)."""
    import io

    with zipfile.ZipFile(io.BytesIO(fmu_bytes)) as zf:
        md = etree.fromstring(zf.read("modelDescription.xml"))
    declared = {t.get("name"): t[0].get("unit") for t in md.iterfind("TypeDefinitions/SimpleType")}
    out = {}
    for v in md.iterfind("ModelVariables/ScalarVariable"):
        typed = v[0]
        unit = typed.get("unit") or declared.get(typed.get("declaredType"))
        out[v.get("name")] = (v.get("causality", "local"), typed.tag, unit)
    return out


def _fmi_base_units(fmu_bytes: bytes) -> dict[str, dict[str, float]]:
    """unit name -> its BaseUnit's attributes that are not the default (an exponent of 0, a
    factor of 1, an offset of 0: FMI 2.0, 2.2.2, as ssc:BaseUnit's), read here with lxml."""
    import io

    defaults = {"factor": 1.0, "offset": 0.0}
    with zipfile.ZipFile(io.BytesIO(fmu_bytes)) as zf:
        md = etree.fromstring(zf.read("modelDescription.xml"))
    return {
        unit.get("name"): {
            k: float(v)
            for base in unit.iterfind("BaseUnit")
            for k, v in base.attrib.items()
            if float(v) != defaults.get(k, 0.0)
        }
        for unit in md.iterfind("UnitDefinitions/Unit")
    }


def test_every_connector_is_its_fmu_variable_with_causality_type_and_unit(
    fmu_dir, tmp_path, schemas
):
    """SSP 1.0 (SystemStructureDescription.xsd): a Connector's kind is the FMU variable's
    causality, its type element (ssc:Real, ssc:Integer, ssc:Boolean) the variable's type, a
    Real's unit attribute its unit, declared in ssd:Units with the FMU's BaseUnit. Checked
    for every connector of twin_push against the modelDescription.xml files inside the
    archive; every input and output of those (Real, Integer, Boolean) is a connector; the
    .ssd valid by the schema (an ssc:Integer or ssc:Boolean has no attribute)."""
    from master.ssp import NS_SSC

    archive = _export(SCENARIO_DIR / "twin_push.yaml", fmu_dir, tmp_path / "push.ssp")
    ns = {"ssd": NS_SSD, "ssc": NS_SSC}
    with zipfile.ZipFile(archive) as zf:
        root = etree.fromstring(zf.read("SystemStructure.ssd"))
        fmus = {
            c.get("source"): zf.read(c.get("source")) for c in root.iter(f"{{{NS_SSD}}}Component")
        }
    assert schemas[".ssd"].validate(root), schemas[".ssd"].error_log
    declared_units = set(root.xpath("ssd:Units/ssc:Unit/@name", namespaces=ns))
    fmi_units = {}
    for fmu in fmus.values():
        fmi_units.update(_fmi_base_units(fmu))
    ssp_units = {
        unit.get("name"): {k: float(v) for k, v in unit.find(f"{{{NS_SSC}}}BaseUnit").items()}
        for unit in root.xpath("ssd:Units/ssc:Unit", namespaces=ns)
    }
    assert ssp_units == {name: fmi_units[name] for name in ssp_units}
    assert sum(bool(base) for base in ssp_units.values()) > 3  # units with SI exponents
    checked = 0
    for component in root.iter(f"{{{NS_SSD}}}Component"):
        variables = _fmi_variables(fmus[component.get("source")])
        connectors = component.findall(f"{{{NS_SSD}}}Connectors/{{{NS_SSD}}}Connector")
        for connector in connectors:
            causality, type_, unit = variables[connector.get("name")]
            (element,) = connector
            assert connector.get("kind") == causality, connector.get("name")
            assert element.tag == f"{{{NS_SSC}}}{type_}", connector.get("name")
            assert element.get("unit") == (unit if type_ == "Real" else None), connector.get("name")
            assert element.get("unit") is None or element.get("unit") in declared_units
            checked += 1
        assert {c.get("name") for c in connectors} >= {
            name
            for name, (causality, type_, _) in variables.items()
            if causality in ("input", "output") and type_ in ("Real", "Integer", "Boolean")
        }
    assert checked > 100


def test_integers_beyond_xs_int_go_to_the_annotation_not_the_parameter_set():
    """ssv:Integer is xs:int (SystemStructureParameterValues.xsd): -2**31 .. 2**31 - 1. An
    FMI 3.0 Int64 value inside that range is an ssv:Integer, one beyond it is left out of the
    parameter set (it goes to the robot-cosim annotation), whatever comes after it."""
    from types import SimpleNamespace

    from master.ssp_export import _parameter_set, ssv_holds

    int64 = SimpleNamespace(type="Int64")
    inside = [-(2**31), -(2**31) + 1, 0, 2**31 - 2, 2**31 - 1]
    assert [ssv_holds(int64, v) for v in inside] == [True] * 5
    assert [ssv_holds(int64, v) for v in (-(2**31) - 1, 2**31, 2**40)] == [False] * 3
    values = {"a": 2**31, "b": 2**31 - 1, "c": -(2**31) - 1, "d": -(2**31)}
    desc = SimpleNamespace(variables={name: int64 for name in values})
    root = etree.fromstring(_parameter_set("u", values, desc))
    ns = {"ssv": NS_SSV}
    assert [
        (p.get("name"), p.xpath("ssv:Integer/@value", namespaces=ns))
        for p in root.xpath("//ssv:Parameter", namespaces=ns)
    ] == [("b", ["2147483647"]), ("d", ["-2147483648"])]


def test_every_xml_entry_of_the_archive_declares_itself(fmu_dir, tmp_path):
    """The .ssd and .ssv entries start with the XML declaration naming UTF-8 (what other
    tools' parsers are told the encoding by)."""
    archive = _export(SCENARIO_DIR / "twin_push.yaml", fmu_dir, tmp_path / "push.ssp")
    with zipfile.ZipFile(archive) as zf:
        entries = [n for n in zf.namelist() if n.endswith((".ssd", ".ssv"))]
        heads = {n: zf.read(n)[:38] for n in entries}
    assert len(entries) > 1
    assert set(heads.values()) == {b"<?xml version='1.0' encoding='UTF-8'?>"}


def test_the_scenarios_events_survive_the_round_trip(fmu_dir, tmp_path):
    """twin_push's two events (its YAML: a push of 50 N on mechanics.f_ext[1] at 1.0 s, taken
    off at 1.2 s) are the events of the scenario read back from its archive."""
    archive = _export(SCENARIO_DIR / "twin_push.yaml", fmu_dir, tmp_path / "push.ssp")
    events = [(e.time, e.set, e.value) for e in load_scenario(archive).model.events]
    assert events == [(1.0, "mechanics.f_ext[1]", 50.0), (1.2, "mechanics.f_ext[1]", 0.0)]
