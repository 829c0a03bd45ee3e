"""
``track-psd``: a line synthesized with a known spectrum gives its A and class back.

The survey files are made by the harmonic synthesis of ``track.profile`` (eq 38 spectra, a
different code path from the Welch estimate) and filtered here with scipy for the band test.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.signal

from ride_vibration.cli import main
from ride_vibration.track.profile import synthesize_profile
from ride_vibration.track.spatial_psd import (MeasuredSpectrum, band_note, spatial_psd,
                                              survey_fit)
from ride_vibration.track.spectra import track_spectrum
from ride_vibration.track.survey import read_survey

SPACING = 0.25


def _line(path, name: str, seed: int, length: float = 20_000.0, band_filter=None,
          gap=None) -> str:
    x, z = synthesize_profile(track_spectrum(name), length, SPACING, seed,
                              wavelength_band_m=(0.5, 300.0))
    if band_filter:
        sos = scipy.signal.butter(4, [1 / band_filter[1], 1 / band_filter[0]], 'bandpass',
                                  fs=1 / SPACING, output='sos')
        z = scipy.signal.sosfiltfilt(sos, z)
    cells = [f'{a:.2f},{1e3 * b:.6f}' for a, b in zip(x, z)]
    if gap:
        for i in range(int(gap[0] / SPACING), int(gap[1] / SPACING)):
            cells[i] = f'{x[i]:.2f},'
    path.write_text('chainage_m,eta_mm\n' + '\n'.join(cells) + '\n')
    return str(path)


@pytest.mark.parametrize('name, seed', [('ore-good', 11), ('ore-poor', 12)])
def test_ore_A_within_10_percent_on_20_km(tmp_path, capsys, name, seed):
    path = _line(tmp_path / 'line.csv', name, seed)
    assert main(['track-psd', path, '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    assert out['ore_A_rad_m'] == pytest.approx(track_spectrum(name).A, rel=0.10)
    assert not out['band_limited'] and out['band_note'] is None
    assert 'm^2/(cycle/m)' in out['psd_convention'] and 'm^2/(rad/m)' in out['psd_convention']
    # The two conventions: S_rad = S_cycle / 2 pi, and both integrate to the variance.
    s_cycle, s_rad = np.array(out['psd']['S_cycle_m2_per_cycle_m']), np.array(
        out['psd']['S_rad_m2_per_rad_m'])
    np.testing.assert_allclose(s_rad, s_cycle / (2 * np.pi))
    survey = read_survey(path)
    var = np.var(survey.eta_m)
    F = np.array(out['psd']['F_cycle_per_m'])
    assert np.trapezoid(s_cycle, F) == pytest.approx(var, rel=0.05)


@pytest.mark.parametrize('fra', ['fra-3', 'fra-5', 'fra-6'])
def test_fra_class_found(tmp_path, capsys, fra):
    path = _line(tmp_path / 'line.csv', fra, 5)
    assert main(['track-psd', path, '--json']) == 0
    assert json.loads(capsys.readouterr().out)['fra_class'] == fra


@pytest.mark.slow  # 5 s in a loaded 2-core run
def test_gaps_are_excluded_and_sections_fitted(tmp_path, capsys):
    # 2 km of the line replaced by empty cells: excluded from the PSD, never interpolated.
    path = _line(tmp_path / 'gap.csv', 'ore-poor', 3, gap=(9_000.0, 11_000.0))
    assert main(['track-psd', path, '--json', '--section-m', '5000']) == 0
    out = json.loads(capsys.readouterr().out)
    assert out['survey']['missing_samples'] == 8000
    assert out['welch']['length_excluded_m'] >= 1999.0
    assert out['ore_A_rad_m'] == pytest.approx(track_spectrum('ore-poor').A, rel=0.10)
    assert len(out['sections']) == 4
    for row in out['sections']:
        assert row['ore_A_rad_m'] == pytest.approx(track_spectrum('ore-poor').A, rel=0.3)


@pytest.mark.slow  # 15 s in a loaded 2-core run
def test_d1_survey_is_detected_and_said_plainly(tmp_path, capsys):
    path = _line(tmp_path / 'd1.csv', 'ore-good', 8, band_filter=(3.0, 25.0))
    assert main(['track-psd', path, '--plot', str(tmp_path / 'psd.png')]) == 0
    captured = capsys.readouterr()
    assert 'detected' in captured.out
    assert 'NOT predicted' in captured.err and 'EN 13848-1 D1' in captured.err
    fit = survey_fit(read_survey(path))
    assert fit.band.limited and 20.0 <= fit.band.longest_m <= 32.0
    assert 2.0 <= fit.band.shortest_m <= 3.5
    # At 200 km/h the lost band starts at V/25 m ≈ 2.2 Hz: carbody bounce (~1 Hz) is in it.
    assert 'below 2.' in band_note(fit.band, 200 / 3.6)
    assert (tmp_path / 'psd.png').stat().st_size > 10_000


def test_declared_band_is_used(tmp_path, capsys):
    path = tmp_path / 'declared.csv'
    body = _line(tmp_path / 'x.csv', 'ore-good', 9, length=3000.0)
    path.write_text('# wavelength_band_m: D1\n' + open(body).read())
    assert main(['track-psd', str(path), '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    assert out['band_m'] == [3.0, 25.0] and out['band_source'] == 'declared'
    assert out['band_limited'] and 'D1' in out['band_note']


def test_measured_spectrum_reproduces_the_synthesis_spectrum(tmp_path):
    """The estimated S(Ω), used by eq 45, is the spectrum the line was synthesized from."""
    path = _line(tmp_path / 'line.csv', 'ore-poor', 21)
    fit = survey_fit(read_survey(path))
    spectrum = MeasuredSpectrum.from_fit(fit, 'line')
    omega = np.geomspace(2 * np.pi / 80, 2 * np.pi / 2, 200)
    ratio = spectrum.S(omega) / track_spectrum('ore-poor').S(omega)
    assert np.median(ratio) == pytest.approx(1.0, abs=0.1)
    assert spectrum.G_f(1.0, 50.0) == pytest.approx(
        2 * np.pi * spectrum.S(2 * np.pi / 50.0) / 50.0)


def test_spatial_psd_needs_a_long_enough_stretch():
    x = np.arange(0.0, 100.0, 0.25)
    with pytest.raises(Exception, match='no gap-free stretch'):
        spatial_psd(x, np.zeros_like(x), segment_m=1024.0)
