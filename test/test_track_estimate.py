"""
``track-estimate``: the line's longitudinal level from the carbody IMUs, against the truth.

The line is an ORE-good profile whose level changes along it (a gain from 0.6 to 2, per
km), written as a survey file and run as ``simulate --measured --track-file`` runs it: the
sessions in-process (one per speed and length, shared by the runs that differ in their IMUs
only), the varying speed through the command itself. The truth per
section is the true profile filtered as the output states (a zero-phase Butterworth
band-pass of order 4 per EN 13848-1 band, here with scipy's filtfilt on the whole line: an
implementation independent of the estimator's), its standard deviation over the section.
Tolerances are the issue's (10 % at 0.02 m/s² noise, 15 % at 0.1) in the worst reported
section; every run must also report enough sections that a broken estimator cannot pass by
reporting nothing. Sessions, bags and estimates are built once per module and shared.
"""

from __future__ import annotations

import dataclasses
import json
import pathlib

import numpy as np
import pytest

from cli_testing import quiet_main
from ride_vibration.analysis.measured import measure
from ride_vibration.analysis.session import (SessionOptions, SpeedProfile, generate_session,
                                             survey_start)
from ride_vibration.analysis.session_bag import write_session
from ride_vibration.cli import main
from ride_vibration.live.imu_sensor import ImuOptions
from ride_vibration.params import load_params
from ride_vibration.track.survey import read_survey
from ride_vibration.units import NS
from track_lines import BANDS, LINE_M, write_line

SEED = 4
#: Sections a run must report per band (D1, D2) for its comparison to mean anything.
MIN_REPORTED = 4
#: The runs written from shared sessions: speed (km/h), length run (m), IMU noise (m/s²) and
#: the true vehicle's zeta_c (None: the nominal vehicle; 0.084 is 0.7 times its 0.12, as
#: ``--true-zeta-c`` takes it).
RUNS = {'80kmh': (80, 2000.0, 0.02, None), '160kmh': (160, 3800.0, 0.02, None),
        '200kmh': (200, 3800.0, 0.02, None), '160kmh_noisy': (160, 3800.0, 0.1, None),
        'worn_nominal': (80, 2000.0, 0.02, 0.084)}
#: The run whose estimate also draws the plot.
PLOTTED = '160kmh'


@pytest.fixture(scope='module')
def line(tmp_path_factory):
    """Return the line: chainage, true η, the survey file and the true band levels."""
    return write_line(tmp_path_factory.mktemp('line'))


def _duration(kmh: float, length_m: float) -> str:
    return f'{length_m / (kmh / 3.6):.1f}'


@pytest.fixture(scope='module')
def measured(line):
    """Return name -> (session, IMU samples) of a RUNS entry, as simulate --measured makes them."""
    params, survey = load_params(), read_survey(line[2])
    sessions, imus = {}, {}

    def make(name):
        kmh, length, noise, zeta_c = RUNS[name]
        if (kmh, length) not in sessions:
            sessions[kmh, length] = generate_session(params, SessionOptions(
                duration_s=float(_duration(kmh, length)), speed=SpeedProfile.constant(kmh / 3.6),
                survey=survey, chainage_origin_m=survey_start(params, survey), seed=SEED))
        session = sessions[kmh, length]
        if name not in imus:
            true = params
            for bogie in (1, 2):
                true = true.with_bogie_damping(bogie, zeta_c=zeta_c)
            imus[name] = measure(session, true, ImuOptions(noise_rms=noise, seed=SEED))
        return session, imus[name]
    return make


@pytest.fixture(scope='module')
def runs(line, measured, tmp_path_factory):
    """Return run(name, simulate options, estimate options, bag) -> summary, cached per name."""
    root = tmp_path_factory.mktemp('runs')
    cache = {}

    def run(name, simulate=None, estimate=(), bag=None):
        if name not in cache:
            if bag is None:
                bag = root / name
                if simulate is None:
                    session, imu = measured(name)
                    write_session(session, bag, measured=imu)
                else:
                    assert quiet_main(['simulate', '--track-file', str(line[2]), '--measured',
                                       '--seed', str(SEED), '--out', str(bag),
                                       *simulate])[0] == 0
            if name == PLOTTED:
                estimate = [*estimate, '--plot', str(root / f'{name}.png')]
            code, out = quiet_main(['track-estimate', str(bag), '--out',
                                    str(root / f'{name}_out'), '--json', *estimate])
            assert code == 0
            cache[name] = json.loads(out)
        return cache[name]
    run.root = root
    return run


def _truth(line, band: str, lo: float, hi: float) -> float:
    x, _, _, truth = line
    inside = (x >= lo) & (x < hi)
    return 1e3 * float(np.std(truth[band][inside]))


def _errors(line, summary: dict, band: str, shift_m: float = 0.0,
            within: tuple[float, float] = (-np.inf, np.inf)) -> list[float]:
    """Return est/true − 1 of the reported sections of a band (truth at chainage + shift)."""
    out = []
    for sec in summary['sections']:
        value = sec[f'{band}_std_mm']
        if value is not None and within[0] <= sec['start_m'] and sec['end_m'] <= within[1]:
            out.append(value / _truth(line, band, sec['start_m'] + shift_m,
                                      sec['end_m'] + shift_m) - 1)
    return out


CASES = [('80kmh', 0.10), ('160kmh', 0.10), ('200kmh', 0.10), ('160kmh_noisy', 0.15)]


@pytest.mark.slow  # 13 s in a loaded 2-core run
@pytest.mark.parametrize('name,tolerance', CASES, ids=[c[0] for c in CASES])
def test_sections_match_the_true_profile_in_the_worst_section(runs, line, name, tolerance):
    kmh, _, noise, _ = RUNS[name]
    summary = runs(name)
    for band in ('d1', 'd2'):
        errors = _errors(line, summary, band)
        assert len(errors) >= MIN_REPORTED, (band, summary['sections'])
        assert max(np.abs(errors)) <= tolerance, (band, errors)
    # D3 where it is reported (its uncertainty decides), same tolerance.
    errors = _errors(line, summary, 'd3')
    assert not errors or max(np.abs(errors)) <= tolerance, errors
    if noise == 0.02 and kmh >= 160:
        assert len(errors) >= MIN_REPORTED   # long waves at speed stand well above 0.02


def test_the_noisy_run_leaves_out_what_the_noise_hides_and_says_why(runs):
    quiet, noisy = runs('160kmh'), runs('160kmh_noisy')
    assert noisy['noise']['center']['white_rms_m_s2'] == pytest.approx(0.1, rel=0.1)
    # Each sensor's r.m.s. is its white noise, estimated to a few % (Welch over ~1 min).
    shortest = [min(lo for lo, _ in item['wavelengths_m'] if lo >= 2.0)
                for item in noisy['not_invertible']
                if any(lo >= 2.0 for lo, _ in item['wavelengths_m'])]
    assert shortest, noisy['not_invertible']   # 0.1 m/s² hides the shortest D1 waves at 160
    for sec in noisy['sections']:
        for band in BANDS:
            assert (sec[f'{band}_std_mm'] is None) == (sec[f'{band}_reason'] is not None)
    left = sum(s['d3_std_mm'] is None for s in noisy['sections'])
    assert left > sum(s['d3_std_mm'] is None for s in quiet['sections'])


@pytest.mark.slow  # 14 s in a loaded 2-core run
def test_a_worn_damper_is_read_right_with_the_identified_vehicle(runs, line):
    # 0.084 against 0.7 × 0.12: three literals and one product, each rounded (2^-53).
    assert RUNS['worn_nominal'][3] == pytest.approx(0.7 * load_params().zeta_c, rel=1e-15)
    nominal = runs('worn_nominal')
    bag = runs.root / 'worn_nominal'
    vehicle = runs.root / 'worn.yaml'
    assert quiet_main(['identify', str(bag), '--segment', '20.48', '--write-config',
                       str(vehicle)])[0] == 0
    identified = runs('worn_identified', estimate=['--config', str(vehicle)], bag=bag)
    # The nominal vehicle is off, by what its notes state for a zeta_c 0.7 times the model's:
    # the bounce resonance (1.2 Hz) lies in D1 at 80 km/h (18 m).
    stated = nominal['vehicle']['bias_if_true_zeta_c']['zeta_c_x0.7']['d1']
    errors = _errors(line, nominal, "d1")
    measured = np.median(np.array(errors) + 1)
    assert abs(stated - 1) > 0.05 and measured == pytest.approx(stated, abs=0.03), errors
    assert any('x0.7' in note or '×0.7' in note for note in nominal['notes'])
    for band in ('d1', 'd2'):
        errors = _errors(line, identified, band)
        assert len(errors) >= MIN_REPORTED and max(np.abs(errors)) <= 0.10, (band, errors)


@pytest.mark.slow  # 6 s in a loaded 2-core run
def test_a_varying_speed_gives_the_same_sections(runs, line, tmp_path):
    profile = runs.root / 'speed.csv'
    profile.write_text('t,speed_kmh\n0,150\n25,200\n45,200\n75,160\n')
    summary = runs('varying', ['--speed-profile', str(profile), '--duration', '72'])
    constant = runs('160kmh')
    for band in ('d1', 'd2'):
        errors = _errors(line, summary, band)
        assert len(errors) >= MIN_REPORTED and max(np.abs(errors)) <= 0.10, (band, errors)
        pairs = [(a[f'{band}_std_mm'], b[f'{band}_std_mm'])
                 for a, b in zip(summary['sections'], constant['sections'])
                 if a[f'{band}_std_mm'] and b[f'{band}_std_mm']]
        assert pairs and max(abs(a / b - 1) for a, b in pairs) <= 0.10


def _reanchored_bag(measured, path: pathlib.Path, jump_s: float, jump_m: float,
                    gap_s: tuple[float, float]) -> None:
    """Write the 160-km/h run with the node's chainage jump_m short until jump_s; an IMU gap."""
    session, imu = measured('160kmh')
    t0 = int(session.accel_ns[0])
    session = dataclasses.replace(session, accel_chainage_m=session.accel_chainage_m - np.where(
        session.accel_ns < t0 + int(jump_s * NS), jump_m, 0.0))
    keep = ~((imu.stamps_ns >= t0 + int(gap_s[0] * NS))
             & (imu.stamps_ns < t0 + int(gap_s[1] * NS)))
    write_session(session, path, measured=dataclasses.replace(
        imu, stamps_ns=imu.stamps_ns[keep], accel_z=imu.accel_z[keep]))


def test_a_reanchor_puts_each_part_where_the_chainage_said(runs, measured, line):
    bag = runs.root / 'reanchored'
    jump_m = 30.0
    _reanchored_bag(measured, bag, jump_s=35.0, jump_m=jump_m, gap_s=(64.0, 65.0))
    summary = runs('reanchored', bag=bag)
    assert len(summary['stretches']) == 3     # split at the re-anchor and at the IMU gap
    fix_m = summary['stretches'][1]['start_m']
    # Where the train was at 35 s, within one 20-Hz chainage interval (2.2 m at 160 km/h).
    assert fix_m == pytest.approx(10.78 + 35.0 * 160 / 3.6, abs=2.5)
    assert any('re-anchor' in note for note in summary['notes'])
    for band in ('d1', 'd2'):
        before = _errors(line, summary, band, shift_m=jump_m, within=(0.0, fix_m - jump_m))
        after = _errors(line, summary, band, within=(fix_m, LINE_M))
        assert len(before) >= 2 and len(after) >= 2, (band, summary['sections'])
        assert max(np.abs(before + after)) <= 0.10, (band, before, after)
    # Nothing is reported from the 30 m the jump skipped as if it had been run over.
    hole = [s for s in summary['sections'] if s['start_m'] <= fix_m - jump_m < s['end_m']]
    assert all(s['d1_std_mm'] is None for s in hole)


def test_the_profile_reads_back_with_the_true_lines_ore_level(runs, line, capsys):
    summary = runs('160kmh')
    profile = summary['profile']
    band = summary['profile_band_m']
    assert band == [3.0, 150.0]
    capsys.readouterr()
    assert main(['track-psd', profile, '--json']) == 0
    estimated = json.loads(capsys.readouterr().out)
    assert estimated['band_source'] == 'declared'
    assert main(['track-psd', str(line[2]), '--band-m', f'{band[0]:g},{band[1]:g}',
                 '--json']) == 0
    true = json.loads(capsys.readouterr().out)
    assert estimated['fit_band_m'] == true['fit_band_m']
    assert estimated['ore_A_rad_m'] == pytest.approx(true['ore_A_rad_m'], rel=0.10)


def test_the_plot_is_written(runs):
    plot = runs(PLOTTED)['plot']
    assert plot == str(runs.root / f'{PLOTTED}.png')
    data = pathlib.Path(plot).read_bytes()
    assert data[:8] == b'\x89PNG\r\n\x1a\n' and len(data) > 20_000


@pytest.fixture(scope='module')
def short_session():
    """Return a 20-s session at 40 m/s (the bags without IMUs and with NaN ones)."""
    return generate_session(load_params(), SessionOptions(duration_s=20.0,
                                                          speed=SpeedProfile.constant(40.0)))


@pytest.mark.parametrize('case', ['no_imus', 'five_seconds', 'all_nan'])
def test_unusable_bags_are_one_line_and_exit_2(case, short_session, tmp_path, capsys):
    bag = tmp_path / case
    if case == 'no_imus':
        write_session(short_session, bag)
    elif case == 'all_nan':
        imu = measure(short_session, load_params(), ImuOptions())
        write_session(short_session, bag, measured=dataclasses.replace(
            imu, accel_z=np.full_like(imu.accel_z, np.nan)))
    else:
        assert main(['simulate', '--speed-kmh', '160', '--duration', '5', '--out', str(bag),
                     '--measured']) == 0
    capsys.readouterr()
    assert main(['track-estimate', str(bag), '--out', str(tmp_path / 'out')]) == 2
    err = capsys.readouterr().err
    assert err.startswith('ride-vibration track-estimate: error: ') and err.count('\n') == 1
    assert {'no_imus': 'no measured accelerations', 'five_seconds': 'long enough',
            'all_nan': 'sensor fault: center IMU saturated'}[case] in err
    assert not (tmp_path / 'out').exists()  # a refused bag leaves no output folder behind
