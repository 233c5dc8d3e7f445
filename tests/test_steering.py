"""Changes while a run goes (master/steering.py), fast, on the hand-written C units: what may
be set and as which type, the /events message against mcap's own ROS 2 encoder and decoder
(a second CDR implementation), and the replay's times."""

from __future__ import annotations

import io
import json
import math
from types import SimpleNamespace

import pytest
from fmpy import read_model_description
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.writer import Writer

from c_fmus import COUNTER_C, COUNTER_XML, build_fmu
from master.fmu import FmuDescription
from master.mcap_writer import McapWriter
from master.scenario import load_scenario
from master.steering import (
    EVENT_SCHEMA,
    EVENT_SCHEMA_NAME,
    EventsFileError,
    Replay,
    check_change,
    decode_event,
    encode_event,
    replay_from,
    settable,
)
from master.system import require_system


@pytest.fixture
def system(tmp_path, small_fmus):
    """The counter with its increment a tunable calculatedParameter (not settable: FMI 2.0
    lets a master set parameters and inputs, not what the FMU calculates), the feedthrough,
    and echo with u connected."""
    xml = COUNTER_XML.replace(
        'name="increment" valueReference="1" causality="parameter" variability="fixed">\n'
        '      <Integer start="1"/>',
        'name="increment" valueReference="1" causality="calculatedParameter" '
        'variability="tunable" initial="calculated">\n      <Integer/>',
    )
    assert xml != COUNTER_XML
    counter = build_fmu(tmp_path / "calculated", "counter", xml, COUNTER_C)
    path = tmp_path / "s.yaml"
    path.write_text(
        f"""
name: steer
stop_time: 1.0
units:
  counter: {{fmu: {counter}, step: 0.1}}
  through: {{fmu: {small_fmus["feedthrough"]}, step: 0.1, inputs: {{label_in: from yaml}}}}
  echo: {{fmu: {small_fmus["echo"]}, step: 0.1}}
connections: [counter.count -> echo.u]
"""
    )
    return require_system(load_scenario(path), [])


def test_what_may_be_set_and_its_start(system):
    """The unconnected inputs (not echo.u, which the counter drives); none of the counter's
    fixed parameters; each starting where the run starts it: the scenario's value, else the
    FMU's start value (tests/c_fmus.py)."""
    targets = settable(system)
    assert set(targets) == {
        "through.flag_in",
        "through.label_in",
        "through.mode_in",
        "through.n_in",
        "through.x_in",
        "echo.v",
        "echo.flag",
    }
    assert all(t.target == name for name, t in targets.items())
    starts = {name: (t.type, t.kind, t.start) for name, t in targets.items()}
    assert starts["through.label_in"] == ("String", "input", "from yaml")
    assert starts["through.x_in"] == ("Real", "input", 0.25)
    assert starts["through.n_in"] == ("Integer", "input", 7)
    assert starts["through.mode_in"] == ("Enumeration", "input", 2)
    assert starts["through.flag_in"] == ("Boolean", "input", True)
    assert starts["echo.flag"] == ("Boolean", "input", False)


@pytest.fixture
def fmi3_system(tmp_path):
    """An FMI 3.0 unit, its modelDescription only (read by the master, no binary needed): a
    tunable structural parameter, a tunable Float64 parameter, an Int8 input, an output, a
    Binary input."""
    (tmp_path / "modelDescription.xml").write_text(
        """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="Sizes" instantiationToken="{sizes}">
  <CoSimulation modelIdentifier="sizes"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <UInt64 name="n" valueReference="1" causality="structuralParameter" variability="tunable"
        start="2" min="1" max="8"/>
    <Float64 name="gain" valueReference="2" causality="parameter" variability="tunable"
        start="1.5"/>
    <Int8 name="k" valueReference="3" causality="input" start="-3"/>
    <Float64 name="y" valueReference="4" causality="output"/>
    <Binary name="blob" valueReference="5" causality="input"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="4"/>
  </ModelStructure>
</fmiModelDescription>
"""
    )
    md = read_model_description(str(tmp_path / "modelDescription.xml"), validate=False)
    desc = FmuDescription(tmp_path / "sizes.fmu", runnable=False, md=md)
    assert desc.variables["n"].causality == "structuralParameter"
    return SimpleNamespace(links=[], descriptions={"sizes": desc}, input_values={}, parameters={})


def test_a_tunable_structural_parameter_is_not_settable_while_running(fmi3_system):
    """FMI 3.0, the causality attribute: "structuralParameter: The variable value can only be
    changed in Configuration Mode or Reconfiguration Mode", and a tunable one's Reconfiguration
    Mode "must be entered before and left afterwards": not by an event set in Step Mode. The
    tunable parameter and the input beside it are settable."""
    assert set(settable(fmi3_system)) == {"sizes.gain", "sizes.k"}


def test_a_binary_input_is_not_settable_while_running(fmi3_system):
    """A change is a number, true/false or text (the /events message's fields), not a
    Binary's bytes: an unconnected Binary input is not offered, and a change of it is refused,
    saying what may be set."""
    assert fmi3_system.descriptions["sizes"].variables["blob"].causality == "input"
    with pytest.raises(ValueError, match="cannot be set while running: expected an unconnected"):
        check_change(settable(fmi3_system), "sizes.blob", "00ff")


def test_fmi3_values_are_numbers_of_their_type_and_range(fmi3_system):
    """A Float64 starts and changes as a float, an Int8 as an int, within FMI 3.0's Int8 range
    (the standard's types table: -128 .. 127)."""
    targets = settable(fmi3_system)
    assert [(t.start, type(t.start)) for t in targets.values()] == [(1.5, float), (-3, int)]
    assert check_change(targets, "sizes.gain", 2) == ("sizes", "gain", 2.0)
    assert type(check_change(targets, "sizes.gain", 2)[2]) is float
    assert check_change(targets, "sizes.k", -128.0) == ("sizes", "k", -128)
    assert type(check_change(targets, "sizes.k", 127)[2]) is int
    for value in (128, -129):
        with pytest.raises(
            ValueError, match=f"sizes.k: expected an Int8 value in \\[-128, 127\\], got {value}"
        ):
            check_change(targets, "sizes.k", value)
    with pytest.raises(ValueError, match="sizes.gain: expected a finite number, got '2'"):
        check_change(targets, "sizes.gain", "2")


@pytest.mark.parametrize(
    "target, value, expected",
    [
        ("through.x_in", 2, 2.0),
        ("through.x_in", -1.5e300, -1.5e300),
        ("through.n_in", 3.0, 3),
        ("through.n_in", -(2**31), -(2**31)),
        ("through.mode_in", 3, 3),
        ("through.flag_in", False, False),
        ("through.label_in", 12, "12"),
    ],
)
def test_a_change_is_of_the_variables_type(system, target, value, expected):
    unit, var, got = check_change(settable(system), target, value)
    assert (f"{unit}.{var}", got, type(got)) == (target, expected, type(expected))


@pytest.mark.parametrize(
    "target, value, message",
    [
        ("through.x_in", True, "through.x_in: expected a finite number, got True"),
        ("through.x_in", "1", "through.x_in: expected a finite number, got '1'"),
        ("through.x_in", math.inf, "through.x_in: expected a finite number, got inf"),
        ("through.x_in", math.nan, "through.x_in: expected a finite number, got nan"),
        ("through.n_in", 2.5, "through.n_in: expected an integer, got 2.5"),
        ("through.n_in", True, "through.n_in: expected an integer, got True"),
        ("through.n_in", "2", "through.n_in: expected an integer, got '2'"),
        ("through.flag_in", 1, "through.flag_in: expected true or false, got 1"),
        ("echo.u", 1, "'echo.u' cannot be set while running: expected an unconnected input"),
        ("counter.limit", 1, "'counter.limit' cannot be set while running"),
    ],
)
def test_a_change_of_another_type_is_refused_naming_it(system, target, value, message):
    with pytest.raises(ValueError) as error:
        check_change(settable(system), target, value)
    assert str(error.value).startswith(message)


VALUES = [1.5, -3, 0.1, 1e300, True, "a text", 2**40, "a longer text of 30 characters"]
TARGETS = ["unit.var[2]", "through.x_in", "a.b", "a_unit_named_at_length.v"]  # paddings 0..3


@pytest.mark.parametrize("target", TARGETS)
@pytest.mark.parametrize("value", VALUES, ids=repr)
def test_an_event_message_is_what_the_ros2_encoder_writes_and_reads(value, target):
    """cosim/msg/Event as encode_event writes it is the message mcap's ROS 2 writer writes
    from the same fields; its decoder reads encode_event's bytes back: the value as JSON
    text, the number (NaN for a text)."""
    number = math.nan if isinstance(value, str) else float(value)
    fields = {"target": target, "value": json.dumps(value), "number": number}
    stream = io.BytesIO()
    writer = Writer(stream)
    schema = writer.register_msgdef(EVENT_SCHEMA_NAME, EVENT_SCHEMA)
    writer.write_message("/events", schema, fields, log_time=1, publish_time=1)
    writer.finish()
    stream.seek(0)
    ((_, _, message, decoded),) = make_reader(
        stream, decoder_factories=[DecoderFactory()]
    ).iter_decoded_messages()
    ours = encode_event(target, value)
    if isinstance(value, str):  # NaN's bits may differ: compare all but the number
        assert ours[:-8] == message.data[:-8] and math.isnan(decoded.number)
    else:
        assert ours == message.data
    assert decode_event(message.data) == (target, value)
    assert decoded.value == json.dumps(value) and decoded.target == target


def test_the_replay_applies_each_change_at_its_time_only():
    replay = Replay(
        [
            (200_000_000, "a", "x", 1.0),
            (200_000_000, "b", "y", 2),
            (500_000_000, "a", "x", 3.0),
        ]
    )
    assert replay.change_times() == [200_000_000, 500_000_000]
    assert replay.changes(200_000_000) == [("a", "x", 1.0), ("b", "y", 2)]
    assert replay.changes(500_000_000) == [("a", "x", 3.0)]
    assert replay.changes(300_000_000) == []


def _events_file(path, events):
    with open(path, "wb") as stream:
        writer = Writer(stream)
        schema = writer.register_msgdef(EVENT_SCHEMA_NAME, EVENT_SCHEMA)
        for t_ns, target, value in events:
            fields = {"target": target, "value": json.dumps(value), "number": float(value)}
            writer.write_message("/events", schema, fields, log_time=t_ns, publish_time=t_ns)
        writer.finish()
    return path


def test_replay_from_a_file_checks_each_change_and_its_time(system, tmp_path):
    first = [(0, "through.n_in", 4), (300_000_000, "through.n_in", 5)]
    good = _events_file(tmp_path / "good.mcap", first)
    assert replay_from(good, system).events == [
        (0, "through", "n_in", 4),
        (300_000_000, "through", "n_in", 5),
    ]
    off = _events_file(tmp_path / "off.mcap", [(250_000_000, "through.n_in", 5)])
    with pytest.raises(
        EventsFileError,
        match=r"/events at t = 0\.25 s: not a base step of this scenario \(base step 0\.1 s\)",
    ):
        replay_from(off, system)
    early = tmp_path / "early.mcap"  # a run's epoch 1 s: log time 0.9 s is t = -0.1 s
    with open(early, "wb") as stream:
        writer = McapWriter(stream)
        writer.start(profile="ros2", library="test")
        schema = writer.register_schema(EVENT_SCHEMA_NAME, "ros2msg", EVENT_SCHEMA.encode())
        channel = writer.register_channel("/events", "cdr", schema, {"log_epoch_ns": str(10**9)})
        for t_ns in (1_000_000_000, 900_000_000):
            data = encode_event("through.n_in", 5)
            writer.add_message(channel, log_time=t_ns, data=data, publish_time=t_ns)
        writer.finish()
    with pytest.raises(EventsFileError, match=r"t = -0\.1 s: not a base step"):
        replay_from(early, system)
    wrong = _events_file(tmp_path / "wrong.mcap", [(300_000_000, "through.n_in", 1.5)])
    with pytest.raises(EventsFileError, match=r"t = 0\.3 s: through\.n_in: expected an integer"):
        replay_from(wrong, system)
    with pytest.raises(EventsFileError, match="cannot read"):
        replay_from(tmp_path / "none.mcap", system)


def test_an_events_file_with_a_target_that_is_not_utf8_is_refused(system, tmp_path):
    """Bytes that are not UTF-8 in a message's target: a one-line error, not a traceback."""
    from master.ros2msg import CDR_HEADER
    from master.steering import EVENTS_TOPIC

    path = tmp_path / "bad.mcap"
    with open(path, "wb") as stream:
        writer = McapWriter(stream)
        writer.start(profile="ros2", library="test")
        schema = writer.register_schema(EVENT_SCHEMA_NAME, "ros2msg", EVENT_SCHEMA.encode())
        channel = writer.register_channel(EVENTS_TOPIC, "cdr", schema)
        body = (3).to_bytes(4, "little") + b"\xff\xfe\0" + bytes(1) + (2).to_bytes(4, "little")
        writer.add_message(channel, 0, CDR_HEADER + body + b"1\0" + bytes(10), 0)
        writer.finish()
    with pytest.raises(EventsFileError, match="not a readable recording with /events"):
        replay_from(path, system)
