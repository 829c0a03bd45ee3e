"""Streaming equals batch bit for bit, whatever the block sizes; memory stays bounded."""

import dataclasses
import math
import tracemalloc

import numpy as np
import pytest

from ride_vibration.comfort import ComfortMonitor, comfort_report

FS = 200.0


def _record(seconds, seed=11):
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * FS)) / FS
    return 0.2 * rng.standard_normal(len(t)) + 0.3 * np.sin(2 * np.pi * 1.3 * t)


def _blocks(n, rng):
    """Split 0..n: single samples first, then a mix of odd and large block sizes."""
    cuts, position = [], 0
    while position < n:
        size = 1 if position < 1100 else int(rng.choice([1, 2, 3, 7, 64, 999, 4001, 30011]))
        position = min(n, position + size)
        cuts.append(position)
    return np.split(np.arange(n), cuts[:-1])


def _same(x, y):
    return x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y))


@pytest.mark.slow  # 9 s in a loaded 2-core run
@pytest.mark.parametrize('method, step_s', [('spectral', 1.0), ('per-component', 0.3)])
def test_streaming_equals_batch_exactly(method, step_s):
    a = _record(640.0)
    report = comfort_report(a, FS, step_s=step_s, sperling_method=method)
    monitor = ComfortMonitor(FS, step_s=step_s, sperling_method=method)
    queued = ComfortMonitor(FS, step_s=step_s, sperling_method=method)
    rng = np.random.default_rng(5)
    times, values, blocks = [], [], []
    for index in _blocks(len(a), rng):
        update = monitor.process(a[index])
        queued.update(a[index])
        times.extend(update.cc_z_t)
        values.extend(update.cc_z)
        blocks.extend(update.n_mv_z)
    assert np.array_equal(times, report.cc_z_t)
    assert np.array_equal(values, report.cc_z)
    assert tuple(blocks) == report.n_mv_z
    snap = monitor.snapshot()
    assert queued.snapshot() == snap
    for name in ('duration_s', 'weighted_rms', 'n_mv_z_partial', 'n_mv_z_partial_windows',
                 'sperling_wz', 'sperling_method', 'en12299_class', 'class_source',
                 'sperling_class', 'warmup_s'):
        assert _same(getattr(snap, name), getattr(report, name)), name
    assert snap.cc_z == report.cc_z[-1] and snap.cc_z_t == report.cc_z_t[-1]
    assert snap.n_mv_z == report.n_mv_z[-1] and snap.n_mv_z_blocks == len(report.n_mv_z)


def test_snapshot_before_the_first_window():
    monitor = ComfortMonitor(FS)
    snap = monitor.snapshot()
    assert snap.duration_s == 0.0 and math.isnan(snap.weighted_rms) and snap.warming_up
    monitor.update(np.full(1, 0.1))
    snap = monitor.snapshot()
    assert math.isnan(snap.cc_z) and snap.n_mv_z is None and snap.n_mv_z_partial is None
    assert snap.en12299_class is None and snap.class_source is None
    assert dataclasses.is_dataclass(snap) and snap.warming_up


@pytest.mark.slow  # 13 s in a loaded 2-core run
def test_memory_is_bounded():
    monitor = ComfortMonitor(FS, sperling_method='per-component')
    a = _record(120.0)
    pieces = np.array_split(a, 60)
    tracemalloc.start()
    try:
        for _ in range(3):  # 6 minutes: past the first N_MV,z block
            for piece in pieces:
                monitor.update(piece)
        monitor.snapshot()
        early = tracemalloc.get_traced_memory()[0]
        for _ in range(10):  # 20 more minutes
            for piece in pieces:
                monitor.update(piece)
        monitor.snapshot()
        late = tracemalloc.get_traced_memory()[0]
    finally:
        tracemalloc.stop()
    assert monitor.snapshot().n_mv_z_blocks == 5
    assert late - early < 20_000
