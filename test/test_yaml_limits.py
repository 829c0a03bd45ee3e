"""Untrusted YAML (bag metadata, vehicle files): limits and one-line errors, never a hang."""

from __future__ import annotations

import time

import pytest

from ride_vibration import safe_yaml
from ride_vibration.bag import open_bag
from ride_vibration.errors import ParameterError, RideVibrationError
from ride_vibration.params import load_params

LAUGHS = 'a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]\n' + ''.join(
    f'{chr(98 + i)}: &{chr(98 + i)} [' + ','.join([f'*{chr(97 + i)}'] * 9) + ']\n'
    for i in range(8))  # 9^9 strings from 1 kB: what safe_load builds and a walk expands
DEEP = '[' * 100_000 + ']' * 100_000
HUGE_COUNTS = '''rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration: {nanoseconds: 1.0e+400}
  starting_time: {nanoseconds_since_epoch: 0}
  message_count: .inf
  relative_file_paths: [x_0.mcap]
'''


@pytest.mark.parametrize('text, match', [(LAUGHS, 'aliases'), (DEEP, 'nest'),
                                         ('a: 1\x00\n', 'NUL'),
                                         ('{a: [1, 2}\n', 'not valid YAML')])
def test_hostile_texts_are_one_line_errors_at_once(text, match):
    start = time.monotonic()
    with pytest.raises(RideVibrationError) as info:
        safe_yaml.load(text, 'x.yaml')
    assert time.monotonic() - start < 2.0
    assert match in str(info.value) and '\n' not in str(info.value), str(info.value)


def test_numbers_are_checked():
    for value in (float('inf'), float('nan'), 1.5, True, 'x', -1, 2 ** 64):
        with pytest.raises(RideVibrationError):
            safe_yaml.finite_int(value, 'count')
    assert safe_yaml.finite_int(3.0, 'count') == 3 and safe_yaml.finite_int(' 7 ', 'c') == 7


@pytest.mark.parametrize('content', [LAUGHS, DEEP, HUGE_COUNTS, b'\x89PNG\r\n\x1a\n\xff\xfe' * 50,
                                     'rosbag2_bagfile_information: &x [*x]\n'])
def test_bag_metadata(tmp_path, content):
    bag = tmp_path / 'bag'
    bag.mkdir()
    path = bag / 'metadata.yaml'
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    start = time.monotonic()
    with pytest.raises(RideVibrationError) as info:
        open_bag(bag)
    assert time.monotonic() - start < 2.0
    text = str(info.value)
    assert 'metadata.yaml' in text and '\n' not in text, text


def test_metadata_that_is_a_fifo_is_refused(tmp_path):
    import os
    (tmp_path / 'bag').mkdir()
    os.mkfifo(tmp_path / 'bag' / 'metadata.yaml')
    with pytest.raises(RideVibrationError, match='not a regular file'):
        open_bag(tmp_path / 'bag')


@pytest.mark.parametrize('content, match', [(LAUGHS, 'aliases'), (DEEP, 'nest'),
                                            (b'\xff\xfe\x00binary', 'UTF-8')])
def test_vehicle_files(tmp_path, content, match):
    path = tmp_path / 'vehicle.yaml'
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    with pytest.raises(ParameterError) as info:
        load_params(path)
    assert match in str(info.value) and '\n' not in str(info.value), str(info.value)


def test_long_and_wide_documents_are_bounded():
    start = time.monotonic()
    with pytest.raises(RideVibrationError, match='nodes'):
        safe_yaml.load('a: [' + '1,' * 1_000_000 + ']\n', 'x.yaml')
    with pytest.raises(RideVibrationError, match='MiB'):
        safe_yaml.load('#' * (safe_yaml.MAX_BYTES + 1), 'x.yaml')
    assert time.monotonic() - start < 10.0  # the pure-Python scanner took 90 s on 1.2 MB
