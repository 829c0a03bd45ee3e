"""``ride-vibration response``: acceleration response factor |ω²H̄| at the three points."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from ride_vibration.cli.common import (add_command, add_frequency_arguments,
                                       add_output_arguments, frequencies,
                                       frequency_demands, plot_path,
                                       print_csv, print_json)
from ride_vibration.cli.model_options import add_vehicle_arguments, speed_mps, vehicle
from ride_vibration.model.response import acceleration_response
from ride_vibration.params import POINTS
from ride_vibration.plotting import plot_curves


def add_parser(subparsers) -> None:
    """Register the subcommand."""
    parser = add_command(subparsers, 'response', run,
                         'acceleration response factor at centre, front and rear',
                         'Carbody acceleration per unit amplitude of a harmonic track '
                         'irregularity, |ω²H̄_c(x, ω)| of eqs 41-44, in (m/s²)/m.',
                         demands=frequency_demands)
    add_vehicle_arguments(parser)
    add_frequency_arguments(parser)
    add_output_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Compute and print/plot the response."""
    plot = plot_path(args.plot)
    params, speed, f = vehicle(args), speed_mps(args), frequencies(args)
    magnitude = np.abs(acceleration_response(params, speed, f))
    points = dict(zip(POINTS, magnitude))
    if args.json:
        print_json({'speed_mps': speed, 'zeta_b': params.zeta_b, 'zeta_c': params.zeta_c,
                    'frequencies_hz': f, 'points': points})
    elif args.csv:
        print_csv(['frequency_hz'] + [f'{p}_mps2_per_m' for p in POINTS],
                  [f, *magnitude])
    else:
        print(f'acceleration response factor, (m/s²)/m, at {args.speed_kmh:g} km/h, '
              f'ζ_b = {params.zeta_b:.3f}, ζ_c = {params.zeta_c:.3f}')
        for point, values in points.items():
            k = int(np.argmax(values))
            print(f'  {point:<6} peak {values[k]:10.4g} at {f[k]:.3f} Hz')
    if plot:
        plot_curves(plot, f, points, xlabel='frequency (Hz)',
                    ylabel='acceleration response factor ((m/s²)/m)',
                    title=f'Carbody acceleration response, {args.speed_kmh:g} km/h, '
                          f'ζ_b = {params.zeta_b:.2f}, ζ_c = {params.zeta_c:.2f}',
                    logy=True)
        print(f'plot: {plot}', file=sys.stderr)
    return 0
