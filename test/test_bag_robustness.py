"""Broken bags: one clear error line naming the file; a killed writer's bag is recovered."""

from __future__ import annotations

import os
import pathlib
import shutil
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import yaml

from ride_vibration.bag import BagRecoveryWarning, BagWriter, encode_rows, open_bag, recover_bag
from ride_vibration.errors import RideVibrationError

ACCEL = 'geometry_msgs/msg/AccelStamped'
COUNT = 20_000


def make_bag(path: pathlib.Path, compression: str | None = None, finish: bool = True,
             chunk_size: int = 32 * 1024) -> np.ndarray:
    """Write COUNT AccelStamped (z = index) in small chunks; abort instead of closing if asked."""
    stamps = 10 ** 18 + np.arange(COUNT, dtype=np.int64) * 1_000_000
    rows = encode_rows(ACCEL, stamps, {'accel.linear.z': np.arange(COUNT, dtype=float)}, 'c')
    bag = BagWriter(path, compression=compression, chunk_size=chunk_size).open()
    bag.add_topic('/a', ACCEL)
    bag.write_rows('/a', stamps, rows)
    if finish:
        bag.close()
    else:
        bag.flush()
        bag.write('/a', int(stamps[-1]) + 1, rows[0].tobytes())  # pending: lost
        bag.abort()
    return stamps


def chunk_middle(path: pathlib.Path, after: int) -> int:
    """Return the middle of the data of the first chunk that starts after byte ``after``."""
    from ride_vibration.bag import mcap_contents
    from ride_vibration.bounded_file import BoundedFile
    with open(path, 'rb') as f:
        chunks = mcap_contents.read_summary(BoundedFile(f, path.stat().st_size)).chunks
    ref = next(c for c in chunks if c.chunk_start_offset > after)
    return ref.chunk_start_offset + ref.chunk_length // 2


def one_line_error(path, match: str, **options) -> str:
    with pytest.raises(RideVibrationError) as info:
        open_bag(path, **options).close()
    text = str(info.value)
    assert '\n' not in text and match in text, text
    return text


def test_missing_empty_and_foreign_inputs(tmp_path):
    one_line_error(tmp_path / 'nothing', 'no such bag')
    (tmp_path / 'empty_dir').mkdir()
    one_line_error(tmp_path / 'empty_dir', 'not a bag')
    empty = tmp_path / 'empty_file'
    empty.mkdir()
    (empty / 'x_0.mcap').write_bytes(b'')
    assert 'x_0.mcap' in one_line_error(empty, 'the file is empty')
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'this is not a bag at all' * 100)
    assert 'junk.mcap' in one_line_error(junk, 'MCAP magic')


def test_bad_metadata(tmp_path):
    make_bag(tmp_path / 'bag')
    meta = tmp_path / 'bag' / 'metadata.yaml'
    text = meta.read_text()
    meta.write_text('rosbag2_bagfile_information: [unclosed\n')
    assert 'metadata.yaml' in one_line_error(tmp_path / 'bag', 'not valid YAML')
    meta.write_text(text.replace('bag_0.mcap', 'gone_0.mcap'))
    assert 'gone_0.mcap' in one_line_error(tmp_path / 'bag', 'missing')
    meta.write_text(text.replace('storage_identifier: mcap', 'storage_identifier: sqlite3'))
    one_line_error(tmp_path / 'bag', "storage is 'sqlite3'")
    meta.write_text('just text\n')
    one_line_error(tmp_path / 'bag', 'no rosbag2_bagfile_information')


@pytest.mark.parametrize('compression', [None, 'zstd'])
def test_corrupt_chunk_is_a_clear_error(tmp_path, compression):
    make_bag(tmp_path / 'bag', compression)
    path = tmp_path / 'bag' / 'bag_0.mcap'
    data = bytearray(path.read_bytes())
    middle = chunk_middle(path, len(data) // 3)
    data[middle:middle + 64] = bytes(64)
    path.write_bytes(bytes(data))
    with open_bag(tmp_path / 'bag', recover=False) as bag:  # strict: damage raises
        with pytest.raises(RideVibrationError) as info:
            bag.read_arrays('/a', ['accel.linear.z'])
    text = str(info.value)
    assert 'bag_0.mcap' in text and 'chunk' in text and '\n' not in text, text


def test_corrupt_summary_is_a_clear_error(tmp_path):
    make_bag(tmp_path / 'bag')
    path = tmp_path / 'bag' / 'bag_0.mcap'
    data = bytearray(path.read_bytes())
    data[-200] ^= 0xFF
    path.write_bytes(bytes(data))
    one_line_error(tmp_path / 'bag', 'CRC', recover=False)


@pytest.mark.parametrize('compression', [None, 'zstd'])
def test_truncated_bag_reads_every_whole_chunk(tmp_path, compression):
    stamps = make_bag(tmp_path / 'bag', compression)
    path = tmp_path / 'bag' / 'bag_0.mcap'
    data = path.read_bytes()
    path.write_bytes(data[:len(data) // 2])
    assert 'no MCAP footer' in one_line_error(tmp_path / 'bag', 'bag_0.mcap', recover=False)
    with pytest.warns(BagRecoveryWarning, match='bag_0.mcap'):
        bag = open_bag(tmp_path / 'bag')
    with bag:
        z = bag.read_arrays('/a', ['accel.linear.z'])['accel.linear.z']
    assert 0 < z.size < COUNT
    np.testing.assert_array_equal(z, np.arange(z.size))
    assert bag.report.recovered_files == ['bag_0.mcap']
    path.write_bytes(data[:5])
    one_line_error(tmp_path / 'bag', 'not an MCAP file')
    assert stamps.size == COUNT


@pytest.mark.slow  # 9 s in a loaded 2-core run
def test_killed_writer_is_recovered_in_place(tmp_path):
    from mcap.reader import make_reader
    make_bag(tmp_path / 'bag', finish=False)
    assert not (tmp_path / 'bag' / 'metadata.yaml').exists()
    with pytest.warns(BagRecoveryWarning):
        with open_bag(tmp_path / 'bag') as bag:
            assert bag.topics['/a'].count == COUNT
    report = recover_bag(tmp_path / 'bag')
    assert report.repaired_files == ['bag_0.mcap'] and report.messages == COUNT
    with open_bag(tmp_path / 'bag', recover=False) as bag:
        z = bag.read_arrays('/a', ['accel.linear.z'])['accel.linear.z']
        assert bag.report.recovered_files == [] and bag.report.problems == []
    np.testing.assert_array_equal(z, np.arange(COUNT))
    info = yaml.safe_load((tmp_path / 'bag' / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information']
    assert info['version'] == 9 and info['message_count'] == COUNT
    assert info['topics_with_message_count'][0]['topic_metadata']['type'] == ACCEL
    with open(tmp_path / 'bag' / 'bag_0.mcap', 'rb') as f:
        assert sum(1 for _ in make_reader(f).iter_messages()) == COUNT
    again = recover_bag(tmp_path / 'bag')
    assert again.repaired_files == [] and again.messages == COUNT


@pytest.mark.slow  # 16 s in a loaded 2-core run
def test_sigkilled_writer_process_leaves_a_recoverable_bag(tmp_path):
    script = textwrap.dedent(f'''
        import sys, time
        import numpy as np
        from ride_vibration.bag import BagWriter, encode_rows
        bag = BagWriter({str(tmp_path / "bag")!r}, compression='zstd',
                        chunk_size=16 * 1024).open()
        bag.add_topic('/a', {ACCEL!r})
        for i in range(100_000):
            row = encode_rows({ACCEL!r}, [i], {{'accel.linear.z': [float(i)]}})[0]
            bag.write('/a', i, row.tobytes())
            if i == 30_000:
                print('ready', flush=True)
        time.sleep(60)
    ''')
    proc = subprocess.Popen([sys.executable, '-c', script], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == 'ready'
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    shutil.copytree(tmp_path / 'bag', tmp_path / 'copy')
    report = recover_bag(tmp_path / 'copy')
    assert report.repaired_files == ['bag_0.mcap']
    with open_bag(tmp_path / 'copy', recover=False) as bag:
        z = bag.read_arrays('/a', ['accel.linear.z'])['accel.linear.z']
    assert 30_000 - 2000 < z.size <= 100_000
    np.testing.assert_array_equal(z, np.arange(z.size))
    assert os.path.exists(tmp_path / 'copy' / 'metadata.yaml')


def test_short_message_is_a_clear_error(tmp_path):
    stamps = 10 ** 18 + np.arange(2000, dtype=np.int64)
    rows = encode_rows(ACCEL, stamps, {'accel.linear.z': np.arange(2000.0)}, 'c')
    with BagWriter(tmp_path / 'bag', compression='zstd') as bag:
        bag.add_topic('/a', ACCEL)
        for i, stamp in enumerate(stamps.tolist()):
            bag.write('/a', stamp, rows[i].tobytes()[:40 if i == 700 else None])
    with open_bag(tmp_path / 'bag') as bag:
        with pytest.raises(RideVibrationError) as info:
            bag.read_arrays('/a', ['accel.linear.z'])
    text = str(info.value)
    assert 'bag_0.mcap' in text and 'shorter than its layout' in text, text


def test_message_index_that_misses_its_records_is_a_clear_error(tmp_path):
    from ride_vibration.bag import mcap_contents
    from ride_vibration.bounded_file import BoundedFile
    stamps = 10 ** 18 + np.arange(3000, dtype=np.int64)
    with BagWriter(tmp_path / 'bag') as bag:
        bag.add_topic('/a', ACCEL)
        bag.add_topic('/b', 'rosgraph_msgs/msg/Clock')
        for i in range(0, 3000, 100):  # two record lengths in each chunk: read by the index
            part = stamps[i:i + 100]
            bag.write_rows('/a', part, encode_rows(ACCEL, part, {}, 'c'))
            bag.write_rows('/b', part, encode_rows('rosgraph_msgs/msg/Clock', part, {}))
    path = tmp_path / 'bag' / 'bag_0.mcap'
    with open(path, 'rb') as f:
        summary = mcap_contents.read_summary(BoundedFile(f, path.stat().st_size))
    channel = next(c.id for c in summary.channels.values() if c.topic == '/a')
    entry = summary.chunks[0].message_index_offsets[channel] + 9 + 2 + 4 + 16  # 2nd entry
    data = bytearray(path.read_bytes())
    data[entry + 8] += 1  # its record offset, one byte off
    path.write_bytes(bytes(data))
    with open_bag(tmp_path / 'bag', recover=False) as bag:  # strict: damage raises
        assert bag.read_arrays('/b', [])['timestamp'].tolist() == stamps.tolist()
        with pytest.raises(RideVibrationError) as info:
            bag.read_arrays('/a', ['header.stamp'])
    text = str(info.value)
    assert 'bag_0.mcap' in text and 'message index' in text and '\n' not in text, text
