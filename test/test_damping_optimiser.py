"""The damping optimiser against the core's direct solve and a brute-force grid."""

import math

import numpy as np
import pytest

from ride_vibration.analysis.damping import (Objective, carbody_transfer, interior_minimum,
                                             objective_map, optimise_damping, point_responses)
from ride_vibration.bench.damping import bench_damping
from ride_vibration.comfort.weighting import weighting_response
from ride_vibration.model.response import acceleration_psd, band_rms, displacement_response
from ride_vibration.params import reference_params
from ride_vibration.track.spectra import track_spectrum

PARAMS = reference_params()


def _core_objective(zeta_c, speed, f, point=0):
    """Band r.m.s. through the core's per-call path (direct solve, eq 45)."""
    damped = PARAMS.with_damping(zeta_c=zeta_c)
    psd = acceleration_psd(damped, speed, f, track_spectrum('ore-good'))
    return float(band_rms(f, psd[point], 0.5, 20.0)[0])


def test_batched_point_responses_equal_the_core_response():
    """
    The optimiser's reuse of one transfer per damping pair over speeds changes nothing.

    (The transfer itself is checked against a direct solve in test_model_modes.py.)
    """
    f = np.geomspace(0.3, 30.0, 200)
    pairs = [(0.22, 0.12), (0.05, 0.6)]
    h = point_responses(PARAMS, carbody_transfer(PARAMS, pairs, f), [30.0, 61.0])
    for d, (zeta_b, zeta_c) in enumerate(pairs):
        for s, speed in enumerate([30.0, 61.0]):
            ref = displacement_response(PARAMS.with_damping(zeta_b, zeta_c), speed, f)
            assert np.max(np.abs(h[d, s] - ref) / np.abs(ref).max()) < 1e-9


def test_map_values_match_a_fine_uniform_grid():
    """The log grid of the objective is converged (0.2 %), all three objectives."""
    speed, zeta_c = 150 / 3.6, [0.03, 0.3]
    fine = np.arange(0.5, 20.0 + 1e-9, 0.001)
    psd = np.array([acceleration_psd(PARAMS.with_damping(zeta_c=z), speed, fine,
                                     track_spectrum('ore-good'))[0] for z in zeta_c])
    wb2 = np.abs(weighting_response('wb-en12299', fine)) ** 2
    # Sperling's B(f)², written out from docs/comfort-notes.md.
    b2 = 0.588 ** 2 * (1.911 * fine ** 2 + (0.25 * fine ** 2) ** 2) / (
        (1 - 0.277 * fine ** 2) ** 2 + (1.563 * fine - 0.0368 * fine ** 3) ** 2)
    expected = {'rms': np.sqrt(np.trapezoid(psd, fine)),
                'n_mv_z': 6 * np.sqrt(np.trapezoid(psd * wb2, fine)),
                'wz': (2 * 1e4 * np.trapezoid(psd * b2, fine)) ** 0.15}
    for kind, values in expected.items():
        got = objective_map(PARAMS, [speed], zeta_c, objective=Objective(kind))[:, 0]
        assert np.allclose(got, values, rtol=2e-3), kind


@pytest.mark.slow  # 11 s in a loaded 2-core run
@pytest.mark.parametrize('speed_kmh', [120.0, 200.0])
def test_optimum_agrees_with_brute_force_grid(speed_kmh):
    speed = speed_kmh / 3.6
    objective = Objective()
    f = objective.frequencies()
    grid = np.linspace(0.02, 0.8, 250)
    brute = np.array([_core_objective(z, speed, f) for z in grid])
    k = int(np.argmin(brute))
    assert 0 < k < len(grid) - 1
    optimum = optimise_damping(PARAMS, [speed], objective).optima[0]
    assert optimum.interior
    assert abs(optimum.zeta_c - grid[k]) <= max(0.01 * grid[k], (grid[1] - grid[0]) / 2)
    assert optimum.value <= brute[k] * (1 + 1e-9)
    assert optimum.zeta_b == PARAMS.zeta_b


def test_minimum_at_the_range_end_is_not_interior():
    optimum = optimise_damping(PARAMS, [120 / 3.6], zeta_c_range=(0.02, 0.06),
                               n_zeta_c=5).optima[0]
    assert not optimum.interior
    assert optimum.zeta_c == pytest.approx(0.06, abs=1e-3)


def test_interior_minimum():
    assert interior_minimum([3.0, 1.0, 2.0]) == 1
    assert interior_minimum([3.0, 2.0, 1.0]) is None
    assert interior_minimum([1.0, 2.0, 3.0]) is None
    assert interior_minimum([1.0, 1.0, 1.0]) is None


def test_all_points_is_the_worst_point():
    speeds, zeta_c = [25.0, 50.0], [0.1, 0.4]
    each = [objective_map(PARAMS, speeds, zeta_c, objective=Objective(point=p))
            for p in ('center', 'front', 'rear')]
    worst = objective_map(PARAMS, speeds, zeta_c, objective=Objective(point='all'))
    assert np.array_equal(worst, np.max(each, axis=0))


def test_two_dimensional_search_beats_its_grid():
    study = optimise_damping(PARAMS, [160 / 3.6], zeta_c_range=(0.05, 0.6),
                             zeta_b_range=(0.05, 0.4), n_zeta_c=12, n_zeta_b=6)
    optimum = study.optima[0]
    assert study.values.shape == (6, 12, 1)
    assert optimum.value <= study.values.min() * (1 + 1e-12)
    check = objective_map(PARAMS.with_damping(zeta_b=optimum.zeta_b), [160 / 3.6],
                          [optimum.zeta_c])[0, 0]
    assert check == pytest.approx(optimum.value, rel=1e-9)


def test_the_damping_bench_runs_and_reports_seconds():
    """The bench's figure is a wall time; its target (<= 10 s) is the bench's, not this test's."""
    figures = bench_damping()
    assert set(figures) == {'damping_map_14x50_s'}
    assert math.isfinite(figures['damping_map_14x50_s']) and figures['damping_map_14x50_s'] > 0
