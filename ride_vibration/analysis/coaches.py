"""
Coaches that drift: each coach's comfort and damping against the fleet's, on the same track.

The fleet reference gives each coach one vote, so that one odd coach (or one coach with many
runs) cannot move it: on a section, the reference is the median over the coaches of each
coach's median run value there; for a damping parameter, the median over the coaches of each
coach's median identified value.

- **Comfort drift.** A coach's runs cross the same sections as the others', so the track's
  own roughness cancels in a ratio: for each section value of a coach's run (weighted r.m.s.,
  per point) the ratio to the section's fleet reference; the coach's drift ratio is the
  median of those ratios (1.0: rides like the fleet; 1.3: 30 % more weighted acceleration on
  the same track). It stands out above ``drift_ratio`` or below its inverse, at any point,
  over at least ``MIN_SHARED`` sections that other coaches ran too.
- **Damping over time.** Where the bags carry measured accelerations (``carbody/imu/*``),
  each coach gets the damping ``identify`` found in each of its bags, in time order, and its
  median per parameter determined by the data (ζ_c, ζ_b, or their front/rear values where the
  data told them apart). It stands out when that median is more than ``DAMPING_RATIO`` from
  the fleet reference (a worn damper lowers it). Without measured accelerations the report
  says so and compares comfort only.

Nobody is named with fewer than ``MIN_COACHES`` coaches: with two, each is as far from the
reference as the other, so the data cannot say which one drifted.
"""

from __future__ import annotations

import math

import numpy as np

from ride_vibration.analysis.fleet_bag import BagResult
from ride_vibration.params import POINTS

#: Default threshold of the drift ratio (×1.2 ≈ +1.6 dB of weighted acceleration).
DRIFT_RATIO = 1.2
#: A coach is judged only over at least this many sections that other coaches ran too.
MIN_SHARED = 3
#: A coach's identified damping this far (ratio) from the fleet's stands out (±25 %).
DAMPING_RATIO = 1.25
#: Coaches needed before one can be named.
MIN_COACHES = 3
STATISTIC = ('drift ratio: median over the coach\'s run sections of (section weighted r.m.s. '
             '/ the section\'s fleet reference: median over the coaches of their median run)')
DAMPING_STATISTIC = ('identified damping: the coach\'s median over its bags / the fleet\'s '
                     'median of the coaches\' medians, per parameter determined by the data')


def compare_coaches(results: list[BagResult], drift_ratio: float = DRIFT_RATIO) -> dict:
    """Return per coach its bags, comfort and drift ratio, and the coaches that stand out."""
    good = [r for r in results if r.ok]
    coaches = sorted({r.coach for r in good})
    per_coach: dict[str, dict] = {}
    for coach in coaches:
        mine = [r for r in good if r.coach == coach]
        per_coach[coach] = {'bags': len(mine), 'source': sorted({r.coach_source for r in mine}),
                            'points': {},
                            'measured_bags': sum(1 for r in mine if r.measured_topics)}
        for point in POINTS:
            rows = [r.row['points'][point] for r in mine]
            per_coach[coach]['points'][point] = {
                'weighted_rms_median_mps2': _median([x['weighted_rms_mps2'] for x in rows]),
                'cc_z_max_median_mps2': _median([x['cc_z_max_mps2'] for x in rows]),
                'n_mv_z_median': _median([x['n_mv_z'] for x in rows])}
    outliers = []
    for point in POINTS:
        for coach, (ratio, shared) in _drift(good, coaches, point).items():
            per_coach[coach]['points'][point].update(drift_ratio=ratio, shared_sections=shared)
            if len(coaches) >= MIN_COACHES and ratio is not None and shared >= MIN_SHARED and (
                    ratio > drift_ratio or ratio < 1.0 / drift_ratio):
                outliers.append({'coach': coach, 'point': point, 'drift_ratio': ratio,
                                 'shared_sections': shared,
                                 'direction': 'rougher' if ratio > 1 else 'smoother'})
    outliers.sort(key=lambda o: -abs(math.log(o['drift_ratio'])))
    measured = sum(1 for r in good if r.measured_topics)
    return {'statistic': STATISTIC, 'threshold': drift_ratio, 'min_shared_sections': MIN_SHARED,
            'min_coaches': MIN_COACHES, 'coaches': per_coach, 'stand_out': outliers,
            'damping_statistic': DAMPING_STATISTIC, 'damping_threshold': DAMPING_RATIO,
            'damping_stand_out': _damping(good, per_coach),
            'measured': (f'{measured} of {len(good)} bags have measured accelerations '
                         '(carbody/imu/*): damping identified per bag' if measured else
                         'none: no bag has measured accelerations (carbody/imu/*), so no '
                         'identified damping: comfort compared only')}


def _drift(good: list[BagResult], coaches: list[str], point: str
           ) -> dict[str, tuple[float | None, int]]:
    """Return per coach its drift ratio at ``point`` and the shared sections it used."""
    runs: dict[str, dict[int, list[float]]] = {coach: {} for coach in coaches}
    for r in good:
        cols = r.sections.get(point)
        if cols is not None:
            for k, value in zip(cols['section'].tolist(), cols['weighted_rms'].tolist()):
                runs[r.coach].setdefault(k, []).append(value)
    votes: dict[int, list[float]] = {}
    for sections in runs.values():
        for k, values in sections.items():
            votes.setdefault(k, []).append(float(np.median(values)))
    reference = {k: float(np.median(v)) for k, v in votes.items() if len(v) > 1}
    out = {}
    for coach, sections in runs.items():
        ratios = [value / reference[k] for k, values in sections.items()
                  if reference.get(k, 0.0) > 0 for value in values]
        shared = sum(1 for k in sections if reference.get(k, 0.0) > 0)
        out[coach] = (float(np.median(ratios)) if ratios else None, shared)
    return out


def _damping(good: list[BagResult], per_coach: dict) -> list[dict]:
    """Add each coach's identified damping over time; return the coaches that stand out."""
    medians: dict[str, dict[str, float]] = {}
    for coach, entry in per_coach.items():
        runs = sorted((r.damping for r in good if r.coach == coach and r.damping),
                      key=lambda d: d['start_utc'])
        entry['damping_over_time'] = [
            {'start_utc': d['start_utc'], 'error': d.get('error'),
             **{name: e['value'] for name, e in d.get('estimates', {}).items()}} for d in runs]
        found: dict[str, list[float]] = {}
        for d in runs:
            for name, e in d.get('estimates', {}).items():
                if e['determined'] and e['value'] is not None:
                    found.setdefault(name, []).append(float(e['value']))
        entry['damping_median'] = medians[coach] = {name: float(np.median(v))
                                                    for name, v in found.items()}
    outliers = []
    names = sorted({name for m in medians.values() for name in m})
    for name in names:
        votes = {coach: m[name] for coach, m in medians.items() if name in m}
        if len(votes) < MIN_COACHES:
            continue
        fleet = float(np.median(list(votes.values())))
        for coach, value in votes.items():
            ratio = value / fleet
            if ratio > DAMPING_RATIO or ratio < 1.0 / DAMPING_RATIO:
                outliers.append({'coach': coach, 'parameter': name, 'ratio': ratio,
                                 'coach_median': value, 'fleet_median': fleet,
                                 'bags': len(per_coach[coach]['damping_over_time'])})
    outliers.sort(key=lambda o: -abs(math.log(o['ratio'])))
    return outliers


def _median(values: list) -> float | None:
    values = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.median(values)) if values else None
