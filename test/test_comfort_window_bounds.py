"""
ComfortMonitor refuses windows and steps whose sample or block counts it cannot afford.

Window ends are counted in numpy int64 (2**63 - 1 samples); a window of 1e300 s used to be
accepted and fail at the first update with an OverflowError. A window that shares only a
short block with the step and the 5-s N_MV window (599.995 s at 200 Hz: one sample) made every
update sum ~10^5 blocks (0.25 s per second of data at 200 Hz, 12 s at 10 kHz): refused too.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from ride_vibration.comfort import ComfortMonitor
from ride_vibration.comfort.monitor import MAX_WINDOW_BLOCKS

INT64_MAX = 2 ** 63 - 1


@pytest.mark.parametrize('fs, window_s, step_s', [
    (200.0, 1e300, 1.0), (200.0, 5.0, 1e300), (200.0, float('inf'), 1.0),
    (1000.0, INT64_MAX / 1000.0 * 1.01, 1.0),
])
def test_a_sample_count_beyond_int64_is_refused_with_the_bound(fs, window_s, step_s):
    with pytest.raises(ValueError, match='int64') as info:
        ComfortMonitor(fs, window_s=window_s, step_s=step_s)
    assert str(INT64_MAX) in str(info.value) and '\n' not in str(info.value)


@pytest.mark.parametrize('fs, window_s, step_s', [(200.0, 599.995, 1.0),
                                                  (10000.0, 599.9999, 0.1),
                                                  (200.0, 20000.0, 1.0)])
def test_a_window_of_too_many_blocks_is_refused(fs, window_s, step_s):
    with pytest.raises(ValueError, match='blocks') as info:
        ComfortMonitor(fs, window_s=window_s, step_s=step_s)
    assert f'{window_s:g} s' in str(info.value) and 'multiple' in str(info.value)


def test_the_nodes_extreme_parameters_fit_and_keep_up():
    # The node's declared extremes (comfort_window <= 600 s, comfort_period >= 0.1 s,
    # output_rate <= 10 kHz): 6e6 samples per window, far inside int64, and a window of
    # 600 s / 0.1 s = 6000 blocks: within the block bound, and faster than real time.
    window_n = 600.0 * 10000
    assert window_n < INT64_MAX and 600.0 / 0.1 <= MAX_WINDOW_BLOCKS
    monitor = ComfortMonitor(10000.0, window_s=600.0, step_s=0.1)
    second = np.random.default_rng(3).normal(size=10000)
    monitor.process(second)
    start = time.perf_counter()
    for _ in range(5):
        monitor.process(second)
    assert (time.perf_counter() - start) / 5 < 0.5  # s of computing per s of data (~0.02)


def test_the_nodes_declared_ranges_are_those_checked_above():
    pytest.importorskip('rclpy')
    from ride_vibration.ros.node import DESCRIPTORS
    names = ('comfort_window', 'comfort_period', 'output_rate')
    ranges = {name: DESCRIPTORS[name] for name in names}
    window = ranges['comfort_window'].floating_point_range[0]
    period = ranges['comfort_period'].floating_point_range[0]
    rate = ranges['output_rate'].integer_range[0]
    assert window.to_value <= 600.0 and period.from_value >= 0.1 and rate.to_value <= 10000
