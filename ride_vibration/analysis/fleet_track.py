"""
The track on the fleet: each measured bag's ``track-estimate``, combined per line and section.

Per bag with carbody IMUs (:func:`bag_track`): :func:`~.track_estimate.estimate_track` as
``track-estimate`` runs it, kept per section (multiples of ``section_m`` in line chainage)
as the D1, D2 and D3 standard deviations with their uncertainties (null with the
estimate's reason where it gave none), with the bag's start time and the line its metadata
names. A bag whose estimate fails keeps its comfort row and says why.

The line of a bag (:func:`bag_line`): the first ``fleet --line NAME=GLOB`` whose pattern
matches its path or a folder above it, else its metadata ``custom_data`` key ``line``
(what ``simulate --line`` writes), else the one unnamed line. A survey's path is not taken
for a line: it names a file (each survey of a wearing line is another file), not the line.

Over the runs of one line (:func:`combine_track`), per section and band: the runs that
reported it, the median, min and max of their values, the median uncertainty, and the
**trend**: the least-squares slope of the values over the runs' start times, mm per month
(a month is a twelfth of the Gregorian year, 30.44 days), with its standard error, null
with the reason where fewer than ``TREND_MIN_RUNS`` runs reported the section or their
start times span less than ``TREND_MIN_DAYS``. :func:`worst_track_sections` ranks by
median D1, then median D2.
"""

from __future__ import annotations

import collections
import datetime
import fnmatch
import math
import os
import pathlib

import numpy as np

from ride_vibration.analysis.session_bag import LINE_KEY
from ride_vibration.analysis.track_estimate import estimate_track
from ride_vibration.bag import BagReader
from ride_vibration.errors import RideVibrationError
from ride_vibration.model.track_sections import EstimateOptions
from ride_vibration.params import VehicleParams
from ride_vibration.units import NS

#: The bands the fleet combines, as track-estimate reports them (D3 where a run had the
#: long stretches it needs), and the bands that rank the sections.
TRACK_BANDS = ('d1', 'd2', 'd3')
RANK_BANDS = ('d1', 'd2')
#: A trend needs this many runs of a section, whose start times span this many days.
TREND_MIN_RUNS = 3
TREND_MIN_DAYS = 7.0
#: Seconds per month: a twelfth of the Gregorian year.
MONTH_S = 365.2425 * 86400.0 / 12.0
NO_IMUS = 'no carbody IMUs (carbody/imu/*): no track estimate'
#: Where a bag's line came from.
LINE_FROM_GLOB = '--line'
LINE_FROM_METADATA = f'metadata {LINE_KEY}'
LINE_UNNAMED = 'none (no --line pattern matched, no metadata line)'


def bag_track(reader: BagReader, params: VehicleParams, vehicle_source: str,
              section_m: float) -> dict:
    """
    Return one bag's track: {'start_ns', 'start_utc', 'line', 'sections'} or with 'error'.

    ``line`` is the bag's metadata ``custom_data[LINE_KEY]`` (None without it).
    ``sections`` lists per section its ``section`` index, start_m, end_m and per band of
    :data:`TRACK_BANDS` ``{band}_std_mm``, ``{band}_uncertainty_mm`` (None where not
    reported) and ``{band}_reason``, as ``track-estimate`` gives them.
    """
    start_ns = int(reader.start_ns)
    custom = (reader.metadata.custom_data if reader.metadata else None) or {}
    out = {'start_ns': start_ns, 'start_utc': utc(start_ns), 'line': custom.get(LINE_KEY)}
    try:
        estimate = estimate_track(reader, params, vehicle_source,
                                  EstimateOptions(section_m=section_m))
    except RideVibrationError as err:
        return {**out, 'error': ' '.join(str(err).split())}
    keys = [f'{b}_{what}' for b in TRACK_BANDS for what in ('std_mm', 'uncertainty_mm',
                                                            'reason')]
    out['sections'] = [{'section': int(round(sec['start_m'] / section_m)),
                        'start_m': sec['start_m'], 'end_m': sec['end_m'],
                        **{k: sec[k] for k in keys}} for sec in estimate.sections]
    return out


def bag_line(path: str, track: dict | None, globs: tuple[tuple[str, str], ...] = ()
             ) -> tuple[str | None, str]:
    """
    Return the line of a bag (None: the unnamed line) and where that came from.

    ``globs`` are ``--line`` (NAME, GLOB) pairs, the first whose shell pattern matches the
    bag's absolute path or a folder above it wins; else the metadata line ``bag_track``
    read; else none.
    """
    where = pathlib.PurePath(path)
    candidates = [str(where), *map(str, where.parents)]
    for name, pattern in globs:
        absolute = os.path.abspath(pattern)
        if any(fnmatch.fnmatchcase(c, absolute) for c in candidates):
            return name, LINE_FROM_GLOB
    if track is not None and track.get('line') is not None:
        return track['line'], LINE_FROM_METADATA
    return None, LINE_UNNAMED


def utc(stamp_ns: int) -> str:
    """Return a stamp (ns since the epoch) as ISO 8601 UTC."""
    return datetime.datetime.fromtimestamp(stamp_ns / NS, datetime.timezone.utc).isoformat()


def trend_per_month(start_ns: np.ndarray, values: np.ndarray
                    ) -> tuple[float | None, float | None, str | None]:
    """
    Return the least-squares slope of ``values`` over the start times and its standard error.

    Both per month (the values' unit per month); None with the reason where fewer than
    TREND_MIN_RUNS values or a span under TREND_MIN_DAYS. The standard error is the
    textbook one, sqrt(Σ residual² / (n - 2) / Σ (t - t̄)²): it says how far the runs
    scatter about the line, not how well each run measured.
    """
    if values.size < TREND_MIN_RUNS:
        return None, None, f'{values.size} run(s) (a trend needs {TREND_MIN_RUNS})'
    months = (start_ns - start_ns.min()) / NS / MONTH_S
    span_days = float(months.max()) * MONTH_S / 86400.0
    if span_days < TREND_MIN_DAYS:
        return None, None, (f'the runs span {span_days:.1f} days (a trend needs '
                            f'{TREND_MIN_DAYS:g})')
    centred = months - months.mean()
    sxx = float(np.dot(centred, centred))
    slope = float(np.dot(centred, values - values.mean()) / sxx)
    residual = values - values.mean() - slope * centred
    return slope, math.sqrt(float(np.dot(residual, residual)) / (values.size - 2) / sxx), None


#: The per-band columns of a line's section table.
BAND_STATS = ('runs', 'median_mm', 'min_mm', 'max_mm', 'uncertainty_median_mm', 'reason',
              'trend_mm_per_month', 'trend_se_mm_per_month', 'trend_reason')


def combine_track(tracks: list[dict], section_m: float) -> dict[str, list]:
    """
    Return the track section table of one line over its runs (lists, sorted by chainage).

    ``tracks`` holds the :func:`bag_track` results of the runs (those with an 'error' give
    nothing). Columns: section, start_m, end_m, then per band ``{b}_runs``,
    ``{b}_median_mm``, ``{b}_min_mm``, ``{b}_max_mm``, ``{b}_uncertainty_median_mm``,
    ``{b}_reason`` (why no run reported it; None where one did),
    ``{b}_trend_mm_per_month``, ``{b}_trend_se_mm_per_month``, ``{b}_trend_reason`` (None
    where a trend is given).
    """
    by_section: dict[int, list[tuple[int, dict]]] = {}
    for track in tracks:
        for sec in track.get('sections', []):
            by_section.setdefault(sec['section'], []).append((track['start_ns'], sec))
    table: dict[str, list] = {name: [] for name in ('section', 'start_m', 'end_m', *(
        f'{b}_{s}' for b in TRACK_BANDS for s in BAND_STATS))}
    for k in sorted(by_section):
        rows = by_section[k]
        if all(sec[f'{b}_std_mm'] is None for _, sec in rows for b in TRACK_BANDS):
            continue
        table['section'].append(k)
        table['start_m'].append(k * section_m)
        table['end_m'].append((k + 1) * section_m)
        for b in TRACK_BANDS:
            for name, value in _band_stats(rows, b).items():
                table[f'{b}_{name}'].append(value)
    return table


def _band_stats(rows: list[tuple[int, dict]], b: str) -> dict:
    """Return one section's BAND_STATS of band ``b`` over its runs (start_ns, section)."""
    got = [(t, sec[f'{b}_std_mm'], sec[f'{b}_uncertainty_mm']) for t, sec in rows
           if sec[f'{b}_std_mm'] is not None]
    stamps = np.array([t for t, _, _ in got], np.int64)
    values = np.array([v for _, v, _ in got], float)
    stats: dict = {'runs': len(got)}
    for name, f in (('median_mm', np.median), ('min_mm', np.min), ('max_mm', np.max)):
        stats[name] = float(f(values)) if got else None
    stats['uncertainty_median_mm'] = float(np.median([u for _, _, u in got])) if got else None
    stats['reason'] = None
    if not got:
        why = collections.Counter(sec.get(f'{b}_reason') or 'not reported' for _, sec in rows)
        reason, count = why.most_common(1)[0]
        stats['reason'] = f'no run reported it ({count} of {len(rows)}: {reason})'
    (stats['trend_mm_per_month'], stats['trend_se_mm_per_month'],
     stats['trend_reason']) = trend_per_month(stamps, values)
    return stats


def combine_lines(entries: list[tuple[str | None, dict]], section_m: float, worst: int
                  ) -> list[dict]:
    """
    Return one entry per line: {'line', 'runs', 'sections', 'worst_sections'}, named first.

    ``entries`` are (line, :func:`bag_track` result without error) pairs; the unnamed line
    (None) comes last.
    """
    lines: dict[str | None, list[dict]] = {}
    for line, track in entries:
        lines.setdefault(line, []).append(track)
    out = []
    for line in sorted(lines, key=lambda name: (name is None, name or '')):
        table = combine_track(lines[line], section_m)
        out.append({'line': line, 'runs': len(lines[line]), 'sections': table,
                    'worst_sections': worst_track_sections(table, worst)})
    return out


def worst_track_sections(table: dict[str, list], count: int) -> list[dict]:
    """Return the ``count`` sections of highest median D1 (then D2), worst first, as rows."""
    def key(j: int) -> tuple:
        return tuple(-(table[f'{b}_median_mm'][j] if table[f'{b}_median_mm'][j] is not None
                       else -math.inf) for b in RANK_BANDS) + (table['section'][j],)

    order = sorted(range(len(table['section'])), key=key)
    return [{name: values[j] for name, values in table.items()} for j in order[:count]]
