"""
Hostile and damaged MCAP files (generated here) and a full disk: limits, losses named.

A chunk that claims a terabyte, indexes that point outside the file, a FIFO or a folder named
``.mcap``, a chunk that fails its CRC, a message index that misses its records: each costs
at most the chunk concerned, is named in one line, and allocates or blocks on nothing. A disk
that fills up while writing leaves a bag that every reader opens.
"""

from __future__ import annotations

import errno
import os
import pathlib
import time
import warnings

import numpy as np
import pytest
from mcap.records import Channel, Chunk, Header, Schema

from ride_vibration.bag import (BagRecoveryWarning, BagWriteError, BagWriter, encode_rows,
                                open_bag, recover_bag)
from ride_vibration.bag import mcap_contents, mcap_records, mcap_writer
from ride_vibration.bounded_file import BoundedFile
from ride_vibration.errors import RideVibrationError
from test_bag_robustness import chunk_middle, make_bag, COUNT

ACCEL = 'geometry_msgs/msg/AccelStamped'


def crafted(path: pathlib.Path, chunk: Chunk) -> None:
    """Write an MCAP file of a header, a schema, a channel and ``chunk``, no summary."""
    records = [Header('ros2', 'hostile'), Schema(id=1, name=ACCEL, encoding='ros2msg', data=b''),
               Channel(id=1, schema_id=1, topic='/a', message_encoding='cdr', metadata={}),
               chunk]
    path.write_bytes(mcap_records.MAGIC + b''.join(mcap_records.encode(r) for r in records))


def test_a_chunk_claiming_a_terabyte_allocates_nothing(tmp_path):
    (tmp_path / 'bag').mkdir()
    crafted(tmp_path / 'bag' / 'x_0.mcap', Chunk(compression='zstd', data=b'\x28\xb5' * 8,
                                                 message_end_time=1, message_start_time=0,
                                                 uncompressed_crc=0, uncompressed_size=2 ** 40))
    start = time.monotonic()
    with pytest.warns(BagRecoveryWarning, match='claims'):
        with open_bag(tmp_path / 'bag') as bag:
            assert bag.read_arrays('/a', [])['timestamp'].size == 0
            assert bag.report.lost and 'claims' in bag.report.lost[0]
    assert time.monotonic() - start < 2.0
    with pytest.raises(RideVibrationError) as info:  # nothing readable: no success claimed
        recover_bag(tmp_path / 'bag')
    assert '\n' not in str(info.value)


def test_a_record_longer_than_the_file(tmp_path):
    path = tmp_path / 'x.mcap'
    raw = mcap_records.MAGIC + mcap_records.encode(Header('ros2', 'h'))
    path.write_bytes(raw + bytes([0x06]) + (2 ** 62).to_bytes(8, 'little') + b'\x00' * 40)
    with pytest.warns(BagRecoveryWarning, match='record at byte 30'):
        open_bag(path).close()


def test_summary_indexes_outside_the_file_cost_their_chunk(tmp_path):
    make_bag(tmp_path / 'bag')
    path = tmp_path / 'bag' / 'bag_0.mcap'
    data = bytearray(path.read_bytes())
    with open(path, 'rb') as f:
        contents = mcap_contents.read_summary(BoundedFile(f, len(data)))
    summary_start = int.from_bytes(data[-37 + 9:-37 + 17], 'little')
    first = contents.chunks[0]
    # the first chunk index's chunk_start_offset, as the summary holds it: point it far away
    at = data.index(first.chunk_start_offset.to_bytes(8, 'little'), summary_start)
    data[at:at + 8] = (2 ** 50).to_bytes(8, 'little')
    data[-12:-8] = bytes(4)  # summary CRC 0: not checked, so the bad index itself is met
    path.write_bytes(bytes(data))
    with pytest.warns(BagRecoveryWarning, match='outside'):
        bag = open_bag(tmp_path / 'bag')
    with bag:
        z = bag.read_arrays('/a', ['accel.linear.z'])['accel.linear.z']
    assert 0 < z.size < COUNT and z[0] > 0 and np.all(np.diff(z) == 1)
    with pytest.raises(RideVibrationError, match='outside'):
        open_bag(tmp_path / 'bag', recover=False)


def test_fifo_and_folder_named_mcap_are_refused_without_blocking(tmp_path):
    os.mkfifo(tmp_path / 'pipe.mcap')
    (tmp_path / 'dir.mcap').mkdir()
    for name in ('pipe.mcap', 'dir.mcap'):
        bag = tmp_path / name.split('.')[0]
        bag.mkdir()
        os.rename(tmp_path / name, bag / name)
        start = time.monotonic()
        with pytest.raises(RideVibrationError) as info:
            open_bag(bag)
        assert 'not a regular file' in str(info.value) and time.monotonic() - start < 2


@pytest.mark.slow  # 7 s in a loaded 2-core run
@pytest.mark.parametrize('compression', [None, 'zstd'])
def test_a_damaged_chunk_costs_that_chunk(tmp_path, compression):
    make_bag(tmp_path / 'bag', compression)
    path = tmp_path / 'bag' / 'bag_0.mcap'
    data = bytearray(path.read_bytes())
    middle = chunk_middle(path, len(data) // 3)
    data[middle:middle + 64] = bytes(64)
    path.write_bytes(bytes(data))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        with open_bag(tmp_path / 'bag') as bag:
            z = bag.read_arrays('/a', ['accel.linear.z'])['accel.linear.z']
            lost = list(bag.report.lost)
    assert 0 < COUNT - z.size < 2000 and len(lost) == 1 and 'bag_0.mcap' in lost[0]
    assert set(np.diff(z)) <= {1.0, COUNT - z.size + 1.0}  # one gap: the chunk
    assert caught and all(issubclass(w.category, BagRecoveryWarning) for w in caught)
    for w in caught:  # one line each: no Python source line under it
        text = warnings.formatwarning(w.message, w.category, w.filename, w.lineno, w.line)
        assert text.count('\n') == 1, text
    report = recover_bag(tmp_path / 'bag')
    assert report.repaired_files == ['bag_0.mcap'] and report.messages == z.size
    assert len(report.lost) == 1
    from mcap.reader import make_reader
    with open(path, 'rb') as f:
        assert sum(1 for _ in make_reader(f, validate_crcs=True).iter_messages()) == z.size


@pytest.mark.parametrize('field, value', [(1, 2 ** 60), (9 + 2, 2 ** 32 - 16)])
def test_a_message_index_claiming_more_than_its_record_costs_nothing(tmp_path, field, value):
    """A record length past the file, or entries longer than their record: read anyway."""
    stamps = 10 ** 18 + np.arange(3000, dtype=np.int64)
    with BagWriter(tmp_path / 'bag') as bag:
        bag.add_topic('/a', ACCEL)
        bag.add_topic('/b', 'rosgraph_msgs/msg/Clock')
        for i in range(0, 3000, 100):
            part = stamps[i:i + 100]
            bag.write_rows('/a', part, encode_rows(ACCEL, part, {}, 'c'))
            bag.write_rows('/b', part, encode_rows('rosgraph_msgs/msg/Clock', part, {}))
    path = tmp_path / 'bag' / 'bag_0.mcap'
    with open(path, 'rb') as f:
        summary = mcap_contents.read_summary(BoundedFile(f, path.stat().st_size))
    channel = next(c.id for c in summary.channels.values() if c.topic == '/a')
    at = summary.chunks[0].message_index_offsets[channel] + field
    data = bytearray(path.read_bytes())
    size = 8 if field == 1 else 4
    data[at:at + size] = value.to_bytes(size, 'little')
    path.write_bytes(bytes(data))
    start = time.monotonic()
    with pytest.warns(BagRecoveryWarning, match='message index'):
        with open_bag(tmp_path / 'bag') as bag:
            assert bag.read_arrays('/a', ['header.stamp'])['header.stamp'].tolist() \
                == stamps.tolist()
    assert time.monotonic() - start < 2.0


def test_a_message_index_that_misses_costs_nothing(tmp_path):
    stamps = 10 ** 18 + np.arange(3000, dtype=np.int64)
    with BagWriter(tmp_path / 'bag') as bag:
        bag.add_topic('/a', ACCEL)
        bag.add_topic('/b', 'rosgraph_msgs/msg/Clock')
        for i in range(0, 3000, 100):
            part = stamps[i:i + 100]
            bag.write_rows('/a', part, encode_rows(ACCEL, part, {}, 'c'))
            bag.write_rows('/b', part, encode_rows('rosgraph_msgs/msg/Clock', part, {}))
    path = tmp_path / 'bag' / 'bag_0.mcap'
    with open(path, 'rb') as f:
        summary = mcap_contents.read_summary(BoundedFile(f, path.stat().st_size))
    channel = next(c.id for c in summary.channels.values() if c.topic == '/a')
    entry = summary.chunks[0].message_index_offsets[channel] + 9 + 2 + 4 + 16
    data = bytearray(path.read_bytes())
    data[entry + 8] += 1
    path.write_bytes(bytes(data))
    with pytest.warns(BagRecoveryWarning, match='record by record'):
        with open_bag(tmp_path / 'bag') as bag:
            assert bag.read_arrays('/a', ['header.stamp'])['header.stamp'].tolist() \
                == stamps.tolist()


def fill(bag: BagWriter, rows: np.ndarray, stamps: np.ndarray) -> int:
    """Write rows until the disk refuses; return how many were handed to the writer."""
    written = 0
    with pytest.raises(BagWriteError) as info:
        for i in range(0, 10 ** 7, rows.shape[0]):
            written += rows.shape[0]
            bag.write_rows('/a', stamps + i, rows)
    assert '\n' not in str(info.value) and 'refused' in str(info.value)
    return written


def check_on_disk(path: pathlib.Path, written: int) -> None:
    """Assert that the bag opens strictly in ours, the mcap library and rosbags."""
    from mcap.reader import make_reader
    from rosbags.rosbag2 import Reader
    with open_bag(path, recover=False) as bag:
        count = bag.message_count
        z = bag.read_arrays('/a', ['accel.linear.z'])['accel.linear.z']
        assert bag.metadata.count == count == z.size
    assert 0 < count <= written
    with open(path / 'bag_0.mcap', 'rb') as f:
        assert sum(1 for _ in make_reader(f, validate_crcs=True).iter_messages()) == count
    with Reader(path) as reader:
        assert reader.message_count == count
    assert not (path / '.ride_vibration_reserve').exists()


def test_a_write_error_closes_the_bag_with_what_is_on_disk(tmp_path, monkeypatch):
    stamps = 10 ** 18 + np.arange(1000, dtype=np.int64)
    rows = encode_rows(ACCEL, stamps, {'accel.linear.z': np.ones(1000)}, 'c')
    bag = BagWriter(tmp_path / 'bag', chunk_size=16 * 1024).open()
    bag.add_topic('/a', ACCEL)
    real = os.writev
    calls = [0]

    def failing(fd, parts):  # the 6th chunk write fails half way, as a filling disk does
        calls[0] += 1
        if calls[0] == 6:
            os.write(fd, b''.join(parts)[:sum(map(len, parts)) // 2])
            raise OSError(errno.EIO, 'Input/output error')
        return real(fd, parts)

    monkeypatch.setattr(mcap_writer.os, 'writev', failing)
    written = fill(bag, rows, stamps)
    monkeypatch.setattr(mcap_writer.os, 'writev', real)
    bag.close()
    assert 'Input/output error' in bag.failed
    check_on_disk(tmp_path / 'bag', written)


@pytest.mark.slow  # 6 s in a loaded 2-core run
@pytest.mark.parametrize('compression', [None, 'zstd'])
def test_a_full_disk_leaves_a_bag_every_reader_opens(small_disk, compression):
    stamps = 10 ** 18 + np.arange(2000, dtype=np.int64)
    rows = encode_rows(ACCEL, stamps, {'accel.linear.z': np.random.default_rng(1).normal(
        size=2000)}, 'carbody_center')
    bag = BagWriter(small_disk / 'bag', compression=compression, chunk_size=64 * 1024).open()
    bag.add_topic('/a', ACCEL)
    written = fill(bag, rows, stamps)
    bag.close()
    assert 'No space left' in bag.failed
    check_on_disk(small_disk / 'bag', written)
