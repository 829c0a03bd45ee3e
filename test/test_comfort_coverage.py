"""Comfort over profile gaps (issue 14): uncovered samples excluded, statuses not OK."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ride_vibration.comfort.monitor import ComfortMonitor, CoveredComfortMonitor
from ride_vibration.live.pipeline import Pipeline, PipelineConfig
from ride_vibration.params import load_params
from ride_vibration.topics import OK, STALE, WARN, comfort_content
from ride_vibration.track.profile import axle_offsets, synthesize_profile
from ride_vibration.track.spectra import track_spectrum
from ride_vibration.units import NS

FS = 200.0


def _signal(seconds: float, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.arange(round(seconds * FS)) / FS
    return 0.2 * np.sin(2 * np.pi * 1.3 * t) + 0.05 * rng.standard_normal(t.size)


def test_after_a_gap_the_indices_are_those_of_the_covered_stretch_alone():
    before, gap, after = _signal(60, 1), np.zeros(round(30 * FS)), _signal(70, 2)
    monitor = CoveredComfortMonitor(FS)
    flags = np.r_[np.ones(before.size, bool), np.zeros(gap.size, bool),
                  np.ones(after.size, bool)]
    a = np.r_[before, gap, after]
    for start in range(0, a.size, 37):  # blocks that straddle the edges
        monitor.update(a[start:start + 37], flags[start:start + 37])
    alone = ComfortMonitor(FS)
    alone.update(after)
    got, want = monitor.snapshot(), alone.snapshot()
    for field in ('cc_z', 'n_mv_z_partial', 'sperling_wz', 'weighted_rms', 'duration_s'):
        # The same samples summed in blocks of 37 and in one: ≤ N·eps ≈ 3e-12 for N = 26 000.
        assert getattr(got, field) == pytest.approx(getattr(want, field), rel=1e-10), field
    assert got.covered_fraction == 1.0
    assert got.uncovered_s == pytest.approx(30.0)


def test_an_empty_block_changes_nothing():
    a = _signal(20, 3)
    fed, plain = CoveredComfortMonitor(FS), CoveredComfortMonitor(FS)
    for monitor, blocks in ((fed, (a[:1000], a[:0], a[1000:], a[:0])), (plain, (a,))):
        for block in blocks:
            monitor.update(block, np.ones(block.size, bool))
    # Split at a whole 1-s block of the sums (200 samples): the same additions in the same
    # order, equal to the bit.
    assert fed.snapshot() == plain.snapshot()


def test_levels_during_and_after_a_gap_follow_the_window_coverage():
    monitor = CoveredComfortMonitor(FS, window_s=5.0)
    monitor.update(_signal(20, 3))
    assert comfort_content(monitor.snapshot())[0] == OK
    monitor.update(np.zeros(round(1 * FS)), np.zeros(round(1 * FS), bool))
    snap = monitor.snapshot()
    assert snap.covered_fraction == pytest.approx(0.8)
    level, message, values = comfort_content(snap)
    assert level == WARN and 'without track profile' in message and math.isnan(snap.cc_z)
    assert values['covered_fraction'] == pytest.approx(0.8)
    monitor.update(np.zeros(round(29 * FS)), np.zeros(round(29 * FS), bool))
    assert monitor.snapshot().covered_fraction == 0.0
    assert comfort_content(monitor.snapshot())[0] == STALE
    levels = []
    for _ in range(7):  # one second at a time after the gap
        monitor.update(_signal(1, 4))
        levels.append(comfort_content(monitor.snapshot())[0])
    # 1-2 s covered of 5: mostly uncovered; 3-4 s: partly; from 5 s: the window is clean.
    assert levels == [STALE, STALE, WARN, WARN, OK, OK, OK]


@pytest.mark.slow  # 27 s in a loaded 2-core run
def test_pipeline_over_a_30_s_profile_gap_is_not_ok_during_and_a_window_after():
    """The node's pipeline, ROS-free: a 30-s hole in the profile at 50 m/s."""
    params = load_params()
    speed, hole = 50.0, (1000.0, 2500.0)
    x, z = synthesize_profile(track_spectrum('ore-good'), 4000.0, 0.25, 3, start_m=-30.0)
    keep = (x < hole[0]) | (x > hole[1])
    pipe = Pipeline(params, PipelineConfig(), PipelineConfig().comfort_monitor)
    t0 = 10 * NS
    pipe.offer_profile(x[keep], z[keep], t0)
    pipe.offer_speed(t0, speed, t0)
    uncovered, levels = [], []
    for tick in range(1, 70 * 100):
        now = t0 + tick * NS // 100
        if tick % 10 == 0:
            pipe.offer_speed(now, speed, now)
        block = pipe.advance(now)
        if block is not None:
            uncovered.extend(block.stamps[~block.covered].tolist())
        if tick % 100 == 0:
            levels.append((now, comfort_content(pipe.comfort['center'].snapshot())[0]))
    offsets = axle_offsets(params.a_c, params.a_b)
    first, last = min(uncovered), max(uncovered)
    # Uncovered from the leading axle entering the hole to the rear axle leaving it.
    assert (first - t0) / NS == pytest.approx((hole[0] - offsets[0]) / speed, abs=0.02)
    assert (last - t0) / NS == pytest.approx((hole[1] - offsets[-1]) / speed, abs=0.02)
    window = 5 * NS
    for now, level in levels:
        if first <= now <= last + window:
            assert level != OK, (now - t0) / NS
        elif now < first or now > last + window + NS:
            assert level == OK, (now - t0) / NS
    during = [level for now, level in levels if first + window < now < last]
    assert during and set(during) == {STALE}
