"""
The fleet report: per bag, per chainage section, per coach; and its files.

Files written into the output folder:

- ``fleet.json``: everything (``run``, ``bags``, ``sections`` per point, ``worst_sections``
  per point, ``coaches``, ``track``), what ``fleet --json`` prints;
- ``bags.csv``: one row per bag, failed ones with their error;
- ``sections.csv``: per point and section the runs, median/p5/p95 of the weighted r.m.s. and
  of Cc_z (m/s²), the speed range, ``few_runs``;
- ``coaches.csv``: per coach and point the comfort and the drift statistic;
- ``track_sections.csv``: per line and track section (:mod:`.fleet_track`) the runs,
  median, min, max, median uncertainty, trend and its standard error of D1, D2 and D3;
- ``comfort_map.png``: comfort against chainage, median line and p5-p95 band per point
  (weighted r.m.s. of the section above, Cc_z below), few-run sections marked; where bags
  had IMUs, a panel per line (up to MAX_TRACK_PANELS) with the estimated D1, D2 and D3
  (median, min-max band);
- ``coaches.png``: the drift statistic per coach and point, the threshold drawn.

Each file is written beside its target and renamed over it: a run stopped while its report
is written leaves every file whole, old or new, never cut short.
"""

from __future__ import annotations

import csv
import json
import pathlib

import numpy as np

from ride_vibration.analysis import line_map
from ride_vibration.analysis.coaches import compare_coaches
from ride_vibration.analysis.fleet_bag import BagResult, FleetOptions
from ride_vibration.analysis.fleet_track import (RANK_BANDS, TRACK_BANDS, TREND_MIN_DAYS,
                                                 TREND_MIN_RUNS, bag_line, combine_lines)
from ride_vibration.analysis.session_bag import LINE_KEY
from ride_vibration.analysis.report_files import json_safe, output_dir
from ride_vibration.output_file import open_output
from ride_vibration.params import POINTS
from ride_vibration.plotting import figure, save_figure

#: The most lines drawn on comfort_map.png, one track panel each (track_sections.csv has all).
MAX_TRACK_PANELS = 3
FILES = ('fleet.json', 'bags.csv', 'sections.csv', 'coaches.csv', 'track_sections.csv',
         'comfort_map.png', 'coaches.png')


def fleet_report(results: list[BagResult], run: dict, retries: dict[int, int],
                 options: FleetOptions, min_runs: int, worst: int, drift_ratio: float,
                 lines: tuple[tuple[str, str], ...] = ()) -> dict:
    """
    Return the report of the bags done.

    ``run`` describes the run (cluster, timing); ``retries`` maps a bag's index to the
    worker deaths its task was part of (tasks Dask re-ran); ``lines`` are the ``--line``
    (NAME, GLOB) pairs (:func:`.fleet_track.bag_line`).
    """
    good = [r for r in results if r.ok]
    table = line_map.combine_runs([r.sections for r in good], options.section_m, min_runs)
    sources: dict[str, int] = {}
    for r in good:
        sources[r.row['chainage_source']] = sources.get(r.row['chainage_source'], 0) + 1
    peaks: dict[str, float] = {}
    for r in results:
        if r.pid:
            worker = f'{r.host}:{r.pid}'
            peaks[worker] = max(peaks.get(worker, 0.0), r.peak_rss_mb)
    run = {**run, 'bags_done': len(results), 'bags_ok': len(good),
           'bags_failed': len(results) - len(good), 'section_m': options.section_m,
           'min_runs': min_runs, 'group_by': options.group_by,
           'chainage_sources': sources, 'peak_rss_mb_per_worker': peaks,
           'retried_tasks': len(retries), 'task_reruns': sum(retries.values())}
    return {'run': run, 'bags': [bag_row(r, retries, lines) for r in results],
            'sections': table, 'worst_sections': line_map.worst_sections(table, worst),
            'coaches': compare_coaches(results, drift_ratio),
            'track': track_report(good, options.track_section_m, worst, lines)}


def track_report(good: list[BagResult], section_m: float, worst: int,
                 lines: tuple[tuple[str, str], ...] = ()) -> dict:
    """Return the track map: the runs estimated, and per line its sections and worst ones."""
    tracks = [r for r in good if r.track is not None]
    estimated = [(bag_line(r.path, r.track, lines)[0], r.track) for r in tracks
                 if 'error' not in r.track]
    per_line = combine_lines(estimated, section_m, worst)
    unnamed = sum(line is None for line, _ in estimated)
    return {'section_m': section_m, 'bands': list(TRACK_BANDS), 'ranked_by': list(RANK_BANDS),
            'spread': 'min and max over the runs that reported the section',
            'trend': f'least-squares slope over the runs\' start times, mm per month, with '
                     f'its standard error (mm per month); null with fewer than '
                     f'{TREND_MIN_RUNS} runs or a span under {TREND_MIN_DAYS:g} days',
            'runs': len(estimated), 'runs_failed': len(tracks) - len(estimated),
            'bags_without_imus': len(good) - len(tracks), 'lines': per_line,
            'unnamed_line': f'{unnamed} runs name no line (no --line pattern matched, no '
                            f'metadata {LINE_KEY!r}): taken as one unnamed line'
                            if unnamed else None}


def bag_row(result: BagResult, retries: dict[int, int],
            lines: tuple[tuple[str, str], ...] = ()) -> dict:
    """Return a bag's entry of the report."""
    line, line_source = bag_line(result.path, result.track, lines)
    return {'index': result.index, 'path': result.path, 'ok': result.ok,
            'error': result.error, 'coach': result.coach, 'coach_source': result.coach_source,
            'line': line, 'line_source': line_source,
            'retried': retries.get(result.index, 0), **result.row,
            'sections': {p: int(c['section'].size) for p, c in result.sections.items()},
            'measured_topics': result.measured_topics,
            'worker': f'{result.host}:{result.pid}' if result.pid else None,
            'task_s': result.task_s, 'task_cpu_s': result.task_cpu_s,
            'peak_rss_mb': result.peak_rss_mb}


def write_fleet_outputs(report: dict, out_dir: str | pathlib.Path) -> dict[str, str]:
    """Write every file into ``out_dir`` (created); return name -> path."""
    out = output_dir(out_dir)
    files = {name: str(out / name) for name in FILES}
    report['run']['files'] = files
    _write_bags_csv(report, files['bags.csv'])
    _write_sections_csv(report, files['sections.csv'])
    _write_coaches_csv(report, files['coaches.csv'])
    _write_track_csv(report, files['track_sections.csv'])
    _plot_map(report, files['comfort_map.png'])
    _plot_coaches(report, files['coaches.png'])
    with open_output(files['fleet.json']) as f:
        json.dump(json_safe(report), f, indent=1)
        f.write('\n')
    return files


def _csv(path: str, header: list[str], rows: list[list]) -> None:
    with open_output(path, newline='') as f:
        writer = csv.writer(f, lineterminator='\n')
        writer.writerow(header)
        for row in rows:
            writer.writerow(['' if v is None else f'{v:.6g}' if isinstance(v, float) else v
                             for v in row])


def _write_track_csv(report: dict, path: str) -> None:
    """One row per line and track section; the unnamed line's cell is empty."""
    lines = report['track']['lines']
    keys = list(lines[0]['sections']) if lines else ['section']
    _csv(path, ['line'] + keys, [[entry['line']] + [entry['sections'][k][j] for k in keys]
                                 for entry in lines
                                 for j in range(len(entry['sections']['section']))])


def _write_bags_csv(report: dict, path: str) -> None:
    header = ['index', 'path', 'coach', 'line', 'ok', 'error', 'retried', 'duration_s',
              'speed_mean_kmh', 'chainage_source', 'chainage_start_m', 'chainage_end_m']
    header += [f'{p}_{k}' for p in POINTS for k in ('weighted_rms_mps2', 'cc_z_max_mps2',
                                                    'n_mv_z')]
    rows = []
    for bag in report['bags']:
        points = bag.get('points', {})
        rows.append([bag.get(k) for k in header[:12]] + [
            points.get(p, {}).get(k) for p in POINTS
            for k in ('weighted_rms_mps2', 'cc_z_max_mps2', 'n_mv_z')])
    _csv(path, header, rows)


def _write_sections_csv(report: dict, path: str) -> None:
    keys = None
    rows = []
    for point, columns in report['sections'].items():
        keys = list(columns)
        rows += [[point] + [columns[k][j] for k in keys] for j in range(len(columns['section']))]
    _csv(path, ['point'] + (keys or ['section']), rows)


def _write_coaches_csv(report: dict, path: str) -> None:
    coaches = report['coaches']
    names = {(o['coach'], o['point']) for o in coaches['stand_out']}
    header = ['coach', 'bags', 'point', 'weighted_rms_median_mps2', 'cc_z_max_median_mps2',
              'n_mv_z_median', 'drift_ratio', 'shared_sections', 'stands_out']
    rows = [[coach, entry['bags'], point, p['weighted_rms_median_mps2'],
             p['cc_z_max_median_mps2'], p['n_mv_z_median'], p['drift_ratio'],
             p['shared_sections'], (coach, point) in names]
            for coach, entry in coaches['coaches'].items() for point, p in entry['points'].items()]
    _csv(path, header, rows)


def _plot_map(report: dict, path: str) -> None:
    """
    Median and p5-p95 band against chainage per point; few-run sections as hollow marks.

    Where bags had IMUs, a panel per line: the estimated D1, D2 and D3 per track section,
    median and min-max band.
    """
    lines = [entry for entry in report['track']['lines'] if entry['sections']['section']]
    lines = lines[:MAX_TRACK_PANELS]
    panels = 2 + len(lines)
    fig = figure(figsize=(9, 6 + 2.5 * (panels - 2)))
    fig.subplots_adjust(left=0.1, right=0.97, top=0.93, bottom=0.09, hspace=0.1)
    axes = fig.subplots(panels, 1, sharex=True)
    min_runs = report['run']['min_runs']
    for n, point in enumerate(POINTS):
        columns = report['sections'][point]
        if not columns['section']:
            continue
        mid = (np.array(columns['start_m']) + np.array(columns['end_m'])) / 2
        few = np.array(columns['few_runs'], bool)
        for ax, name in zip(axes, ('weighted_rms', 'cc_z')):
            median = np.array(columns[f'{name}_median'])
            ax.fill_between(mid, columns[f'{name}_p5'], columns[f'{name}_p95'], step='mid',
                            color=f'C{n}', alpha=0.2, lw=0)
            ax.step(mid, median, where='mid', color=f'C{n}', lw=1.2, label=point)
            if few.any():
                ax.plot(mid[few], median[few], 'o', mfc='none', mec=f'C{n}', ms=4)
    if any(any(report['sections'][p]['few_runs']) for p in POINTS):
        axes[0].plot([], [], 'o', mfc='none', mec='k', ms=4,
                     label=f'fewer than {min_runs} runs')
    axes[0].set(ylabel='section weighted r.m.s. (m/s²)',
                title=f'Line comfort map: {report["run"]["bags_ok"]} runs, '
                      f'{report["run"]["section_m"]:g}-m sections (median, p5-p95 band)')
    axes[1].set(ylabel='Cc_z in the section (m/s²)', xlabel='chainage (m)')
    for ax, entry in zip(axes[2:], lines):
        _plot_track(ax, report['track'], entry)
        ax.set_xlabel('')
    axes[-1].set_xlabel('chainage (m)')
    if lines:
        axes[1].set_xlabel('')
    for ax in axes:
        ax.grid(True, alpha=0.3)
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(fontsize='small', ncol=4)
    save_figure(fig, path, dpi=90)


def _plot_track(ax, track: dict, entry: dict) -> None:
    """Draw one line's estimated D1, D2, D3 std per track section: median, min-max band."""
    table = entry['sections']
    mid = (np.array(table['start_m']) + np.array(table['end_m'])) / 2
    for n, band in enumerate(TRACK_BANDS):
        median, low, high = (np.array([np.nan if v is None else v for v in table[
            f'{band}_{name}_mm']]) for name in ('median', 'min', 'max'))
        ax.fill_between(mid, low, high, step='mid', color=f'C{n + 3}', alpha=0.2, lw=0)
        ax.step(mid, median, where='mid', color=f'C{n + 3}', lw=1.2,
                label=f'{band.upper()} median ({track["section_m"]:g}-m sections)')
    name = 'unnamed line' if entry['line'] is None else f'line {entry["line"]}'
    ax.set(ylabel='estimated level std (mm)')
    ax.legend(fontsize='small', title=f'{name}: {entry["runs"]} runs with IMUs, min-max band',
              title_fontsize='small')


def _plot_coaches(report: dict, path: str) -> None:
    coaches = report['coaches']
    names = list(coaches['coaches'])
    fig = figure(figsize=(max(5.0, 1.0 + 0.7 * len(names)), 4))
    fig.subplots_adjust(left=0.14, right=0.97, top=0.9, bottom=0.2)
    ax = fig.add_subplot()
    width = 0.8 / len(POINTS)
    for n, point in enumerate(POINTS):
        ratios = [coaches['coaches'][c]['points'][point]['drift_ratio'] for c in names]
        ax.bar(np.arange(len(names)) + (n - 1) * width,
               [np.nan if r is None else r for r in ratios], width, color=f'C{n}', label=point)
    for level in (coaches['threshold'], 1.0 / coaches['threshold']):
        ax.axhline(level, color='k', ls='--', lw=0.8)
    ax.axhline(1.0, color='k', lw=0.5)
    ax.set_xticks(np.arange(len(names)), names, rotation=30, ha='right')
    ax.set(ylabel='drift ratio', title='Coaches against the fleet on the same sections')
    ax.grid(True, axis='y', alpha=0.3)
    if names:
        ax.legend(fontsize='small')
    save_figure(fig, path, dpi=90)
