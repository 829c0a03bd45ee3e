"""
Untrusted files are sized before they are read, and never read past their limit + 1 byte.

Every reader of a user's file (vehicle and modes YAML, bag metadata, speed profile, comfort
record, survey CSV) goes through ``bounded_file``. The oversized files here are sparse (no
disk used): a reader that read them whole before checking would allocate their size, which
``tracemalloc`` sees; a refusal from the size alone allocates next to nothing.
"""

from __future__ import annotations

import os
import threading
import time
import tracemalloc

import pytest

from ride_vibration import safe_yaml
from ride_vibration.analysis.calibrate import read_modes
from ride_vibration.analysis.session import MAX_SPEED_PROFILE_BYTES, SpeedProfile
from ride_vibration.bounded_file import open_bounded, read_bounded
from ride_vibration.cli.comfort import read_acceleration_csv
from ride_vibration.limits import INPUT_BYTES
from ride_vibration.errors import LimitError, ParameterError, RideVibrationError
from ride_vibration.params import load_params
from ride_vibration.track.survey import read_survey

#: Bytes a refusal may allocate (the files are 8 MiB to 1 GB).
REFUSAL_BYTES = 1e6


def _sparse(path, size: int, head: bytes = b''):
    with open(path, 'wb') as f:
        f.write(head)
        f.truncate(size)
    return path


def _refusal(read, path) -> tuple[str, float]:
    """Return (message, peak bytes allocated) of ``read(path)``'s refusal."""
    tracemalloc.start()
    try:
        with pytest.raises(RideVibrationError) as info:
            read(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    return str(info.value), peak


@pytest.mark.parametrize('read, size, kind', [
    (load_params, safe_yaml.MAX_BYTES + 1, ParameterError),
    (safe_yaml.load_file, safe_yaml.MAX_BYTES + 1, RideVibrationError),
    (read_modes, safe_yaml.MAX_BYTES + 1, RideVibrationError),
    (SpeedProfile.from_csv, MAX_SPEED_PROFILE_BYTES + 1, RideVibrationError),
    (lambda path: read_acceleration_csv(str(path), None), int(INPUT_BYTES.maximum) + 1,
     LimitError),
    (read_survey, int(INPUT_BYTES.maximum) + 1, LimitError),
], ids=['params', 'yaml', 'modes', 'speed-profile', 'comfort-input', 'survey'])
def test_an_oversized_file_is_refused_by_its_size_unread(tmp_path, read, size, kind):
    path = _sparse(tmp_path / 'big.csv', size, b't,a,chainage_m,eta_m,speed_kmh\n')
    message, peak = _refusal(read, path)
    assert str(path) in message and ('MiB' in message or INPUT_BYTES.name in message), message
    assert '\n' not in message
    assert peak < REFUSAL_BYTES, f'{peak / 1e6:.1f} MB allocated to refuse a {size}-byte file'
    with pytest.raises(kind):
        read(path)


def test_a_file_that_grows_past_the_limit_is_read_to_limit_plus_one(tmp_path):
    path = tmp_path / 'growing'
    path.write_bytes(b'x' * 10)
    sizes = []

    def too_large(size: int) -> Exception:
        sizes.append(size)
        return RideVibrationError('too large')

    with open_bounded(path, 10, too_large) as f:  # 10 bytes: within the limit when opened
        with open(path, 'ab') as grow:
            grow.write(b'y' * 100_000)
        with pytest.raises(RideVibrationError, match='too large'):
            f.read()
    assert sizes == [11]  # one byte past the limit read, not the 100 kB that followed
    assert read_bounded(tmp_path / 'growing', 200_000) == b'x' * 10 + b'y' * 100_000


@pytest.mark.parametrize('kind', ['fifo', 'directory', 'missing'])
def test_a_path_that_is_no_regular_file_is_refused_without_blocking(tmp_path, kind):
    path = tmp_path / 'vehicle.yaml'
    if kind == 'fifo':
        os.mkfifo(path)
    elif kind == 'directory':
        path.mkdir()
    result: list = []
    worker = threading.Thread(target=lambda: result.append(_refusal(load_params, path)),
                              daemon=True)  # a blocked open would hang the thread, not pytest
    start = time.monotonic()
    worker.start()
    worker.join(5.0)
    assert result, f'load_params on a {kind} did not return within 5 s'
    message = result[0][0]
    assert time.monotonic() - start < 2.0
    assert ('not a regular file' if kind != 'missing' else 'No such file') in message, message
