"""master.mcap_info reads back unit channels of a file written with mcap's own Writer."""

import json

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from master.mcap_info import McapReadError, find_unit_channels, read_summary, read_unit_channel
from master.recorder import CDR_HEADER

# topic -> its fields (the recorder's "fields" metadata: members per field)
FIELDS = {"/arm": {"x": ["x"], "v": ["v[1]", "v[2]"]}, "/bus": {"y": ["y"]}}
# (topic, log time in ns, row); /arm's third message is written before its second
MESSAGES = [
    ("/arm", 0, [1.0, 2.0, 3.0]),
    ("/bus", 0, [7.0]),
    ("/arm", 2000, [5.0, 6.0, 7.0]),
    ("/bus", 1000, [8.0]),
    ("/arm", 1000, [4.0, 5.0, 6.0]),
]


@pytest.fixture
def recording(tmp_path):
    path = tmp_path / "units.mcap"
    with path.open("wb") as stream:
        writer = Writer(stream)
        writer.start()
        schema = writer.register_schema("unit", "ros2msg", b"float64[] data")
        ids = {
            topic: writer.register_channel(topic, "cdr", schema, {"fields": json.dumps(fields)})
            for topic, fields in FIELDS.items()
        }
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


@pytest.mark.parametrize("size", range(0, 8))
def test_a_file_of_a_few_bytes_is_an_error_naming_it(tmp_path, recording, size):
    stub = tmp_path / "stub.mcap"
    stub.write_bytes(recording.read_bytes()[:size])
    with pytest.raises(McapReadError, match=f"{stub}: "):
        read_summary(stub)
    with pytest.raises(McapReadError, match=f"{stub}: "):
        read_unit_channel(stub, "/arm")


def test_a_corrupt_compressed_chunk_is_an_error_naming_the_file(tmp_path):
    """A zstd chunk with bytes overwritten in its middle: the decompressor's own error (or the
    chunk's CRC) becomes a McapReadError, not a traceback."""
    path = tmp_path / "big.mcap"
    with path.open("wb") as stream:
        writer = Writer(stream, chunk_size=1 << 16)
        writer.start()
        schema = writer.register_schema("unit", "ros2msg", b"float64[] data")
        channel = writer.register_channel(
            "/arm", "cdr", schema, {"fields": json.dumps({"x": ["x"]})}
        )
        for k in range(20000):  # smooth values: zstd compresses them (random ones it stores)
            writer.add_message(
                channel,
                log_time=k,
                publish_time=k,
                data=CDR_HEADER + np.float64(np.sin(k / 100)).tobytes(),
            )
        writer.finish()
    with path.open("rb") as stream:
        chunk = make_reader(stream).get_summary().chunk_indexes[1]
    data = bytearray(path.read_bytes())
    middle = chunk.chunk_start_offset + chunk.chunk_length // 2  # inside its compressed records
    data[middle : middle + 64] = bytes(64)
    path.write_bytes(bytes(data))
    with pytest.raises(McapReadError, match=f"{path}: not a readable MCAP file"):
        read_unit_channel(path, "/arm")
