"""
``ride-vibration analyze``: PSD against the model, comfort over time, plots and a summary.

Reads a session bag (recorded from the node or written by ``simulate``) without ROS and
writes summary.json, CSV tables and PNG plots into ``--out`` (see
:mod:`ride_vibration.analysis.report_files`).
"""

from __future__ import annotations

import argparse
import pathlib
import sys

from ride_vibration.analysis.psd import WINDOW
from ride_vibration.analysis.report import AnalysisOptions, analyze_bag
from ride_vibration.analysis.report_files import write_outputs
from ride_vibration.analysis.report_summary import Analysis, to_summary
from ride_vibration.cli.common import add_command, positive_float, print_json
from ride_vibration.cli.model_options import add_vehicle_arguments
from ride_vibration.comfort.monitor import VERTICAL_WEIGHTINGS
from ride_vibration.errors import RideVibrationError
from ride_vibration.params import POINTS
from ride_vibration.track.spectra import TRACK_NAMES


def add_parser(subparsers) -> None:
    """Register the subcommand."""
    parser = add_command(subparsers, 'analyze', run,
                         'PSD against the model, comfort over time, plots and a summary',
                         'Analyse a session bag: Welch PSD per point against the model\'s PSD '
                         '(eq 45) at the mean speed on an assumed track spectrum, third-octave '
                         'band powers, EN 12299 Cc_z/N_MV,z and Sperling Wz over time; '
                         'optionally re-run the model on the recorded inputs with other '
                         'damping.')
    parser.add_argument('bag', metavar='BAG', help='bag directory (or .mcap file)')
    parser.add_argument('--out', metavar='DIR',
                        help='output folder (default: ./<bag name>_analysis)')
    parser.add_argument('--json', action='store_true', help='print the summary as JSON')
    parser.add_argument('--track', choices=TRACK_NAMES,
                        help='track spectrum the overlay assumes (default: the simulated '
                             'session\'s, else ore-good)')
    parser.add_argument('--track-file', metavar='FILE',
                        help='survey of the line (CSV or bag): the overlay uses the spectrum '
                             'of the stretch traversed, located by the recorded chainage '
                             '(replaces --track)')
    parser.add_argument('--weighting', choices=VERTICAL_WEIGHTINGS, default='wb-en12299',
                        help='comfort weighting (default wb-en12299)')
    parser.add_argument('--segment-s', type=positive_float, default=20.0, metavar='S',
                        help='Welch segment length, rounded to a power of two samples '
                             '(default 20 s)')
    add_vehicle_arguments(parser, speed=False)
    parser.add_argument('--resimulate', action='store_true',
                        help='re-run the model on the recorded speed and profile with '
                             '--zeta-b/--zeta-c (default: the recorded damping)')
    parser.add_argument('--progress', action='store_true',
                        help='show progress on stderr even when it is not a terminal')


class _Progress:
    """A one-line percentage on stderr."""

    def __call__(self, fraction: float, stage: str) -> None:
        sys.stderr.write(f'\ranalyze: {100 * fraction:3.0f}% {stage:<24}')
        sys.stderr.flush()

    def done(self) -> None:
        sys.stderr.write('\ranalyze: 100% done' + ' ' * 20 + '\n')


def run(args: argparse.Namespace) -> int:
    """Analyse the bag and write the files."""
    if not args.resimulate and (args.zeta_b is not None or args.zeta_c is not None):
        raise RideVibrationError('--zeta-b/--zeta-c set the damping of --resimulate: add it '
                                 '(the overlay uses the recorded damping)')
    progress = _Progress() if args.progress or sys.stderr.isatty() else None
    options = AnalysisOptions(track=args.track, weighting=args.weighting,
                              segment_s=args.segment_s, config=args.config,
                              resimulate=args.resimulate, zeta_b=args.zeta_b,
                              zeta_c=args.zeta_c, track_file=args.track_file)
    analysis = analyze_bag(args.bag, options, progress)
    out = args.out or f'{pathlib.Path(args.bag).resolve().name}_analysis'
    files = write_outputs(analysis, out)
    if progress:
        progress.done()
    if args.json:
        print_json(to_summary(analysis, files))
        return 0
    _print_summary(analysis, out)
    return 0


def _fmt(value: object, spec: str = '.3f') -> str:
    return '-' if value is None else format(value, spec)


def _print_summary(s: Analysis, out: str) -> None:
    speed, theory, psd = s.speed, s.theory, s.spectra.welch
    print(f'{s.bag}: {s.duration_s:.1f} s at {s.outputs.rate_hz:g} Hz, speed mean '
          f'{speed.mean_kmh:.1f} km/h ({speed.min_kmh:.0f}-{speed.max_kmh:.0f})')
    cov = s.coverage
    if not cov.recorded:
        print('coverage: not recorded in this bag (every sample taken as predicted with profile)')
    else:
        print(f'coverage: {cov.covered_s:.1f} s of {cov.duration_s:.1f} s predicted with '
              f'track profile under every axle; analysed {cov.analysed_s:.1f} s in '
              f'{len(cov.stretches_s)} stretch(es)')
    print(f'theory: eq 45 at the mean speed, {theory.track} track ({theory.track_source}),'
          f' {theory.vehicle}, zeta_b {theory.zeta_b:g} zeta_c {theory.zeta_c:g} '
          f'({theory.damping_source})')
    chainage = s.chainage
    print(f'chainage: {chainage.start_m:.1f}-{chainage.end_m:.1f} m ({chainage.source})')
    band = s.spectra.band_hz
    print(f'PSD: Welch, {WINDOW}, nperseg {psd.nperseg} ({psd.resolution_hz:.3g} '
          f'Hz), {psd.averages} averages; band {band[0]:g}-{band[1]:g} Hz')
    print(f'{"point":<7}{"rms":>8}{"band":>8}{"theory":>8}{"dB":>7}{"1/3oct":>8}'
          f'{"N_MV,z":>8}{"class":>20}{"Wz":>6}')
    for point in POINTS:
        p = s.points[point]
        c = p.comfort
        print(f'{point:<7}{p.rms_mps2:8.4f}{p.band_rms_measured_mps2:8.4f}'
              f'{_fmt(p.band_rms_theory_mps2, ".4f"):>8}{_fmt(p.band_rms_db, "+.2f"):>7}'
              f'{_fmt(p.third_octave_max_abs_db, ".2f"):>8}'
              f'{_fmt(c.n_mv_z_last if c else None, ".2f"):>8}'
              f'{(c.en12299_class if c else None) or "-":>20}'
              f'{_fmt(c.sperling_wz if c else None, ".2f"):>6}')
    print('  (rms, band: m/s²; dB: band power measured/theory; 1/3oct: largest |dB| of the '
          'third-octave bands; N_MV,z: last complete 5-min block, else partial)')
    resim = s.resimulation
    if resim is not None:
        print(f're-simulated with zeta_b {resim.zeta_b:g}, zeta_c {resim.zeta_c:g}:')
        for point in POINTS:
            r = resim.points[point]
            print(f'  {point:<6} band rms {r.band_rms_mps2:.4f} m/s² '
                  f'({r.band_rms_db_vs_recorded:+.2f} dB vs recorded), difference '
                  f'{_fmt(r.rms_difference_to_recorded_pct, ".2f")} % r.m.s., N_MV,z '
                  f'{_fmt(r.comfort.n_mv_z_last if r.comfort else None, ".2f")}')
    for warning in s.warnings:
        print(f'warning: {warning}', file=sys.stderr)
    print(f'files: {out}/ (summary.json, psd.csv, third_octave.csv, comfort.csv, '
          'comfort_blocks.csv, psd_*.png, comfort.png)')
