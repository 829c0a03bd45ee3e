"""
What an MCAP file holds: from its summary, or from a scan of its records where it has none.

``read_summary`` reads the footer, the summary (schemas, channels, statistics, chunk indexes,
metadata indexes) and the metadata records, each checked against the file; ``scan`` walks a
file record by record (``mcap.stream_reader.StreamReader``), what a killed writer's file
needs. Both return ``McapContents``.
"""

from __future__ import annotations

import dataclasses
import io
import zlib
from typing import BinaryIO, Iterator

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import (Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, McapRecord,
                          Message, Metadata, MetadataIndex, Schema, Statistics)
from mcap.stream_reader import StreamReader

from ride_vibration.bag.mcap_records import (MAGIC, MAX_CHUNK_BYTES, PARSE_ERRORS, U16,
                                             McapFormatError, decompress, record_spans,
                                             short_reason)
from ride_vibration.bounded_file import BoundedFile

_FOOTER_BYTES = 9 + 20 + 8  # footer record and magic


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
    except (StopIteration, *PARSE_ERRORS):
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
    section = _summary_section(f)
    if section is None:
        return None
    footer, summary = section
    contents = McapContents(header.profile, header.library, indexed=True, complete=True)
    statistics, metadata_indexes = _summary_records(contents, summary, footer.summary_start)
    has_chunks = bool(contents.chunks or contents.lost)
    if statistics is None or (statistics.message_count and not has_chunks):
        return None  # no counts, or messages outside chunks: the data section is scanned
    contents.counts = dict(statistics.channel_message_counts)
    _read_metadata(f, contents, metadata_indexes, footer.summary_start)
    return contents


def _summary_section(f: BoundedFile) -> tuple[Footer, bytes] | None:
    """Return the footer and the summary section with the footer; None without a summary."""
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
    return footer, summary + tail


def _summary_records(contents: McapContents, summary: bytes, summary_start: int
                     ) -> tuple[Statistics | None, list[MetadataIndex]]:
    """Add the summary's schemas, channels and chunk indexes to ``contents``; return the rest."""
    statistics = None
    metadata_indexes = []
    try:
        for record in _records(io.BytesIO(summary), len(summary)):
            if isinstance(record, Schema):
                contents.schemas[record.id] = record
            elif isinstance(record, Channel):
                contents.channels[record.id] = record
            elif isinstance(record, ChunkIndex):
                problem = _check_chunk_index(record, summary_start)
                if problem:
                    contents.lost.append(f'chunk at byte {record.chunk_start_offset}: '
                                         f'{problem}')
                else:
                    contents.chunks.append(record)
            elif isinstance(record, Statistics):
                statistics = record
            elif isinstance(record, MetadataIndex):
                metadata_indexes.append(record)
    except PARSE_ERRORS as err:
        raise McapFormatError(f'the summary section is damaged ({short_reason(err)})') from None
    return statistics, metadata_indexes


def _read_metadata(f: BoundedFile, contents: McapContents, indexes: list[MetadataIndex],
                   summary_start: int) -> None:
    """Add the metadata records that ``indexes`` point at to ``contents``, each checked."""
    for index in indexes:
        if not 8 <= index.offset <= summary_start - index.length:
            raise McapFormatError('a metadata index points outside the data section')
        f.seek(index.offset)
        try:
            record = next(_records(f, index.length))
        except (StopIteration, *PARSE_ERRORS) as err:
            raise McapFormatError(f'the metadata record at byte {index.offset} is damaged '
                                  f'({short_reason(err)})') from None
        if not isinstance(record, Metadata):
            raise McapFormatError(f'no metadata record at byte {index.offset} where the index '
                                  'points')
        contents.metadata[record.name] = record.metadata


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
        except PARSE_ERRORS as err:
            if start >= f.size:
                contents.problem = 'the file ends without a summary'
            elif f.tell() >= f.size:
                contents.problem = f'the file ends inside a record at byte {start}'
            else:
                contents.problem = f'record at byte {start} is damaged: {short_reason(err)}'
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
        for opcode, pos, length in record_spans(raw):
            if opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
                stream = ReadDataStream(io.BytesIO(raw[pos + 9:pos + 9 + length]))
                _register(contents, (Schema if opcode == Opcode.SCHEMA else Channel).read(
                    stream))
            elif opcode == Opcode.MESSAGE:
                if length < 22:
                    raise McapFormatError(f'the message record at byte {pos} is short')
                (channel_id,) = U16.unpack_from(raw, pos + 9)
                found[channel_id] = found.get(channel_id, 0) + 1
    except (McapFormatError, *PARSE_ERRORS) as err:
        contents.lost.append(f'chunk at byte {start}: {short_reason(err)}')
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
