"""
``ride-vibration track-psd``: a surveyed line's own spectrum, its ORE A and FRA class.

See :mod:`ride_vibration.track.spatial_psd` for the method and the two PSD conventions.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys

import numpy as np

from ride_vibration.cli.common import add_command, plot_path, positive_float, print_json
from ride_vibration.limits import SECTIONS, require
from ride_vibration.errors import RideVibrationError
from ride_vibration.plotting import figure, save_figure
from ride_vibration.track.spatial_psd import (FRA_NAMES, ORE_GOOD, ORE_POOR, SEGMENT_M,
                                              TrackFit, band_note, fit_track, spatial_psd,
                                              survey_fit)
from ride_vibration.track.spectra import track_spectrum
from ride_vibration.track.survey import parse_band, read_survey


def add_parser(subparsers) -> None:
    """Register the subcommand."""
    parser = add_command(subparsers, 'track-psd', run,
                         'spatial PSD of a survey file, best-fitting ORE A and FRA class',
                         'One-sided spatial PSD of the vertical irregularity of a survey file '
                         '(or a bag of track/vertical_profile): Welch over the uniformly '
                         'resampled chainage with gaps excluded, in m^2/(cycle/m) and in the '
                         'ORE convention m^2/(rad/m); the best-fitting ORE A (eq 38) and FRA '
                         'class; the wavelength band the survey holds (declared or detected).')
    parser.add_argument('file', metavar='FILE', help='survey CSV or bag')
    parser.add_argument('--section-m', type=positive_float, metavar='M',
                        help='also fit each consecutive section of this length, m')
    parser.add_argument('--segment-m', type=positive_float, default=SEGMENT_M, metavar='M',
                        help=f'Welch segment length, m (default {SEGMENT_M:g}; sections use at '
                             'most a quarter of their length)')
    parser.add_argument('--max-gap', type=positive_float, default=1.0, metavar='M',
                        help='widest spacing still interpolated, m (the node\'s '
                             'profile_max_gap, default 1): wider is a gap, excluded')
    parser.add_argument('--band-m', metavar='LO,HI|D1',
                        help='the survey\'s wavelength band, m (overrides the file\'s '
                             'declaration and the detection), e.g. 3,25 or D1')
    parser.add_argument('--json', action='store_true', help='print the result as JSON')
    parser.add_argument('--plot', metavar='FILE.png',
                        help='plot S(Omega) against ORE good/poor and the FRA classes')


def run(args: argparse.Namespace) -> int:
    """Estimate, fit, print and plot."""
    plot = plot_path(args.plot)
    survey = read_survey(args.file)
    if args.band_m:
        survey = dataclasses.replace(survey,
                                     declared_band_m=parse_band(args.band_m, '--band-m'))
    if args.section_m:
        require(SECTIONS, (survey.end_m - survey.start_m) / args.section_m,
                f'--section-m {args.section_m:g} over {args.file}')
    whole = survey_fit(survey, args.max_gap, args.segment_m)
    sections = _sections(survey, whole, args) if args.section_m else []
    if args.json:
        print_json({'file': args.file, 'survey': survey.describe(), 'max_gap_m': args.max_gap,
                    **whole.summary(),
                    'psd': {'F_cycle_per_m': whole.psd.F_cpm, 'S_cycle_m2_per_cycle_m':
                            whole.psd.S_cycle, 'Omega_rad_per_m': whole.psd.Omega,
                            'S_rad_m2_per_rad_m': whole.psd.S_rad},
                    'sections': sections})
    else:
        _print(survey, whole, sections)
    if plot:
        _plot(plot, whole, args.file)
        print(f'plot: {plot}', file=sys.stderr)
    return 0


def _sections(survey, whole: TrackFit, args: argparse.Namespace) -> list[dict]:
    """Fit each section with the whole line's band; a section without data is reported so."""
    out = []
    band = (whole.band.shortest_m, whole.band.longest_m)
    segment = min(args.segment_m, args.section_m / 4.0)
    count = int(math.ceil((survey.end_m - survey.start_m) / args.section_m))
    for i in range(count):
        lo = survey.start_m + i * args.section_m
        hi = lo + args.section_m
        x, z = survey.window(lo, hi)
        row = {'start_m': lo, 'end_m': hi}
        try:
            fit = fit_track(spatial_psd(x, z, args.max_gap, segment, source=args.file), band)
        except RideVibrationError as err:
            row['error'] = str(err)
        else:
            row.update({'ore_A_rad_m': fit.ore_A, 'ore_A_vs_good': fit.ore_A / ORE_GOOD.A,
                        'fra_class': fit.fra_class, 'segments': fit.psd.segments,
                        'segment_m': fit.psd.segment_m,
                        'ore_fit_rms_misfit_db': fit.misfit_db})
        out.append(row)
    return out


def _print(survey, whole: TrackFit, sections: list[dict]) -> None:
    s = whole.summary()
    print(f'{survey.source}: {survey.chainage_m.size} samples, {survey.start_m:.1f}-'
          f'{survey.end_m:.1f} m, spacing {survey.spacing_m:g} m, {survey.form}; '
          f'{survey.missing} missing samples')
    print(f'PSD: one-sided Welch, {whole.psd.segments} segments of {whole.psd.segment_m:g} m '
          f'(Hann, 50 %), {whole.psd.length_excluded_m:.0f} m excluded as gaps; S in '
          'm^2/(cycle/m) = 2 pi x S in m^2/(rad/m) (ORE convention, eq 38)')
    print(f'band: {whole.band.shortest_m:.3g}-{whole.band.longest_m:.3g} m ({whole.band.how}); '
          f'fit over {whole.fit_band_m[0]:.3g}-{whole.fit_band_m[1]:.3g} m')
    print(f'ORE (eq 38) A = {whole.ore_A:.4g} rad*m = {s["ore_A_vs_good"]:.2f} x high quality '
          f'({ORE_GOOD.A:g}), {s["ore_A_vs_poor"]:.2f} x low quality ({ORE_POOR.A:g}); '
          f'r.m.s. misfit {whole.misfit_db:.1f} dB')
    print(f'FRA class: {whole.fra_class[4:]} (nearest A_v; {whole.fra_class} A = '
          f'{track_spectrum(whole.fra_class).A:.3g} rad*m, fitted {whole.fra_A:.3g})')
    note = band_note(whole.band)
    if note:
        print(f'warning: {note}', file=sys.stderr)
    for row in sections:
        where = f'  {row["start_m"]:10.1f}-{row["end_m"]:10.1f} m'
        if 'error' in row:
            print(f'{where}: {row["error"]}')
        else:
            print(f'{where}: A = {row["ore_A_rad_m"]:.3g} rad*m ({row["ore_A_vs_good"]:.2f} x '
                  f'good), FRA class {row["fra_class"][4:]}')


def _plot(path: str, fit: TrackFit, name: str) -> None:
    fig = figure(figsize=(8, 5), layout='constrained')
    ax = fig.add_subplot()
    keep = fit.psd.Omega > 0
    om = fit.psd.Omega[keep]
    ax.loglog(om, fit.psd.S_rad[keep], color='k', lw=1.2, label=f'{name} (Welch)')
    ax.loglog(om, fit.ore_A * ORE_GOOD.S(om) / ORE_GOOD.A, 'k--', lw=1,
              label=f'ORE fit, A = {fit.ore_A:.3g} rad·m')
    for spectrum, style in ((ORE_GOOD, 'C0'), (ORE_POOR, 'C3')):
        ax.loglog(om, spectrum.S(om), style, lw=1.5, label=spectrum.name)
    for i, fra in enumerate(FRA_NAMES):
        ax.loglog(om, track_spectrum(fra).S(om), color=f'C{i + 4}', lw=0.9, ls=':',
                  label=fra)
    for edge in (fit.band.shortest_m, fit.band.longest_m):
        ax.axvline(2 * np.pi / edge, color='0.6', lw=0.8)
    ax.set(xlabel='wavenumber Ω (rad/m)', ylabel='S(Ω), m²/(rad/m), one-sided',
           title=f'Vertical irregularity: band {fit.band.shortest_m:.3g}-'
                 f'{fit.band.longest_m:.3g} m ({fit.band.how}), FRA {fit.fra_class[4:]}')
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    save_figure(fig, path, dpi=110)
