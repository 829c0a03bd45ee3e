"""
MCAP files of rosbag2 bags on the ``mcap`` library, with the fast paths it lacks.

The library encodes and parses every record here (``mcap.records``: header, schemas,
channels, chunk headers, indexes, statistics, metadata, summary offsets, footer) and walks
files record by record (``mcap.stream_reader.StreamReader``: the summary section, a killed
writer's file). The layout is rosbag2's (its MCAP plugin on the C++ mcap writer): profile
``ros2``; a channel's schema and channel records inside the chunk that holds its first
message, in each file; summary with schemas, channels, statistics, chunk indexes and
metadata indexes, summary offsets, footer with the summary CRC.

Hand-written, and why:

- The message records of a chunk and their message indexes (``McapWriter.write`` and
  ``write_batch``): ``mcap.writer.Writer.add_message`` builds a record object a message and
  cannot take prepared records; measured here 250 k msg/s (one call a message, 256 KiB
  chunks) against 750 k msg/s for ``write`` and 575 k msg/s for ``encode_rows`` +
  ``write_batch``; an hour of a simulated session (10.8 M messages) would take 43 s to write
  instead of 3 s. So ``McapWriter`` assembles chunks itself and writes every other record
  through the library's record classes.
- Reading chunks (``read_chunk``, ``decompress``): the library decompresses into the size a
  chunk claims (a damaged or hostile file claims a terabyte) and makes an object a message
  (10.8 M of them for an hour at 3 points: 30 s). Here sizes are checked against the file and
  ``MAX_CHUNK_BYTES`` first, and messages become numpy views (``MessageRecords``) that
  ``cdr.decode_columns`` reads in bulk.
- ``BoundedFile``: the library reads whatever length a record claims; reads are cut at the
  end of the file, so a claimed terabyte costs a short read, never an allocation.
"""

from __future__ import annotations

import array
import dataclasses
import functools
import io
import os
import struct
import sys
import zlib
from typing import BinaryIO, Callable, Iterator

import numpy as np
from mcap.data_stream import ReadDataStream, RecordBuilder
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import (Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, McapRecord,
                          Message, Metadata, MetadataIndex, Schema, Statistics, SummaryOffset)
from mcap.stream_reader import StreamReader

if sys.version_info >= (3, 14):
    from compression import zstd
else:
    from backports import zstd
try:  # decompresses a frame of known size in one go, 3x as fast as zstd's streaming
    import zstandard
except ImportError:
    zstandard = None

MAGIC = b'\x89MCAP0\r\n'
MESSAGE_HEADER = 1 + 8 + 2 + 4 + 8 + 8  # opcode, length, channel, sequence, log and publish time
DEFAULT_CHUNK_SIZE = 768 * 1024  # mcap C++ writer's default, as rosbag2 uses it
#: Largest chunk that is decompressed (rosbag2 writes 768 KiB; a claim above is damage).
MAX_CHUNK_BYTES = 256 * 2 ** 20
_FOOTER_BYTES = 9 + 20 + 8  # footer record and magic

_U16, _U32 = struct.Struct('<H'), struct.Struct('<I')
_MSG = struct.Struct('<BQHIQQ')
_HEAD = np.dtype({'names': ['opcode', 'length', 'channel', 'log_time'],
                  'formats': ['u1', '<u8', '<u2', '<u8'], 'offsets': [0, 1, 9, 15],
                  'itemsize': MESSAGE_HEADER})  # a message record's header
_REC = struct.Struct('<BQ')
_CHUNK = struct.Struct('<BQQQQII')  # opcode, length, start, end, size, CRC, compression length
_OP_MESSAGE = int(Opcode.MESSAGE)  # an int: numpy and struct take the enum slowly (-10..50 %)
_PARSE_ERRORS = (McapError, struct.error, UnicodeDecodeError, ValueError, KeyError,
                 IndexError, TypeError)


class McapFormatError(Exception):
    """The bytes of an MCAP file do not follow the specification (message names the place)."""


def encode(record: McapRecord) -> bytes:
    """Return a record's bytes (the library's encoder)."""
    builder = RecordBuilder()
    record.write(builder)
    return builder.end()


# -- writing ---------------------------------------------------------------------------------


class DiskWriteError(OSError):
    """Writing to the disk failed (full, I/O error); the file ends at its last whole chunk."""


class McapWriter:
    """Write one chunked MCAP file; messages go through a chunk buffer of ``chunk_size`` bytes."""

    def __init__(self, path: str, library: str, compression: str | None = None,
                 chunk_size: int = DEFAULT_CHUNK_SIZE) -> None:
        """Create ``path`` (it must not exist) and write the magic and the header."""
        self.path = path
        self._file: BinaryIO = open(path, 'xb', buffering=0)  # each write whole or undone
        self._compress: Callable[[bytes], bytes] | None = None
        if compression == 'zstd':  # frames with a checksum: zstd checks it faster than a CRC
            self._compress = functools.partial(zstd.compress, options={
                zstd.CompressionParameter.compression_level: 1,
                zstd.CompressionParameter.checksum_flag: 1})
        elif compression:
            raise ValueError(f'unsupported chunk compression {compression!r}')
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
        chunk += _MSG.pack(_OP_MESSAGE, 22 + len(data), channel_id, 0, log_time,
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
        block[:, 0] = _OP_MESSAGE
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
            records.append(_REC.pack(Opcode.MESSAGE_INDEX, 6 + len(body))
                           + _U16.pack(channel_id) + _U32.pack(len(body)) + body)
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


# -- reading ---------------------------------------------------------------------------------


class BoundedFile:
    """
    A file whose reads stop at ``size``: a record's claimed length allocates nothing.

    Not an ``io.RawIOBase``: the library would buffer it, and ``tell()`` is the place of the
    record the stream reader has just returned.
    """

    def __init__(self, f: BinaryIO, size: int) -> None:
        """Read ``f`` (its first ``size`` bytes)."""
        self._f, self.size, self.pos = f, size, 0

    def readable(self) -> bool:
        """Return True."""
        return True

    def seekable(self) -> bool:
        """Return True."""
        return True

    def seek(self, offset: int, whence: int = io.SEEK_SET) -> int:
        """Move to ``offset`` (from the start, the position or the end)."""
        base = {io.SEEK_SET: 0, io.SEEK_CUR: self.pos, io.SEEK_END: self.size}[whence]
        self.pos = max(0, base + offset)
        return self.pos

    def tell(self) -> int:
        """Return the position."""
        return self.pos

    def read(self, size: int = -1) -> bytes:
        """Return up to ``size`` bytes, never past the bound."""
        left = max(0, self.size - self.pos)
        size = left if size is None or size < 0 else min(size, left)
        data = os.pread(self._f.fileno(), size, self.pos) if size else b''
        self.pos += len(data)
        return data


@dataclasses.dataclass
class McapContents:
    """
    What an MCAP file holds, from its summary or from a scan of its records.

    ``indexed``: chunks and counts come from the summary (message indexes usable);
    ``complete``: the data section ends with a Data End or footer record; ``problem``: what
    is wrong with the file (a scan that stopped early, a summary that could not be used);
    ``lost``: the chunks that could not be read, each with why.
    """

    profile: str
    library: str
    schemas: dict[int, Schema] = dataclasses.field(default_factory=dict)
    channels: dict[int, Channel] = dataclasses.field(default_factory=dict)
    chunks: list[ChunkIndex] = dataclasses.field(default_factory=list)
    loose: list[tuple[int, int, int, int]] = dataclasses.field(default_factory=list)
    counts: dict[int, int] = dataclasses.field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = dataclasses.field(default_factory=dict)
    indexed: bool = False
    complete: bool = False
    problem: str = ''
    lost: list[str] = dataclasses.field(default_factory=list)

    @property
    def message_count(self) -> int:
        """Return the messages of the file's channels (summary statistics, or counted)."""
        return sum(self.counts.values())

    def time_range(self) -> tuple[int, int] | None:
        """Return the (first, last) log time of the file's messages, None without messages."""
        times = [(c.message_start_time, c.message_end_time) for c in self.chunks]
        times += [(t, t) for t, *_ in self.loose]
        if not times:
            return None
        return min(t for t, _ in times), max(t for _, t in times)


def _records(stream: BinaryIO, size: int) -> Iterator[McapRecord]:
    """Yield the records from the position of ``stream`` (the library's stream reader)."""
    return StreamReader(stream, skip_magic=True, emit_chunks=True,
                        record_size_limit=size).records


def read_header(f: BoundedFile) -> Header:
    """Check the magic and return the header record."""
    f.seek(0)
    head = f.read(8)
    if not head:
        raise McapFormatError('the file is empty')
    if head != MAGIC:
        raise McapFormatError('the file does not start with the MCAP magic')
    try:
        header = next(_records(f, f.size))
    except (StopIteration, *_PARSE_ERRORS):
        raise McapFormatError('the file ends inside its header record') from None
    if not isinstance(header, Header):
        raise McapFormatError('the first record is not an MCAP header')
    return header


def _check_chunk_index(ref: ChunkIndex, summary_start: int) -> str:
    """Return what is wrong with a chunk index entry ('' if it fits the file)."""
    if not 8 <= ref.chunk_start_offset <= summary_start - ref.chunk_length:
        return 'its index points outside the data section'
    if ref.uncompressed_size > MAX_CHUNK_BYTES:
        return f'it claims {ref.uncompressed_size} bytes uncompressed'
    if any(not ref.chunk_start_offset < at < summary_start
           for at in ref.message_index_offsets.values()):
        return 'its message index offsets point outside the data section'
    return ''


def read_summary(f: BoundedFile) -> McapContents | None:
    """
    Read the header, footer, summary and metadata; None if the file has no summary.

    Raise McapFormatError if the file has no footer (truncated) or a summary that is broken
    (its CRC, records or offsets). Chunk index entries that do not fit the file are left out
    and named in ``lost``.
    """
    header = read_header(f)
    footer_at = f.size - _FOOTER_BYTES
    if footer_at < 8 + 9:
        raise McapFormatError('the file is too short for an MCAP footer')
    f.seek(footer_at)
    tail = f.read(_FOOTER_BYTES)
    if tail[-8:] != MAGIC or tail[0] != Opcode.FOOTER:
        raise McapFormatError('the file has no MCAP footer (truncated, or its writer was '
                              'killed)')
    footer = Footer.read(ReadDataStream(io.BytesIO(tail[9:29])))
    if footer.summary_start == 0:
        return None
    if not 8 <= footer.summary_start <= footer_at:
        raise McapFormatError('the footer points outside the file')
    f.seek(footer.summary_start)
    summary = f.read(footer_at - footer.summary_start)
    if footer.summary_crc and zlib.crc32(summary + tail[:25]) != footer.summary_crc:
        raise McapFormatError('the summary section fails its CRC check')
    contents = McapContents(header.profile, header.library, indexed=True, complete=True)
    statistics = None
    metadata_indexes = []
    try:
        for record in _records(io.BytesIO(summary + tail), len(summary) + len(tail)):
            if isinstance(record, Schema):
                contents.schemas[record.id] = record
            elif isinstance(record, Channel):
                contents.channels[record.id] = record
            elif isinstance(record, ChunkIndex):
                problem = _check_chunk_index(record, footer.summary_start)
                if problem:
                    contents.lost.append(f'chunk at byte {record.chunk_start_offset}: '
                                         f'{problem}')
                else:
                    contents.chunks.append(record)
            elif isinstance(record, Statistics):
                statistics = record
            elif isinstance(record, MetadataIndex):
                metadata_indexes.append(record)
    except _PARSE_ERRORS as err:
        raise McapFormatError(f'the summary section is damaged ({_why(err)})') from None
    has_chunks = bool(contents.chunks or contents.lost)
    if statistics is None or (statistics.message_count and not has_chunks):
        return None  # no counts, or messages outside chunks: the data section is scanned
    contents.counts = dict(statistics.channel_message_counts)
    for index in metadata_indexes:
        if not 8 <= index.offset <= footer.summary_start - index.length:
            raise McapFormatError('a metadata index points outside the data section')
        f.seek(index.offset)
        try:
            record = next(_records(f, index.length))
        except (StopIteration, *_PARSE_ERRORS) as err:
            raise McapFormatError(f'the metadata record at byte {index.offset} is damaged '
                                  f'({_why(err)})') from None
        if not isinstance(record, Metadata):
            raise McapFormatError(f'no metadata record at byte {index.offset} where the index '
                                  'points')
        contents.metadata[record.name] = record.metadata
    return contents


def _why(err: BaseException) -> str:
    return ' '.join(str(err).split())[:120] or type(err).__name__


def scan(f: BoundedFile) -> McapContents:
    """
    Read a file's data section record by record, stopping at the first incomplete record.

    Chunks are checked (sizes, decompressed, CRC): a chunk that a killed writer left half
    written ends the scan there; a whole chunk that fails its checks is named in ``lost``
    and the scan goes on. Everything else before the end is usable.
    """
    header = read_header(f)
    contents = McapContents(header.profile, header.library)
    start = f.tell()
    records = _records(f, f.size)
    while True:
        try:
            record = next(records)
        except StopIteration:
            contents.problem = 'the file ends without a summary'
            return contents
        except _PARSE_ERRORS as err:
            if start >= f.size:
                contents.problem = 'the file ends without a summary'
            elif f.tell() >= f.size:
                contents.problem = f'the file ends inside a record at byte {start}'
            else:
                contents.problem = f'record at byte {start} is damaged: {_why(err)}'
            return contents
        end = f.tell()
        if isinstance(record, (DataEnd, Footer)):
            contents.complete = True
            return contents
        if isinstance(record, Chunk):
            _scan_chunk(contents, record, start, end)
        elif isinstance(record, (Schema, Channel)):
            _register(contents, record)
        elif isinstance(record, Message):
            contents.loose.append((record.log_time, record.channel_id, end - len(record.data),
                                   len(record.data)))
            contents.counts[record.channel_id] = contents.counts.get(record.channel_id, 0) + 1
        elif isinstance(record, Metadata):
            contents.metadata[record.name] = record.metadata
        start = end


def _scan_chunk(contents: McapContents, chunk: Chunk, start: int, end: int) -> None:
    """Check a scanned chunk; add its channels, counts and place to ``contents``."""
    try:
        raw = decompress(chunk.data, chunk.compression, chunk.uncompressed_size,
                         chunk.uncompressed_crc)
        found: dict[int, int] = {}
        for opcode, pos, length in _record_spans(raw):
            if opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
                stream = ReadDataStream(io.BytesIO(raw[pos + 9:pos + 9 + length]))
                _register(contents, (Schema if opcode == Opcode.SCHEMA else Channel).read(
                    stream))
            elif opcode == Opcode.MESSAGE:
                if length < 22:
                    raise McapFormatError(f'the message record at byte {pos} is short')
                (channel_id,) = _U16.unpack_from(raw, pos + 9)
                found[channel_id] = found.get(channel_id, 0) + 1
    except (McapFormatError, *_PARSE_ERRORS) as err:
        contents.lost.append(f'chunk at byte {start}: {_why(err)}')
        return
    for channel_id, count in found.items():
        contents.counts[channel_id] = contents.counts.get(channel_id, 0) + count
    contents.chunks.append(ChunkIndex(
        chunk_length=end - start, chunk_start_offset=start, compression=chunk.compression,
        compressed_size=len(chunk.data), message_end_time=chunk.message_end_time,
        message_index_length=0, message_index_offsets={},
        message_start_time=chunk.message_start_time,
        uncompressed_size=chunk.uncompressed_size))


def _register(contents: McapContents, record: Schema | Channel) -> None:
    """Add a schema or channel record (in a chunk or not) to a file's tables."""
    if isinstance(record, Schema):
        contents.schemas[record.id] = record
    else:
        contents.channels[record.id] = record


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
    parts, left = [], size + 1  # never more than the chunk claims (and one byte to tell)
    while data and left > 0:
        frame = zstd.ZstdDecompressor()
        parts.append(frame.decompress(data, max_length=left))
        left -= len(parts[-1])
        if not frame.eof and left > 0:
            raise McapFormatError('a zstd chunk ends inside a frame')
        data = frame.unused_data
    return b''.join(parts), False


def decompress(data: bytes | memoryview, compression: str, size: int, crc: int) -> bytes:
    """
    Return a chunk's records, checked against their size and CRC.

    The claimed size is checked against ``MAX_CHUNK_BYTES`` before anything is allocated, and
    decompression stops past it. The CRC is not computed again for a zstd frame that zstd
    checked against its checksum.
    """
    if size > MAX_CHUNK_BYTES:
        raise McapFormatError(f'a chunk claims {size} bytes uncompressed (more than '
                              f'{MAX_CHUNK_BYTES // 2 ** 20} MiB)')
    checked = False
    try:
        if compression == 'zstd':
            raw, checked = _unzstd(data, size)
        elif compression == 'lz4':
            import lz4.frame
            raw = lz4.frame.LZ4FrameDecompressor().decompress(bytes(data), max_length=size + 1)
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


def iter_messages(raw: bytes) -> Iterator[Message]:
    """Yield the message records of a chunk's records (the library's parser)."""
    for opcode, pos, length in _record_spans(raw):
        if opcode == Opcode.MESSAGE:
            yield Message.read(ReadDataStream(io.BytesIO(raw[pos + 9:pos + 9 + length])),
                               length)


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


def _heads(heads: np.ndarray, positions: np.ndarray) -> MessageRecords:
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
    if opcode != _OP_MESSAGE or length < 22 or len(raw) % step:
        return None
    heads = np.ndarray(len(raw) // step, _HEAD, raw, 0, (step,))
    if np.any(heads['opcode'] != _OP_MESSAGE) or np.any(heads['length'] != length):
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
    records = _heads(heads, positions)
    if np.any(heads['opcode'] != _OP_MESSAGE) or np.any(records.channel != channel_id) \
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
        if opcode == Opcode.MESSAGE:
            if length < 22:
                raise McapFormatError(f'the message record at byte {pos} of a chunk is short')
            _, _, channel_id, _, log_time, _ = unpack(raw, pos)
            rows.append((channel_id, log_time, pos + MESSAGE_HEADER, length - 22))
    table = np.array(rows, dtype=np.int64).reshape(-1, 4)
    return MessageRecords(table[:, 0], table[:, 1], table[:, 2], table[:, 3])


def read_chunk(f: BinaryIO, ref: ChunkIndex) -> bytes:
    """Return the decompressed records of a chunk (positioned reads: safe from threads)."""
    data = os.pread(f.fileno(), ref.chunk_length, ref.chunk_start_offset)
    if len(data) < 9 + 40 or data[0] != Opcode.CHUNK:
        raise McapFormatError(f'no chunk at byte {ref.chunk_start_offset} where the index '
                              'points')
    (length,) = struct.unpack_from('<Q', data, 1)
    if 9 + length > len(data):
        raise McapFormatError(f'the chunk at byte {ref.chunk_start_offset} is longer than its '
                              'index says')
    # The chunk header by hand, the data as a view: the library's Chunk.read copies the data
    # once more (1.7 s -> 2.3 s for the hour of the bag bench).
    body = memoryview(data)[9:9 + length]
    try:
        _, _, size, crc, name_length = struct.unpack_from('<QQQII', body)
        compression = str(body[32:32 + name_length], 'utf-8')
        (data_size,) = struct.unpack_from('<Q', body, 32 + name_length)
    except (struct.error, UnicodeDecodeError) as err:
        raise McapFormatError(f'the chunk header is damaged ({_why(err)})') from None
    at = 40 + name_length
    if at + data_size > len(body):
        raise McapFormatError('the chunk data runs past its record')
    return decompress(body[at:at + data_size], compression, size, crc)


def read_message_index(f: BinaryIO, offset: int, size: int) -> np.ndarray:
    """
    Return the (log time, record offset) pairs of a message index record as uint64 (N, 2).

    The record's claimed length is checked against the file's ``size``; positioned reads:
    safe from threads.
    """
    head = os.pread(f.fileno(), 15, offset)
    if len(head) != 15 or head[0] != Opcode.MESSAGE_INDEX:
        raise McapFormatError(f'no message index at byte {offset} where the index points')
    length, _, entries = struct.unpack_from('<QHI', head, 1)
    if offset + 9 + length > size or 6 + entries > length or entries % 16:
        raise McapFormatError(f'the message index at byte {offset} is damaged')
    body = os.pread(f.fileno(), entries, offset + 15)
    if len(body) != entries:
        raise McapFormatError(f'the file ends inside a record (at byte {offset})')
    return np.frombuffer(body, '<u8').reshape(-1, 2)
