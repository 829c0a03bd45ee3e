"""``ride-vibration psd``: one-sided carbody acceleration PSD (eq 45) and its band r.m.s."""

from __future__ import annotations

import argparse
import sys

from ride_vibration.cli.common import (add_command, add_frequency_arguments,
                                       add_output_arguments, frequencies,
                                       frequency_demands, plot_path,
                                       print_csv, print_json)
from ride_vibration.cli.model_options import add_vehicle_arguments, speed_mps, vehicle
from ride_vibration.model.response import acceleration_psd, band_rms
from ride_vibration.params import POINTS
from ride_vibration.plotting import plot_curves
from ride_vibration.track.spatial_psd import MeasuredSpectrum, band_note, survey_fit
from ride_vibration.track.spectra import TRACK_NAMES, track_spectrum
from ride_vibration.track.survey import read_survey


def add_parser(subparsers) -> None:
    """Register the subcommand."""
    parser = add_command(subparsers, 'psd', run,
                         'acceleration PSD at centre, front and rear on a track spectrum',
                         'One-sided carbody acceleration PSD G_ca = ω⁴ G |H̄_c|² of eq 45, per '
                         'Hz, in (m/s²)²/Hz, so that its integral over the band is the '
                         'variance; r.m.s. over the band in m/s².',
                         demands=frequency_demands)
    add_vehicle_arguments(parser)
    parser.add_argument('--track', choices=TRACK_NAMES, default='ore-good',
                        help='track irregularity spectrum (default ore-good: ORE/eq 38, '
                             'A = 4.032e-7 rad·m)')
    parser.add_argument('--track-file', metavar='FILE',
                        help='a surveyed line (CSV or bag): eq 45 with the spectrum estimated '
                             'from it (Welch, as track-psd) instead of --track')
    add_frequency_arguments(parser, fmin=0.5, fmax=30.0)
    add_output_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Compute and print/plot the PSD and r.m.s."""
    plot = plot_path(args.plot)
    params, speed, f = vehicle(args), speed_mps(args), frequencies(args)
    note = None
    if args.track_file:
        fit = survey_fit(read_survey(args.track_file))
        spectrum = MeasuredSpectrum.from_fit(fit, args.track_file)
        track, note = args.track_file, band_note(fit.band, speed)
    else:
        spectrum, track = track_spectrum(args.track), args.track
    psd = acceleration_psd(params, speed, f, spectrum)
    rms = band_rms(f, psd)
    points = dict(zip(POINTS, psd))
    if args.json:
        print_json({'speed_mps': speed, 'track': track, 'band_note': note,
                    'zeta_b': params.zeta_b,
                    'zeta_c': params.zeta_c, 'psd_unit': '(m/s^2)^2/Hz, one-sided',
                    'frequencies_hz': f, 'points': points,
                    'rms': dict(zip(POINTS, rms)), 'rms_unit': 'm/s^2',
                    'rms_band_hz': [float(f[0]), float(f[-1])]})
    elif args.csv:
        print_csv(['frequency_hz'] + [f'{p}_psd_m2s-4_per_hz' for p in POINTS], [f, *psd])
    else:
        print(f'carbody acceleration, {args.speed_kmh:g} km/h on {track}, '
              f'r.m.s. over {f[0]:g}-{f[-1]:g} Hz (one-sided PSD integrated):')
        for point, value in zip(POINTS, rms):
            print(f'  {point:<6} {value:.4f} m/s²')
    if plot:
        plot_curves(plot, f, points, xlabel='frequency (Hz)',
                    ylabel='acceleration PSD ((m/s²)²/Hz)',
                    title=f'Carbody acceleration PSD, {args.speed_kmh:g} km/h, {track}',
                    logy=True)
        print(f'plot: {plot}', file=sys.stderr)
    if note:
        print(f'warning: {note}', file=sys.stderr)
    return 0
