"""
``analyze`` over profile gaps (issue 14): covered stretches only, a warning, or a refusal.

A session on a surveyed line is causal and deterministic, so the "covered part alone" is an
independent bag: the same line and speed simulated only for as long as the profile covered
every axle. The PSD of a two-stretch record is checked against scipy.signal.welch of each
stretch.
"""

from __future__ import annotations

import pathlib

import numpy as np
import pytest
import scipy.signal

from ride_vibration.analysis.report import analyze_bag
from ride_vibration.analysis.session import SessionOptions, SpeedProfile, generate_session
from ride_vibration.analysis.session_bag import read_coverage, read_outputs, write_session
from ride_vibration.bag import open_bag
from ride_vibration.cli import main
from ride_vibration.comfort import comfort_report
from ride_vibration.params import POINTS, load_params
from ride_vibration.track.profile import axle_offsets, synthesize_profile
from ride_vibration.track.spectra import track_spectrum
from ride_vibration.track.survey import Survey

V = 200 / 3.6
FS = 200.0
REPO = pathlib.Path(__file__).resolve().parents[1]


def _line(keep) -> Survey:
    x, z = synthesize_profile(track_spectrum('ore-good'), 12000.0, 0.25, 21, start_m=-50.0)
    k = keep(x)
    return Survey('test line', x[k], z[k])


def _bag(path: pathlib.Path, survey: Survey, duration: float) -> pathlib.Path:
    session = generate_session(load_params(), SessionOptions(
        duration_s=duration, speed=SpeedProfile.constant(V), survey=survey))
    write_session(session, path)
    return path


@pytest.fixture(scope='module')
def ended(tmp_path_factory):
    """Simulate 150 s on a line that ends at 5000 m (about 90 s in), and its covered part."""
    where = tmp_path_factory.mktemp('cov')
    survey = _line(lambda x: x <= 5000.0)
    bag = _bag(where / 'ended', survey, 150.0)
    with open_bag(bag) as reader:
        outputs = read_outputs(reader)
        coverage = read_coverage(reader, outputs)
    n1 = coverage.stretches[0][1]
    alone = _bag(where / 'alone', survey, n1 / FS)
    return bag, alone, coverage, outputs


@pytest.mark.slow  # 8 s in a loaded 2-core run
def test_simulate_records_the_samples_predicted_past_the_end_of_the_line(ended):
    _, _, coverage, outputs = ended
    lead = axle_offsets(load_params().a_c, load_params().a_b)[0]
    assert coverage.recorded and len(coverage.stretches) == 1
    first_uncovered = outputs.stamps_ns[coverage.stretches[0][1]] - outputs.stamps_ns[0]
    assert first_uncovered / 1e9 == pytest.approx((5000.0 - lead) / V, abs=1.5 / FS)
    assert not coverage.covered[coverage.stretches[0][1]:].any()


@pytest.mark.slow  # 8 s in a loaded 2-core run
def test_a_bag_with_a_gap_analyses_as_its_covered_part_alone(ended):
    bag, alone, coverage, _ = ended
    got, want = analyze_bag(str(bag)), analyze_bag(str(alone))
    # Two simulations of different lengths are blocked differently by the block-lifted
    # recursion and round differently (~1e-15 of the signal per step); a PSD bin 10^5 below
    # the peak (the centre's geometric-filtering notches) magnifies that up to 10^5 times.
    np.testing.assert_allclose(got.spectra.welch.psd, want.spectra.welch.psd, rtol=1e-9)
    s, t = got.summary, want.summary
    for point in POINTS:
        p, q = s['points'][point], t['points'][point]
        for key in ('band_rms_measured_mps2', 'band_rms_db', 'rms_mps2'):
            assert p[key] == pytest.approx(q[key], rel=1e-9), key
        for key in ('cc_z_max_mps2', 'weighted_rms_mps2', 'n_mv_z_partial', 'sperling_wz'):
            assert p['comfort'][key] == pytest.approx(q['comfort'][key], rel=1e-9), key
    assert abs(s['points']['center']['band_rms_db']) < 1.5  # not the -3.98 dB of issue 14
    assert s['coverage']['recorded'] and s['coverage']['analysed_s'] == pytest.approx(
        coverage.stretches[0][1] / FS)
    assert s['coverage']['uncovered_s'] > 55.0
    assert any('without track profile' in w and 'covered stretch' in w for w in s['warnings'])
    assert t['coverage']['uncovered_s'] == 0.0
    # summary.json's keys as analyze wrote them before its result became typed: a cut record
    # adds what was cut.
    whole = ['recorded', 'duration_s', 'covered_s', 'uncovered_s', 'covered_fraction',
             'analysed_s', 'stretches_s']
    assert list(t['coverage']) == whole
    assert list(s['coverage']) == whole + ['skipped_stretches', 'min_stretch_s']
    assert not any('profile' in w for w in t['warnings'])


@pytest.mark.slow  # 8 s in a loaded 2-core run
def test_a_gap_inside_the_run_leaves_two_stretches_each_its_own_welch(tmp_path):
    bag = _bag(tmp_path / 'hole', _line(lambda x: (x < 2500.0) | (x > 4000.0)), 150.0)
    analysis = analyze_bag(str(bag))
    with open_bag(bag) as reader:
        outputs = read_outputs(reader)
        stretches = read_coverage(reader, outputs).stretches
    assert len(stretches) == 2
    nperseg = analysis.spectra.welch.nperseg
    total, count = 0.0, 0
    for lo, hi in stretches:
        x = outputs.accel[lo:hi, 0]
        f, g = scipy.signal.welch(x - x.mean(), FS, nperseg=nperseg, detrend=False)
        segments = (hi - lo - nperseg // 2) // (nperseg // 2)
        total, count = total + g * segments, count + segments
    np.testing.assert_allclose(analysis.spectra.welch.psd[0], total / count, rtol=1e-9)
    rep = analysis.comfort['center']
    for lo, hi in stretches:
        alone = comfort_report(outputs.accel[lo:hi, 0], FS)
        mine = (rep.cc_z_t > lo / FS) & (rep.cc_z_t <= hi / FS + 1e-9)
        # Running sums over the whole record vs the stretch alone (≤ N·eps, N = 30 000).
        np.testing.assert_allclose(rep.cc_z[mine], alone.cc_z, rtol=1e-10)


def test_too_little_covered_is_refused_with_one_line(tmp_path, capsys):
    bag = _bag(tmp_path / 'short', _line(lambda x: x <= 1200.0), 90.0)
    assert main(['analyze', str(bag), '--out', str(tmp_path / 'out')]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'too little' in err and 'without track profile' in err


def test_a_bag_that_does_not_record_coverage_is_analysed_whole_and_says_so():
    analysis = analyze_bag(str(REPO / 'bags' / 'sample_session'))
    coverage = analysis.summary['coverage']
    assert not coverage['recorded'] and coverage['analysed_s'] == coverage['duration_s']
    assert any('does not record' in w for w in analysis.summary['warnings'])
