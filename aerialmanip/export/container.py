"""The MCAP container written in bulk: the records ``mcap.writer.Writer`` writes, byte for byte.

``Writer.add_message`` is one Python call per message: seconds for the tens of thousands of
messages of a minute's flight (docs/export.md, "Bulk container").  :func:`write_container` writes the same file (the Writer's defaults: zstd chunks of
1 MiB, every index, schemas and channels repeated in the summary, statistics, summary offsets,
CRCs) from whole streams at once: each stream's Message records are laid out with numpy (its
payloads have one size), then cut into chunks where the Writer would cut them.  Every other
record is the ``mcap`` package's own (:mod:`mcap.records`), written by its own code.
``tests/test_mcap.py`` checks that the file equals the Writer's byte for byte.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass

import numpy as np

CHUNK_SIZE = 1024 * 1024
"""Uncompressed bytes after which a chunk is closed (mcap.writer.Writer's default)."""


@dataclass
class Channel:
    """One channel and its messages, in log-time order within the channel.

    payloads: (N, size) uint8, or N bytes objects.  log_ns: (N,) int64 ns (also the publish time).
    """

    topic: str
    message_encoding: str
    schema_name: str
    schema_encoding: str
    schema_data: bytes
    metadata: dict
    payloads: object
    log_ns: np.ndarray


def write_container(stream, channels: list[Channel], profile: str, library: str, metadata: dict[str, dict[str, str]]) -> None:
    """Write an MCAP file to the binary ``stream``: every message of ``channels`` in log-time order
    (ties: channel order), sequence = its index in its channel; then the ``metadata`` records."""
    from mcap.data_stream import RecordBuilder
    from mcap.records import Channel as ChannelRecord
    from mcap.records import DataEnd, Header, Metadata, MetadataIndex, Schema, Statistics
    from mcap.writer import MCAP0_MAGIC

    out = _Output(stream, RecordBuilder())
    stream.write(MCAP0_MAGIC)
    Header(profile, library).write(out.records)
    out.flush()
    schemas, schema_ids, channel_records = [], {}, []
    chunk = RecordBuilder()  # the Writer puts schemas and channels in the first chunk
    for channel in channels:
        key = (channel.schema_name, channel.schema_encoding, channel.schema_data)
        if key not in schema_ids:
            schema_ids[key] = len(schemas) + 1
            schemas.append(Schema(id=schema_ids[key], name=channel.schema_name, encoding=channel.schema_encoding,
                                  data=channel.schema_data))
            schemas[-1].write(chunk)
        channel_records.append(ChannelRecord(id=len(channel_records) + 1, topic=channel.topic, message_encoding=channel.message_encoding,
                                             schema_id=schema_ids[key], metadata=channel.metadata))
        channel_records[-1].write(chunk)
    prefix = chunk.end()

    messages = _message_records(channels)
    chunk_indexes, metadata_indexes = [], []

    def write_metadata():  # the Writer writes metadata when asked: after the chunks closed so far
        for name, data in metadata.items():
            offset = out.tell()
            Metadata(name=name, metadata=data).write(out.records)
            metadata_indexes.append(MetadataIndex(offset=offset, length=out.records.count, name=name))
            out.flush()

    for start, stop, first, full in _chunk_bounds(messages.lengths, len(prefix)):
        if stop == len(messages) and not full:  # the chunk still open when the messages end closes in finish()
            write_metadata()
        chunk_indexes.append(out.chunk(prefix if first else b"", messages, start, stop))
    if len(metadata_indexes) < len(metadata):
        write_metadata()
    DataEnd(0).write(out.records)
    out.flush()

    channel_ids, first, count = np.unique(messages.ids, return_index=True, return_counts=True)
    in_order = np.argsort(first)  # the Writer counts in the order each channel's first message came
    times = messages.times
    statistics = Statistics(
        message_count=len(messages), schema_count=len(schemas), channel_count=len(channel_records), attachment_count=0,
        metadata_count=len(metadata), chunk_count=len(chunk_indexes),
        message_start_time=int(times.min()) if len(times) else 0, message_end_time=int(times.max()) if len(times) else 0,
        channel_message_counts=dict(zip(channel_ids[in_order].tolist(), count[in_order].tolist())),
    )
    out.summary(schemas, channel_records, statistics, chunk_indexes, metadata_indexes)


class _Output:
    """The stream and the record builder the Writer flushes into it."""

    def __init__(self, stream, records):
        self.stream, self.records = stream, records

    def tell(self) -> int:
        return self.stream.tell()

    def flush(self) -> None:
        self.stream.write(self.records.end())

    def chunk(self, prefix: bytes, messages: "_Messages", start: int, stop: int):
        """One zstd Chunk record of ``prefix`` and messages start..stop-1, and its MessageIndex
        records; returns its ChunkIndex."""
        import zstandard
        from mcap.records import Chunk, ChunkIndex

        lengths, times, ids = messages.lengths[start:stop], messages.times[start:stop], messages.ids[start:stop]
        data = prefix + messages.joined(start, stop)
        compressed = zstandard.compress(data)
        start, end = int(times.min()), int(times.max())
        record = Chunk(compression="zstd", data=compressed, message_start_time=start, message_end_time=end,
                       uncompressed_crc=zlib.crc32(data), uncompressed_size=len(data))
        self.flush()
        chunk_start = self.tell()
        record.write(self.records)
        index = ChunkIndex(message_start_time=start, message_end_time=end, chunk_start_offset=chunk_start,
                           chunk_length=self.records.count, message_index_offsets={}, message_index_length=0,
                           compression="zstd", compressed_size=len(compressed), uncompressed_size=len(data))
        self.flush()
        index_start = self.tell()
        offsets = len(prefix) + np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
        channel_ids, first = np.unique(ids, return_index=True)
        for channel_id in channel_ids[np.argsort(first)].tolist():  # the order channels appear in the chunk
            mine = ids == channel_id
            index.message_index_offsets[channel_id] = index_start + self.records.count
            self.records.write(_message_index(channel_id, times[mine], offsets[mine]))
        index.message_index_length = self.records.count
        self.flush()
        return index

    def summary(self, schemas, channels, statistics, chunk_indexes, metadata_indexes) -> None:
        """The summary section, its offsets and the footer, as ``Writer.finish`` writes them."""
        from mcap.data_stream import RecordBuilder
        from mcap.opcode import Opcode
        from mcap.records import Footer, SummaryOffset
        from mcap.writer import MCAP0_MAGIC

        summary_start = self.tell()
        builder = RecordBuilder()
        offsets = []
        groups = ((Opcode.SCHEMA, schemas), (Opcode.CHANNEL, channels), (Opcode.STATISTICS, [statistics]),
                  (Opcode.CHUNK_INDEX, chunk_indexes), (Opcode.ATTACHMENT_INDEX, []), (Opcode.METADATA_INDEX, metadata_indexes))
        for opcode, group in groups:
            group_start = builder.count
            for record in group:
                record.write(builder)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + group_start,
                                         group_length=builder.count - group_start))
        summary_offset_start = summary_start + builder.count
        for offset in offsets:
            offset.write(builder)
        data = builder.end()
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start if data else 0, summary_offset_start),
                         zlib.crc32(data))
        self.stream.write(data)
        Footer(summary_start=summary_start if data else 0, summary_offset_start=summary_offset_start, summary_crc=crc).write(self.records)
        self.flush()
        self.stream.write(MCAP0_MAGIC)


@dataclass
class _Messages:
    """Every Message record of a file: one byte array (channel after channel) and, in log-time
    order, where each record starts in it, its length, log time and channel id."""

    data: np.ndarray
    source: np.ndarray
    lengths: np.ndarray
    times: np.ndarray
    ids: np.ndarray

    def __len__(self) -> int:
        return len(self.lengths)

    def joined(self, start: int, stop: int) -> bytes:
        """Records start..stop-1 end to end: byte k of the result is byte k - dest_i of record i."""
        lengths = self.lengths[start:stop]
        dest = np.cumsum(lengths) - lengths
        index = np.repeat(self.source[start:stop] - dest, lengths) + np.arange(int(lengths.sum()))
        return self.data[index].tobytes()


def _message_records(channels: list[Channel]) -> _Messages:
    """Every Message record, laid out per channel, ordered by log time (ties: channel order)."""
    flats, sources, lengths, times, ids = [], [], [], [], []
    base = 0
    for channel_id, channel in enumerate(channels, start=1):
        log_ns = np.asarray(channel.log_ns, dtype=np.int64)
        flat, sizes = _channel_records(channel_id, channel.payloads, log_ns)
        flats.append(flat)
        sources.append(base + np.cumsum(sizes) - sizes)
        lengths.append(sizes)
        times.append(log_ns)
        ids.append(np.full(len(log_ns), channel_id, dtype=np.int64))
        base += len(flat)
    times, ids = np.concatenate(times), np.concatenate(ids)
    order = np.lexsort((ids, times))  # stable: a channel's own order is kept at equal times
    return _Messages(np.concatenate(flats), np.concatenate(sources)[order], np.concatenate(lengths)[order], times[order], ids[order])


_MESSAGE_OPCODE = 0x05
_MESSAGE_INDEX_OPCODE = 0x07


def _channel_records(channel_id: int, payloads, log_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A channel's Message records end to end (opcode, length, channel id, sequence, log and
    publish time, data) as uint8, and each record's length."""
    n = len(log_ns)
    if isinstance(payloads, np.ndarray) and n:
        size = payloads.shape[1]
        layout = np.dtype([("opcode", "u1"), ("length", "<u8"), ("channel", "<u2"), ("sequence", "<u4"),
                           ("log", "<u8"), ("publish", "<u8"), ("data", "u1", (size,))])
        rows = np.empty(n, dtype=layout)
        rows["opcode"], rows["length"], rows["channel"] = _MESSAGE_OPCODE, 22 + size, channel_id
        rows["sequence"] = np.arange(n)
        rows["log"] = rows["publish"] = log_ns
        rows["data"] = payloads
        return rows.view(np.uint8), np.full(n, layout.itemsize, dtype=np.int64)
    records = [struct.pack("<BQHIQQ", _MESSAGE_OPCODE, 22 + len(data), channel_id, i, t, t) + bytes(data)
               for i, (t, data) in enumerate(zip(log_ns.tolist(), payloads))]
    return np.frombuffer(b"".join(records), dtype=np.uint8), np.array([len(r) for r in records], dtype=np.int64)


def _message_index(channel_id: int, times: np.ndarray, offsets: np.ndarray) -> bytes:
    """A MessageIndex record: channel id, then (log time, offset in the chunk) pairs."""
    pairs = np.empty((len(times), 2), dtype="<u8")
    pairs[:, 0], pairs[:, 1] = times, offsets
    body = struct.pack("<HI", channel_id, pairs.nbytes) + pairs.tobytes()
    return struct.pack("<BQ", _MESSAGE_INDEX_OPCODE, len(body)) + body


def _chunk_bounds(lengths: np.ndarray, prefix: int, chunk_size: int = CHUNK_SIZE):
    """(start, stop, holds the prefix, closed by size) of each chunk: the Writer closes a chunk
    after the message that takes it past ``chunk_size`` bytes (the first chunk starts with the
    schemas and channels, ``prefix`` bytes)."""
    cumulative = np.cumsum(lengths)
    start, base, first = 0, 0, True
    while start < len(lengths):
        used = (prefix if first else 0) + cumulative[start:] - base  # bytes in the chunk after each message
        past = int(np.searchsorted(used, chunk_size, side="right"))
        stop = start + past + 1 if past < len(used) else len(lengths)
        yield start, stop, first, past < len(used)
        base, start, first = cumulative[stop - 1], stop, False
