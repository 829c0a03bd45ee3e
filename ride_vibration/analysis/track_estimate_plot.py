"""
The plot of ``track-estimate``: the level along the chainage and the per-section quality.

Top: the estimated level (the reported bands together), and the bag's recorded profile in
the same bands beside it when the bag has one. Below: the D1 and D2 standard deviation per
section with its uncertainty, over shaded quality bands in the style of EN 13848-6 (five
classes A-E of the standard deviation). The class limits here are illustrative, not the
standard's tables: an infrastructure manager sets them per line and speed.
"""

from __future__ import annotations

import numpy as np

from ride_vibration.analysis.track_estimate import TrackEstimate
from ride_vibration.model.track_inverse import band_pass
from ride_vibration.plotting import figure, save_figure

#: Illustrative upper limits (mm) of classes A-D per band (E beyond), EN 13848-6 style.
QUALITY_LIMITS_MM = {'D1': (0.6, 1.0, 1.5, 2.2), 'D2': (1.0, 1.6, 2.4, 3.5)}
_CLASS_COLOURS = ('#d9f0d3', '#f0f5c8', '#fde9c0', '#f9d0b8', '#f2b8b8')
#: At most this many points of the level are drawn (a stride over a long line).
_MAX_POINTS = 40_000


def _recorded_level(result: TrackEstimate) -> tuple[np.ndarray, np.ndarray] | None:
    """Return the recorded profile on the estimate's grid, in its bands (None without one)."""
    if result.recorded is None or result.profile_m.size < 2:
        return None
    x, z = result.recorded
    order = np.argsort(x)
    x, z = x[order], z[order]
    lo, hi = max(x[0], result.profile_m[0]), min(x[-1], result.profile_m[-1])
    if hi - lo < 10 * result.spacing_m:
        return None
    grid = np.arange(lo, hi, result.spacing_m)
    bands = band_pass(np.interp(grid, x, z), result.spacing_m)
    return grid, sum(bands[b] for b in bands if _in_profile(result, b))


def _in_profile(result: TrackEstimate, band: str) -> bool:
    lo, hi = result.band_m
    return {'D1': lo < 25.0, 'D2': True, 'D3': hi > 70.0}[band]


def plot_track_estimate(result: TrackEstimate, path: str, title: str) -> None:
    """Write the three panels (see the module docstring) to ``path`` (PNG)."""
    fig = figure(figsize=(10, 8.5), layout='constrained')
    axes = fig.subplots(3, 1, sharex=True, height_ratios=(1.2, 1, 1))
    stride = max(1, result.profile_m.size // _MAX_POINTS)
    ax = axes[0]
    x, eta = result.profile_m[::stride], 1e3 * result.profile_eta[::stride]
    gaps = np.flatnonzero(np.diff(x) > 2 * stride * result.spacing_m)
    ax.plot(np.insert(x, gaps + 1, np.nan), np.insert(eta, gaps + 1, np.nan), lw=0.6,
            label='estimated from the carbody IMUs')
    recorded = _recorded_level(result)
    if recorded is not None:
        rx, rz = recorded
        ax.plot(rx[::stride], 1e3 * rz[::stride] - 4 * np.nanstd(eta), lw=0.6,
                color='tab:gray', label='recorded profile in the bag (offset for clarity)')
    lo, hi = result.band_m
    ax.set_ylabel(f'level {lo:g}-{hi:g} m, mm')
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc='best')
    for ax, band in zip(axes[1:], ('D1', 'D2')):
        key = band.lower()
        limits = (0.0, *QUALITY_LIMITS_MM[band])
        values = [s[f'{key}_std_mm'] for s in result.sections]
        top = max([v for v in values if v is not None] + [limits[-1]]) * 1.15
        for i, (a, b) in enumerate(zip(limits, (*limits[1:], top))):
            ax.axhspan(a, b, color=_CLASS_COLOURS[i], zorder=0)
            ax.text(1.002, (a + min(b, top)) / 2, 'ABCDE'[i], transform=ax.get_yaxis_transform(),
                    fontsize=8, va='center')
        done = [s for s in result.sections if s[f'{key}_std_mm'] is not None]
        mid = [(s['start_m'] + s['end_m']) / 2 for s in done]
        ax.errorbar(mid, [s[f'{key}_std_mm'] for s in done],
                    yerr=[s[f'{key}_uncertainty_mm'] for s in done], fmt='o', ms=3,
                    capsize=2, color='tab:blue', label='estimate ± 1 σ')
        missing = [(s['start_m'] + s['end_m']) / 2 for s in result.sections
                   if s[f'{key}_std_mm'] is None and s['coverage'] > 0]
        if missing:
            ax.plot(missing, np.full(len(missing), 0.02 * top), 'x', color='tab:red', ms=4,
                    label='not reported (see JSON reasons)')
        if recorded is not None:
            _recorded_sections(ax, result, recorded[0], band)
        ax.set_ylim(0, top)
        length = result.sections[0]['end_m'] - result.sections[0]['start_m']
        ax.set_ylabel(f'{band} std per {length:g} m, mm')
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc='best')
    axes[1].set_title('quality classes A-E: illustrative limits in the style of EN 13848-6',
                      fontsize=8)
    axes[-1].set_xlabel('line chainage, m')
    fig.suptitle(title, fontsize=10)
    save_figure(fig, path, dpi=110)


def _recorded_sections(ax, result: TrackEstimate, grid: np.ndarray, band: str) -> None:
    """Draw the recorded profile's band std per section (sections wholly inside it)."""
    x, z = result.recorded
    order = np.argsort(x)
    level = band_pass(np.interp(grid, x[order], z[order]), result.spacing_m)[band]
    mid, std = [], []
    for s in result.sections:
        inside = (grid >= s['start_m']) & (grid < s['end_m'])
        if s['start_m'] >= grid[0] and s['end_m'] <= grid[-1] and inside.any():
            mid.append((s['start_m'] + s['end_m']) / 2)
            std.append(1e3 * float(np.std(level[inside])))
    ax.plot(mid, std, '_', color='k', ms=10, mew=1.5, label='recorded profile')
