"""Each finding of the paper, checked as a number against independent computations."""

import numpy as np
import pytest

from ride_vibration.analysis import paper
from ride_vibration.model.response import acceleration_psd, acceleration_response
from ride_vibration.params import reference_params
from ride_vibration.track.spectra import track_spectrum

PARAMS = reference_params()


@pytest.fixture(scope='module')
def sweep():
    return paper.speed_sweep(PARAMS)


@pytest.fixture(scope='module')
def rows(sweep):
    return paper.findings(PARAMS, sweep)


@pytest.mark.slow  # 5 s in a loaded 2-core run
def test_every_finding_is_reproduced(rows):
    assert len(rows) == 8
    assert [row.claim for row in rows if not row.reproduced] == []


def test_ten_frequencies_within_0_15_percent():
    table = paper.frequency_table(PARAMS)
    assert len(table) == 10
    assert max(abs(row['error_percent']) for row in table) < 0.15


@pytest.mark.slow  # 19 s in a loaded 2-core run
def test_bending_minimum_near_0_36_at_200_and_none_at_100():
    """Brute force over ζ_c through the core's direct solve."""
    grid = np.linspace(0.01, 1.0, 991)

    def centre(speed_kmh, zeta_c):
        damped = PARAMS.with_damping(zeta_b=0.22, zeta_c=zeta_c)
        return abs(acceleration_response(damped, speed_kmh / 3.6, [8.2])[0, 0])

    at_200 = [centre(200, z) for z in grid]
    best = grid[int(np.argmin(at_200))]
    assert best == pytest.approx(0.36, abs=0.04)
    assert paper.bending_minimum(PARAMS, 200.0) == pytest.approx(best, abs=1e-3)
    at_100 = [centre(100, z) for z in grid[::10]]
    assert np.argmin(at_100) == 0 and paper.bending_minimum(PARAMS, 100.0) is None


def test_low_bounce_falls_with_damping():
    curves = paper.fig4_curves(PARAMS)
    for speed in paper.SPEEDS_KMH:
        ref = [abs(acceleration_response(PARAMS.with_damping(0.22, z), speed / 3.6,
                                         [1.17])[0, 0]) for z in paper.FIG4_ZETA_C[::33]]
        assert np.allclose(curves[speed][0][::33], ref, rtol=1e-9)
        assert np.all(np.diff(curves[speed][0]) < 0)


@pytest.mark.slow  # 5 s in a loaded 2-core run
def test_sweep_matches_the_core_psd(sweep):
    k = int(np.flatnonzero(sweep['speed_kmh'] == 165.0)[0])
    f = np.geomspace(0.3, 25.0, 3000)
    psd = acceleration_psd(PARAMS, 165 / 3.6, f, track_spectrum('ore-good'))[0]
    ratio = psd[(f >= 7) & (f <= 9.5)].max() / psd[(f >= 0.5) & (f <= 2)].max()
    assert sweep['bending_to_bounce'][k] == pytest.approx(ratio, rel=5e-3)
    assert ratio > 1   # bending dominates at 165 km/h ...
    k = int(np.flatnonzero(sweep['speed_kmh'] == 100.0)[0])
    assert sweep['bending_to_bounce'][k] < 0.1   # ... the low bounce at 100 km/h


@pytest.mark.slow  # 5 s in a loaded 2-core run
def test_window_and_rear_dip(sweep):
    (low, high), = paper.speed_window(sweep['speed_kmh'], sweep['bending_to_bounce'])
    assert 145 <= low <= 160 and 165 <= high <= 180
    rear = sweep['rms'][:, 2]
    k = paper.interior_minimum(rear)
    assert k is not None and 105 <= sweep['speed_kmh'][k] <= 135
    assert np.all(np.diff(sweep['rms'][:, 1]) > 0)


def test_band_measures_on_synthetic_curves():
    f = np.geomspace(0.5, 25.0, 2000)
    centres, ratios = paper.third_octave_ratio(f, 3 * f ** 2, f ** 2)
    assert np.allclose(ratios, 3.0)
    c = np.array([1.0, 2.0, 4.0, 8.0])
    crossing = paper.crossover_hz(c, np.array([0.5, 0.8, 2.0, 3.0]))
    assert crossing == pytest.approx(2 * 2 ** (np.log(1.25) / np.log(2.5)))
    assert np.isnan(paper.crossover_hz(c, np.array([2.0, 0.5, 2.0, 0.5])))
    v = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    assert paper.speed_window(v, np.array([0.0, 2.0, 2.0, 0.0, 0.0])) == [(0.5, 2.5)]
