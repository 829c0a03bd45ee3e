"""
The files of ``analyze``: summary.json, CSV tables and PNG plots of an :class:`Analysis`.

- ``summary.json``: :func:`~.report_summary.to_summary` with the files (what ``--json``
  prints);
- ``psd.csv``: frequency_hz, then per point measured, theory (and resimulated) PSD,
  (m/s²)²/Hz one-sided;
- ``third_octave.csv``: band centre and edges, per point the band powers, (m/s²)²;
- ``comfort.csv``: Cc_z over time per point (t_s from the first sample, end of each window)
  with the warm-up flag;
- ``comfort_blocks.csv``: per 5-min block (the last one partial) N_MV,z and Sperling Wz;
- ``psd_center.png``, ``psd_front.png``, ``psd_rear.png``, ``comfort.png``.
"""

from __future__ import annotations

import csv
import math
import pathlib

import numpy as np
from matplotlib.ticker import LogFormatter, NullLocator

from ride_vibration import strict_json
from ride_vibration.analysis.report_summary import Analysis, to_summary
from ride_vibration.errors import RideVibrationError
from ride_vibration.output_file import open_output
from ride_vibration.params import POINTS
from ride_vibration.plotting import figure, save_figure
from ride_vibration.strict_json import json_safe  # noqa: F401 (callers import it here)

PLOT_FMAX_HZ = 30.0
#: Decades below the measured peak shown on the PSD plots (the notches go deeper).
PLOT_DECADES = 7


def output_dir(out_dir: str | pathlib.Path) -> pathlib.Path:
    """Create ``out_dir`` (and its parents) for a report's files; one-line error if it can't."""
    out = pathlib.Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise RideVibrationError(f'{out}: cannot create ({err.strerror})') from None
    return out


def write_outputs(analysis: Analysis, out_dir: str | pathlib.Path) -> dict[str, str]:
    """Write every file into ``out_dir`` (created); return name -> path."""
    out = output_dir(out_dir)
    files = {name: str(out / name) for name in (
        'summary.json', 'psd.csv', 'third_octave.csv', 'comfort.csv', 'comfort_blocks.csv',
        *(f'psd_{point}.png' for point in POINTS), 'comfort.png')}
    _write_psd_csv(analysis, files['psd.csv'])
    _write_bands_csv(analysis, files['third_octave.csv'])
    _write_comfort_csv(analysis, files['comfort.csv'])
    _write_blocks_csv(analysis, files['comfort_blocks.csv'])
    for i, point in enumerate(POINTS):
        _plot_psd(analysis, i, point, files[f'psd_{point}.png'])
    _plot_comfort(analysis, files['comfort.png'])
    with open_output(files['summary.json']) as f:
        f.write(strict_json.dumps(to_summary(analysis, files)))
        f.write('\n')
    return files


def _rows(path: str, header: list[str], columns: list[np.ndarray]) -> None:
    with open_output(path, newline='') as f:
        writer = csv.writer(f, lineterminator='\n')
        writer.writerow(header)
        for row in zip(*columns):
            writer.writerow(['' if isinstance(v, float) and math.isnan(v) else
                             f'{v:.8g}' if isinstance(v, float) else v for v in row])


def _curves(analysis: Analysis) -> dict[str, np.ndarray]:
    spectra = analysis.spectra
    curves = {'measured': spectra.welch.psd}
    if spectra.theory_psd is not None:
        curves['theory'] = spectra.theory_psd
    if spectra.resim_welch is not None:
        curves['resimulated'] = spectra.resim_welch.psd
    return curves


def _write_psd_csv(analysis: Analysis, path: str) -> None:
    curves = _curves(analysis)
    header = ['frequency_hz'] + [f'{p}_{k}_m2s-4_per_hz' for p in POINTS for k in curves]
    columns = [analysis.spectra.welch.f_hz.tolist()] + [
        curves[k][i].tolist() for i in range(len(POINTS)) for k in curves]
    _rows(path, header, columns)


def _write_bands_csv(analysis: Analysis, path: str) -> None:
    spectra = analysis.spectra
    centres, lo, hi, powers = (spectra.centre_hz, spectra.lower_hz, spectra.upper_hz,
                               spectra.powers)
    header = ['centre_hz', 'lower_hz', 'upper_hz'] + [f'{p}_{k}_m2s-4' for p in POINTS
                                                      for k in powers]
    columns = [centres.tolist(), lo.tolist(), hi.tolist()] + [
        powers[k][i].tolist() for i in range(len(POINTS)) for k in powers]
    _rows(path, header, columns)


def _write_comfort_csv(analysis: Analysis, path: str) -> None:
    reports = analysis.comfort
    if not reports:
        _rows(path, ['t_s'], [])
        return
    first = reports[POINTS[0]]
    header = ['t_s'] + [f'{p}_cc_z_m_s2' for p in POINTS] + ['warming_up']
    columns = [first.cc_z_t.tolist()] + [reports[p].cc_z.tolist() for p in POINTS] + [
        ['true' if w else 'false' for w in first.cc_z_warmup]]
    _rows(path, header, columns)


def _write_blocks_csv(analysis: Analysis, path: str) -> None:
    blocks = [block.to_dict() for block in analysis.blocks]
    keys = list(blocks[0]) if blocks else ['block']
    _rows(path, keys, [[b[k] if b[k] is not None else float('nan') for b in blocks]
                       for k in keys])


def _plot_psd(analysis: Analysis, i: int, point: str, path: str) -> None:
    welch = analysis.spectra.welch
    psd = welch.settings()
    f = welch.f_hz
    keep = (f > 0) & (f <= PLOT_FMAX_HZ)
    fig = figure(figsize=(8, 4.8))
    fig.subplots_adjust(left=0.1, right=0.97, top=0.92, bottom=0.11)
    ax = fig.add_subplot()
    styles = {'measured': {'color': 'C0', 'lw': 1.0}, 'theory': {'color': 'k', 'lw': 1.2},
              'resimulated': {'color': 'C3', 'lw': 1.0, 'ls': '--'}}
    labels = {'measured': 'recorded (Welch)',
              'theory': f'theory, eq 45 ({analysis.theory.track}, '
                        f'{analysis.speed.mean_kmh:.0f} km/h mean)',
              'resimulated': 're-simulated'}
    r = analysis.resimulation
    if r is not None:
        labels['resimulated'] = f're-simulated, ζ_b {r.zeta_b:g}, ζ_c {r.zeta_c:g}'
    for key, values in _curves(analysis).items():
        ax.plot(f[keep], values[i][keep], label=labels[key], **styles[key])
    ax.set_yscale('log')
    peak = float(np.nanmax(welch.psd[i][keep]))
    ax.set_ylim(peak * 10.0 ** -PLOT_DECADES, peak * 3.0)
    ax.yaxis.set_minor_locator(NullLocator())
    ax.yaxis.set_major_formatter(LogFormatter())  # plain '1e-05' labels: no mathtext parsing
    ax.set(xlabel='frequency (Hz)', ylabel='acceleration PSD ((m/s²)²/Hz)',
           title=f'Carbody {point}: PSD, Welch {psd["nperseg"]} samples '
                 f'({psd["resolution_hz"]:.3g} Hz), {psd["window"]}')
    ax.grid(True, alpha=0.3)
    ax.legend()
    save_figure(fig, path, dpi=100)


def _plot_comfort(analysis: Analysis, path: str) -> None:
    fig = figure(figsize=(8, 7))
    fig.subplots_adjust(left=0.12, right=0.97, top=0.95, bottom=0.07, hspace=0.12)
    axes = fig.subplots(3, 1, sharex=True)
    for n, point in enumerate(POINTS):
        rep = analysis.comfort.get(point)
        if rep is None:
            continue
        color = f'C{n}'
        axes[0].plot(rep.cc_z_t, rep.cc_z, lw=0.8, color=color, label=point)
        for b in analysis.blocks:
            style = {'color': color, 'lw': 2.0, 'ls': '-' if b.complete else ':',
                     'label': point if b.block == 0 else None}
            span = [b.start_s, b.end_s]
            if b.n_mv_z[point] is not None:
                axes[1].plot(span, [b.n_mv_z[point]] * 2, **style)
            axes[2].plot(span, [b.sperling_wz[point]] * 2, **style)
    axes[0].set(ylabel='Cc_z (m/s²)', title='Ride comfort (EN 12299 vertical; Sperling)')
    axes[1].set(ylabel='N_MV,z per 5-min block\n(dotted: partial)')
    axes[2].set(ylabel='Sperling Wz per block', xlabel='time from the first sample (s)')
    for ax in axes:
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:  # nothing to label before a full window
            ax.legend(fontsize='small')
    save_figure(fig, path, dpi=100)
