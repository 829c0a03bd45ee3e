"""
The chainage estimator: a 1 %-fast speed sensor with fixes every km, slews, re-anchors.

The truth is integrated here independently (a trapezoid on a fine grid of a varying speed);
the estimator only sees the biased speed, block by block as the node calls it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ride_vibration.track.chainage import (ANCHORED, REANCHORED, SLEWED, ChainageEstimator,
                                           FixPolicy)
from ride_vibration.units import NS

RATE = 1000
BLOCK = 10  # steps per advance, as a 100 Hz tick at 1 kHz


def _true_speed(t: np.ndarray) -> np.ndarray:
    return 50.0 + 5.0 * np.sin(2 * np.pi * t / 120.0)   # 45-55 m/s


def _run(duration_s: float, bias: float, fix_every_m: float | None, origin: float = 100.0,
         fix_offset=None):
    """Return (t, true chainage, estimated chainage, fix results) at every step."""
    n = int(duration_s * RATE)
    t = np.arange(n) / RATE
    v = _true_speed(t)
    x_true = origin + np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) / RATE)))
    est = ChainageEstimator(origin)
    s = np.empty(n)
    results = []
    next_fix = origin + fix_every_m if fix_every_m else math.inf
    for k0 in range(0, n, BLOCK):
        stamp = k0 * NS // RATE
        # The speed sample of this tick: the sensor's, 1 % fast (zero-order hold per block).
        s[k0:k0 + BLOCK] = est.advance(bias * v[k0], BLOCK, RATE, stamp)
        if x_true[k0] >= next_fix:
            x_fix = x_true[k0] + (fix_offset(len(results)) if fix_offset else 0.0)
            results.append((k0, est.offer(stamp, x_fix, stamp)))
            next_fix += fix_every_m
    return t, x_true, s, results


def test_dead_reckoning_drifts_one_percent():
    t, x_true, s, _ = _run(60.0, 1.01, None)
    travelled = x_true[-1] - x_true[0]
    assert s[-1] - x_true[-1] == pytest.approx(0.01 * travelled, rel=0.02)


def test_fast_sensor_with_fixes_every_km_stays_within_half_a_metre():
    t, x_true, s, results = _run(150.0, 1.01, 1000.0)
    assert len(results) >= 6
    assert all(r.action == SLEWED for _, r in results)
    # The first fix finds the 10 m of the first km; after it the scale is learnt.
    assert results[0][1].error_m == pytest.approx(-10.0, abs=0.5)
    for (k_fix, _), (k_next, _) in zip(results, results[1:] + [(len(t), None)]):
        # Once the correction is slewed in (≤ 20 m at 5 % of the distance: ≤ 400 m, ~8 s),
        # the error stays below 0.5 m until the next fix.
        settled = k_fix + int(10.0 * RATE)
        err = np.abs(s[settled:k_next] - x_true[settled:k_next])
        assert err.max() < 0.5, (k_fix, err.max())
    for _, r in results[1:]:
        assert abs(r.error_m) < 0.5


def test_slew_never_jumps():
    _, x_true, s, results = _run(40.0, 1.01, 1000.0)
    assert results
    ds = np.diff(s)
    nominal = 1.01 * _true_speed(np.arange(s.size - 1) / RATE) / RATE
    # Step to step the chainage moves by the (scaled) odometer step ± 5 %: no jump.
    assert np.all(ds > 0.9 * nominal / 1.1) and np.all(ds < 1.1 * nominal * 1.06)


def test_fix_50_m_off_reanchors_and_absurd_ones_are_rejected():
    est = ChainageEstimator(0.0)
    est.advance(50.0, 1000, RATE, 0)                       # 50 m in 1 s
    now = NS
    result = est.offer(now, 100.0, now)
    assert result.action == REANCHORED and result.error_m == pytest.approx(50.0)
    assert est.chainage == pytest.approx(100.0) and est.pending_m == 0.0
    for x, stamp, reason in ((1e7, now, 'absurd'), (math.nan, now, 'non_finite'),
                             (100.0, now - 11 * NS, 'stale'), (100.0, now + 2 * NS, 'future')):
        r = est.offer(stamp, x, now)
        assert not r.accepted and r.reason == reason
    assert est.chainage == pytest.approx(100.0)


def test_fix_before_the_start_sets_the_origin():
    est = ChainageEstimator(0.0)
    assert est.offer(0, 1500.0, 0).action == ANCHORED
    assert est.advance(10.0, 3, RATE, 0)[0] == 1500.0
    far = ChainageEstimator(0.0, FixPolicy(reanchor_max_m=1e4))  # a wider bound lets it
    assert far.offer(0, 5000.0, 0).action == ANCHORED and far.chainage == 5000.0


@pytest.mark.parametrize('x', [1e308, -1e308, 5e6, -5e6, 2000.5, -2000.5])
def test_a_first_fix_far_from_the_origin_is_absurd_and_sets_nothing(x):
    """One fix before the start is held to the bound of every later one (reanchor_max_m)."""
    origin = 12300.0
    est = ChainageEstimator(origin)
    result = est.offer(0, origin + x, 0)
    assert not result.accepted and result.reason == 'absurd'
    assert est.chainage == origin and est.last_fix_ns is None
    # The correct fixes still count: the first anchors, the next ones slew.
    assert est.offer(0, origin + 40.0, 0).action == ANCHORED
    est.advance(50.0, 1000, RATE, 0)
    assert est.offer(NS, origin + 40.0 + 50.0 + 3.0, NS).action == SLEWED


def test_fix_stamped_in_the_past_is_compared_with_the_estimate_then():
    est = ChainageEstimator(0.0)
    est.advance(50.0, 2000, RATE, 0)                       # at 2 s: 100 m
    # Where the train was 1 s ago: 50 m. No error.
    assert est.offer(NS, 50.0, 2 * NS).error_m == pytest.approx(0.0, abs=1e-9)


def test_policy_is_checked():
    with pytest.raises(Exception):
        FixPolicy(slew_max_m=30.0, reanchor_max_m=10.0)
