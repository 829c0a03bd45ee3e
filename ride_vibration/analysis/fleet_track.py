"""
The track on the fleet: each measured bag's ``track-estimate``, combined per line section.

Per bag with carbody IMUs (:func:`bag_track`): :func:`~.track_estimate.estimate_track` as
``track-estimate`` runs it, kept per section (multiples of ``section_m`` in line chainage)
as the D1 and D2 standard deviations with their uncertainties (null where the estimate
gave a reason), with the bag's start time. A bag whose estimate fails keeps its comfort
row and says why.

Over the runs (:func:`combine_track`), per section and band: the runs that reported it, the
median, min and max of their values, the median uncertainty, and the **trend**: the
least-squares slope of the values over the runs' start times, mm per month (a month is a
twelfth of the Gregorian year, 30.44 days), null with the reason where fewer than
``TREND_MIN_RUNS`` runs reported the section or their start times span less than
``TREND_MIN_DAYS``. All bags of a fleet are taken as runs of one line: its chainage is the
line's. :func:`worst_track_sections` ranks by median D1, then median D2.
"""

from __future__ import annotations

import datetime
import math

import numpy as np

from ride_vibration.analysis.track_estimate import estimate_track
from ride_vibration.bag import BagReader
from ride_vibration.errors import RideVibrationError
from ride_vibration.model.track_sections import EstimateOptions
from ride_vibration.params import VehicleParams
from ride_vibration.units import NS

#: The bands the fleet combines (D3 needs long stretches and rarely reaches 5 % per run).
TRACK_BANDS = ('d1', 'd2')
#: A trend needs this many runs of a section, whose start times span this many days.
TREND_MIN_RUNS = 3
TREND_MIN_DAYS = 7.0
#: Seconds per month: a twelfth of the Gregorian year.
MONTH_S = 365.2425 * 86400.0 / 12.0
NO_IMUS = 'no carbody IMUs (carbody/imu/*): no track estimate'


def bag_track(reader: BagReader, params: VehicleParams, vehicle_source: str,
              section_m: float) -> dict:
    """
    Return one bag's track sections: {'start_ns', 'start_utc', 'sections'} or with 'error'.

    ``sections`` lists per section its ``section`` index, start_m, end_m and per band of
    :data:`TRACK_BANDS` ``{band}_std_mm``, ``{band}_uncertainty_mm`` (None where not
    reported), as ``track-estimate`` gives them.
    """
    start_ns = int(reader.start_ns)
    out = {'start_ns': start_ns, 'start_utc': utc(start_ns)}
    try:
        estimate = estimate_track(reader, params, vehicle_source,
                                  EstimateOptions(section_m=section_m))
    except RideVibrationError as err:
        return {**out, 'error': ' '.join(str(err).split())}
    keys = [f'{b}_{what}' for b in TRACK_BANDS for what in ('std_mm', 'uncertainty_mm')]
    out['sections'] = [{'section': int(round(sec['start_m'] / section_m)),
                        'start_m': sec['start_m'], 'end_m': sec['end_m'],
                        **{k: sec[k] for k in keys}} for sec in estimate.sections]
    return out


def utc(stamp_ns: int) -> str:
    """Return a stamp (ns since the epoch) as ISO 8601 UTC."""
    return datetime.datetime.fromtimestamp(stamp_ns / NS, datetime.timezone.utc).isoformat()


def trend_per_month(start_ns: np.ndarray, values: np.ndarray) -> tuple[float | None, str | None]:
    """
    Return the least-squares slope of ``values`` over the start times, per month, or a reason.

    None with the reason where fewer than TREND_MIN_RUNS values or a span under
    TREND_MIN_DAYS.
    """
    if values.size < TREND_MIN_RUNS:
        return None, f'{values.size} run(s) (a trend needs {TREND_MIN_RUNS})'
    months = (start_ns - start_ns.min()) / NS / MONTH_S
    span_days = float(months.max()) * MONTH_S / 86400.0
    if span_days < TREND_MIN_DAYS:
        return None, (f'the runs span {span_days:.1f} days (a trend needs '
                      f'{TREND_MIN_DAYS:g})')
    centred = months - months.mean()
    return float(np.dot(centred, values - values.mean()) / np.dot(centred, centred)), None


def combine_track(tracks: list[dict], section_m: float) -> dict[str, list]:
    """
    Return the track section table over the runs (lists, sorted by chainage).

    ``tracks`` holds the :func:`bag_track` results of the runs (those with an 'error' give
    nothing). Columns: section, start_m, end_m, then per band ``{b}_runs``,
    ``{b}_median_mm``, ``{b}_min_mm``, ``{b}_max_mm``, ``{b}_uncertainty_median_mm``,
    ``{b}_trend_mm_per_month``, ``{b}_trend_reason`` (None where a trend is given).
    """
    by_section: dict[int, list[tuple[int, dict]]] = {}
    for track in tracks:
        for sec in track.get('sections', []):
            by_section.setdefault(sec['section'], []).append((track['start_ns'], sec))
    stats = ('runs', 'median_mm', 'min_mm', 'max_mm', 'uncertainty_median_mm',
             'trend_mm_per_month', 'trend_reason')
    table: dict[str, list] = {name: [] for name in ('section', 'start_m', 'end_m', *(
        f'{b}_{s}' for b in TRACK_BANDS for s in stats))}
    for k in sorted(by_section):
        rows = by_section[k]
        if all(sec[f'{b}_std_mm'] is None for _, sec in rows for b in TRACK_BANDS):
            continue
        table['section'].append(k)
        table['start_m'].append(k * section_m)
        table['end_m'].append((k + 1) * section_m)
        for b in TRACK_BANDS:
            got = [(t, sec[f'{b}_std_mm'], sec[f'{b}_uncertainty_mm']) for t, sec in rows
                   if sec[f'{b}_std_mm'] is not None]
            stamps = np.array([t for t, _, _ in got], np.int64)
            values = np.array([v for _, v, _ in got], float)
            table[f'{b}_runs'].append(len(got))
            for name, f in (('median_mm', np.median), ('min_mm', np.min), ('max_mm', np.max)):
                table[f'{b}_{name}'].append(float(f(values)) if got else None)
            table[f'{b}_uncertainty_median_mm'].append(
                float(np.median([u for _, _, u in got])) if got else None)
            slope, reason = trend_per_month(stamps, values)
            table[f'{b}_trend_mm_per_month'].append(slope)
            table[f'{b}_trend_reason'].append(reason)
    return table


def worst_track_sections(table: dict[str, list], count: int) -> list[dict]:
    """Return the ``count`` sections of highest median D1 (then D2), worst first, as rows."""
    def key(j: int) -> tuple:
        return tuple(-(table[f'{b}_median_mm'][j] if table[f'{b}_median_mm'][j] is not None
                       else -math.inf) for b in TRACK_BANDS) + (table['section'][j],)

    order = sorted(range(len(table['section'])), key=key)
    return [{name: values[j] for name, values in table.items()} for j in order[:count]]
