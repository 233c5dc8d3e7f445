"""The SSP import's reading of values (master/ssp_import.py) against another reader of the same
XML Schema types: libxml2's schema validation (through lxml) says which texts are an xs:double,
an xs:int or an xs:boolean; the import must take exactly those, with their values."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from lxml import etree

from master.ssp_import import json_value, parse_double, typed_value


def _schema(type_: str) -> etree.XMLSchema:
    return etree.XMLSchema(
        etree.fromstring(
            '<xs:schema xmlns:xs="http://www.w3.org/2001/XMLSchema">'
            '<xs:element name="v"><xs:complexType>'
            f'<xs:attribute name="x" type="xs:{type_}"/>'
            "</xs:complexType></xs:element></xs:schema>"
        )
    )


def _valid(schema: etree.XMLSchema, text: str) -> bool:
    element = etree.Element("v")
    element.set("x", text)
    return schema.validate(etree.ElementTree(element))


def _accepts(read, text: str) -> bool:
    try:
        read(text)
    except ValueError:
        return False
    return True


DOUBLES = [
    "0", "1", "-1", "+1", "1.5", "-.5", "+.5", ".5", "5.", "1e3", "1E3", "1e+3", "1e-3",
    "-1.25E-2", " 2.5 ", "\t7\n", "INF", "-INF", "NaN", "007", "1e400",
    "", " ", ".", "e3", "1.2.3", "inf", "nan", "Infinity", "+-1", "1,5", "0x10",
    "1_000", "1 2", "- 1", "1d", "--1", "NAN", "+NaN", "-NaN", "١.٥", "٣",
]  # fmt: skip
# where libxml2 is more lenient than the standard: an E must be followed by an integer
# (XML Schema Part 2, 3.2.5.1: the lexical space of double is a mantissa optionally followed by
# "E" or "e" and an integer)
NOT_DOUBLES = ["1e", "1e+", "1E-"]


@pytest.mark.parametrize("text", DOUBLES + NOT_DOUBLES)
def test_an_xs_double_is_what_libxml2_takes(text):
    valid = text not in NOT_DOUBLES and _valid(_schema("double"), text)
    assert _accepts(parse_double, text) == valid, text
    if valid:
        value, expected = parse_double(text), float(text.strip().replace("INF", "inf"))
        assert value == expected or (math.isnan(value) and math.isnan(expected))


INTS = [
    "0", "7", "-7", "+7", "007", " 12 ", "2147483647", "-2147483648", "2147483648",
    "-2147483649", "99999999999", "1.0", "1e3", "", "+", "-", "1 2", "0x1", "٣",
]  # fmt: skip


@pytest.mark.parametrize("text", INTS)
def test_an_xs_int_is_what_libxml2_takes(text):
    valid = _valid(_schema("int"), text)
    assert _accepts(lambda t: typed_value("Integer", t), text) == valid, text
    if valid:
        assert typed_value("Integer", text) == int(text.strip())


BOOLEANS = ["true", "false", "1", "0", " true ", "True", "FALSE", "yes", "", "01", "2"]


@pytest.mark.parametrize("text", BOOLEANS)
def test_an_xs_boolean_is_what_libxml2_takes(text):
    valid = _valid(_schema("boolean"), text)
    assert _accepts(lambda t: typed_value("Boolean", t), text) == valid, text
    if valid:
        assert typed_value("Boolean", text) is (text.strip() in ("true", "1"))


def test_a_missing_value_and_the_types_read_as_text():
    with pytest.raises(ValueError, match="no value attribute"):
        typed_value("Real", None)
    for type_ in ("String", "Enumeration", "Binary"):
        assert typed_value(type_, " a b ") == " a b "


def test_json_nested_16_deep_is_read_and_17_refused():
    """docs/ssp.md: the annotation's JSON values nested at most 16 deep (a scalar alone is 1
    level, each list around it one more)."""
    assert json_value("[" * 15 + "1" + "]" * 15) == [[[[[[[[[[[[[[[1]]]]]]]]]]]]]]]
    with pytest.raises(ValueError, match="deeper than 16"):
        json_value("[" * 16 + "1" + "]" * 16)
    assert json_value('{"a": ' * 15 + "1" + "}" * 15) is not None
    with pytest.raises(ValueError, match="deeper than 16"):
        json_value('{"a": ' * 16 + "1" + "}" * 16)


def test_a_lone_surrogate_in_the_annotations_json_is_refused():
    """JSON may escape a lone surrogate (RFC 8259, 8.2: such a string is not Unicode text); it
    can be neither UTF-8 nor the scenario's YAML."""
    with pytest.raises(ValueError, match="not valid Unicode"):
        json_value('"\\ud800"')
    assert json_value('"\\ud83d\\ude00"') == "\U0001f600"  # a pair is a character


# ---- scenario_data on archives written by hand, as the standard allows (not as we export) ---

SSD_HEAD = (
    '<?xml version="1.0" encoding="UTF-8"?>\n'
    '<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/'
    'SystemStructureDescription" xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"'
    ' xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"'
    ' xmlns:cosim="https://github.com/robot-cosim/ssp/1.0" version="1.0" name="hand">\n'
)


def _ssd(tmp_path, system: str, experiment: str = '<ssd:DefaultExperiment stopTime="1"/>\n'):
    """(data, problems, places) of an archive of one hand-written SSD and an empty a.fmu."""
    import zipfile

    from master.ssp_archive import Archive
    from master.ssp_import import scenario_data

    text = SSD_HEAD + system + experiment + "</ssd:SystemStructureDescription>\n"
    path = tmp_path / "hand.ssp"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("SystemStructure.ssd", text)
        zf.writestr("a.fmu", b"")
    archive = Archive(path)
    try:
        return (text, *scenario_data(archive))
    finally:
        archive.close()


def _line(text: str, fragment: str) -> int:
    return text[: text.index(fragment)].count("\n") + 1


COMPONENT = (
    '<ssd:Component name="a" source="a.fmu">\n'
    "<ssd:ParameterBindings>\n"
    '<ssd:ParameterBinding sourceBase="SSD"><ssd:ParameterValues>\n'
    '<ssv:ParameterSet version="1.0" name="p"><ssv:Parameters>\n'
    '<ssv:Parameter name="k"><ssv:Real value="2.5"/></ssv:Parameter>\n'
    "</ssv:Parameters></ssv:ParameterSet>\n"
    "</ssd:ParameterValues></ssd:ParameterBinding>\n"
    "</ssd:ParameterBindings>\n"
    "</ssd:Component>\n"
)


def test_a_binding_that_names_its_default_source_base_is_read(tmp_path):
    """SystemStructureDescription.xsd: ParameterBinding's sourceBase is "SSD" or "component",
    default "SSD"; written out, "SSD" means the same as left out."""
    _, data, problems, _ = _ssd(
        tmp_path, f'<ssd:System name="s"><ssd:Elements>\n{COMPONENT}</ssd:Elements></ssd:System>\n'
    )
    assert problems == []
    assert data["units"]["a"]["parameters"] == {"k": 2.5}


def test_a_system_inside_the_system_is_refused_at_its_line(tmp_path):
    """SSP 1.0 allows ssd:System and ssd:SignalDictionaryReference among the Elements; only
    Components are supported, each other element is a problem at its own line."""
    system = (
        '<ssd:System name="s"><ssd:Elements>\n'
        f"{COMPONENT}"
        '<ssd:System name="inner"/>\n'
        '<ssd:SignalDictionaryReference name="d" dictionary="x"/>\n'
        "</ssd:Elements></ssd:System>\n"
    )
    text, data, problems, _ = _ssd(tmp_path, system)
    assert [(p.line, p.key) for p in problems] == [
        (_line(text, '<ssd:System name="inner"'), "System 'inner'"),
        (_line(text, "<ssd:SignalDictionaryReference"), "SignalDictionaryReference 'd'"),
    ]
    assert list(data["units"]) == ["a"]


@pytest.mark.parametrize(
    "experiment, key",
    [
        ('\n\n<ssd:DefaultExperiment startTime="0"/>\n', "DefaultExperiment"),
        (
            '\n<ssd:DefaultExperiment startTime="soon" stopTime="1"/>\n',
            "DefaultExperiment @startTime",
        ),
    ],
)
def test_a_default_experiment_without_stop_time_or_a_bad_start_is_said_at_its_line(
    tmp_path, experiment, key
):
    """DefaultExperiment's stopTime is the run's stop time, and its startTime an xs:double
    (SystemStructureCommon.xsd): a missing one or one that is no number is said at its line."""
    text, _, problems, _ = _ssd(tmp_path, '<ssd:System name="s"/>\n', experiment=experiment)
    assert [(p.line, p.key) for p in problems] == [(_line(text, "<ssd:DefaultExperiment"), key)]


def test_each_of_several_viewers_is_named_by_its_position(tmp_path):
    """Viewers are numbered from 1 in the order of their index, as events are in the file."""
    system = (
        '<ssd:System name="s"><ssd:Annotations><ssc:Annotation type="org.robot-cosim.scenario">'
        "<cosim:Scenario>\n"
        '<cosim:Viewer index="1" parent=\'"b"\'/>\n'
        '<cosim:Viewer index="0" parent=\'"a"\'/>\n'
        "</cosim:Scenario></ssc:Annotation></ssd:Annotations></ssd:System>\n"
    )
    text, data, problems, places = _ssd(tmp_path, system)
    assert problems == [] and data["viewer"] == [{"parent": "a"}, {"parent": "b"}]
    line_of_index_0 = _line(text, '<cosim:Viewer index="0"')
    assert places("viewer[0].parent")[1:] == (line_of_index_0, "cosim:Viewer #1 (parent)")
    assert places("viewer[1]")[2] == "cosim:Viewer #2"


def test_a_component_of_another_type_is_refused_and_one_without_its_fmu_step_too(tmp_path):
    """SSP 1.0 (SystemStructureDescription.xsd, Component @type): the MIME type of the
    component's source, default application/x-fmu-sharedlibrary; an SSD
    (application/x-ssp-definition) is another type. A component without the annotation's step
    steps at its FMU's DefaultExperiment stepSize; an FMU that cannot be read has none: an
    SspError naming the component, not the FMU loader's exception."""
    from master.ssp_archive import temporary_folders
    from master.ssp_import import translate
    from master.ssp_names import SspError

    other = COMPONENT.replace(
        'source="a.fmu"', 'source="a.fmu" type="application/x-ssp-definition"'
    )
    text, _, problems, _ = _ssd(
        tmp_path, f'<ssd:System name="s"><ssd:Elements>\n{other}</ssd:Elements></ssd:System>\n'
    )
    assert [(p.line, p.key) for p in problems] == [(_line(text, "<ssd:Component"), "Component 'a'")]
    assert "application/x-ssp-definition" in problems[0].message
    _ssd(
        tmp_path, f'<ssd:System name="s"><ssd:Elements>\n{COMPONENT}</ssd:Elements></ssd:System>\n'
    )
    with temporary_folders(), pytest.raises(SspError) as error:
        translate(tmp_path / "hand.ssp")
    assert [p.key for p in error.value.problems] == ["Component 'a'"]
    assert "no communication step" in error.value.problems[0].message


def test_a_bad_value_of_the_second_event_is_said_at_its_line_as_event_2(tmp_path):
    """Events are numbered from 1 in the order of the file; a problem of one names its
    number and its own line."""
    system = (
        '<ssd:System name="s"><ssd:Annotations><ssc:Annotation type="org.robot-cosim.scenario">'
        "<cosim:Scenario>\n"
        '<cosim:Event time="1" set=\'"a.k"\' value="3"/>\n'
        '<cosim:Event time="two" set=\'"a.k"\' value="4"/>\n'
        "</cosim:Scenario></ssc:Annotation></ssd:Annotations></ssd:System>\n"
    )
    text, data, problems, places = _ssd(tmp_path, system)
    assert [(p.line, p.key) for p in problems] == [
        (_line(text, '<cosim:Event time="two"'), "cosim:Event #2 @time")
    ]
    assert data["events"][0] == {"time": 1, "set": "a.k", "value": 3}
    assert places("events[1]")[1:] == (_line(text, '<cosim:Event time="two"'), "cosim:Event #2")


def test_every_component_without_a_step_is_refused_not_only_the_first(tmp_path):
    """A component's step comes from the annotation or else its FMU's DefaultExperiment;
    each component is looked at, also those after one that has its step."""
    from master.ssp_archive import temporary_folders
    from master.ssp_import import translate
    from master.ssp_names import SspError

    second = COMPONENT.replace('name="a"', 'name="b"')
    system = (
        f'<ssd:System name="s"><ssd:Elements>\n{COMPONENT}{second}</ssd:Elements>\n'
        '<ssd:Annotations><ssc:Annotation type="org.robot-cosim.scenario"><cosim:Scenario>\n'
        '<cosim:Unit name="a" step="0.01"/>\n'
        "</cosim:Scenario></ssc:Annotation></ssd:Annotations></ssd:System>\n"
    )
    text, data, problems, _ = _ssd(tmp_path, system)
    assert (
        problems == [] and data["units"]["a"]["step"] == 0.01 and "step" not in data["units"]["b"]
    )
    with temporary_folders(), pytest.raises(SspError) as error:
        translate(tmp_path / "hand.ssp")
    assert [(p.line, p.key) for p in error.value.problems] == [
        (_line(text, '<ssd:Component name="b"'), "Component 'b'")
    ]
    assert "no communication step" in error.value.problems[0].message


def test_a_scenario_attribute_is_placed_at_the_scenario_element(tmp_path):
    """The annotation's cosim:Scenario attributes are the scenario's top-level keys: a
    problem with one (base_step) is said at that element's line and attribute. An
    auto_connect there does not hold: the SSD's Connections are all the system has."""
    system = (
        '<ssd:System name="s"><ssd:Annotations><ssc:Annotation type="org.robot-cosim.scenario">'
        '\n\n<cosim:Scenario base_step="0.001" auto_connect="true"/>\n'
        "</ssc:Annotation></ssd:Annotations></ssd:System>\n"
    )
    text, data, problems, places = _ssd(tmp_path, system)
    assert problems == [] and data["base_step"] == 0.001 and data["auto_connect"] is False
    line = _line(text, "<cosim:Scenario")
    assert places("base_step")[1:] == (line, "cosim:Scenario @base_step")


def test_only_the_scenario_files_problems_are_moved_to_the_archive():
    """SourceMap: a problem the checks find in the translated scenario.yaml is said at the
    archive's element; a problem of any other file is left as it is."""
    from master.ssp_import import SourceMap
    from support.yamlsource import Problem

    places = SourceMap(Path("/data/arm.ssp"))
    places.add("stop_time", "SystemStructure.ssd", 7, "DefaultExperiment @stopTime")
    scenario = Path("/tmp/cosim_ssp_1/scenario.yaml")
    for other in ("/tmp/cosim_ssp_1/a.yaml", "/tmp/cosim_ssp_1/z.yaml"):
        problem = Problem(other, 3, "stop_time", "expected a number")
        assert places.relocate(problem, scenario) == problem
    moved = places.relocate(Problem(str(scenario), 3, "stop_time", "expected a number"), scenario)
    assert moved == Problem(
        "/data/arm.ssp:SystemStructure.ssd", 7, "DefaultExperiment @stopTime", "expected a number"
    )


def test_a_key_without_a_place_is_said_at_its_nearest_parents_even_of_one_letter():
    """SourceMap: a dotted key (``a.b``, ``a[0].b``) with no place of its own is said at its
    nearest parent's, however short the parent's name: ``a`` is the parent of ``a.b`` and of
    ``a[0]``. Only a key with no placed parent at all is said at the .ssd."""
    from master.ssp_import import SSD_NAME, SourceMap

    places = SourceMap(Path("/data/arm.ssp"))
    places.add("a", "SystemStructure.ssd", 4, "Component 'a'")
    places.add("e[1]", "SystemStructure.ssd", 9, "cosim:Event #2")
    entry = "/data/arm.ssp:SystemStructure.ssd"
    assert places("a.parameters.k") == (entry, 4, "Component 'a' (parameters.k)")
    assert places("a[0]") == (entry, 4, "Component 'a' ([0])")
    assert places("e[1].value") == (entry, 9, "cosim:Event #2 (value)")
    assert places("b.x") == (f"/data/arm.ssp:{SSD_NAME}", None, "b.x")


def test_the_connections_are_placed_at_their_element_else_at_the_system(tmp_path):
    """A problem with the connections as a whole is said at the ssd:Connections element, and
    at the ssd:System when the system has none (SSP 1.0: Connections is optional)."""
    system = (
        '<ssd:System name="s">\n<ssd:Elements>\n'
        f"{COMPONENT}</ssd:Elements>\n\n<ssd:Connections>\n"
        '<ssd:Connection startElement="a" startConnector="y" endElement="a" endConnector="u"/>\n'
        "</ssd:Connections>\n</ssd:System>\n"
    )
    text, _, _, places = _ssd(tmp_path, system)
    assert places("connections")[1:] == (_line(text, "<ssd:Connections>"), "Connections")
    text, _, _, places = _ssd(tmp_path, '\n<ssd:System name="s"/>\n')
    assert places("connections")[1:] == (_line(text, '<ssd:System name="s"'), "Connections")


def test_an_element_of_no_namespace_among_the_elements_is_refused_at_its_line(tmp_path):
    """An element in no namespace (a "Component" written without the ssd prefix and without
    a default namespace) is not an ssd:Component: a problem at its line naming it, not a
    failure to read the file."""
    system = (
        '<ssd:System name="s"><ssd:Elements>\n'
        f"{COMPONENT}"
        '<Component name="bare" source="a.fmu"/>\n'
        "</ssd:Elements></ssd:System>\n"
    )
    text, data, problems, _ = _ssd(tmp_path, system)
    assert [(p.line, p.key) for p in problems] == [
        (_line(text, '<Component name="bare"'), "Component 'bare'")
    ]
    assert list(data["units"]) == ["a"]


def test_every_bad_parameter_of_a_set_is_said_not_only_the_first(tmp_path):
    """Each parameter of a bound set is read: a nameless one does not hide the problem of
    the next, each at its own line."""
    parameters = (
        '<ssv:Parameter><ssv:Real value="1"/></ssv:Parameter>\n'
        '<ssv:Parameter name="k"><ssv:Real value="fast"/></ssv:Parameter>\n'
    )
    component = COMPONENT.replace(
        '<ssv:Parameter name="k"><ssv:Real value="2.5"/></ssv:Parameter>\n', parameters
    )
    text, _, problems, _ = _ssd(
        tmp_path, f'<ssd:System name="s"><ssd:Elements>\n{component}</ssd:Elements></ssd:System>\n'
    )
    assert [p.line for p in problems] == [
        _line(text, "<ssv:Parameter><ssv:Real"),
        _line(text, '<ssv:Real value="fast"'),
    ]
    assert "missing name" in problems[0].message


def test_a_long_bad_json_value_is_quoted_by_its_first_60_characters():
    """The message quotes the start of a bad annotation value, cut to 60 characters, so that
    a long value does not flood the terminal."""
    text = "[" + "1, " * 50 + "oops]"
    with pytest.raises(ValueError) as error:
        json_value(text)
    assert repr(text[:60]) in str(error.value) and repr(text[:61]) not in str(error.value)
