"""
Write chunked MCAP files as rosbag2 does, the chunks assembled by hand.

The layout is rosbag2's (its MCAP plugin on the C++ mcap writer): profile ``ros2``; a
channel's schema and channel records inside the chunk that holds its first message, in each
file; summary with schemas, channels, statistics, chunk indexes and metadata indexes, summary
offsets, footer with the summary CRC.

The message records of a chunk and their message indexes are hand-written (``McapWriter.write``
and ``write_batch``): ``mcap.writer.Writer.add_message`` builds a record object a message and
cannot take prepared records; measured here 250 k msg/s (one call a message, 256 KiB chunks)
against 750 k msg/s for ``write`` and 575 k msg/s for ``encode_rows`` + ``write_batch``; an
hour of a simulated session (10.8 M messages) would take 43 s to write instead of 3 s. So
``McapWriter`` assembles chunks itself and writes every other record through the library's
record classes.
"""

from __future__ import annotations

import array
import os
import struct
import zlib
from typing import BinaryIO

import numpy as np
from mcap.opcode import Opcode
from mcap.records import (Channel, ChunkIndex, DataEnd, Footer, Header, Metadata, MetadataIndex,
                          Schema, Statistics, SummaryOffset)

from ride_vibration.bag.mcap_records import (MAGIC, MESSAGE_HEADER, MESSAGE_STRUCT, OP_MESSAGE,
                                             RECORD_STRUCT, U16, chunk_compressor, encode)

DEFAULT_CHUNK_SIZE = 768 * 1024  # mcap C++ writer's default, as rosbag2 uses it

_U32 = struct.Struct('<I')
_CHUNK = struct.Struct('<BQQQQII')  # opcode, length, start, end, size, CRC, compression length


class DiskWriteError(OSError):
    """Writing to the disk failed (full, I/O error); the file ends at its last whole chunk."""


class McapWriter:
    """Write one chunked MCAP file; messages go through a chunk buffer of ``chunk_size`` bytes."""

    def __init__(self, path: str, library: str, compression: str | None = None,
                 chunk_size: int = DEFAULT_CHUNK_SIZE) -> None:
        """Create ``path`` (it must not exist) and write the magic and the header."""
        self.path = path
        self._file: BinaryIO = open(path, 'xb', buffering=0)  # each write whole or undone
        self._compress = chunk_compressor(compression)
        self.compression = compression or ''
        self.chunk_size = chunk_size
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self._announced: set[tuple[type, int]] = set()  # (Schema or Channel, id) written
        self._live: set[int] = set()  # the channels announced (a set of ints: per message)
        self.chunk_indexes: list[ChunkIndex] = []
        self.channel_counts: dict[int, int] = {}
        self.message_count = 0
        self.start_time = 2 ** 64 - 1
        self.end_time = 0
        self._offset = 0
        self.failed: OSError | None = None
        self._write(MAGIC + encode(Header('ros2', library)))
        self._new_chunk()

    @property
    def flushed_bytes(self) -> int:
        """Return the bytes written to the file so far (pending chunk excluded)."""
        return self._offset

    @property
    def pending_bytes(self) -> int:
        """Return the uncompressed bytes of the pending chunk."""
        return len(self._chunk)

    def _write(self, *parts: bytes) -> None:
        """Append ``parts`` whole; on an OSError cut the file back to where it was and raise."""
        if self.failed is not None:
            raise DiskWriteError(self.failed.errno, f'{self.path}: writing stopped earlier')
        size = sum(map(len, parts))
        try:
            done = os.writev(self._file.fileno(), parts)  # one call, no copy of the chunk
            while done < size:  # a short write: the rest, byte-exact
                rest = b''.join(parts)[done:]
                done += self._file.write(rest)
        except OSError as err:
            self.failed = err
            try:
                self._file.truncate(self._offset)
                self._file.seek(self._offset)
            except OSError:
                pass
            raise DiskWriteError(err.errno, f'{self.path}: {err.strerror}') from None
        self._offset += size

    def _new_chunk(self) -> None:
        self._chunk = bytearray()
        self._index: dict[int, array.array] = {}
        self._chunk_start = 2 ** 64 - 1
        self._chunk_end = 0
        self._chunk_announced: list[tuple[type, int]] = []

    def add_schema(self, schema: Schema) -> None:
        """Register a schema (written into the chunk of the first message that uses it)."""
        self.schemas[schema.id] = schema

    def add_channel(self, channel: Channel) -> None:
        """Register a channel (written into the chunk of its first message, as rosbag2 does)."""
        self.channels[channel.id] = channel
        self.channel_counts[channel.id] = 0

    def _announce(self, channel_id: int) -> None:
        """Put the schema and channel records into the chunk before the channel's first message."""
        channel = self.channels[channel_id]
        records = [(Channel, channel_id, channel)]
        if channel.schema_id and (Schema, channel.schema_id) not in self._announced:
            records.insert(0, (Schema, channel.schema_id, self.schemas[channel.schema_id]))
        for kind, record_id, record in records:
            self._chunk += encode(record)
            self._announced.add((kind, record_id))
            self._chunk_announced.append((kind, record_id))
        self._live.add(channel_id)

    def write(self, channel_id: int, log_time: int, data: bytes,
              publish_time: int | None = None) -> None:
        """Append one message to the pending chunk; write the chunk out once it is full."""
        if channel_id not in self._live:
            self._announce(channel_id)
        chunk = self._chunk
        index = self._index.get(channel_id)
        if index is None:
            index = self._index[channel_id] = array.array('Q')
        index.append(log_time)
        index.append(len(chunk))
        chunk += MESSAGE_STRUCT.pack(OP_MESSAGE, 22 + len(data), channel_id, 0, log_time,
                                     log_time if publish_time is None else publish_time)
        chunk += data
        self.channel_counts[channel_id] += 1
        self.message_count += 1
        if log_time < self._chunk_start:
            self._chunk_start = log_time
        if log_time > self._chunk_end:
            self._chunk_end = log_time
        if len(chunk) >= self.chunk_size:
            self.flush_chunk()

    def write_batch(self, channel_id: int, log_times: np.ndarray, rows: np.ndarray) -> None:
        """Append messages of equal size: ``rows`` is (N, L) uint8, one CDR message a row."""
        count, size = rows.shape
        if count == 0:
            return
        times = np.ascontiguousarray(log_times, dtype='<u8')
        step = MESSAGE_HEADER + size
        block = np.empty((count, step), np.uint8)
        block[:, 0] = OP_MESSAGE
        block[:, 1:9].view('<u8')[:, 0] = 22 + size
        block[:, 9:11].view('<u2')[:, 0] = channel_id
        block[:, 11:15] = 0
        block[:, 15:23].view('<u8')[:, 0] = times
        block[:, 23:31].view('<u8')[:, 0] = times
        block[:, 31:] = rows
        done = 0
        while done < count:
            if channel_id not in self._live:
                self._announce(channel_id)
            room = max(1, -(-(self.chunk_size - len(self._chunk)) // step))
            stop = min(count, done + room)
            base = len(self._chunk)
            self._chunk += block[done:stop].tobytes()
            pairs = np.empty((stop - done, 2), '<u8')
            pairs[:, 0] = times[done:stop]
            pairs[:, 1] = base + step * np.arange(stop - done, dtype=np.uint64)
            index = self._index.setdefault(channel_id, array.array('Q'))
            index.frombytes(pairs.tobytes())
            self._chunk_start = min(self._chunk_start, int(times[done:stop].min()))
            self._chunk_end = max(self._chunk_end, int(times[done:stop].max()))
            self.channel_counts[channel_id] += stop - done
            self.message_count += stop - done
            done = stop
            if len(self._chunk) >= self.chunk_size:
                self.flush_chunk()

    def flush_chunk(self) -> None:
        """Write the pending chunk and its message indexes to the file (one write)."""
        if not self._index:
            return
        raw = bytes(self._chunk)
        data = self._compress(raw) if self._compress else raw
        # The chunk record's fields by hand, its data not copied (mcap.records.Chunk.write
        # copies it twice: 15 % of write_rows).
        name = self.compression.encode()
        head = (_CHUNK.pack(Opcode.CHUNK, 40 + len(name) + len(data), self._chunk_start,
                            self._chunk_end, len(raw), zlib.crc32(raw), len(name))
                + name + struct.pack('<Q', len(data)))
        chunk_length = len(head) + len(data)
        start = self._offset + chunk_length
        offsets, records = {}, []
        for channel_id, entries in sorted(self._index.items()):  # the library's is per message
            body = entries.tobytes()
            offsets[channel_id] = start + sum(map(len, records))
            records.append(RECORD_STRUCT.pack(Opcode.MESSAGE_INDEX, 6 + len(body))
                           + U16.pack(channel_id) + _U32.pack(len(body)) + body)
        indexes = b''.join(records)
        try:
            self._write(head, data, indexes)
        except DiskWriteError:
            self.drop_pending()
            raise
        self.chunk_indexes.append(ChunkIndex(
            chunk_length=chunk_length, chunk_start_offset=start - chunk_length,
            compression=self.compression, compressed_size=len(data),
            message_end_time=self._chunk_end,
            message_index_length=len(indexes), message_index_offsets=offsets,
            message_start_time=self._chunk_start, uncompressed_size=len(raw)))
        self.start_time = min(self.start_time, self._chunk_start)
        self.end_time = max(self.end_time, self._chunk_end)
        self._new_chunk()

    def drop_pending(self) -> None:
        """Forget the pending chunk: its messages, their counts, the records it announced."""
        self._announced.difference_update(self._chunk_announced)
        self._live = {i for kind, i in self._announced if kind is Channel}
        for channel_id, entries in self._index.items():
            self.channel_counts[channel_id] -= len(entries) // 2
            self.message_count -= len(entries) // 2
        self._new_chunk()

    def close(self, metadata: dict[str, dict[str, str]] | None = None) -> None:
        """Write the last chunk, the metadata records, the summary and the footer; close."""
        try:
            self.flush_chunk()
            self._close(metadata or {})
        finally:
            self._file.close()

    def _close(self, metadata: dict[str, dict[str, str]]) -> None:
        data = bytearray()
        metadata_indexes = []
        for name, values in metadata.items():
            record = encode(Metadata(name, values))
            metadata_indexes.append(MetadataIndex(self._offset + len(data), len(record), name))
            data += record
        data += encode(DataEnd(0))
        summary_start = self._offset + len(data)
        empty = self.message_count == 0
        groups = [(Opcode.SCHEMA, list(self.schemas.values())),
                  (Opcode.CHANNEL, list(self.channels.values())),
                  (Opcode.STATISTICS, [Statistics(
                      attachment_count=0, channel_count=len(self.channels),
                      channel_message_counts=dict(sorted(self.channel_counts.items())),
                      chunk_count=len(self.chunk_indexes), message_count=self.message_count,
                      message_end_time=0 if empty else self.end_time,
                      message_start_time=0 if empty else self.start_time,
                      metadata_count=len(metadata_indexes),
                      schema_count=len(self.schemas))]),
                  (Opcode.CHUNK_INDEX, self.chunk_indexes),
                  (Opcode.METADATA_INDEX, metadata_indexes)]
        summary = bytearray()
        offsets = bytearray()
        for opcode, records in groups:
            if records:
                body = b''.join(encode(r) for r in records)
                offsets += encode(SummaryOffset(opcode, summary_start + len(summary), len(body)))
                summary += body
        summary_offset_start = summary_start + len(summary)
        summary += offsets
        footer = encode(Footer(summary_start, summary_offset_start, 0))[:-4]
        crc = zlib.crc32(bytes(summary) + footer)
        self._write(bytes(data + summary) + footer + _U32.pack(crc) + MAGIC)

    def abort(self) -> None:
        """Close the file without a summary (what a killed writer leaves)."""
        self._file.close()
