"""
The paper's findings (docs/model-notes.md, last section), each as a number the model must show.

Definitions used here (the paper states the findings in words):
- "the response" is the acceleration response factor |ω²H̄_c| in (m/s²)/m (Fig. 3);
- "lowers below ≈ 12 Hz / raises above" compares damped with undamped responses by the
  geometric mean of their ratio over 0.5-12 Hz and over 15-30 Hz;
- "bending-dominated" means the centre PSD's peak in 7-9.5 Hz exceeds its peak in the
  bounce band 0.5-2.5 Hz; the "dip" of the rear-bogie PSD is a local minimum of its peak
  value over speed.
"""

import dataclasses

import numpy as np
import pytest

from ride_vibration.model.response import acceleration_psd, acceleration_response
from ride_vibration.params import reference_params
from ride_vibration.track.spectra import track_spectrum

F = np.linspace(0.5, 30.0, 2951)
KMH = 1 / 3.6


@pytest.fixture(scope='module')
def params():
    return reference_params()


def _response(params, kmh, f=F):
    return np.abs(acceleration_response(params, kmh * KMH, f))


def _geometric_mean_ratio(a, b, band):
    return np.exp(np.mean(np.log(a[:, band] / b[:, band]), axis=1))


def test_only_symmetric_modes_at_the_centre(params):
    """J_c enters only the antisymmetric system: the centre must not see it, the bogies must."""
    changed = dataclasses.replace(params, J_c=params.J_c * 1.7)
    base, other = _response(params, 200), _response(changed, 200)
    np.testing.assert_allclose(other[0], base[0], rtol=1e-10)
    assert np.max(np.abs(other[1:] / base[1:] - 1)) > 0.1


def test_front_equals_rear_undamped_but_not_damped(params):
    undamped = _response(params.undamped(), 200, F + 0.0013)   # keep off exact poles
    np.testing.assert_allclose(undamped[1], undamped[2], rtol=1e-8)
    damped = _response(params, 200)
    assert np.max(np.abs(damped[1] / damped[2] - 1)) > 0.2


def test_damping_lowers_below_12_hz_and_raises_above(params):
    undamped = _response(params.undamped(), 200, F + 0.0013)
    damped = _response(params, 200, F + 0.0013)
    assert np.all(_geometric_mean_ratio(damped, undamped, F <= 12) < 0.8)
    assert np.all(_geometric_mean_ratio(damped, undamped, F >= 15) > 1.5)


def test_bounce_response_falls_monotonically_with_zeta_c(params):
    zetas = np.linspace(0.02, 0.6, 30)
    bounce = [_response(params.with_damping(zeta_c=z), 200, [1.17])[0, 0] for z in zetas]
    assert np.all(np.diff(bounce) < 0)


def _bending_vs_zeta_c(params, kmh, zetas):
    return np.array([_response(params.with_damping(zeta_c=z), kmh, [8.2])[0, 0]
                     for z in zetas])


def test_bending_response_has_an_optimum_zeta_c_at_200_but_not_100_kmh(params):
    zetas = np.linspace(0.02, 0.8, 157)
    at_200 = _bending_vs_zeta_c(params, 200, zetas)
    best = int(np.argmin(at_200))
    assert 0 < best < len(zetas) - 1, 'the minimum must be interior'
    assert zetas[best] == pytest.approx(0.36, abs=0.04)
    at_100 = _bending_vs_zeta_c(params, 100, zetas)
    assert np.all(np.diff(at_100) > 0), 'no optimum at 100 km/h: damping only raises it'


def test_doubled_damping(params):
    """0.44/0.24 vs 0.22/0.12: bounce down, > 15 Hz up, bending peak up at 100, down at 200."""
    doubled = params.with_damping(zeta_b=0.44, zeta_c=0.24)
    bounce, bending, high = (F >= 0.8) & (F <= 1.6), (F >= 7) & (F <= 9.5), F >= 15
    for kmh in (100, 200):
        ref, dbl = _response(params, kmh), _response(doubled, kmh)
        assert np.all(dbl[:, bounce].max(axis=1) < ref[:, bounce].max(axis=1))
        assert np.all(_geometric_mean_ratio(dbl, ref, high) > 1.2)
    ratio = {kmh: _response(doubled, kmh)[0, bending].max() / _response(params, kmh)[0,
             bending].max() for kmh in (100, 200)}
    assert ratio[100] > 1.05 and ratio[200] < 0.7


def _psd_sweep(params, speeds_kmh):
    spectrum = track_spectrum('ore-good')
    return np.array([acceleration_psd(params, v * KMH, F, spectrum) for v in speeds_kmh])


def test_centre_psd_is_bending_dominated_only_near_155_to_170_kmh(params):
    speeds = np.arange(80, 241, 5)
    psd = _psd_sweep(params, speeds)[:, 0]
    bounce, bending = (F >= 0.5) & (F <= 2.5), (F >= 7) & (F <= 9.5)
    dominated = psd[:, bending].max(axis=1) > psd[:, bounce].max(axis=1)
    window = speeds[dominated]
    assert len(window) and np.all(np.diff(window) == 5), f'one contiguous window: {window}'
    assert 150 <= window[0] <= 160 and 165 <= window[-1] <= 175


def test_rear_bogie_psd_dips_near_120_kmh_while_front_rises(params):
    speeds = np.arange(80, 201, 5)
    peaks = _psd_sweep(params, speeds).max(axis=2)
    rear = peaks[:, 2]
    dip = speeds[int(np.argmin(rear))]
    assert 110 <= dip <= 130 and rear.argmin() not in (0, len(speeds) - 1)
    assert rear.min() < 0.2 * rear[0]
    front = peaks[:, 1]
    assert front[-1] > 1.5 * front[0]
    assert np.all(np.diff(front) / front[:-1] > -0.03), 'front: no dip (at most 3 % wobble)'
