"""`cosim recover` on partial files made here by mcap's own Writer (a run killed while its
recorder wrote: the header, metadata, an attachment and the chunks written so far, the last
perhaps cut): every message of a whole chunk comes back as it was (topic, schema, times,
sequence, data), read by mcap's reader; the run metadata says failed, killed, how many
messages up to which time. Fast: no run, no FMU."""

from __future__ import annotations

import fcntl
import io

import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from master.recover import RecoverError, recover

SCHEMA = b"float64 x\n"
PER_CHUNK = 10  # messages (of 16 bytes + record overhead) that fill one chunk


START_NS = 999_000_000_000  # the first log time: near 1000 s, the 9 digits shown reach 1 us


def _stream(messages: int, finish: bool = False, run_metadata: bool = False) -> bytes:
    """A recording as the recorder writes one: profile ros2, start metadata, an attachment,
    /a and /b interleaved (log time 1 ms apart from 999 s, publish time + 7 ns, sequence from
    1), /c without a schema (schema id 0) every fifth message; at the end, metadata named
    before and after "run" (``notes``, ``scenario``) and a run record if asked."""
    out = io.BytesIO()
    writer = Writer(out, chunk_size=PER_CHUNK * 60, compression=CompressionType.NONE)
    writer.start(profile="ros2", library="test")
    writer.add_metadata("scenario", {"name": "partial"})
    writer.add_attachment(1, 2, "scenario.yaml", "application/yaml", b"name: partial\n")
    schema = writer.register_schema("test/msg/X", "ros2msg", SCHEMA)
    channels = [
        writer.register_channel(topic, "cdr", schema, {"unit": topic[1:]}) for topic in ("/a", "/b")
    ]
    plain = writer.register_channel("/c", "json", 0, {})
    for k in range(messages):
        t = START_NS + 1_000_000 * k
        payload = b"\0\1\0\0" + k.to_bytes(4, "little") + bytes(8)
        if k % 5 == 4:
            writer.add_message(plain, t, b'{"k": %d}' % k, t + 7, k // 5 + 1)
        else:
            writer.add_message(channels[k % 2], t, payload, t + 7, k // 2 + 1)
    writer.add_metadata("notes", {"late": "0"})
    if run_metadata:
        writer.add_metadata("run", {"status": "ok"})
    if finish:
        writer.finish()
    return out.getvalue()


def _in_whole_chunks(finished: bytes, size: int) -> int:
    """How many messages the chunks lying wholly in the first ``size`` bytes hold, by mcap's
    chunk index of the finished file (message k has log time k + 1 ms)."""
    chunks = make_reader(io.BytesIO(finished)).get_summary().chunk_indexes
    ends = [c.message_end_time for c in chunks if c.chunk_start_offset + c.chunk_length <= size]
    return (max(ends) - START_NS) // 1_000_000 + 1 if ends else 0


def _messages(data: bytes) -> list[tuple]:
    reader = make_reader(io.BytesIO(data))
    return [
        (
            c.topic,
            c.metadata,
            s and s.name,
            s and s.data,
            m.log_time,
            m.publish_time,
            m.sequence,
            m.data,
        )
        for s, c, m in reader.iter_messages(log_time_order=False)
    ]


def test_every_message_of_the_whole_chunks_comes_back_with_run_metadata(tmp_path):
    messages = 3 * PER_CHUNK + 4  # three whole chunks, the fourth never written
    partial = tmp_path / "run.mcap.part"
    partial.write_bytes(_stream(messages, run_metadata=True))
    result = recover(partial)
    out = tmp_path / "run.mcap"
    assert result.output == out and not (tmp_path / "run.mcap.recovering").exists()
    got = _messages(out.read_bytes())
    want = _messages(_stream(messages, finish=True))
    assert got == want[: len(got)]
    assert len(got) == _in_whole_chunks(_stream(messages, finish=True), partial.stat().st_size)
    assert len(got) >= 2 * PER_CHUNK
    assert result.messages == len(got) and result.last_time_s == got[-1][4] / 1e9
    reader = make_reader(open(out, "rb"))
    assert reader.get_header().profile == "ros2"
    records = [(m.name, m.metadata) for m in reader.iter_metadata()]
    assert [name for name, _ in records] == ["scenario", "notes", "run"]  # its run replaced
    metadata = dict(records)
    assert metadata["scenario"] == {"name": "partial"}
    run = metadata["run"]
    assert run["status"] == "failed" and "killed" in run["reason"]
    assert run["messages"] == str(len(got)) and float(run["simulated_s"]) == got[-1][4] / 1e9
    last = got[-1][4]  # whole ms from 999 s: the reason shows it to 9 digits
    assert f"t = {last // 10**9}.{last % 10**9 // 10**6:03d} s" in run["reason"]
    assert "run.mcap.part" in run["reason"]
    assert run["reason"].endswith(f"(reading stopped at: {result.stopped_at})")
    assert metadata["notes"] == {"late": "0"}
    assert {m[0] for m in got} == {"/a", "/b", "/c"} and got[4][2] is None  # /c: no schema
    (attachment,) = list(reader.iter_attachments())
    assert (attachment.name, attachment.media_type, attachment.data) == (
        "scenario.yaml",
        "application/yaml",
        b"name: partial\n",
    )
    assert (attachment.create_time, attachment.log_time) == (1, 2)  # as add_attachment got them


@pytest.mark.parametrize("cut", [1, 100, 301])
def test_a_file_cut_inside_a_chunk_keeps_the_chunks_before(tmp_path, cut):
    whole = _stream(4 * PER_CHUNK)
    partial = tmp_path / "cut.mcap.part"
    partial.write_bytes(whole[:-cut])
    result = recover(partial, tmp_path / "named.mcap")
    got = _messages((tmp_path / "named.mcap").read_bytes())
    finished = _stream(4 * PER_CHUNK, finish=True)
    assert got == _messages(finished)[: len(got)]
    assert len(got) == _in_whole_chunks(finished, len(whole) - cut) > 0
    assert result.stopped_at != "end of file"
    # the reader's error: its type, and its message when it has one
    assert result.stopped_at.split(":")[0] in ("EndOfFile", "error")
    assert result.stopped_at in ("EndOfFile",) or ": " in result.stopped_at
    assert not result.stopped_at.endswith(": ")


def test_a_chunk_that_fails_its_crc_ends_the_reading(tmp_path):
    """A byte flipped in the second chunk's data: its CRC fails (mcap's reader checks it), so
    only the first chunk's messages are recovered, not a corrupt one."""
    whole = bytearray(_stream(4 * PER_CHUNK))
    finished = _stream(4 * PER_CHUNK, finish=True)
    chunks = make_reader(io.BytesIO(finished)).get_summary().chunk_indexes
    second = chunks[1]
    whole[second.chunk_start_offset + second.chunk_length - 3] ^= 0xFF
    partial = tmp_path / "crc.mcap.part"
    partial.write_bytes(bytes(whole))
    result = recover(partial)
    got = _messages((tmp_path / "crc.mcap").read_bytes())
    assert len(got) == _in_whole_chunks(finished, second.chunk_start_offset)
    assert got == _messages(finished)[: len(got)]
    assert "crc" in result.stopped_at.lower()


def test_what_cannot_be_recovered_is_refused_naming_the_file(tmp_path):
    finished = tmp_path / "done.mcap.part"  # notes (before run by name) come first
    finished.write_bytes(_stream(5, finish=True, run_metadata=True))
    with pytest.raises(RecoverError, match=r"done\.mcap\.part: a finished recording \(status ok\)"):
        recover(finished)
    with pytest.raises(RecoverError, match="no such file"):
        recover(tmp_path / "none.mcap.part")
    empty = tmp_path / "empty.mcap.part"
    empty.write_bytes(_stream(0)[:20])
    with pytest.raises(RecoverError, match="no MCAP records to recover"):
        recover(empty)
    plain = tmp_path / "plain.mcap"
    plain.write_bytes(_stream(30))
    with pytest.raises(RecoverError, match="name the recovered file with -o"):
        recover(plain)
    held = tmp_path / "held.mcap.part"
    held.write_bytes(_stream(30))
    with open(held, "rb") as writing:
        fcntl.flock(writing.fileno(), fcntl.LOCK_EX)
        with pytest.raises(RecoverError, match="a run is still writing it"):
            recover(held)
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "done.mcap.part",
        "empty.mcap.part",
        "held.mcap.part",
        "plain.mcap",
    ]
