"""
The line comfort map: one run's accelerations cut into chainage sections, many runs combined.

A run (one bag) gives, per carbody point and per fixed chainage section of ``section_m``
(section k covers [k·section_m, (k+1)·section_m)):

- ``weighted_rms``: the r.m.s. of the Wb-weighted acceleration (the EN 12299 comfort filter,
  causal, as ``comfort``) over the samples whose point lies in the section;
- ``cc_z``: the largest settled EN 12299 Cc_z (5-s running r.m.s., 1-s step) among the
  windows whose centre lies in the section; where no window centre falls in it (a section
  crossed in less than one step) the window centred nearest the section's middle. Cc_z spans
  5 s (280 m at 200 km/h), so it smears a rough stretch over its neighbours; the weighted
  r.m.s. of the section is the local figure and the one the worst sections are ranked by;
- the speed range and the samples, with ``covered_m`` (the chainage span the run covered).

A point's chainage is the carbody-centre chainage plus its lever arm (centre 0, front +a_c,
rear −a_c: the front bogie leads). Samples inside the weighting filter's warm-up are left
out, and a section the run covered over less than ``MIN_COVER`` of its length (the ends of a
run) is dropped, so every section value is a whole-section figure.

Over the runs, per point and section: the number of runs, the median, p5 and p95 (numpy
'linear' percentiles, as the comfort indices) of both figures and the speed range; a section
with fewer than ``min_runs`` runs is marked ``few_runs`` (kept, never hidden).
"""

from __future__ import annotations

import math

import numpy as np

from ride_vibration.params import POINTS

#: A run's section counts only if the run covered at least this fraction of it.
MIN_COVER = 0.5
#: Per-run section columns (per point), in this order.
RUN_COLUMNS = ('section', 'samples', 'covered_m', 'weighted_rms', 'cc_z', 'speed_min_mps',
               'speed_max_mps')


def run_sections(chainage_m: np.ndarray, weighted: np.ndarray, settled: np.ndarray,
                 speed_mps: np.ndarray, cc_z: np.ndarray, cc_z_chainage_m: np.ndarray,
                 section_m: float) -> dict[str, np.ndarray]:
    """
    Return one point's section columns (:data:`RUN_COLUMNS`) of one run.

    ``chainage_m``, ``weighted`` (Wb-weighted acceleration, m/s²), ``settled`` (bool) and
    ``speed_mps`` are per sample; ``cc_z`` the settled Cc_z values with the chainage of
    each window's centre. Samples with a non-finite chainage are left out.
    """
    use = settled & np.isfinite(chainage_m)
    s, aw, v = chainage_m[use], weighted[use], speed_mps[use]
    empty = {name: np.zeros(0) for name in RUN_COLUMNS}
    empty['section'] = np.zeros(0, np.int64)
    if s.size == 0:
        return empty
    index = np.floor(s / section_m).astype(np.int64)
    order = np.argsort(index, kind='stable')
    index, s, aw, v = index[order], s[order], aw[order], v[order]
    starts = np.flatnonzero(np.r_[True, np.diff(index) != 0])
    sections = index[starts]
    samples = np.diff(np.r_[starts, index.size])
    covered = np.maximum.reduceat(s, starts) - np.minimum.reduceat(s, starts)
    rms = np.sqrt(np.add.reduceat(aw * aw, starts) / samples)
    keep = covered >= MIN_COVER * section_m
    if not keep.any():
        return empty
    out = {'section': sections[keep], 'samples': samples[keep].astype(float),
           'covered_m': covered[keep], 'weighted_rms': rms[keep],
           'cc_z': _section_cc_z(sections[keep], cc_z, cc_z_chainage_m, section_m),
           'speed_min_mps': np.minimum.reduceat(v, starts)[keep],
           'speed_max_mps': np.maximum.reduceat(v, starts)[keep]}
    return out


def _section_cc_z(sections: np.ndarray, cc_z: np.ndarray, centre_m: np.ndarray,
                  section_m: float) -> np.ndarray:
    """Return per section the largest Cc_z centred in it, else the one centred nearest."""
    out = np.full(sections.size, math.nan)
    good = np.isfinite(centre_m) & np.isfinite(cc_z)
    cc_z, centre_m = cc_z[good], centre_m[good]
    if cc_z.size == 0:
        return out
    where = np.floor(centre_m / section_m).astype(np.int64)
    for j, section in enumerate(sections.tolist()):
        inside = where == section
        if inside.any():
            out[j] = cc_z[inside].max()
        else:
            out[j] = cc_z[np.argmin(np.abs(centre_m - (section + 0.5) * section_m))]
    return out


def combine_runs(runs: list[dict[str, dict[str, np.ndarray]]], section_m: float,
                 min_runs: int) -> dict[str, dict[str, list]]:
    """
    Return per point the section table over all runs (lists, sorted by chainage).

    ``runs`` holds per run its :func:`run_sections` columns per point. Columns: section,
    start_m, end_m, runs, few_runs, then median/p5/p95 of weighted_rms and cc_z (m/s²),
    speed_min_kmh, speed_max_kmh.
    """
    table = {}
    for point in POINTS:
        parts = [run[point] for run in runs if point in run and run[point]['section'].size]
        columns: dict[str, list] = {name: [] for name in (
            'section', 'start_m', 'end_m', 'runs', 'few_runs',
            'weighted_rms_median', 'weighted_rms_p5', 'weighted_rms_p95',
            'cc_z_median', 'cc_z_p5', 'cc_z_p95', 'speed_min_kmh', 'speed_max_kmh')}
        if parts:
            section = np.concatenate([p['section'] for p in parts])
            values = {name: np.concatenate([p[name] for p in parts]) for name in
                      ('weighted_rms', 'cc_z', 'speed_min_mps', 'speed_max_mps')}
            order = np.argsort(section, kind='stable')
            section = section[order]
            values = {name: v[order] for name, v in values.items()}
            starts = np.flatnonzero(np.r_[True, np.diff(section) != 0])
            for lo, hi in zip(starts.tolist(), np.r_[starts[1:], section.size].tolist()):
                k = int(section[lo])
                rms, cc = values['weighted_rms'][lo:hi], values['cc_z'][lo:hi]
                columns['section'].append(k)
                columns['start_m'].append(k * section_m)
                columns['end_m'].append((k + 1) * section_m)
                columns['runs'].append(hi - lo)
                columns['few_runs'].append(hi - lo < min_runs)
                for name, data in (('weighted_rms', rms), ('cc_z', cc)):
                    p5, median, p95 = np.percentile(data, [5, 50, 95])
                    columns[f'{name}_median'].append(float(median))
                    columns[f'{name}_p5'].append(float(p5))
                    columns[f'{name}_p95'].append(float(p95))
                columns['speed_min_kmh'].append(3.6 * float(values['speed_min_mps'][lo:hi].min()))
                columns['speed_max_kmh'].append(3.6 * float(values['speed_max_mps'][lo:hi].max()))
        table[point] = columns
    return table


def worst_sections(table: dict[str, dict[str, list]], count: int) -> dict[str, list[dict]]:
    """
    Return per point the ``count`` sections of highest median weighted r.m.s., worst first.

    Each entry is the section's row; ``few_runs`` sections are listed and marked like the
    others, not left out.
    """
    worst = {}
    for point, columns in table.items():
        order = sorted(range(len(columns['section'])),
                       key=lambda j: (-columns['weighted_rms_median'][j], columns['section'][j]))
        worst[point] = [{name: values[j] for name, values in columns.items()}
                        for j in order[:count]]
    return worst
