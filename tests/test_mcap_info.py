"""master.mcap_info reads back unit channels of a file written with mcap's own Writer."""

import json

import numpy as np
import pytest
from mcap.writer import Writer

from master.mcap_info import McapReadError, find_unit_channels, read_unit_channel
from master.recorder import CDR_HEADER

# topic -> its fields (the recorder's "fields" metadata: members per field)
FIELDS = {"/arm": {"x": ["x"], "v": ["v[1]", "v[2]"]}, "/bus": {"y": ["y"]}}
# (topic, log time in ns, row); /arm's third message is written before its second
MESSAGES = [("/arm", 0, [1.0, 2.0, 3.0]), ("/bus", 0, [7.0]), ("/arm", 2000, [5.0, 6.0, 7.0]),
            ("/bus", 1000, [8.0]), ("/arm", 1000, [4.0, 5.0, 6.0])]


@pytest.fixture
def recording(tmp_path):
    path = tmp_path / "units.mcap"
    with path.open("wb") as stream:
        writer = Writer(stream)
        writer.start()
        schema = writer.register_schema("unit", "ros2msg", b"float64[] data")
        ids = {topic: writer.register_channel(topic, "cdr", schema,
                                              {"fields": json.dumps(fields)})
               for topic, fields in FIELDS.items()}
        for topic, t_ns, row in MESSAGES:
            data = CDR_HEADER + np.asarray(row, dtype="<f8").tobytes()
            writer.add_message(ids[topic], log_time=t_ns, data=data, publish_time=t_ns)
        writer.finish()
    return path


def test_a_unit_channel_comes_back_in_time_order_split_into_its_fields(recording):
    t, fields = read_unit_channel(recording, "/arm")
    assert t.tolist() == [0.0, 1e-6, 2e-6]
    assert fields["x"].tolist() == [1.0, 4.0, 5.0]
    assert fields["v"].tolist() == [[2.0, 3.0], [5.0, 6.0], [6.0, 7.0]]


def test_channels_are_found_by_the_fields_they_record(recording):
    arm, bus, none = find_unit_channels(recording, ("x", "v"), ("y",), ("y", "x"))
    assert arm[1]["x"].tolist() == [1.0, 4.0, 5.0]
    assert bus[0].tolist() == [0.0, 1e-6] and bus[1]["y"].tolist() == [7.0, 8.0]
    assert none is None


def test_a_missing_channel_or_file_is_an_error_naming_the_file(recording, tmp_path):
    with pytest.raises(McapReadError, match=f"{recording}: no unit channel '/hand'"):
        read_unit_channel(recording, "/hand")
    with pytest.raises(McapReadError, match="cannot read"):
        read_unit_channel(tmp_path / "absent.mcap", "/arm")
    truncated = tmp_path / "truncated.mcap"
    truncated.write_bytes(recording.read_bytes()[:200])
    with pytest.raises(McapReadError, match=f"{truncated}: "):
        read_unit_channel(truncated, "/arm")
