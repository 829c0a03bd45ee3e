"""
MCAP records on the ``mcap`` library, and the chunk layer read by hand: sizes checked first.

The library encodes and parses every record (``mcap.records``: header, schemas, channels,
chunk headers, indexes, statistics, metadata, summary offsets, footer). The layout is
rosbag2's (its MCAP plugin on the C++ mcap writer): profile ``ros2``; a channel's schema and
channel records inside the chunk that holds its first message, in each file. What a file holds
is read in ``mcap_contents``, written in ``mcap_writer``.

Reading chunks (``read_chunk``, ``decompress``) is hand-written: the library decompresses into
the size a chunk claims (a damaged or hostile file claims a terabyte) and makes an object a
message (10.8 M of them for an hour at 3 points: 30 s). Here sizes are checked against the
file and ``MAX_CHUNK_BYTES`` first, and messages become numpy views (``MessageRecords``) that
``cdr.decode_columns`` reads in bulk.
"""

from __future__ import annotations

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
from mcap.records import ChunkIndex, McapRecord, Message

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
#: Largest chunk that is decompressed (rosbag2 writes 768 KiB; a claim above is damage).
MAX_CHUNK_BYTES = 256 * 2 ** 20

U16 = struct.Struct('<H')
MESSAGE_STRUCT = struct.Struct('<BQHIQQ')  # a message record's header
_HEAD = np.dtype({'names': ['opcode', 'length', 'channel', 'log_time'],
                  'formats': ['u1', '<u8', '<u2', '<u8'], 'offsets': [0, 1, 9, 15],
                  'itemsize': MESSAGE_HEADER})  # a message record's header
RECORD_STRUCT = struct.Struct('<BQ')  # a record's opcode and length
OP_MESSAGE = int(Opcode.MESSAGE)  # an int: numpy and struct take the enum slowly (-10..50 %)
#: What the library raises on bytes it cannot parse.
PARSE_ERRORS = (McapError, struct.error, UnicodeDecodeError, ValueError, KeyError,
                IndexError, TypeError)


class McapFormatError(Exception):
    """The bytes of an MCAP file do not follow the specification (message names the place)."""


def encode(record: McapRecord) -> bytes:
    """Return a record's bytes (the library's encoder)."""
    builder = RecordBuilder()
    record.write(builder)
    return builder.end()


def short_reason(err: BaseException) -> str:
    """Return what an exception says, on one line of at most 120 characters."""
    return ' '.join(str(err).split())[:120] or type(err).__name__


def chunk_compressor(compression: str | None) -> Callable[[bytes], bytes] | None:
    """Return the compressor of chunk records for ``compression`` (None: uncompressed)."""
    if compression == 'zstd':  # frames with a checksum: zstd checks it faster than a CRC
        return functools.partial(zstd.compress, options={
            zstd.CompressionParameter.compression_level: 1,
            zstd.CompressionParameter.checksum_flag: 1})
    if compression:
        raise ValueError(f'unsupported chunk compression {compression!r}')
    return None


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


def record_spans(raw: bytes) -> Iterator[tuple[int, int, int]]:
    """Yield (opcode, offset, body length) of each record in a chunk's records."""
    pos, end = 0, len(raw)
    while pos < end:
        if pos + 9 > end:
            raise McapFormatError('a chunk ends inside a record')
        opcode, length = RECORD_STRUCT.unpack_from(raw, pos)
        if pos + 9 + length > end:
            raise McapFormatError('a chunk ends inside a record')
        yield opcode, pos, length
        pos += 9 + length


def iter_messages(raw: bytes) -> Iterator[Message]:
    """Yield the message records of a chunk's records (the library's parser)."""
    for opcode, pos, length in record_spans(raw):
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
    opcode, length = RECORD_STRUCT.unpack_from(raw)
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
    records = _heads(heads, positions)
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
    unpack = MESSAGE_STRUCT.unpack_from
    for opcode, pos, length in record_spans(raw):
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
        raise McapFormatError(f'the chunk header is damaged ({short_reason(err)})') from None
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
