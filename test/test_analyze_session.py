"""
``analyze``: recorded PSDs against eq 45, the damping what-if, and clear refusals.

The theory here is computed in the test from the frequency-domain model (eq 45), integrated
on its own grid: an independent path from the time-domain simulation that made the bag.
Bands are third octaves because the centre PSD has deep notches (geometric filtering),
where density ratios are meaningless; band powers average over them.
"""

from __future__ import annotations

import json
import pathlib

import numpy as np
import pytest

from ride_vibration.analysis.report import AnalysisOptions, analyze_bag
from ride_vibration.analysis.report_files import json_safe, write_outputs
from ride_vibration.analysis.session import SessionOptions, SpeedProfile, generate_session
from ride_vibration.analysis.session_bag import write_session
from bag_builders import write_message
from ride_vibration.bag import BagWriter
from ride_vibration.cli import main
from ride_vibration.model.response import acceleration_psd
from ride_vibration.params import POINTS, load_params
from ride_vibration.track.spectra import track_spectrum

V = 200 / 3.6
SHARED = pathlib.Path(__file__).resolve().parents[1] / '..' / 'shared' / 'data' / 'rosbag2'


@pytest.fixture(scope='module')
def bag(tmp_path_factory) -> pathlib.Path:
    """Write a 90 s session at 200 km/h on ore-good, reference damping."""
    path = tmp_path_factory.mktemp('an') / 'session'
    session = generate_session(load_params(), SessionOptions(
        duration_s=90.0, speed=SpeedProfile.constant(V), seed=11))
    write_session(session, path)
    return path


def _analyze(capsys, *args) -> dict:
    assert main(['analyze', *map(str, args), '--json']) == 0
    return json.loads(capsys.readouterr().out)


def _theory_bands(params, lo, hi) -> np.ndarray:
    f = np.geomspace(0.3, 25.0, 60000)
    psd = acceleration_psd(params, V, f, track_spectrum('ore-good'))
    cum = np.concatenate([np.zeros((3, 1)), np.cumsum(
        0.5 * (psd[:, 1:] + psd[:, :-1]) * np.diff(f), axis=1)], axis=1)
    return np.array([np.interp(hi, f, c) - np.interp(lo, f, c) for c in cum])


@pytest.fixture(scope='module')
def analysed(bag, tmp_path_factory):
    """Return the summary (as JSON gives it) and the output folder of a default analysis."""
    out = tmp_path_factory.mktemp('out')
    analysis = analyze_bag(str(bag))
    write_outputs(analysis, out)
    return json.loads(json.dumps(json_safe(analysis.summary))), out


@pytest.mark.slow  # 13 s in a loaded 2-core run
def test_psd_matches_theory_in_third_octaves(analysed):
    summary, _ = analysed
    bands = summary['third_octave']
    lo, hi = np.array(bands['lower_hz']), np.array(bands['upper_hz'])
    assert bands['centre_hz'][0] == pytest.approx(0.5012, rel=1e-3)
    assert bands['centre_hz'][-1] == pytest.approx(19.95, rel=1e-3)
    theory = _theory_bands(load_params(), lo, hi)
    for i, point in enumerate(POINTS):
        db = 10 * np.log10(np.array(bands[point]['measured']) / theory[i])
        assert np.all(np.abs(db) < 2.0), (point, np.round(db, 2))
        p = summary['points'][point]
        assert abs(p['band_rms_db']) < 0.5
    assert summary['psd']['window'] == 'hann' and summary['psd']['nperseg'] == 4096
    assert summary['speed']['mean_kmh'] == pytest.approx(200.0)
    assert summary['theory']['zeta_c'] == 0.12
    assert 'recorded' in summary['theory']['damping_source']
    assert summary['warnings'] == []


@pytest.mark.slow  # 13 s in a loaded 2-core run
def test_files_and_comfort(analysed):
    summary, out = analysed
    for name in ('summary.json', 'psd.csv', 'third_octave.csv', 'comfort.csv',
                 'comfort_blocks.csv', 'psd_center.png', 'psd_front.png', 'psd_rear.png',
                 'comfort.png'):
        assert (out / name).stat().st_size > 100, name
    header = (out / 'psd.csv').read_text().splitlines()[0].split(',')
    assert header[:3] == ['frequency_hz', 'center_measured_m2s-4_per_hz',
                          'center_theory_m2s-4_per_hz']
    comfort = summary['points']['center']['comfort']
    assert comfort['n_mv_z'] == [] and comfort['n_mv_z_partial'] > 0      # 90 s: no full block
    assert comfort['class_source'] == 'n_mv_z_partial'
    rows = (out / 'comfort.csv').read_text().splitlines()
    assert len(rows) - 1 == len(range(5, 91))                             # Cc_z every 1 s from 5 s
    assert summary['comfort_blocks'][0]['complete'] is False


@pytest.mark.slow  # 13 s in a loaded 2-core run
def test_resimulate_same_damping_reproduces(bag):
    summary = analyze_bag(str(bag), AnalysisOptions(resimulate=True, zeta_b=0.22,
                                                    zeta_c=0.12)).summary
    for point in POINTS:
        assert summary['resimulation']['points'][point]['rms_difference_to_recorded_pct'] < 1.0


@pytest.mark.slow  # 13 s in a loaded 2-core run
def test_resimulate_other_damping_goes_the_expected_way(bag):
    """Triple ζ_c: band powers move as the frequency-domain model says they should."""
    summary = analyze_bag(str(bag), AnalysisOptions(resimulate=True, zeta_c=0.36)).summary
    bands = summary['third_octave']
    lo, hi = np.array(bands['lower_hz']), np.array(bands['upper_hz'])
    params = load_params()
    expected = 10 * np.log10(_theory_bands(params.with_damping(zeta_c=0.36), lo, hi)
                             / _theory_bands(params, lo, hi))
    for i, point in enumerate(POINTS):
        got = 10 * np.log10(np.array(bands[point]['resimulated'])
                            / np.array(bands[point]['measured']))
        clear = np.abs(expected[i]) > 1.0
        assert np.all(np.sign(got[clear]) == np.sign(expected[i][clear])), point
        assert np.allclose(got[clear], expected[i][clear], atol=1.5)
    centres = np.array(bands['centre_hz'])
    center = summary['resimulation']['points']['center']
    assert center['rms_difference_to_recorded_pct'] > 5
    bounce = np.argmin(np.abs(centres - 1.26))
    assert bands['center']['resimulated'][bounce] < bands['center']['measured'][bounce]


@pytest.mark.slow  # 10 s in a loaded 2-core run
def test_speed_changes_warn(tmp_path, capsys):
    ramp = SpeedProfile(np.array([0.0, 20.0]), np.array([150 / 3.6, 200 / 3.6]))
    write_session(generate_session(load_params(), SessionOptions(duration_s=20.0, speed=ramp)),
                  tmp_path / 'ramp')
    summary = _analyze(capsys, tmp_path / 'ramp', '--out', tmp_path / 'out')
    assert summary['speed']['min_kmh'] == pytest.approx(150, abs=0.5)
    assert any('approximate' in w for w in summary['warnings'])


def test_missing_topics_exit_2(tmp_path, capsys):
    with BagWriter(tmp_path / 'speed_only') as writer:
        writer.add_topic('/speed', 'geometry_msgs/msg/TwistStamped')
        write_message(writer, '/speed', 1, {'twist': {'linear': {'x': 10.0}}})
    assert main(['analyze', str(tmp_path / 'speed_only'), '--out', str(tmp_path / 'o')]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert 'missing topic(s) /carbody/accel/center' in err
    assert '/carbody/accel/rear' in err and 'the bag has /speed' in err


@pytest.mark.skipif(not (SHARED / 'talker').exists(), reason='shared test bags absent')
def test_real_rosbag2_bag_names_what_is_missing(tmp_path, capsys):
    assert main(['analyze', str(SHARED / 'talker'), '--out', str(tmp_path / 'o')]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'missing topic(s)' in err
    assert '/topic (std_msgs/String)' in err and '/speed' in err


@pytest.mark.slow  # 13 s in a loaded 2-core run
def test_damping_without_resimulate_is_refused(bag, tmp_path, capsys):
    assert main(['analyze', str(bag), '--zeta-c', '0.3', '--out', str(tmp_path)]) == 2
    assert '--resimulate' in capsys.readouterr().err
