"""An MCAP writer for many small messages, made of mcap's public record classes.

mcap's ``Writer.add_message`` builds a record object and writes it field by field, and a
full chunk is compressed while the caller waits: the 10507 messages of a paper_ctc_twin
recording take about 130 ms that way against 50 ms here, next to a stepping loop of ~0.13 s
(benchmarks/bench_recording.py compares the two per message). :class:`McapWriter` writes the
same file (the same bytes as ``mcap.writer.Writer`` with its default options;
tests/test_recorder.py checks it) with the records serialised by ``mcap.records`` and
``mcap.data_stream`` (mcap's documented modules), except the two records written per message,
packed here at once:

- Message records: one struct pack per message (:func:`message_record`), or many records laid
  end to end by the caller and added in one go (:meth:`McapWriter.add_records`);
- MessageIndex records: the (log time, offset) pairs of a chunk packed in numpy.

A full chunk is compressed on a worker thread (zstandard, lz4 and zlib release the GIL) while
the next one fills, and written with its message indexes before anything that follows it in
the file.
"""

from __future__ import annotations

import io
import struct
import zlib
from collections import defaultdict
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

MAGIC = b"\x89MCAP0\r\n"  # the MCAP format's magic, at both ends of a file
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")  # opcode, record length, channel, sequence, times
MESSAGE_HEAD_SIZE = _MESSAGE_HEAD.size  # 31: log_time at bytes 15-22, publish_time at 23-30
_INDEX_HEAD = struct.Struct("<BQHI")  # opcode, record length, channel, length of the entries


def message_record(
    channel_id: int, t_ns: int, data: bytes, publish_time: int | None = None, sequence: int = 0
) -> bytes:
    """One MCAP Message record (log time ``t_ns``; publish time the same unless given)."""
    publish = t_ns if publish_time is None else publish_time
    return (
        _MESSAGE_HEAD.pack(Opcode.MESSAGE, 22 + len(data), channel_id, sequence, t_ns, publish)
        + data
    )


def _message_index_record(channel_id: int, entries: list) -> bytes:
    """A MessageIndex record: channel, then (log time, offset in the chunk) per message.
    ``entries``: (time, offset) tuples (one message) and (k, 2) arrays (many), in the order
    the messages were added."""
    parts, loose = [], []
    for entry in entries:
        if isinstance(entry, np.ndarray):
            if loose:
                parts.append(np.array(loose, dtype="<u8"))
                loose = []
            parts.append(entry.astype("<u8"))
        else:
            loose.append(entry)
    if loose:
        parts.append(np.array(loose, dtype="<u8"))
    pairs = np.concatenate(parts).tobytes() if parts else b""
    return _INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 6 + len(pairs), channel_id, len(pairs)) + pairs


def _widen(record, empty: bool, t_min: int, t_max: int) -> None:
    """Stretch a message time range (Statistics, or a chunk) over [t_min, t_max] (an empty
    one takes t_min as its start, as mcap's Writer does)."""
    if empty or t_min < record.message_start_time:
        record.message_start_time = t_min
    if t_max > record.message_end_time:
        record.message_end_time = t_max


class _OpenChunk:
    """The records of the chunk being filled, its time range and its message index."""

    def __init__(self):
        self.data = io.BytesIO()
        self.message_start_time = self.message_end_time = 0
        self.num_messages = 0
        self.index: dict[int, list] = {}  # channel -> entries (first-seen channel order)


def _compress(compression: str, data: bytes, level: int | None = None) -> tuple[bytes, int]:
    """(compressed data, CRC-32 of the uncompressed data); ``level``: zstd's (None: its
    default, 3, as mcap's Writer)."""
    if compression == "zstd":
        import zstandard

        packed = (
            zstandard.compress(data)
            if level is None
            else zstandard.ZstdCompressor(level=level).compress(data)
        )
    elif compression == "lz4":
        import lz4.frame

        packed = lz4.frame.compress(data)
    else:
        packed = data
    return packed, zlib.crc32(data)


class McapWriter:
    """Writes an MCAP file: ``start``, ``register_schema``/``register_channel``,
    ``add_message``/``add_records``, ``add_metadata``/``add_attachment``, ``finish`` (the
    methods of ``mcap.writer.Writer``, plus ``add_records``). ``compression``: "zstd",
    "lz4" or ""; ``zstd_level``: None for zstd's default (mcap's Writer's bytes); every
    index, the summary and the CRCs are written."""

    MAX_SEALED = 4  # chunks compressing at once, at most (~chunk_size each)

    def __init__(
        self,
        stream,
        chunk_size: int = 1 << 20,
        compression: str = "zstd",
        time_offset_ns: int = 0,
        zstd_level: int | None = None,
    ):
        if compression not in ("zstd", "lz4", ""):
            raise ValueError(f"compression is 'zstd', 'lz4' or '', got {compression!r}")
        # added to every message's log and publish time (a run's epoch); each channel's
        # metadata says it as log_epoch_ns, so readers can take it off again
        self.time_offset_ns = int(time_offset_ns)
        self._stream, self._chunk_size, self._compression = stream, chunk_size, compression
        self._zstd_level = zstd_level
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._statistics = Statistics(
            message_count=0,
            schema_count=0,
            channel_count=0,
            attachment_count=0,
            metadata_count=0,
            chunk_count=0,
            message_start_time=0,
            message_end_time=0,
            channel_message_counts=defaultdict(int),
        )
        self._sequence: dict[int, int] = defaultdict(int)  # channel -> messages so far
        self._chunk = _OpenChunk()
        self._sealed: list = []  # full chunks whose compression runs, oldest first
        self._compressor: ThreadPoolExecutor | None = None

    def _write(self, *records) -> int:
        """Write records at the end of the file; the offset of the first."""
        builder, offset = RecordBuilder(), self._stream.tell()
        for record in records:
            record.write(builder)
        self._stream.write(builder.end())
        return offset

    def start(self, profile: str = "", library: str = "") -> None:
        self._stream.write(MAGIC)
        self._write(Header(profile=profile, library=library))

    # ---- schemas and channels: records of the open chunk, repeated in the summary -----------

    def _add_to_chunk(self, record) -> None:
        builder = RecordBuilder()
        record.write(builder)
        self._chunk.data.write(builder.end())
        if self._chunk.data.tell() > self._chunk_size:
            self._seal()

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas.append(schema)
        self._statistics.schema_count += 1
        self._add_to_chunk(schema)
        return schema.id

    def register_channel(
        self,
        topic: str,
        message_encoding: str,
        schema_id: int,
        metadata: dict[str, str] | None = None,
    ) -> int:
        metadata = dict(metadata or {})
        if self.time_offset_ns:
            metadata["log_epoch_ns"] = str(self.time_offset_ns)
        channel = Channel(
            id=len(self._channels) + 1,
            topic=topic,
            message_encoding=message_encoding,
            schema_id=schema_id,
            metadata=metadata,
        )
        self._channels.append(channel)
        self._statistics.channel_count += 1
        self._add_to_chunk(channel)
        return channel.id

    # ---- messages -------------------------------------------------------------------------

    def add_message(
        self,
        channel_id: int,
        log_time: int,
        data: bytes,
        publish_time: int,
        sequence: int | None = None,
    ) -> None:
        """``sequence`` None: the message's number on its channel (1, 2, ...)."""
        self._sequence[channel_id] += 1
        if sequence is None:
            sequence = self._sequence[channel_id]
        log_time += self.time_offset_ns
        publish_time += self.time_offset_ns
        stats, chunk = self._statistics, self._chunk
        _widen(stats, stats.message_count == 0, log_time, log_time)
        stats.channel_message_counts[channel_id] += 1
        stats.message_count += 1
        _widen(chunk, chunk.num_messages == 0, log_time, log_time)
        chunk.index.setdefault(channel_id, []).append((log_time, chunk.data.tell()))
        chunk.num_messages += 1
        chunk.data.write(message_record(channel_id, log_time, data, publish_time, sequence))
        if chunk.data.tell() > self._chunk_size:
            self._seal()

    def add_records(self, channel_ids, times, sizes, data) -> None:
        """Add many messages given as complete Message records (``message_record`` bytes)
        laid end to end in ``data``, ``sizes`` bytes each, in order: the same file as
        ``add_message`` called once per message (their sequence numbers are set here), with
        the bookkeeping done per chunk's share in numpy and one buffer write."""
        ids = np.asarray(channel_ids, dtype=np.int64)
        ts = np.asarray(times, dtype=np.int64) + self.time_offset_ns
        ends = np.cumsum(np.asarray(sizes, dtype=np.int64))
        if len(ends) and ends[-1] != len(memoryview(data).cast("B")):
            raise ValueError(
                f"records of {int(ends[-1])} bytes in all, got "
                f"{len(memoryview(data).cast('B'))} bytes"
            )
        data = memoryview(self._numbered(ids, ends, data)).cast("B")
        first, count = 0, len(ends)
        while first < count:
            filled = self._chunk.data.tell()
            start = int(ends[first - 1]) if first else 0
            in_chunk = filled - start + ends[first:]  # chunk size after each message
            over = np.flatnonzero(in_chunk > self._chunk_size)
            last = first + (int(over[0]) + 1 if len(over) else len(in_chunk))
            offsets = np.concatenate([[filled], in_chunk[: last - first - 1]])
            self._book(ids[first:last], ts[first:last], offsets)
            self._chunk.data.write(data[start : int(ends[last - 1])])
            if len(over):  # as one by one: the message that overfills the chunk closes it
                self._seal()
            first = last

    def _numbered(self, ids: np.ndarray, ends: np.ndarray, data) -> np.ndarray:
        """A copy of the records with each one's sequence number (bytes 11-14 of a Message
        record) counting on its channel, as ``add_message`` numbers them, and the time offset
        added to its log and publish times (bytes 15-30)."""
        out = np.frombuffer(data, dtype=np.uint8).copy()
        if not len(ids):
            return out
        sequence = np.empty(len(ids), dtype="<u4")
        for channel_id in np.unique(ids).tolist():
            mine = ids == channel_id
            count = int(mine.sum())
            first = self._sequence[channel_id]
            sequence[mine] = np.arange(first + 1, first + count + 1)
            self._sequence[channel_id] = first + count
        starts = np.concatenate([[0], ends[:-1]])
        out[starts[:, None] + 11 + np.arange(4)] = sequence.view(np.uint8).reshape(-1, 4)
        if self.time_offset_ns:
            stamps = out[starts[:, None] + 15 + np.arange(16)].copy().view("<u8")
            stamps += np.uint64(self.time_offset_ns)
            out[starts[:, None] + 15 + np.arange(16)] = stamps.view(np.uint8).reshape(-1, 16)
        return out

    def _book(self, ids: np.ndarray, ts: np.ndarray, offsets: np.ndarray) -> None:
        """Statistics and chunk message index of messages going into the open chunk, as
        ``add_message`` keeps them (channels in first-seen order)."""
        stats, chunk = self._statistics, self._chunk
        t_min, t_max = int(ts.min()), int(ts.max())
        _widen(stats, stats.message_count == 0, t_min, t_max)
        stats.message_count += len(ids)
        _widen(chunk, chunk.num_messages == 0, t_min, t_max)
        chunk.num_messages += len(ids)
        channels, first_seen, counts = np.unique(ids, return_index=True, return_counts=True)
        for k in np.argsort(first_seen).tolist():
            channel_id = int(channels[k])
            stats.channel_message_counts[channel_id] += int(counts[k])
            mine = ids == channel_id
            chunk.index.setdefault(channel_id, []).append(
                np.stack([ts[mine], offsets[mine]], axis=1)
            )  # (k, 2) at once

    # ---- chunks: compressed on a worker thread, written in order -----------------------------

    def _seal(self) -> None:
        """Close the open chunk (if it holds messages) and start compressing it."""
        self._write_sealed(keep=self.MAX_SEALED - 1)
        chunk = self._chunk
        if chunk.num_messages == 0:
            return
        self._statistics.chunk_count += 1
        if self._compressor is None:
            self._compressor = ThreadPoolExecutor(1, thread_name_prefix="mcap-chunk")
        data = chunk.data.getvalue()
        self._sealed.append(
            (
                self._compressor.submit(_compress, self._compression, data, self._zstd_level),
                len(data),
                chunk,
            )
        )
        self._chunk = _OpenChunk()

    def _write_sealed(self, keep: int = 0) -> None:
        """Write sealed chunks, oldest first, each with its message indexes: those compressed
        already, and while more than ``keep`` are left, the oldest (waiting for it)."""
        while self._sealed and (self._sealed[0][0].done() or len(self._sealed) > keep):
            future, size, chunk = self._sealed.pop(0)
            packed, crc = future.result()
            chunk_start = self._write(
                Chunk(
                    compression=self._compression,
                    data=packed,
                    uncompressed_crc=crc,
                    uncompressed_size=size,
                    message_start_time=chunk.message_start_time,
                    message_end_time=chunk.message_end_time,
                )
            )
            index_start = self._stream.tell()
            indexes = [
                _message_index_record(channel_id, entries)
                for channel_id, entries in chunk.index.items()
            ]
            offsets = np.concatenate([[0], np.cumsum([len(r) for r in indexes])]).tolist()
            self._stream.write(b"".join(indexes))
            self._chunk_indexes.append(
                ChunkIndex(
                    message_start_time=chunk.message_start_time,
                    message_end_time=chunk.message_end_time,
                    chunk_start_offset=chunk_start,
                    chunk_length=index_start - chunk_start,
                    message_index_offsets={
                        channel_id: index_start + offset
                        for channel_id, offset in zip(chunk.index, offsets)
                    },
                    message_index_length=int(offsets[-1]),
                    compression=self._compression,
                    compressed_size=len(packed),
                    uncompressed_size=size,
                )
            )

    # ---- metadata and attachments: at once, after the chunks closed before them ------------

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._write_sealed()
        metadata = Metadata(name=name, metadata=data)
        offset = self._write(metadata)
        self._statistics.metadata_count += 1
        self._metadata_indexes.append(
            MetadataIndex(offset=offset, length=self._stream.tell() - offset, name=name)
        )

    def add_attachment(
        self, create_time: int, log_time: int, name: str, media_type: str, data: bytes
    ) -> None:
        self._write_sealed()
        offset = self._write(
            Attachment(
                create_time=create_time,
                log_time=log_time,
                name=name,
                media_type=media_type,
                data=data,
            )
        )
        self._statistics.attachment_count += 1
        self._attachment_indexes.append(
            AttachmentIndex(
                offset=offset,
                length=self._stream.tell() - offset,
                create_time=create_time,
                log_time=log_time,
                data_size=len(data),
                name=name,
                media_type=media_type,
            )
        )

    # ---- the end: summary section and footer ------------------------------------------------

    def abandon(self) -> None:
        """Stop without finishing the file (it could not be written): the worker thread ends,
        nothing more is written."""
        if self._compressor is not None:
            self._compressor.shutdown(cancel_futures=True)
            self._compressor = None

    def finish(self) -> None:
        """Write the open chunk, the summary and the footer (the stream stays open)."""
        self._seal()
        self._write_sealed()
        if self._compressor is not None:
            self._compressor.shutdown()
            self._compressor = None
        self._write(DataEnd(data_section_crc=0))
        summary_start = self._stream.tell()
        summary, offsets = RecordBuilder(), []
        groups = (
            (Opcode.SCHEMA, self._schemas),
            (Opcode.CHANNEL, self._channels),
            (Opcode.STATISTICS, [self._statistics]),
            (Opcode.CHUNK_INDEX, self._chunk_indexes),
            (Opcode.ATTACHMENT_INDEX, self._attachment_indexes),
            (Opcode.METADATA_INDEX, self._metadata_indexes),
        )
        for opcode, records in groups:
            group_start = summary.count
            for record in records:
                record.write(summary)
            offsets.append(
                SummaryOffset(
                    group_opcode=opcode,
                    group_start=summary_start + group_start,
                    group_length=summary.count - group_start,
                )
            )
        summary_offset_start = summary_start + summary.count
        for offset in offsets:
            offset.write(summary)
        footer = Footer(
            summary_start=summary_start, summary_offset_start=summary_offset_start, summary_crc=0
        )
        unsigned = RecordBuilder()
        footer.write(unsigned)  # the CRC covers the summary and the footer up to the CRC
        summary_data = summary.end()
        footer.summary_crc = zlib.crc32(unsigned.end()[:-4], zlib.crc32(summary_data))
        self._stream.write(summary_data)
        self._write(footer)
        self._stream.write(MAGIC)
