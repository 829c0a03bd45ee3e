"""
The fleet's track map: each measured bag's ``track-estimate``, combined per line section.

Four runs of ``simulate --measured --track-file`` at 160 km/h, 20 days apart
(``--start-time``), on a line that wears: run i's profile is the same ORE-good profile
times a gain that grows linearly in time, 1.0, 1.5, 2.0, 2.5, and times 2.5 more over the
section 1000-1200 m (the section made worse on purpose), plus a bag without IMUs. Every
run names its line ``L1`` in its metadata (``simulate --line``). The bags
are analysed by the fleet's per-bag task in a plain loop (the Dask side is test_fleet.py's)
and, independently, by the ``track-estimate`` command. The true trend of a section's band
follows from the gains: the band's true standard deviation of the unscaled profile (a
zero-phase Butterworth band-pass, scipy's sosfiltfilt over the whole line, as
test_track_estimate.py) times the gain's growth per month.
"""

from __future__ import annotations

import contextlib
import datetime
import io
import json
import math
import pathlib

import numpy as np
import pytest
import scipy.signal

from cli_testing import quiet_main
from ride_vibration.analysis.fleet_bag import FleetOptions, analyze_fleet_bag
from ride_vibration.analysis.fleet_report import fleet_report, write_fleet_outputs
from ride_vibration.analysis.fleet_track import (LINE_FROM_GLOB, LINE_FROM_METADATA,
                                                 LINE_UNNAMED, MONTH_S, NO_IMUS, bag_line,
                                                 combine_track, trend_per_month,
                                                 worst_track_sections)
from ride_vibration.cli import main
from ride_vibration.cli.fleet import _print_report
from ride_vibration.track.profile import synthesize_profile
from ride_vibration.track.spectra import track_spectrum

LINE_M = 2400.0
SPACING = 0.25
KMH = 160
DURATION_S = 50.0
ROUGH_M = (1000.0, 1200.0)
ROUGH_GAIN = 2.5
DAYS = (0, 20, 40, 60)
GAINS = (1.0, 1.5, 2.0, 2.5)
#: The gain's growth per month: 0.5 per 20 days.
GAIN_PER_MONTH = 0.5 / 20.0 * MONTH_S / 86400.0
#: Every band track-estimate reports (D3 where a run had the stretch it needs).
BANDS = {'d1': (3.0, 25.0), 'd2': (25.0, 70.0), 'd3': (70.0, 150.0)}
LINE = 'L1'
#: One run's relative error in a section: the estimate's own uncertainty limit (5 %, its
#: MAX_UNCERTAINTY), above the 1-4 % test_track_estimate.py sees at 160 km/h, 0.02 m/s².
RUN_ERROR = 0.05


@pytest.fixture(scope='module')
def line(tmp_path_factory):
    """Write the runs' bags; return root, bag paths, the base profile and the no-IMU bag."""
    root = tmp_path_factory.mktemp('fleet_track')
    x, z = synthesize_profile(track_spectrum('ore-good'), LINE_M, SPACING, 5, start_m=0.0)
    z = z * np.where((x >= ROUGH_M[0]) & (x < ROUGH_M[1]), ROUGH_GAIN, 1.0)
    bags = []
    for i, (day, gain) in enumerate(zip(DAYS, GAINS)):
        survey = root / f'line{i}.csv'
        np.savetxt(survey, np.column_stack([x, 1e3 * gain * z]), delimiter=',',
                   header='chainage_m,eta_mm', comments='', fmt='%.10g')
        start = datetime.datetime(2026, 3, 1, 8, tzinfo=datetime.timezone.utc) \
            + datetime.timedelta(days=day)
        bag = root / f'run{i}'
        assert quiet_main(['simulate', '--speed-kmh', str(KMH), '--duration', str(DURATION_S),
                           '--track-file', str(survey), '--measured', '--seed', str(i + 1),
                           '--start-time', start.isoformat(), '--line', LINE,
                           '--out', str(bag)])[0] == 0
        bags.append(str(bag))
    no_imus = root / 'no_imus'
    assert quiet_main(['simulate', '--speed-kmh', '144', '--duration', '20',
                       '--out', str(no_imus)])[0] == 0
    return root, bags, (x, z), str(no_imus)


@pytest.fixture(scope='module')
def results(line):
    """Return the fleet task's results of the four runs and of the bag without IMUs."""
    _, bags, _, no_imus = line
    return [analyze_fleet_bag(i, path, FleetOptions()) for i, path in
            enumerate([*bags, no_imus])]


def _report(results, lines=()) -> dict:
    run = {'bags_total': len(results), 'wall_s': 0.0, 'workers': 1}     # a plain loop
    return fleet_report(results, run, {}, FleetOptions(), 3, 10, 1.2, lines)


def _line(report: dict, name: str | None = LINE) -> dict:
    """Return the track map's entry of one line."""
    found = [entry for entry in report['track']['lines'] if entry['line'] == name]
    assert len(found) == 1, report['track']['lines']
    return found[0]


def _true_std_mm(profile, band: str, lo_m: float, hi_m: float) -> float:
    x, z = profile
    lo, hi = BANDS[band]
    sos = scipy.signal.butter(4, [1 / hi, 1 / lo], btype='bandpass', fs=1 / SPACING,
                              output='sos')
    inside = (x >= lo_m) & (x < hi_m)
    return 1e3 * float(np.std(scipy.signal.sosfiltfilt(sos, z)[inside]))


@pytest.mark.slow  # 26 s in a loaded 2-core run
def test_the_fleet_median_is_the_median_of_the_track_estimates(line, results):
    root, bags, _, _ = line
    per_bag = []
    for i, bag in enumerate(bags):
        code, out = quiet_main(['track-estimate', bag, '--out', str(root / f'te{i}'), '--json'])
        assert code == 0
        per_bag.append({s['start_m']: s for s in json.loads(out)['sections']})
    table = _line(_report(results))['sections']
    checked, d3 = 0, {'reported': 0, 'reasons': 0}
    for j, start in enumerate(table['start_m']):
        for band in BANDS:
            values = [b[start][f'{band}_std_mm'] for b in per_bag
                      if start in b and b[start][f'{band}_std_mm'] is not None]
            assert table[f'{band}_runs'][j] == len(values)
            if not values:      # null, with a reason track-estimate gave for the section
                reasons = {b[start][f'{band}_reason'] for b in per_bag if start in b}
                assert table[f'{band}_median_mm'][j] is None
                assert any(r and r in table[f'{band}_reason'][j] for r in reasons), \
                    (band, start, table[f'{band}_reason'][j], reasons)
                d3['reasons'] += band == 'd3'
            else:
                assert table[f'{band}_reason'][j] is None
                d3['reported'] += band == 'd3'
            if values:
                # The same estimate of the same bags: equal but for float rounding.
                assert table[f'{band}_median_mm'][j] == pytest.approx(np.median(values),
                                                                      rel=1e-12)
                assert table[f'{band}_min_mm'][j] == pytest.approx(min(values), rel=1e-12)
                assert table[f'{band}_max_mm'][j] == pytest.approx(max(values), rel=1e-12)
                checked += len(values) == len(bags)
    assert checked >= 8, table     # at least 4 sections of each band seen by every run
    assert sum(d3.values()) == len(table['section']), d3     # D3 is in every row
    print('fleet D1 median per section (mm):', [round(v, 4) for v in table['d1_median_mm']])
    print(f'D3: {d3["reported"]} sections reported, {d3["reasons"]} null with a reason')


@pytest.mark.slow  # 26 s in a loaded 2-core run
def test_the_rough_section_ranks_worst(results):
    worst = _line(_report(results))['worst_sections']
    assert (worst[0]['start_m'], worst[0]['end_m']) == ROUGH_M, worst[:3]
    medians = [w['d1_median_mm'] for w in worst]
    assert medians == sorted(medians, reverse=True)
    # 2.5 times rougher: well above every other section (ORE sections differ by ~±30 %).
    assert worst[0]['d1_median_mm'] > 1.5 * worst[1]['d1_median_mm']
    print('worst track sections (start_m, D1 median, D2 median mm):',
          [(w['start_m'], round(w['d1_median_mm'], 3), round(w['d2_median_mm'], 3))
           for w in worst[:3]])


@pytest.mark.slow  # 26 s in a loaded 2-core run
def test_the_trend_is_the_gains_growth(line, results):
    """Per section the slope recovers gain growth × true std within RUN_ERROR's spread."""
    _, bags, profile, _ = line
    table = _line(_report(results))['sections']
    months = np.array(DAYS) * 86400.0 / MONTH_S
    weights = (months - months.mean()) / np.sum((months - months.mean()) ** 2)
    # Each run within RUN_ERROR of its truth gain_i·S moves the least-squares slope by at
    # most Σ|w_i|·gain_i·RUN_ERROR·S.
    bound = float(np.sum(np.abs(weights) * np.array(GAINS))) * RUN_ERROR
    # The residuals of a least-squares fit are at most the errors about the true line (the
    # fit minimises them): Σr² ≤ Σ(gain_i·RUN_ERROR·S)², so SE ≤ that over (n-2)·Σ(t-t̄)².
    se_bound = RUN_ERROR * math.sqrt(float(np.sum(np.square(GAINS))) / (len(DAYS) - 2)
                                     / float(np.sum((months - months.mean()) ** 2)))
    ratios, errors = [], []
    for j, (lo, hi) in enumerate(zip(table['start_m'], table['end_m'])):
        for band in BANDS:
            slope = table[f'{band}_trend_mm_per_month'][j]
            if table[f'{band}_runs'][j] < len(bags):
                continue
            assert slope is not None and table[f'{band}_trend_reason'][j] is None
            base = _true_std_mm(profile, band, lo, hi)
            se = table[f'{band}_trend_se_mm_per_month'][j]
            assert se is not None and math.isfinite(se) and 0 <= se <= se_bound * base, \
                (band, lo, se, se_bound * base)
            errors.append(se / (GAIN_PER_MONTH * base))
            assert slope == pytest.approx(GAIN_PER_MONTH * base, abs=bound * base), \
                (band, lo, slope, GAIN_PER_MONTH * base)
            ratios.append(slope / (GAIN_PER_MONTH * base))
    assert len(ratios) >= 8, table
    print(f'trend / true trend per section and band: {np.round(ratios, 3).tolist()}; '
          f'bound ±{bound / GAIN_PER_MONTH:.3f}; standard error / true trend: '
          f'{np.round(errors, 3).tolist()} (bound {se_bound / GAIN_PER_MONTH:.3f})')


@pytest.mark.slow  # 26 s in a loaded 2-core run
def test_fewer_than_three_runs_give_no_trend_and_say_why(results):
    table = _line(_report(results[:2]))['sections']
    assert table['section'], table
    for band in BANDS:
        assert all(t is None for t in table[f'{band}_trend_mm_per_month'])
        assert all(t is None for t in table[f'{band}_trend_se_mm_per_month'])
        assert all(r is not None and r.startswith(('2 run', '1 run', '0 run')) and 'needs 3' in r
                   for r in table[f'{band}_trend_reason'])


@pytest.mark.slow  # 26 s in a loaded 2-core run
def test_the_bag_without_imus_says_so_and_adds_nothing(results, tmp_path):
    no_imus = results[-1]
    assert no_imus.ok and no_imus.track is None and no_imus.row['track'] == NO_IMUS
    report = _report(results)
    track = report['track']
    assert (track['runs'], track['bags_without_imus'], track['runs_failed']) == (4, 1, 0)
    assert _report(results[:-1])['track']['lines'] == track['lines']
    assert report['bags'][-1]['track'] == NO_IMUS
    assert (report['bags'][-1]['line'], report['bags'][-1]['line_source']) == (None, LINE_UNNAMED)
    files = write_fleet_outputs(report, tmp_path / 'out')
    rows = pathlib.Path(files['track_sections.csv']).read_text().splitlines()
    sections = _line(report)['sections']
    assert len(rows) == 1 + len(sections['section'])
    header = rows[0].split(',')
    assert header[0] == 'line' and all(r.startswith(f'{LINE},') for r in rows[1:])
    assert {'d3_median_mm', 'd3_reason', 'd1_trend_se_mm_per_month'} <= set(header)
    assert pathlib.Path(files['comfort_map.png']).stat().st_size > 20_000
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        _print_report(report, str(tmp_path / 'out'))
    text = out.getvalue()
    assert f'{ROUGH_M[0]:.0f}-{ROUGH_M[1]:.0f} m  D1' in text and '4 runs with IMUs' in text
    assert f'line {LINE} by median D1' in text and ' ± ' in text


def test_combine_track_against_hand_values():
    """Median, min-max, an exact linear trend, and the reasons a trend is not given."""
    day = 86400 * 10**9

    def run(t_ns, d1, d2=None, section=3):
        return {'start_ns': t_ns, 'sections': [
            {'section': section, 'start_m': 200.0 * section, 'end_m': 200.0 * (section + 1),
             'd1_std_mm': d1, 'd1_uncertainty_mm': 0.01, 'd1_reason': None, 'd2_std_mm': d2,
             'd2_uncertainty_mm': None if d2 is None else 0.02, 'd2_reason': None,
             'd3_std_mm': None, 'd3_uncertainty_mm': None, 'd3_reason': 'too short'}]}

    month_ns = MONTH_S * 1e9
    # D1 grows by exactly 0.1 mm per month over 0, 1, 3 months.
    table = combine_track([run(0, 1.0, 2.0), run(int(month_ns), 1.1),
                           run(int(3 * month_ns), 1.3, 2.5)], 200.0)
    assert table['section'] == [3] and table['start_m'] == [600.0]
    assert table['d1_runs'] == [3] and table['d1_median_mm'] == [pytest.approx(1.1)]
    assert (table['d1_min_mm'], table['d1_max_mm']) == ([1.0], [1.3])
    assert table['d1_trend_mm_per_month'] == [pytest.approx(0.1, rel=1e-9)]
    assert table['d1_trend_se_mm_per_month'] == [pytest.approx(0.0, abs=1e-12)]   # on a line
    assert table['d3_median_mm'] == [None] and table['d3_runs'] == [0]
    assert table['d3_reason'] == ['no run reported it (3 of 3: too short)']
    assert table['d2_trend_se_mm_per_month'] == [None]
    assert table['d2_runs'] == [2] and table['d2_median_mm'] == [pytest.approx(2.25)]
    assert table['d2_trend_mm_per_month'] == [None]
    assert table['d2_trend_reason'] == ['2 run(s) (a trend needs 3)']
    close = combine_track([run(k * day, 1.0 + k) for k in range(4)], 200.0)
    assert close['d1_trend_mm_per_month'] == [None]
    assert close['d1_trend_reason'] == ['the runs span 3.0 days (a trend needs 7)']
    # Ranked by median D1, then D2; a section without D1 comes last.
    table = combine_track([run(0, 1.0, 3.0, 1), run(0, 2.0, 1.0, 2), run(0, 1.0, 4.0, 5),
                           run(0, None, 9.0, 7)], 200.0)
    assert [w['section'] for w in worst_track_sections(table, 4)] == [2, 5, 1, 7]


@pytest.mark.slow  # 26 s in a loaded 2-core run
def test_start_time_sets_the_bags_start_and_bad_ones_are_one_line(results, tmp_path, capsys):
    first = datetime.datetime(2026, 3, 1, 8, tzinfo=datetime.timezone.utc)
    for day, result in zip(DAYS, results):
        # The bag starts with the profile preload, 1 s before the first speed message.
        expected = first + datetime.timedelta(days=day, seconds=-1)
        assert result.track['start_utc'] == expected.isoformat()
    for bad in ('2026-13-01', 'yesterday', '1900-01-01T00:00:00Z'):
        capsys.readouterr()
        with pytest.raises(SystemExit) as refused:      # the parser's one-line refusal
            main(['simulate', '--speed-kmh', '100', '--duration', '2', '--start-time', bad,
                  '--out', str(tmp_path / 'bag')])
        err = capsys.readouterr().err
        assert refused.value.code == 2 and err.startswith('ride-vibration simulate: error: ') \
            and err.count('\n') == 1 and '--start-time' in err, err
    assert not (tmp_path / 'bag').exists()


def test_trend_standard_error_against_hand_values():
    """0, 1, 0 mm at months 0, 1, 2: slope 0, residuals -1/3, 2/3, -1/3, SE sqrt(1/3)."""
    month_ns = MONTH_S * 1e9
    stamps = np.array([0, month_ns, 2 * month_ns], np.int64)
    slope, se, reason = trend_per_month(stamps, np.array([0.0, 1.0, 0.0]))
    # Σr² = 2/3 over n - 2 = 1, Σ(t - t̄)² = 2 months²: SE² = 1/3 (float rounding only).
    assert (slope, reason) == (pytest.approx(0.0, abs=1e-12), None)
    assert se == pytest.approx(math.sqrt(1.0 / 3.0), rel=1e-12)
    assert trend_per_month(stamps[:2], np.array([0.0, 1.0])) == (
        None, None, '2 run(s) (a trend needs 3)')


def test_the_line_of_a_bag(tmp_path):
    """--line globs first (path or a folder above it), then the metadata line, else none."""
    bag = str(tmp_path / 'north' / 'coach7' / 'run1')
    named = {'line': 'L9'}
    assert bag_line(bag, named) == ('L9', LINE_FROM_METADATA)
    assert bag_line(bag, {'line': None}) == (None, LINE_UNNAMED)
    assert bag_line(bag, None) == (None, LINE_UNNAMED)
    globs = (('south', str(tmp_path / 'south')), ('north', str(tmp_path / 'nor*')))
    assert bag_line(bag, named, globs) == ('north', LINE_FROM_GLOB)     # a folder above
    assert bag_line(bag, named, (('one', str(tmp_path / '*' / 'run1')),)) == (
        'one', LINE_FROM_GLOB)
    assert bag_line(bag, named, (('other', str(tmp_path / 'north' / 'run*')),)) == (
        'L9', LINE_FROM_METADATA)                   # run1 is not directly in north/


@pytest.mark.slow  # 26 s in a loaded 2-core run
def test_two_lines_give_two_section_tables(line, results, tmp_path):
    """
    Runs 0 and 1 put on line 'early' by --line; runs 2 and 3 stay on their metadata line.

    Each line's table is the median of its own runs only (gains 1.0, 1.5 against 2.0, 2.5:
    mixed runs would give other medians), and neither has a trend (two runs each).
    """
    root, bags, _, _ = line
    early = (('early', str(root / 'run[01]')),)
    report = _report(results, early)
    assert [e['line'] for e in report['track']['lines']] == ['L1', 'early']
    assert [b['line'] for b in report['bags']] == ['early', 'early', LINE, LINE, None]
    assert [b['line_source'] for b in report['bags'][:3]] == [LINE_FROM_GLOB, LINE_FROM_GLOB,
                                                              LINE_FROM_METADATA]
    for name, runs in (('early', results[:2]), (LINE, results[2:4])):
        entry = _line(report, name)
        assert entry['runs'] == 2
        table = entry['sections']
        per_run = [{sec['start_m']: sec for sec in r.track['sections']} for r in runs]
        checked = 0
        for j, start in enumerate(table['start_m']):
            values = [r[start]['d1_std_mm'] for r in per_run
                      if start in r and r[start]['d1_std_mm'] is not None]
            assert table['d1_runs'][j] == len(values) <= 2
            if values:
                # The same numbers: equal but for float rounding.
                assert table['d1_median_mm'][j] == pytest.approx(np.median(values), rel=1e-12)
                checked += 1
        assert checked >= 4 and all(t is None for t in table['d1_trend_mm_per_month'])
    later, first = (_line(report, n)['sections'] for n in (LINE, 'early'))
    assert later['d1_median_mm'] != first['d1_median_mm']
    files = write_fleet_outputs(report, tmp_path / 'out')
    rows = pathlib.Path(files['track_sections.csv']).read_text().splitlines()[1:]
    assert {r.split(',')[0] for r in rows} == {'early', LINE}
    assert len(rows) == len(later['section']) + len(first['section'])
