"""Recordings for the ROS 2 tools: rosbags' AnyReader reads every message of every channel
(header profile ros2, /tf as tf2_msgs/msg/TFMessage, all CDR), and each decodes to what
mcap-ros2-support's decoder reads (two independent CDR readers); sequence numbers count per
channel; --log-epoch moves every log time and header stamp and nothing else."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader
from ruamel.yaml import YAML

from cosim.app.cli import twin_application
from master.mcap_writer import McapWriter
from master.rosbag2 import BagError, write_bag
from master.run import run_scenario
from master.steering import EventsChannel, read_events

APP = twin_application()
STOP = 0.05
EPOCH_NS = 1_767_225_600_123_456_789


def plain(value):
    """A decoded message as nested dicts and lists, from either decoder's objects."""
    if dataclasses.is_dataclass(value):
        return {
            f.name: plain(getattr(value, f.name))
            for f in dataclasses.fields(value)
            if not f.name.startswith("__")
        }  # rosbags' __msgtype__
    if hasattr(value, "__slots__"):
        return {name: plain(getattr(value, name)) for name in value.__slots__}
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    return value


def events_file(path: Path) -> Path:
    """A recording with only /events: one push on the flange and a gain change."""
    with open(path, "wb") as stream:
        writer = McapWriter(stream)
        writer.start(profile="ros2", library="test")
        events = EventsChannel(writer)
        events.write(20_000_000, "mechanics", "f_ext[1]", 40.0)
        events.write(30_000_000, "controller", "kp[2]", 150.0)
        writer.finish()
    return path


def record(folder: Path, name: str, **options) -> Path:
    scenario = APP.resolve_scenario("paper_ctc_twin")
    APP.prepare_run(scenario)
    out = folder / f"{name}.mcap"
    run_scenario(
        scenario, out, stop_time=STOP, fmu_search=APP.fmu_search(), progress=False, **options
    )
    return out


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    folder = tmp_path_factory.mktemp("rosbag")
    steering = events_file(folder / "steering.mcap")
    return (
        record(folder, "plain", events_from=steering),
        record(folder, "epoch", events_from=steering, log_epoch_ns=EPOCH_NS),
    )


def mcap_messages(path: Path) -> list:
    with open(path, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        return [
            (c.topic, m.log_time, m.sequence, plain(d))
            for _, c, m, d in reader.iter_decoded_messages(log_time_order=False)
        ]


def test_anyreader_reads_every_message_as_the_mcap_decoder_does(recordings, tmp_path):
    recording = recordings[0]
    with open(recording, "rb") as stream:
        reader = make_reader(stream)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
    bag = write_bag(recording, tmp_path / "bag").parent
    with AnyReader([bag]) as bag_reader:
        topics = {c.topic for c in bag_reader.connections}
        ours = [
            (c.topic, t, plain(bag_reader.deserialize(raw, c.msgtype)))
            for c, t, raw in bag_reader.messages()
        ]
    assert (
        topics
        == {c.topic for c in summary.channels.values()}
        >= {"/tf", "/joint_states", "/robot_description", "/events", "/controller", "/mechanics"}
    )
    theirs = mcap_messages(recording)
    assert len(ours) == len(theirs) == summary.statistics.message_count
    key = lambda m: (m[0], m[1])  # noqa: E731 - both in (topic, time) order
    for (topic, t, message), (topic_2, t_2, _, message_2) in zip(
        sorted(ours, key=key), sorted(theirs, key=lambda m: (m[0], m[1], m[2]))
    ):
        assert (topic, t, message) == (topic_2, t_2, message_2)


def test_sequence_numbers_count_per_channel(recordings):
    numbers: dict[str, list[int]] = {}
    for topic, _, sequence, _ in mcap_messages(recordings[0]):
        numbers.setdefault(topic, []).append(sequence)
    for topic, sequence in numbers.items():
        assert sequence == list(range(1, len(sequence) + 1)), topic


def test_events_from_a_log_epoch_recording_act_at_their_simulated_times(recordings, tmp_path):
    """--events-from a run recorded with --log-epoch: its /events log times are the epoch
    plus the simulated times (20 ms and 30 ms, as events_file wrote them); the replay applies
    them at those simulated times, so it records what the run without an epoch recorded."""
    plain_run, epoch_run = recordings
    assert [(t, target, value) for t, target, value in read_events(epoch_run)] == [
        (20_000_000, "mechanics.f_ext[1]", 40.0),
        (30_000_000, "controller.kp[2]", 150.0),
    ]
    replay = record(tmp_path, "replay", events_from=epoch_run)
    assert mcap_messages(replay) == mcap_messages(plain_run)


def test_log_epoch_moves_every_log_time_and_stamp_only(recordings):
    plain_run, epoch_run = (mcap_messages(r) for r in recordings)
    assert len(plain_run) == len(epoch_run)
    for (topic, t, seq, message), (topic_2, t_2, seq_2, message_2) in zip(plain_run, epoch_run):
        assert (topic_2, t_2 - EPOCH_NS, seq_2) == (topic, t, seq)
        if topic == "/tf":
            for k, transform in enumerate(message_2["transforms"]):
                stamp = transform["header"]["stamp"]
                assert stamp["sec"] * 10**9 + stamp["nanosec"] == t_2
                transform["header"]["stamp"] = message["transforms"][k]["header"]["stamp"]
        if topic == "/joint_states":
            stamp = message_2["header"]["stamp"]
            assert stamp["sec"] * 10**9 + stamp["nanosec"] == t_2
            message_2["header"]["stamp"] = message["header"]["stamp"]
        assert message_2 == message, topic  # the rest is the same run


def empty_mcap(path: Path, profile: str) -> Path:
    """An MCAP of no channels and no messages, with this profile."""
    with open(path, "wb") as stream:
        writer = McapWriter(stream)
        writer.start(profile=profile, library="test")
        writer.finish()
    return path


def test_a_recording_that_is_not_ros2_is_refused(tmp_path):
    old = empty_mcap(tmp_path / "old.mcap", profile="")
    with pytest.raises(BagError, match="profile ''"):
        write_bag(old, tmp_path / "bag")
    for profile in ("ros1", "ros2-draft"):  # only exactly "ros2", before or after it by name
        other = empty_mcap(tmp_path / f"{profile}.mcap", profile=profile)
        with pytest.raises(BagError, match=f"profile '{profile}'"):
            write_bag(other, tmp_path / "bag")
    with pytest.raises(BagError, match="cannot read"):
        write_bag(tmp_path / "missing.mcap", tmp_path / "bag")


def test_events_replayed_from_a_file_are_applied_and_recorded(recordings):
    """The two changes of the steering file are in the run's /events, at their times, and the
    push shows in the mechanics' external work from the next step on."""
    messages = mcap_messages(recordings[0])
    events = [(t, m["target"], m["value"]) for topic, t, _, m in messages if topic == "/events"]
    assert events == [
        (20_000_000, "mechanics.f_ext[1]", "40.0"),
        (30_000_000, "controller.kp[2]", "150.0"),
    ]
    w_ext = {t: m["w_ext"] for topic, t, _, m in messages if topic == "/mechanics"}
    assert all(w_ext[t] == 0.0 for t in w_ext if t <= 20_000_000)
    assert w_ext[21_000_000] != 0.0


def assert_bag_span(metadata: Path, file: str, start_ns: int, duration_ns: int, count: int):
    """The bag's metadata.yaml gives the span and count, for the bag and for its one file."""
    info = YAML(typ="safe").load(metadata.read_text())["rosbag2_bagfile_information"]
    span = {
        "starting_time": {"nanoseconds_since_epoch": start_ns},
        "duration": {"nanoseconds": duration_ns},
        "message_count": count,
    }
    assert {key: info[key] for key in span} == span
    assert info["files"] == [{"path": file, **span}]


def test_a_bag_of_two_events_has_their_count_start_and_duration(tmp_path):
    """The rosbag2 fields of a recording of two messages at 20 and 30 ms (events_file), each
    derived by hand: 2 messages from 20 ms on, lasting 10 ms, in the bag and in its one file;
    rosbags' Reader reads that range (its end 1 ns past the last message) and the count."""
    recording = events_file(tmp_path / "events.mcap")
    path = write_bag(recording, tmp_path / "bag")
    assert_bag_span(path, "events.mcap", start_ns=20_000_000, duration_ns=10_000_000, count=2)
    with Reader(path.parent) as reader:
        assert (reader.start_time, reader.end_time) == (20_000_000, 30_000_001)
        assert [(c.topic, c.msgcount) for c in reader.connections] == [("/events", 2)]


def test_a_bag_goes_over_its_own_export_or_beside_its_recording_only(tmp_path):
    """The folder may hold this recording's earlier export (its metadata.yaml and file) or the
    recording alone (-o its own folder); with anything more, or with another file of the
    same name, the export is refused and the folder left as it was."""
    recording = events_file(tmp_path / "events.mcap")
    bag = tmp_path / "bag"
    write_bag(recording, bag)
    write_bag(recording, bag)  # over its own earlier export
    alone = tmp_path / "alone"
    alone.mkdir()
    write_bag(events_file(alone / "events.mcap"), alone)
    for folder in (bag, alone):
        with Reader(folder) as reader:
            assert reader.message_count == 2, folder
    for name in ("a", "b", "c", "d", "notes.txt"):  # 7 entries, the first 5 named
        (bag / name).write_text("mine\n")
    other = tmp_path / "other"
    other.mkdir()
    events_file(other / "events.mcap")  # the same name, not this recording
    for folder in (bag, other):
        before = {p.name: p.read_bytes() for p in folder.iterdir()}
        with pytest.raises(BagError, match="not an earlier export of events.mcap") as error:
            write_bag(recording, folder)
        shown = "a, b, c, d, events.mcap, ..." if folder == bag else "events.mcap"
        assert f"not empty ({shown}) and" in str(error.value)
        assert {p.name: p.read_bytes() for p in folder.iterdir()} == before, folder


def plain_mcap(
    path: Path, schema_encoding: str | None, statistics: bool = True, encoding: str = "cdr"
) -> Path:
    """A ros2-profile MCAP of mcap's own writer: one channel /x (messages ``encoding``) of one
    message, with a schema of ``schema_encoding`` (None: no schema), with or without its
    statistics."""
    from mcap.writer import Writer

    with open(path, "wb") as stream:
        writer = Writer(stream, use_statistics=statistics)
        writer.start(profile="ros2", library="test")
        schema_id = 0
        if schema_encoding is not None:
            schema_id = writer.register_schema("std_msgs/msg/Empty", schema_encoding, b"")
        channel = writer.register_channel("/x", encoding, schema_id)
        writer.add_message(channel, log_time=1, data=b"\x00\x01\x00\x00", publish_time=1)
        writer.finish()
    return path


def test_a_recording_without_statistics_or_a_ros2msg_schema_is_refused(tmp_path):
    bag = tmp_path / "bag"
    with pytest.raises(BagError, match="has no summary"):
        write_bag(plain_mcap(tmp_path / "a.mcap", "ros2msg", statistics=False), bag)
    for encoding in ("ros2idl", None):
        with pytest.raises(BagError, match="channel /x is cdr without a ros2msg schema"):
            write_bag(plain_mcap(tmp_path / "b.mcap", encoding), bag)
    with pytest.raises(BagError, match="channel /x is json without a ros2msg schema"):
        write_bag(plain_mcap(tmp_path / "c.mcap", "ros2msg", encoding="json"), bag)
    assert not bag.exists()


def test_a_bag_of_no_messages_starts_at_0_and_lasts_0(tmp_path):
    """rosbag2's fields for an empty recording (by hand): no messages, no time range."""
    empty = empty_mcap(tmp_path / "empty.mcap", profile="ros2")
    assert_bag_span(write_bag(empty, tmp_path / "bag"), "empty.mcap", 0, 0, 0)
    with Reader(tmp_path / "bag") as reader:
        assert (reader.message_count, reader.duration, list(reader.connections)) == (0, 0, [])


def test_another_bags_metadata_in_the_folder_is_left_alone(tmp_path):
    """A folder holding only another bag's metadata.yaml (naming a.mcap) is no earlier export
    of events.mcap: refused, the file unchanged (rosbag2 names a bag's files in it)."""
    recording = events_file(tmp_path / "events.mcap")
    folder = tmp_path / "bag"
    folder.mkdir()
    theirs = "rosbag2_bagfile_information:\n  version: 5\n  relative_file_paths: [a.mcap]\n"
    (folder / "metadata.yaml").write_text(theirs)
    with pytest.raises(BagError, match="not empty \\(metadata.yaml\\) and not an earlier"):
        write_bag(recording, folder)
    assert [p.name for p in folder.iterdir()] == ["metadata.yaml"]
    assert (folder / "metadata.yaml").read_text() == theirs


# the keys rosbag2's reader requires of a metadata.yaml from each version on
# (rosbag2_storage/include/rosbag2_storage/yaml.hpp, convert<BagMetadata>::decode)
ROSBAG2_REQUIRED_FROM = {
    1: {"version", "storage_identifier", "relative_file_paths", "duration", "starting_time"},
    2: {"message_count", "topics_with_message_count"},
    3: {"compression_format", "compression_mode"},
    5: {"files"},
    6: {"custom_data"},
    8: {"ros_distro"},
}


def test_the_bags_version_is_the_one_its_keys_are_of(tmp_path):
    """The metadata declares the version whose keys it holds: every key rosbag2 requires up to
    it, none it requires from a later one (a version 6 reader would want custom_data)."""
    info = YAML(typ="safe").load(
        write_bag(events_file(tmp_path / "e.mcap"), tmp_path / "b").read_text()
    )
    info = info["rosbag2_bagfile_information"]
    held = [v for v, keys in ROSBAG2_REQUIRED_FROM.items() if keys <= info.keys()]
    newest = max(v for v in held if all(u in held for u in ROSBAG2_REQUIRED_FROM if u <= v))
    later = min(v for v in ROSBAG2_REQUIRED_FROM if v > newest)
    assert newest <= info["version"] < later


def test_a_file_that_is_not_mcap_is_refused_as_such(tmp_path):
    """The MCAP format opens with its magic bytes (0x89 "MCAP0" CR LF): a CSV log saved under
    a .mcap name has none, and is refused as no readable MCAP file, no folder made."""
    text = tmp_path / "log.mcap"
    text.write_text("t,q1\n0.0,0.5\n")
    with pytest.raises(BagError, match="log.mcap: not a readable MCAP file"):
        write_bag(text, tmp_path / "bag")
    assert not (tmp_path / "bag").exists()


def test_a_metadata_yaml_that_is_not_utf8_is_no_earlier_export(tmp_path):
    """YAML is UTF-8 (or UTF-16/32 with a byte order mark): a metadata.yaml in Latin-1 ("café",
    its é the byte 0xE9) is no bag of this recording; refused as the folder's other files are,
    and left as it was."""
    recording = events_file(tmp_path / "events.mcap")
    folder = tmp_path / "bag"
    folder.mkdir()
    theirs = "# café\nrosbag2_bagfile_information: {relative_file_paths: [events.mcap]}\n"
    (folder / "metadata.yaml").write_bytes(theirs.encode("latin-1"))
    with pytest.raises(BagError, match="not empty \\(metadata.yaml\\) and not an earlier"):
        write_bag(recording, folder)
    assert (folder / "metadata.yaml").read_bytes() == theirs.encode("latin-1")


@pytest.mark.parametrize(
    "names, shown",
    [
        ("abcde", "a, b, c, d, e"),  # five: all of them
        ("abcdef", "a, b, c, d, e, ..."),  # six: the first five and more
    ],
)
def test_a_refused_folder_shows_its_first_five_names(tmp_path, names, shown):
    recording = events_file(tmp_path / "events.mcap")
    folder = tmp_path / "bag"
    folder.mkdir()
    for name in names:
        (folder / name).write_text("mine\n")
    with pytest.raises(BagError) as error:
        write_bag(recording, folder)
    assert f"not empty ({shown}) and" in str(error.value)
