"""
Sessions on a surveyed line offline: true chainage in the bag, resimulation and analysis there.

A bag written on a survey from chainage 2 km resimulates to its own recorded outputs only if
the resimulation runs at the recorded chainage (at origin 0 the train would be off the
survey); the analysis takes the spectrum of the stretch traversed; a bag without ``chainage``
still analyses, at origin 0, and says so; a band-limited survey is said in every output.
"""

from __future__ import annotations

import json
import pathlib

import numpy as np
import pytest
import scipy.signal

from ride_vibration import topics as tp
from ride_vibration.bag import BagWriter, open_bag
from ride_vibration.cli import main
from ride_vibration.track.profile import synthesize_profile
from ride_vibration.track.spectra import track_spectrum

START = 2000.0


def _survey(path: pathlib.Path, name: str = 'ore-poor', d1: bool = False) -> str:
    x, z = synthesize_profile(track_spectrum(name), 8000.0, 0.25, 17, start_m=1000.0)
    if d1:
        sos = scipy.signal.butter(4, [1 / 25.0, 1 / 3.0], 'bandpass', fs=4.0, output='sos')
        z = scipy.signal.sosfiltfilt(sos, z)
    np.savetxt(path, np.column_stack((x, 1e3 * z)), delimiter=',', header='chainage_m,eta_mm',
               comments='', fmt='%.10g')
    return str(path)


@pytest.fixture(scope='module')
def line(tmp_path_factory):
    d = tmp_path_factory.mktemp('line')
    survey = _survey(d / 'line.csv')
    bag = d / 'bag'
    assert main(['simulate', '--speed-kmh', '160', '--duration', '40', '--track-file', survey,
                 '--start-chainage', str(START), '--out', str(bag)]) == 0
    return survey, bag


def test_the_bag_records_the_true_chainage(line):
    _, bag = line
    with open_bag(bag) as reader:
        cols = reader.read_arrays(tp.CHAINAGE, ['header.stamp', 'point.x'])
    x = cols['point.x']
    assert x[0] == pytest.approx(START)
    assert x[-1] == pytest.approx(START + 160 / 3.6 * (40 - 0.05), abs=1.0)
    assert np.all(np.diff(cols['header.stamp']) == 50_000_000)     # 20 Hz, model time


@pytest.mark.slow  # 12 s in a loaded 2-core run
def test_resimulation_and_analysis_at_the_recorded_chainage(line, tmp_path, capsys):
    survey, bag = line
    assert main(['analyze', str(bag), '--track-file', survey, '--resimulate', '--json',
                 '--out', str(tmp_path / 'a')]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s['chainage']['source'] == 'recorded chainage topic'
    assert s['chainage']['start_m'] == pytest.approx(START)
    assert s['resimulation']['chainage_origin_m'] == pytest.approx(START)
    for point in ('center', 'front', 'rear'):
        assert s['resimulation']['points'][point]['rms_difference_to_recorded_pct'] < 0.01
    # The overlay comes from the stretch traversed (rear axle at 2 km to the front at the end).
    stretch = s['track_file']
    assert stretch['start_m'] == pytest.approx(START - 10.2, abs=1.0)
    assert stretch['ore_A_rad_m'] == pytest.approx(track_spectrum('ore-poor').A, rel=0.35)
    assert s['theory']['track_source'].startswith('--track-file')
    for point in ('center', 'front', 'rear'):
        assert abs(s['points'][point]['band_rms_db']) < 1.5


@pytest.mark.slow  # 17 s in a loaded 2-core run
def test_a_bag_without_chainage_analyses_at_origin_0_and_says_so(line, tmp_path, capsys):
    """A rosbag2 bag with only the node's inputs and outputs (no chainage, no custom data)."""
    _, bag = line
    plain = tmp_path / 'plain'
    keep = (tp.SPEED, *tp.ACCEL.values())
    with open_bag(bag) as reader, BagWriter(plain) as out:
        for name in keep:
            out.add_topic(name, tp.TYPES[name], tp.ACCEL_QOS)
        for topic, stamp, data in reader.raw_messages(keep):
            out.write(topic, stamp, data)
    assert main(['analyze', str(plain), '--json', '--out', str(tmp_path / 'a')]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s['chainage']['source'] == ('not recorded: dead reckoning from origin 0 m (the '
                                       'node\'s default)')
    assert s['chainage']['start_m'] == pytest.approx(0.0, abs=1.0)
    assert main(['analyze', str(plain), '--out', str(tmp_path / 'b')]) == 0
    assert 'origin 0 m' in capsys.readouterr().out


@pytest.mark.slow  # 13 s in a loaded 2-core run
def test_band_limited_survey_is_said_by_simulate_psd_and_analyze(tmp_path, capsys):
    survey = _survey(tmp_path / 'd1.csv', 'ore-good', d1=True)
    bag = tmp_path / 'bag'
    assert main(['simulate', '--speed-kmh', '200', '--duration', '35', '--track-file', survey,
                 '--out', str(bag)]) == 0
    assert 'NOT predicted' in capsys.readouterr().err
    assert main(['psd', '--speed-kmh', '200', '--track-file', survey, '--json']) == 0
    captured = capsys.readouterr()
    assert 'NOT predicted' in json.loads(captured.out)['band_note']
    assert 'NOT predicted' in captured.err
    assert main(['analyze', str(bag), '--track-file', survey, '--json', '--out',
                 str(tmp_path / 'a')]) == 0
    s = json.loads(capsys.readouterr().out)
    assert any('NOT predicted' in w and 'below 2.' in w for w in s['warnings'])
    assert 'NOT predicted' in s['theory']['assumption']
