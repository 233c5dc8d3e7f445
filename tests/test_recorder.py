"""The recorder's MCAP writer (one message, many records, chunks compressed on a worker
thread) writes the very bytes mcap's own Writer writes."""

import io

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from master.mcap_writer import McapWriter, message_record
from master.recorder import CDR_HEADER, cdr_records, channel_layout


def _messages(count: int = 3000):
    """(channel index, time, CDR data) of a run of interleaved messages of 3 channels."""
    rng = np.random.default_rng(0)
    return [
        (k % 3, 1000 * k + (k % 3), CDR_HEADER + rng.normal(size=3).tobytes()) for k in range(count)
    ]


def _write(mode: str, chunk_size: int) -> bytes:
    """mode: 'mcap' (mcap's Writer.add_message), 'fast' (McapWriter.add_message one by one),
    'records' (add_records in uneven batches), 'mixed' (both, batch by batch). Metadata and
    an attachment in between. mcap's Writer is given each message's number on its channel as
    its sequence (1, 2, ...): what McapWriter numbers them by itself."""
    stream = io.BytesIO()
    writer = (Writer if mode == "mcap" else McapWriter)(stream, chunk_size=chunk_size)
    writer.start(profile="", library="test")
    schema = writer.register_schema("s", "ros2msg", b"float64[3] x\n")
    channels = [writer.register_channel(f"/c{i}", "cdr", schema) for i in range(3)]
    messages = _messages()
    counted = {c: 0 for c in channels}
    batches = np.split(np.arange(len(messages)), [1, 7, 300, 301, 1500, 2999])
    for number, batch in enumerate(batches):
        if number == 3:
            writer.add_metadata("between", {"k": "v"})
            writer.add_attachment(
                create_time=1, log_time=2, name="a.txt", media_type="text/plain", data=b"attached"
            )
        rows = [messages[k] for k in batch]
        if mode == "records" or (mode == "mixed" and number % 2):
            records = [message_record(channels[c], t, d) for c, t, d in rows]
            writer.add_records(
                [channels[c] for c, _, _ in rows],
                [t for _, t, _ in rows],
                [len(r) for r in records],
                b"".join(records),
            )
            continue
        for c, t, data in rows:
            counted[channels[c]] += 1
            if mode == "mcap":
                writer.add_message(
                    channels[c],
                    log_time=t,
                    data=data,
                    publish_time=t,
                    sequence=counted[channels[c]],
                )
            else:
                writer.add_message(channels[c], log_time=t, data=data, publish_time=t)
    writer.finish()
    return stream.getvalue()


@pytest.mark.parametrize("chunk_size", [4096, 1 << 20])  # many chunks, and one
def test_fast_paths_write_identical_files(chunk_size):
    reference = _write("mcap", chunk_size)
    assert _write("fast", chunk_size) == reference
    assert _write("records", chunk_size) == reference
    assert _write("mixed", chunk_size) == reference


@pytest.mark.parametrize("compression", ["zstd", "lz4", ""])
def test_messages_with_their_own_publish_times_and_sequences_as_mcap_writes_them(compression):
    """add_message with publish time and sequence, each compression: mcap's Writer's bytes."""
    files = []
    for ours in (False, True):
        stream = io.BytesIO()
        if ours:
            writer = McapWriter(stream, chunk_size=2048, compression=compression)
        else:
            writer = Writer(
                stream,
                chunk_size=2048,
                compression={
                    "zstd": CompressionType.ZSTD,
                    "lz4": CompressionType.LZ4,
                    "": CompressionType.NONE,
                }[compression],
            )
        writer.start(profile="ros2", library="test")
        channel = writer.register_channel(
            "/c",
            "cdr",
            writer.register_schema("s", "ros2msg", b"float64 x\n"),
            metadata={"unit": "m"},
        )
        for k, (_, t, data) in enumerate(_messages(500)):
            writer.add_message(
                channel, log_time=t, data=data, publish_time=t + 3 * k, sequence=k % 7
            )
        writer.finish()
        files.append(stream.getvalue())
    assert files[1] == files[0]


def test_fast_path_file_reads_back():
    data = _write("records", 4096)
    reader = make_reader(io.BytesIO(data))
    summary = reader.get_summary()
    assert summary.statistics.message_count == 3000 and len(summary.chunk_indexes) > 10
    got = [
        (m.channel_id, m.log_time, m.data) for _, _, m in reader.iter_messages(log_time_order=False)
    ]
    assert got == [(c + 1, t, d) for c, t, d in _messages()]


def test_cdr_records_are_the_single_message_records():
    rng = np.random.default_rng(1)
    values = rng.normal(size=(5, 4))
    times = np.array([0, 10, 2**40, 2**62, 7])
    built = cdr_records(3, times, values)
    assert [r.tobytes() for r in built] == [
        message_record(3, int(t), CDR_HEADER + row.tobytes()) for t, row in zip(times, values)
    ]
    block = np.zeros((5, 2 + built.shape[1] + 3), dtype=np.uint8)  # into columns of a block
    cdr_records(3, times, values, out=block[:, 2 : 2 + built.shape[1]])
    assert (
        np.array_equal(block[:, 2:-3], built) and not block[:, :2].any() and not block[:, -3:].any()
    )


def test_channel_layout_groups_arrays():
    layout = channel_layout(["q[2]", "e", "q[1]", "x[1]"])
    assert layout.schema == "float64[2] q\nfloat64 e\nfloat64[1] x\n"
    assert list(layout.order) == [2, 0, 1, 3]


def test_zstd_level_changes_the_chunks_not_the_messages():
    """The recorder's zstd level (the fast -3, and 19 for contrast) gives other chunk bytes
    than zstd's default but the same messages, read back by mcap's reader with CRCs checked."""
    smooth = [
        (k % 3, 1000 * k, CDR_HEADER + np.sin(1e-3 * k + np.arange(3)).tobytes())
        for k in range(3000)
    ]  # smooth values: the levels compress them differently
    files = {}
    for level in (None, -3, 19):
        stream = io.BytesIO()
        writer = McapWriter(stream, chunk_size=1 << 16, zstd_level=level)
        writer.start(profile="", library="test")
        schema = writer.register_schema("s", "ros2msg", b"float64[3] x\n")
        channels = [writer.register_channel(f"/c{i}", "cdr", schema) for i in range(3)]
        for c, t, data in smooth:
            writer.add_message(channels[c], log_time=t, data=data, publish_time=t)
        writer.finish()
        files[level] = stream.getvalue()
        reader = make_reader(io.BytesIO(files[level]), validate_crcs=True)
        read = [(ch.topic, m.log_time, m.data) for _, ch, m in reader.iter_messages()]
        assert read == [(f"/c{c}", t, d) for c, t, d in smooth]
    assert len(files[19]) < len(files[None]) < len(files[-3])


def test_a_log_message_stamps_the_seconds_and_nanoseconds_of_its_time():
    """rcl_interfaces/msg/Log's stamp is a builtin_interfaces/Time: whole seconds and the
    nanoseconds past them (0 .. 999999999), read back with rosbags' CDR reader."""
    from types import SimpleNamespace

    from rosbags.typesys import Stores, get_typestore

    from master.recorder import encode_log

    store = get_typestore(Stores.ROS2_HUMBLE)
    record = SimpleNamespace(status=1, category="logStatusWarning", message="slow")
    stamps = {}
    for t_ns in (300_000_000, 1_000_000_000, 1_500_000_000, 2_999_999_999, 86_400 * 10**9 + 7):
        log = store.deserialize_cdr(encode_log(t_ns, "drive", record), "rcl_interfaces/msg/Log")
        stamps[t_ns] = (log.stamp.sec, log.stamp.nanosec)
        assert (log.level, log.name, log.msg) == (30, "drive", "[logStatusWarning] slow")
    assert stamps == {
        300_000_000: (0, 300_000_000),
        1_000_000_000: (1, 0),
        1_500_000_000: (1, 500_000_000),
        2_999_999_999: (2, 999_999_999),
        86_400 * 10**9 + 7: (86_400, 7),
    }


# ---- a recorded run, read back with mcap's reader -----------------------------------------


class _StepHook:
    """A recorder hook (as the viewer's channels) with one message per step of ``unit`` on
    ``/hook``, stamped with that step's time: the recorder places a batch's hook messages
    before the unit's own message of the same row (master.viewer, on_batch)."""

    def __init__(self, unit: str):
        self.unit, self.channel, self.writer, self.orders = unit, None, None, []

    def on_start(self, sim, writer) -> None:
        schema = writer.register_schema("std_msgs/msg/Empty", "ros2msg", b"")
        self.channel = writer.register_channel("/hook", "cdr", schema)
        self.writer = writer

    def on_output(self, unit, t_ns, outputs) -> None:
        if unit == self.unit:
            self.writer.add_message(self.channel, log_time=t_ns, publish_time=t_ns, data=CDR_HEADER)

    def on_batch(self, batch) -> list:
        self.orders.append(batch.order)
        rows = batch.rows_of(self.unit)
        return [
            (row, self.unit, self.channel, t_ns, CDR_HEADER)
            for row, t_ns in zip(rows.tolist(), batch.times(self.unit, rows).tolist())
        ]


def _three_units(tmp_path, small_fmus) -> str:
    path = tmp_path / "three.yaml"
    path.write_text(
        f"""
name: three
stop_time: 1.0
auto_connect: false
units:
  a: {{fmu: {small_fmus["counter"]}, step: 0.1}}
  b: {{fmu: {small_fmus["counter"]}, step: 0.1}}
  echo: {{fmu: {small_fmus["echo"]}, step: 0.1}}
connections: [a.count -> echo.u]
"""
    )
    return path


def _file_order(path) -> list[tuple[str, int]]:
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        return [(ch.topic, m.log_time) for _, ch, m in reader.iter_messages(log_time_order=False)]


@pytest.mark.parametrize("hooked, position", [("b", 1), ("echo", 2)])
def test_a_hook_s_messages_of_three_units_go_before_their_unit_s_in_time_order(
    tmp_path, small_fmus, hooked, position
):
    """Three units stepping together (a unit count that is no power of two), a hook on the
    second or third: in the file, every message's time is at least the one before it, and
    each hook message comes right before its unit's message of the same time."""
    from master.run import run_scenario

    hook = _StepHook(hooked)
    out = tmp_path / "r.mcap"
    path = _three_units(tmp_path, small_fmus)
    run_scenario(path, out, engine="native", progress=False, extra_channels=hook)
    assert hook.orders  # the batched path was taken, with the unit where it was meant to be
    assert all(order.index(hooked) == position for order in hook.orders)
    order = _file_order(out)
    times = [t for _, t in order]
    assert times == sorted(times)
    hooks = [k for k, (topic, _) in enumerate(order) if topic == "/hook"]
    assert len(hooks) == 11  # t = 0 and the 10 steps
    assert all(order[k + 1] == (f"/{hooked}", order[k][1]) for k in hooks)


def test_the_drain_time_is_part_of_the_run_s_wall_time_after_the_loop(tmp_path, small_fmus):
    """The summary's drain_s is the wall time the run waited after its stepping loop for the
    recorder's writer thread (what `cosim bench` adds to the loop's for a recorded run): the
    loop and the drain are parts of the run, whose time the test measures itself."""
    import time

    from master.run import run_scenario

    path = _three_units(tmp_path, small_fmus)
    started = time.perf_counter()
    summary = run_scenario(path, tmp_path / "r.mcap", engine="native", progress=False)
    measured_s = time.perf_counter() - started
    assert summary.drain_s >= 0.0 and summary.wall_loop_s > 0.0
    assert summary.wall_recorded_s == summary.wall_loop_s + summary.drain_s
    assert summary.wall_recorded_s <= summary.wall_total_s <= measured_s


def test_the_chunks_are_up_to_1_mib_compressed_by_zstd_at_level_minus_3(tmp_path, small_fmus):
    """docs/architecture.md and docs/performance.md: zstd-compressed chunks of up to 1 MiB of
    messages, at zstd's fast level -3. The file's Chunk records as mcap's reader reads them:
    the run's few kB of messages in one zstd chunk, whose bytes are zstandard's compression
    of its records at level -3 (at zstd's default level 3 they differ)."""
    import zstandard
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    from master.run import run_scenario

    out = tmp_path / "r.mcap"
    run_scenario(_three_units(tmp_path, small_fmus), out, engine="native", progress=False)
    with open(out, "rb") as stream:
        chunks = [r for r in StreamReader(stream, emit_chunks=True).records if isinstance(r, Chunk)]
    assert len(chunks) == 1
    (chunk,) = chunks
    assert chunk.compression == "zstd" and chunk.uncompressed_size < 1 << 20
    records = zstandard.ZstdDecompressor().decompress(chunk.data)
    assert len(records) == chunk.uncompressed_size
    assert chunk.data == zstandard.ZstdCompressor(level=-3).compress(records)
    assert chunk.data != zstandard.ZstdCompressor(level=3).compress(records)
    with open(out, "rb") as stream:
        assert sum(1 for _ in make_reader(stream).iter_messages()) == 33  # 11 per unit


def _feedthrough_with_array(fmu, folder, second_unit: str):
    """The feedthrough FMU with its Real outputs y and gain renamed x[1] (in m) and x[2] (in
    ``second_unit``): one array field x of two elements."""
    import zipfile

    from c_fmus import FEEDTHROUGH_XML

    units = '<UnitDefinitions><Unit name="m"/><Unit name="rad"/></UnitDefinitions>\n  '
    xml = (
        FEEDTHROUGH_XML.replace("<TypeDefinitions>", units + "<TypeDefinitions>")
        .replace(
            'name="y" valueReference="1" causality="output" variability="continuous">\n'
            "      <Real/>",
            'name="x[1]" valueReference="1" causality="output" variability="continuous">\n'
            '      <Real unit="m"/>',
        )
        .replace(
            'name="gain" valueReference="2" causality="output" variability="constant" '
            'initial="exact">\n      <Real start="0"/>',
            'name="x[2]" valueReference="2" causality="output" variability="constant" '
            f'initial="exact">\n      <Real start="0" unit="{second_unit}"/>',
        )
    )
    assert xml.count('name="x[') == 2
    target = folder / f"x_{second_unit}.fmu"
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(target, "w") as dst:
        for name in src.namelist():
            data = xml.encode() if name == "modelDescription.xml" else src.read(name)
            dst.writestr(name, data)
    return target


@pytest.mark.parametrize("second_unit, expected", [("m", "m"), ("rad", "")])
def test_an_array_field_has_the_unit_its_elements_share_or_none(
    tmp_path, small_fmus, second_unit, expected
):
    """A channel's `units` metadata names a field's physical unit from the modelDescription:
    x[1] and x[2] both in m make the field x in m; x[1] in m and x[2] in rad have no one
    unit, and the field's is '' (unknown) rather than either element's."""
    import json

    from master.run import run_scenario

    fmu = _feedthrough_with_array(small_fmus["feedthrough"], tmp_path, second_unit)
    path = tmp_path / "array.yaml"
    path.write_text(f"name: array\nstop_time: 0.2\nunits:\n  f: {{fmu: {fmu}, step: 0.1}}\n")
    out = tmp_path / "r.mcap"
    run_scenario(path, out, progress=False)
    with open(out, "rb") as stream:
        (channel,) = [
            c for c in make_reader(stream).get_summary().channels.values() if c.topic == "/f"
        ]
    assert json.loads(channel.metadata["fields"])["x"] == ["x[1]", "x[2]"]
    assert json.loads(channel.metadata["units"])["x"] == expected


class _BrokenHook(_StepHook):
    """A hook with a bug: its second batch raises (in the recorder's writer thread)."""

    def on_batch(self, batch) -> list:
        if self.orders:
            raise ZeroDivisionError("the hook's bug")
        return super().on_batch(batch)


def test_a_bug_while_writing_a_batch_fails_the_run_with_a_readable_file_saying_why(
    tmp_path, small_fmus
):
    """The project's rule for a recorder that cannot write a batch for a reason other than
    the disk: the run fails, and its recording is kept, readable by mcap's reader, its run
    metadata "failed" with the error as the reason."""
    from master.run import run_scenario
    from master.schedule import SimulationError

    hook = _BrokenHook("b")
    out = tmp_path / "r.mcap"
    path = _three_units(tmp_path, small_fmus)
    path.write_text(path.read_text().replace("stop_time: 1.0", "stop_time: 30.0"))
    with pytest.raises(SimulationError, match="the hook's bug"):
        run_scenario(path, out, engine="native", progress=False, extra_channels=hook)
    with open(out, "rb") as stream:
        reader = make_reader(stream)
        run = {m.name: m.metadata for m in reader.iter_metadata()}["run"]
        assert any(True for _ in reader.iter_messages())
    assert run["status"] == "failed" and "the hook's bug" in run["reason"]
