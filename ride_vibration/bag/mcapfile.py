"""
MCAP records: a chunked file writer and the readers of a file's summary and data section.

The layout follows the MCAP specification (https://mcap.dev/spec) as rosbag2's MCAP plugin
writes it: profile ``ros2``, schemas and channels in the data section, messages in chunks
(optionally zstd), one message index per channel and chunk, a summary with schemas, channels,
statistics, chunk and metadata indexes and summary offsets, and a footer with the summary CRC.
"""

from __future__ import annotations

import array
import dataclasses
import functools
import os
import struct
import sys
import zlib
from typing import BinaryIO, Callable, Iterator

import numpy as np

if sys.version_info >= (3, 14):
    from compression import zstd
else:
    from backports import zstd
try:  # decompresses a frame of known size in one go, 3x as fast as zstd's streaming
    import zstandard
except ImportError:
    zstandard = None

MAGIC = b'\x89MCAP0\r\n'
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = (
    0x01, 0x02, 0x03, 0x04, 0x05, 0x06)
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_ATTACHMENT, OP_ATTACHMENT_INDEX = 0x07, 0x08, 0x09, 0x0A
OP_STATISTICS, OP_METADATA, OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = (
    0x0B, 0x0C, 0x0D, 0x0E, 0x0F)
MESSAGE_HEADER = 1 + 8 + 2 + 4 + 8 + 8  # opcode, length, channel, sequence, log and publish time
DEFAULT_CHUNK_SIZE = 768 * 1024  # mcap C++ writer's default, as rosbag2 uses it

_U16, _U32, _U64 = struct.Struct('<H'), struct.Struct('<I'), struct.Struct('<Q')
_MSG = struct.Struct('<BQHIQQ')
_HEAD = np.dtype({'names': ['opcode', 'length', 'channel', 'log_time'],
                  'formats': ['u1', '<u8', '<u2', '<u8'], 'offsets': [0, 1, 9, 15],
                  'itemsize': MESSAGE_HEADER})  # a message record's header
_REC = struct.Struct('<BQ')


class McapFormatError(Exception):
    """The bytes of an MCAP file do not follow the specification (message names the place)."""


def _string(text: str) -> bytes:
    raw = text.encode('utf-8')
    return _U32.pack(len(raw)) + raw


def _bytes(raw: bytes) -> bytes:
    return _U32.pack(len(raw)) + raw


def _map(items: dict[str, str]) -> bytes:
    body = b''.join(_string(k) + _string(v) for k, v in items.items())
    return _U32.pack(len(body)) + body


def _record(opcode: int, body: bytes) -> bytes:
    return _REC.pack(opcode, len(body)) + body


@dataclasses.dataclass
class Schema:
    """An MCAP schema record."""

    id: int
    name: str
    encoding: str
    data: bytes

    def record(self) -> bytes:
        """Return the record's bytes."""
        return _record(OP_SCHEMA, _U16.pack(self.id) + _string(self.name)
                       + _string(self.encoding) + _bytes(self.data))


@dataclasses.dataclass
class Channel:
    """An MCAP channel record."""

    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]

    def record(self) -> bytes:
        """Return the record's bytes."""
        return _record(OP_CHANNEL, _U16.pack(self.id) + _U16.pack(self.schema_id)
                       + _string(self.topic) + _string(self.message_encoding)
                       + _map(self.metadata))


@dataclasses.dataclass
class ChunkRef:
    """Where a chunk lies in its file and what its index says about it."""

    offset: int
    length: int
    start_time: int
    end_time: int
    compression: str
    compressed_size: int
    uncompressed_size: int
    message_index_offsets: dict[int, int] | None = None


class McapWriter:
    """Write one chunked MCAP file; messages go through a chunk buffer of ``chunk_size`` bytes."""

    def __init__(self, path: str, library: str, compression: str | None = None,
                 chunk_size: int = DEFAULT_CHUNK_SIZE) -> None:
        """Create ``path`` (it must not exist) and write the magic and the header."""
        self.path = path
        self._file: BinaryIO = open(path, 'xb')
        self._compress: Callable[[bytes], bytes] | None = None
        if compression == 'zstd':  # frames with a checksum: zstd checks it faster than a CRC
            self._compress = functools.partial(zstd.compress, options={
                zstd.CompressionParameter.compression_level: 1,
                zstd.CompressionParameter.checksum_flag: 1})
        elif compression:
            raise ValueError(f'unsupported chunk compression {compression!r}')
        self.compression = compression or ''
        self.chunk_size = chunk_size
        self.schemas: list[Schema] = []
        self.channels: list[Channel] = []
        self.chunk_indexes: list[bytes] = []
        self.channel_counts: dict[int, int] = {}
        self.message_count = 0
        self.start_time = 2 ** 64 - 1
        self.end_time = 0
        self._offset = 0
        self._write(MAGIC + _record(OP_HEADER, _string('ros2') + _string(library)))
        self._new_chunk()

    @property
    def flushed_bytes(self) -> int:
        """Return the bytes written to the file so far (pending chunk excluded)."""
        return self._offset

    @property
    def pending_bytes(self) -> int:
        """Return the uncompressed bytes of the pending chunk."""
        return len(self._chunk)

    def _write(self, data: bytes) -> None:
        self._file.write(data)
        self._offset += len(data)

    def _new_chunk(self) -> None:
        self._chunk = bytearray()
        self._index: dict[int, array.array] = {}
        self._chunk_start = 2 ** 64 - 1
        self._chunk_end = 0

    def add_schema(self, schema: Schema) -> None:
        """Write a schema record to the data section (before any message that uses it)."""
        self.schemas.append(schema)
        self._write(schema.record())

    def add_channel(self, channel: Channel) -> None:
        """Write a channel record to the data section (before any message that uses it)."""
        self.channels.append(channel)
        self.channel_counts[channel.id] = 0
        self._write(channel.record())

    def write(self, channel_id: int, log_time: int, data: bytes,
              publish_time: int | None = None) -> None:
        """Append one message to the pending chunk; write the chunk out once it is full."""
        chunk = self._chunk
        index = self._index.get(channel_id)
        if index is None:
            index = self._index[channel_id] = array.array('Q')
        index.append(log_time)
        index.append(len(chunk))
        chunk += _MSG.pack(OP_MESSAGE, 22 + len(data), channel_id, 0, log_time,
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
        """Write the pending chunk and its message indexes to the file."""
        if not self._chunk:
            return
        raw = bytes(self._chunk)
        data = self._compress(raw) if self._compress else raw
        body = (struct.pack('<QQQI', self._chunk_start, self._chunk_end, len(raw),
                            zlib.crc32(raw)) + _string(self.compression)
                + _U64.pack(len(data)))
        chunk_offset = self._offset
        self._write(_REC.pack(OP_CHUNK, len(body) + len(data)) + body)
        self._write(data)
        chunk_length = self._offset - chunk_offset
        index_offsets = []
        index_records = []
        position = self._offset
        for channel_id, entries in sorted(self._index.items()):
            record = _record(OP_MESSAGE_INDEX, _U16.pack(channel_id)
                             + _bytes(entries.tobytes()))
            index_offsets.append(_U16.pack(channel_id) + _U64.pack(position))
            index_records.append(record)
            position += len(record)
        self._write(b''.join(index_records))
        offsets = b''.join(index_offsets)
        self.chunk_indexes.append(_record(OP_CHUNK_INDEX, struct.pack(
            '<QQQQ', self._chunk_start, self._chunk_end, chunk_offset, chunk_length)
            + _bytes(offsets) + _U64.pack(position - chunk_offset - chunk_length)
            + _string(self.compression) + struct.pack('<QQ', len(data), len(raw))))
        self.start_time = min(self.start_time, self._chunk_start)
        self.end_time = max(self.end_time, self._chunk_end)
        self._new_chunk()
        self._file.flush()

    def close(self, metadata: dict[str, dict[str, str]] | None = None) -> None:
        """Write the last chunk, the metadata records, the summary and the footer; close."""
        self.flush_chunk()
        metadata_index = []
        for name, values in (metadata or {}).items():
            start = self._offset
            self._write(_record(OP_METADATA, _string(name) + _map(values)))
            metadata_index.append(_record(OP_METADATA_INDEX, struct.pack(
                '<QQ', start, self._offset - start) + _string(name)))
        self._write(_record(OP_DATA_END, _U32.pack(0)))
        summary_start = self._offset
        groups = [(OP_SCHEMA, [s.record() for s in self.schemas]),
                  (OP_CHANNEL, [c.record() for c in self.channels]),
                  (OP_CHUNK_INDEX, self.chunk_indexes),
                  (OP_METADATA_INDEX, metadata_index)]
        counts = b''.join(_U16.pack(k) + _U64.pack(v) for k, v in sorted(
            self.channel_counts.items()))
        empty = self.message_count == 0
        statistics = _record(OP_STATISTICS, struct.pack(
            '<QHIIIIQQ', self.message_count, len(self.schemas), len(self.channels), 0,
            len(metadata_index), len(self.chunk_indexes), 0 if empty else self.start_time,
            0 if empty else self.end_time) + _bytes(counts))
        groups.append((OP_STATISTICS, [statistics]))
        summary = bytearray()
        offsets = bytearray()
        for opcode, records in groups:
            if records:
                body = b''.join(records)
                offsets += _record(OP_SUMMARY_OFFSET, struct.pack(
                    '<BQQ', opcode, summary_start + len(summary), len(body)))
                summary += body
        summary_offset_start = summary_start + len(summary)
        summary += offsets
        footer = _REC.pack(OP_FOOTER, 20) + struct.pack('<QQ', summary_start,
                                                        summary_offset_start)
        crc = zlib.crc32(bytes(summary) + footer)
        self._write(bytes(summary) + footer + _U32.pack(crc) + MAGIC)
        self._file.close()

    def abort(self) -> None:
        """Close the file without a summary (what a killed writer leaves)."""
        self._file.close()


# -- reading ---------------------------------------------------------------------------------


class _Cursor:
    """Read MCAP primitives from a bytes-like object."""

    __slots__ = ('data', 'pos')

    def __init__(self, data: bytes | memoryview, pos: int = 0) -> None:
        self.data = data
        self.pos = pos

    def take(self, size: int) -> bytes | memoryview:
        end = self.pos + size
        if end > len(self.data):
            raise McapFormatError(f'record field runs past its record at byte {self.pos}')
        value = self.data[self.pos:end]
        self.pos = end
        return value

    def u16(self) -> int:
        return _U16.unpack(self.take(2))[0]

    def u32(self) -> int:
        return _U32.unpack(self.take(4))[0]

    def u64(self) -> int:
        return _U64.unpack(self.take(8))[0]

    def string(self) -> str:
        try:
            return bytes(self.take(self.u32())).decode('utf-8')
        except UnicodeDecodeError:
            raise McapFormatError(f'a string before byte {self.pos} is not UTF-8') from None

    def blob(self) -> bytes:
        return bytes(self.take(self.u32()))

    def string_map(self) -> dict[str, str]:
        end = self.pos + self.u32()
        result = {}
        while self.pos < end:
            key = self.string()
            result[key] = self.string()
        return result


def parse_schema(body: bytes) -> Schema:
    """Parse a schema record's body."""
    cur = _Cursor(body)
    return Schema(cur.u16(), cur.string(), cur.string(), cur.blob())


def parse_channel(body: bytes) -> Channel:
    """Parse a channel record's body."""
    cur = _Cursor(body)
    return Channel(cur.u16(), cur.u16(), cur.string(), cur.string(), cur.string_map())


def parse_metadata(body: bytes) -> tuple[str, dict[str, str]]:
    """Parse a metadata record's body into (name, mapping)."""
    cur = _Cursor(body)
    return cur.string(), cur.string_map()


def parse_chunk_header(body: bytes | memoryview) -> tuple[int, int, int, int, str, int, int]:
    """Return (start, end, uncompressed size, crc, compression, data offset, data size)."""
    cur = _Cursor(body)
    start, end, size, crc = cur.u64(), cur.u64(), cur.u64(), cur.u32()
    compression = cur.string()
    data_size = cur.u64()
    return start, end, size, crc, compression, cur.pos, data_size


def _unzstd(data: bytes | memoryview, size: int) -> tuple[bytes, bool]:
    """Return a zstd chunk's records, and whether zstd checked them against a checksum."""
    if zstandard is not None:
        try:
            frame = zstandard.get_frame_parameters(data)
            if frame.content_size == size:
                return (zstandard.ZstdDecompressor().decompress(data, allow_extra_data=False),
                        frame.has_checksum)
        except zstandard.ZstdError:
            pass  # not one frame of ``size`` bytes, or damaged: zstd says which
    return zstd.decompress(data), False


def decompress(data: bytes | memoryview, compression: str, size: int, crc: int) -> bytes:
    """
    Return a chunk's records, checked against their size and CRC.

    The CRC is not computed again for a zstd frame that zstd checked against its checksum.
    """
    checked = False
    try:
        if compression == 'zstd':
            raw, checked = _unzstd(data, size)
        elif compression == 'lz4':
            import lz4.frame
            raw = lz4.frame.decompress(bytes(data))
        elif compression == '':
            raw = bytes(data)
        else:
            raise McapFormatError(f'unsupported chunk compression {compression!r}')
    except (zstd.ZstdError, RuntimeError) as err:
        raise McapFormatError(f'a chunk does not decompress ({compression}: {err})') from None
    if len(raw) != size:
        raise McapFormatError(f'a chunk holds {len(raw)} bytes, its header says {size}')
    if crc and not checked and zlib.crc32(raw) != crc:
        raise McapFormatError('a chunk fails its CRC check')
    return raw


@dataclasses.dataclass
class Summary:
    """What an MCAP file's summary section says."""

    schemas: dict[int, Schema]
    channels: dict[int, Channel]
    chunks: list[ChunkRef]
    channel_counts: dict[int, int] | None
    metadata_offsets: list[tuple[int, int]]
    message_count: int | None


def read_header(f: BinaryIO) -> tuple[str, str]:
    """Check the magic and return the header's (profile, library)."""
    head = f.read(8)
    if not head:
        raise McapFormatError('the file is empty')
    if head != MAGIC:
        raise McapFormatError('the file does not start with the MCAP magic')
    opcode, length = _read_record_head(f)
    if opcode != OP_HEADER:
        raise McapFormatError('the first record is not an MCAP header')
    cur = _Cursor(_read_exact(f, length))
    return cur.string(), cur.string()


def _read_exact(f: BinaryIO, size: int) -> bytes:
    data = f.read(size)
    if len(data) != size:
        raise McapFormatError(f'the file ends inside a record (at byte {f.tell()})')
    return data


def _read_record_head(f: BinaryIO) -> tuple[int, int]:
    head = f.read(9)
    if len(head) != 9:
        raise McapFormatError(f'the file ends inside a record (at byte {f.tell()})')
    return _REC.unpack(head)


def read_summary(f: BinaryIO, size: int) -> Summary | None:
    """
    Read the footer and summary; None if the file has no summary (data must be scanned).

    Raise McapFormatError if the file has no footer (truncated) or a summary that is broken.
    """
    footer_at = size - 37  # footer record (29 bytes) and magic
    if footer_at < 8 + 9:
        raise McapFormatError('the file is too short for an MCAP footer')
    f.seek(footer_at)
    tail = f.read(37)
    if tail[-8:] != MAGIC or tail[0] != OP_FOOTER:
        raise McapFormatError('the file has no MCAP footer (truncated, or its writer was '
                              'killed)')
    summary_start, _, crc = struct.unpack_from('<QQI', tail, 9)
    if summary_start == 0:
        return None
    if not 8 <= summary_start <= footer_at:
        raise McapFormatError('the footer points outside the file')
    f.seek(summary_start)
    summary = f.read(footer_at - summary_start)
    if crc and zlib.crc32(summary + tail[:25]) != crc:
        raise McapFormatError('the summary section fails its CRC check')
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    chunks: list[ChunkRef] = []
    counts = None
    message_count = None
    metadata_offsets = []
    pos = 0
    while pos < len(summary):
        if pos + 9 > len(summary):
            raise McapFormatError('the summary section ends inside a record')
        opcode, length = _REC.unpack_from(summary, pos)
        body = summary[pos + 9:pos + 9 + length]
        if len(body) != length:
            raise McapFormatError('the summary section ends inside a record')
        pos += 9 + length
        if opcode == OP_SCHEMA:
            schema = parse_schema(body)
            schemas[schema.id] = schema
        elif opcode == OP_CHANNEL:
            channel = parse_channel(body)
            channels[channel.id] = channel
        elif opcode == OP_CHUNK_INDEX:
            cur = _Cursor(body)
            start, end, offset, clen = cur.u64(), cur.u64(), cur.u64(), cur.u64()
            entries = cur.take(cur.u32())
            index = {cid: off for cid, off in struct.iter_unpack('<HQ', entries)}
            cur.u64()
            compression = cur.string()
            chunks.append(ChunkRef(offset, clen, start, end, compression, cur.u64(), cur.u64(),
                                   index))
        elif opcode == OP_STATISTICS:
            cur = _Cursor(body)
            message_count = cur.u64()
            cur.take(2 + 4 + 4 + 4 + 4 + 8 + 8)
            counts = {cid: n for cid, n in struct.iter_unpack('<HQ', cur.take(cur.u32()))}
        elif opcode == OP_METADATA_INDEX:
            cur = _Cursor(body)
            metadata_offsets.append((cur.u64(), cur.u64()))
    return Summary(schemas, channels, chunks, counts, metadata_offsets, message_count)


@dataclasses.dataclass
class ScanResult:
    """What a linear scan of a file's data section found."""

    schemas: dict[int, Schema]
    channels: dict[int, Channel]
    chunks: list[ChunkRef]
    loose: list[tuple[int, int, int, int]]  # messages outside chunks: (time, channel, pos, len)
    metadata: list[tuple[str, dict[str, str]]]
    counts: dict[int, int]
    complete: bool  # the data section ended with a Data End or footer record
    good_bytes: int  # the offset up to which records were whole
    problem: str


def scan(f: BinaryIO, size: int) -> ScanResult:
    """
    Read a file's data section record by record, stopping at the first incomplete record.

    Chunks are checked (decompressed, size and CRC): a chunk that a killed writer left half
    written ends the scan there; everything before it is usable.
    """
    read_header(f)
    result = ScanResult({}, {}, [], [], [], {}, False, f.tell(), '')
    while True:
        pos = f.tell()
        head = f.read(9)
        if len(head) < 9:
            result.problem = 'the file ends without a summary' if not head else (
                f'the file ends inside a record at byte {pos}')
            return result
        opcode, length = _REC.unpack(head)
        if opcode in (OP_DATA_END, OP_FOOTER):
            result.complete = True
            result.good_bytes = pos
            return result
        if pos + 9 + length > size:
            result.problem = f'the file ends inside a record at byte {pos}'
            return result
        body = f.read(length)
        try:
            if opcode in (OP_SCHEMA, OP_CHANNEL):
                _register(result, opcode, body)
            elif opcode == OP_CHUNK:
                start, end, usize, crc, compression, data_at, data_size = (
                    parse_chunk_header(body))
                raw = decompress(memoryview(body)[data_at:data_at + data_size], compression,
                                 usize, crc)
                for op, rec_body in iter_records(raw):
                    if op == OP_MESSAGE:
                        channel_id = _U16.unpack_from(rec_body)[0]
                        result.counts[channel_id] = result.counts.get(channel_id, 0) + 1
                    elif op in (OP_SCHEMA, OP_CHANNEL):
                        _register(result, op, rec_body)
                result.chunks.append(ChunkRef(pos, 9 + length, start, end, compression,
                                              data_size, usize))
            elif opcode == OP_MESSAGE:
                channel_id, _, log_time = struct.unpack_from('<HIQ', body)
                result.loose.append((log_time, channel_id, pos + 9 + 22, length - 22))
                result.counts[channel_id] = result.counts.get(channel_id, 0) + 1
            elif opcode == OP_METADATA:
                result.metadata.append(parse_metadata(body))
        except (McapFormatError, struct.error) as err:
            result.problem = f'record at byte {pos} is damaged: {err}'
            return result
        result.good_bytes = pos + 9 + length


def _register(result: ScanResult, opcode: int, body: bytes | memoryview) -> None:
    """Add a schema or channel record (in a chunk or not) to a scan's tables."""
    if opcode == OP_SCHEMA:
        schema = parse_schema(body)
        result.schemas[schema.id] = schema
    else:
        channel = parse_channel(body)
        result.channels[channel.id] = channel


def _record_spans(raw: bytes) -> Iterator[tuple[int, int, int]]:
    """Yield (opcode, offset, body length) of each record in a chunk's records."""
    pos, end = 0, len(raw)
    while pos < end:
        if pos + 9 > end:
            raise McapFormatError('a chunk ends inside a record')
        opcode, length = _REC.unpack_from(raw, pos)
        if pos + 9 + length > end:
            raise McapFormatError('a chunk ends inside a record')
        yield opcode, pos, length
        pos += 9 + length


def iter_records(raw: bytes) -> Iterator[tuple[int, memoryview]]:
    """Yield (opcode, body) of each record in a chunk's records."""
    view = memoryview(raw)
    for opcode, pos, length in _record_spans(raw):
        yield opcode, view[pos + 9:pos + 9 + length]


@dataclasses.dataclass
class MessageRecords:
    """
    A chunk's message records: channel ids, log times (int64), data offsets and lengths.

    ``start`` is a range and ``size`` one int where the records are messages of one length,
    back to back (what a chunk of one fixed-size type holds).
    """

    channel: np.ndarray
    log_time: np.ndarray
    start: np.ndarray | range
    size: np.ndarray | int

    def __len__(self) -> int:
        """Return the number of records."""
        return self.log_time.size

    def starts(self) -> np.ndarray:
        """Return the data offsets as an int64 array."""
        if isinstance(self.start, range):
            return np.arange(self.start.start, self.start.stop, self.start.step, np.int64)
        return self.start

    @functools.cached_property
    def span(self) -> tuple[int, int]:
        """Return the lowest and the highest channel id (0, -1 without records)."""
        if not len(self):
            return 0, -1
        return int(self.channel.min()), int(self.channel.max())

    def select(self, channels: list[int]) -> MessageRecords:
        """Return the records of ``channels``."""
        low, high = self.span
        if low == high and low in channels:
            return self
        if low == high or all(c < low or c > high for c in channels):
            return self._subset(slice(0))
        return self._subset(np.isin(self.channel, channels))

    def _subset(self, keep: slice | np.ndarray) -> MessageRecords:
        size = self.size if isinstance(self.size, int) else self.size[keep]
        start = self.start[keep] if isinstance(keep, slice) else self.starts()[keep]
        return MessageRecords(self.channel[keep], self.log_time[keep], start, size)


def _records(heads: np.ndarray, positions: np.ndarray) -> MessageRecords:
    """Return the records at ``positions`` whose headers (``_HEAD``) are ``heads``."""
    return MessageRecords(heads['channel'], heads['log_time'].astype(np.int64),
                          positions + MESSAGE_HEADER, heads['length'].astype(np.int64) - 22)


def uniform_messages(raw: bytes) -> MessageRecords | None:
    """
    Return the records of a chunk of message records of one length, else None.

    Vectorized: the record headers are read through one strided view of the chunk.
    """
    if len(raw) < MESSAGE_HEADER:
        return None
    opcode, length = _REC.unpack_from(raw)
    step = 9 + length
    if opcode != OP_MESSAGE or length < 22 or len(raw) % step:
        return None
    heads = np.ndarray(len(raw) // step, _HEAD, raw, 0, (step,))
    if np.any(heads['opcode'] != OP_MESSAGE) or np.any(heads['length'] != length):
        return None
    return MessageRecords(heads['channel'], heads['log_time'].astype(np.int64),
                          range(MESSAGE_HEADER, len(raw), step), length - 22)


def indexed_messages(raw: bytes, positions: np.ndarray, channel_id: int) -> MessageRecords:
    """
    Return the records at ``positions`` (from the message index of ``channel_id``).

    Raise McapFormatError unless each is a whole message record of ``channel_id``.
    """
    positions = positions.astype(np.int64)
    if positions.size and (positions.min() < 0
                           or positions.max() > len(raw) - MESSAGE_HEADER):
        raise McapFormatError('a message index points outside its chunk')
    heads = np.ndarray(max(len(raw) - MESSAGE_HEADER + 1, 0), f'V{MESSAGE_HEADER}', raw, 0,
                       (1,))[positions].view(_HEAD)  # gathering void items is the fast copy
    records = _records(heads, positions)
    if np.any(heads['opcode'] != OP_MESSAGE) or np.any(records.channel != channel_id) \
            or np.any(records.size < 0) or np.any(records.start + records.size > len(raw)):
        raise McapFormatError(f'the message index of channel {channel_id} does not point at '
                              'its messages')
    return records


def join_messages(parts: list[MessageRecords]) -> MessageRecords:
    """Return the records of ``parts`` one after the other."""
    if len(parts) == 1:
        return parts[0]

    def column(values: Iterator[np.ndarray]) -> np.ndarray:
        return np.concatenate([np.zeros(0, np.int64), *values])

    return MessageRecords(column(p.channel for p in parts), column(p.log_time for p in parts),
                          column(p.starts() for p in parts),
                          column(np.broadcast_to(p.size, len(p)) for p in parts))


def chunk_messages(raw: bytes) -> MessageRecords:
    """
    Return the message records of a chunk, in the order of the records.

    Vectorized where the chunk holds message records of one length only, else record by record.
    """
    uniform = uniform_messages(raw)
    if uniform is not None:
        return uniform
    rows = []
    unpack = _MSG.unpack_from
    for opcode, pos, length in _record_spans(raw):
        if opcode == OP_MESSAGE:
            if length < 22:
                raise McapFormatError(f'the message record at byte {pos} of a chunk is short')
            _, _, channel_id, _, log_time, _ = unpack(raw, pos)
            rows.append((channel_id, log_time, pos + MESSAGE_HEADER, length - 22))
    table = np.array(rows, dtype=np.int64).reshape(-1, 4)
    return MessageRecords(table[:, 0], table[:, 1], table[:, 2], table[:, 3])


def read_chunk(f: BinaryIO, ref: ChunkRef) -> bytes:
    """Return the decompressed records of a chunk (positioned reads: safe from threads)."""
    data = os.pread(f.fileno(), max(ref.length, 9), ref.offset)
    if len(data) < 9:
        raise McapFormatError(f'the file ends inside a record (at byte {ref.offset})')
    opcode, length = _REC.unpack_from(data)
    if opcode != OP_CHUNK:
        raise McapFormatError(f'no chunk at byte {ref.offset} where the index points')
    if len(data) != 9 + length:
        data = os.pread(f.fileno(), 9 + length, ref.offset)
        if len(data) != 9 + length:
            raise McapFormatError(f'the file ends inside a record (at byte {ref.offset})')
    body = memoryview(data)[9:]
    _, _, size, crc, compression, data_at, data_size = parse_chunk_header(body)
    return decompress(body[data_at:data_at + data_size], compression, size, crc)


def read_message_index(f: BinaryIO, offset: int) -> np.ndarray:
    """
    Return the (log time, record offset) pairs of a message index record as uint64 (N, 2).

    Positioned reads: safe from threads.
    """
    head = os.pread(f.fileno(), 9, offset)
    if len(head) != 9 or head[0] != OP_MESSAGE_INDEX:
        raise McapFormatError(f'no message index at byte {offset} where the index points')
    (length,) = _U64.unpack_from(head, 1)
    body = os.pread(f.fileno(), length, offset + 9)
    if len(body) != length:
        raise McapFormatError(f'the file ends inside a record (at byte {offset})')
    (size,) = _U32.unpack_from(body, 2)
    if 6 + size > len(body) or size % 16:
        raise McapFormatError(f'the message index at byte {offset} is damaged')
    return np.frombuffer(body, '<u8', size // 8, 6).reshape(-1, 2)


def read_metadata_record(f: BinaryIO, offset: int) -> tuple[str, dict[str, str]]:
    """Return (name, mapping) of the metadata record at ``offset``."""
    f.seek(offset)
    opcode, length = _read_record_head(f)
    if opcode != OP_METADATA:
        raise McapFormatError(f'no metadata record at byte {offset} where the index points')
    return parse_metadata(_read_exact(f, length))
