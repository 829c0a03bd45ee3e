"""``ride-vibration optimize-damping``: the suspension damping that minimises carbody vibration."""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from ride_vibration.analysis.damping import (DEFAULT_BAND_HZ, DEFAULT_ZETA_C_RANGE, OBJECTIVES,
                                             POINT_CHOICES, Objective, optimise_damping,
                                             plot_damping_map)
from ride_vibration.cli.common import (add_command, add_output_arguments, frequency_hz,
                                       plot_path, positive_float, print_json)
from ride_vibration.limits import DAMPING_MAP, SPEEDS, Demand, limit_message
from ride_vibration.cli.model_options import add_vehicle_arguments, speed_kmh, vehicle
from ride_vibration.errors import RideVibrationError
from ride_vibration.track.spectra import TRACK_NAMES


#: Damping ratios of the map per axis (the optimum is then refined between them).
ZETA_C_POINTS = 50
ZETA_B_POINTS = 12


def speed_range(text: str) -> list[float]:
    """Parse ``START:STOP:STEP`` (inclusive) or ``V1,V2,...`` in km/h (an argparse type)."""
    try:
        if ':' not in text:
            values = [speed_kmh(item) for item in text.split(',') if item.strip()]
        else:
            start, stop, step = (speed_kmh(item) if n < 2 else positive_float(item)
                                 for n, item in enumerate(text.split(':')))
            if stop < start:
                raise ValueError
            count = math.floor((stop - start) / step + 1e-9) + 1  # before allocating any
            if count > SPEEDS.maximum:
                raise argparse.ArgumentTypeError(limit_message(SPEEDS, count, text))
            values = list(start + step * np.arange(count))
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected START:STOP:STEP or V1,V2,... km/h, '
                                         f'got {text!r}') from None
    if not values or len(values) > SPEEDS.maximum:
        raise argparse.ArgumentTypeError(limit_message(SPEEDS, len(values), text))
    return values


def ratio_range(text: str) -> tuple[float, float]:
    """Parse ``A:B`` with 0 <= A < B <= 10 (an argparse type)."""
    try:
        low, high = (float(item) for item in text.split(':'))
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected A:B, got {text!r}') from None
    if not (math.isfinite(low) and math.isfinite(high) and 0 <= low < high <= 10):
        raise argparse.ArgumentTypeError(f'need 0 <= A < B <= 10, got {text!r}')
    return low, high


def add_parser(subparsers) -> None:
    """Register the subcommand."""
    parser = add_command(
        subparsers, 'optimize-damping', run,
        'per speed, the damping ratio that minimises the carbody vibration',
        'For each speed, the secondary damping ζ_c (and the primary ζ_b too when '
        '--zeta-b-range is given) that minimises a band r.m.s. of the carbody acceleration PSD '
        '(eq 45) on a track spectrum: rms (m/s²), n_mv_z (6·Wb-weighted r.m.s., the stationary '
        'frequency-domain estimate of EN 12299 N_MV,z, not a measured percentile) or wz '
        '(Sperling, spectral form). --point all minimises the largest of the three points. '
        'Without --zeta-b-range ζ_b stays at the vehicle value.', demands=demands)
    parser.add_argument('--speeds-kmh', type=speed_range, required=True,
                        help='START:STOP:STEP (inclusive) or V1,V2,... km/h')
    parser.add_argument('--point', choices=POINT_CHOICES, default='center')
    parser.add_argument('--objective', choices=tuple(OBJECTIVES), default='rms')
    parser.add_argument('--track', choices=TRACK_NAMES, default='ore-good')
    parser.add_argument('--zeta-c-range', type=ratio_range, default=DEFAULT_ZETA_C_RANGE,
                        metavar='A:B', help='ζ_c searched (default %(default)s)')
    parser.add_argument('--zeta-b-range', type=ratio_range, metavar='A:B',
                        help='also search ζ_b (2-D)')
    parser.add_argument('--fmin', type=frequency_hz, default=DEFAULT_BAND_HZ[0],
                        help='band low edge, Hz (default %(default)s)')
    parser.add_argument('--fmax', type=frequency_hz, default=DEFAULT_BAND_HZ[1],
                        help='band high edge, Hz (default %(default)s)')
    add_vehicle_arguments(parser, speed=False)
    add_output_arguments(parser, csv_output=False)


def _objective(args: argparse.Namespace) -> Objective:
    if args.fmax <= args.fmin:
        raise RideVibrationError(f'--fmax ({args.fmax}) must be above --fmin ({args.fmin})')
    return Objective(args.objective, args.point, args.track, (args.fmin, args.fmax))


def demands(args: argparse.Namespace) -> list[Demand]:
    """Return the size of the damping map: speeds × damping pairs × band frequencies."""
    pairs = ZETA_C_POINTS * (ZETA_B_POINTS if args.zeta_b_range else 1)
    return [Demand(DAMPING_MAP, len(args.speeds_kmh) * pairs * len(_objective(args).frequencies()),
                   f'{len(args.speeds_kmh)} speeds × {pairs} damping pairs × the '
                   '--fmin..--fmax grid')]


def run(args: argparse.Namespace) -> int:
    """Map, optimise and report."""
    plot = plot_path(args.plot)
    objective = _objective(args)
    speeds = np.asarray(args.speeds_kmh) / 3.6
    study = optimise_damping(vehicle(args), speeds, objective, args.zeta_c_range,
                             args.zeta_b_range, n_zeta_c=ZETA_C_POINTS, n_zeta_b=ZETA_B_POINTS)
    if args.json:
        print_json({'objective': objective.kind, 'unit': objective.unit,
                    'point': objective.point, 'track': objective.track,
                    'band_hz': objective.band_hz, 'zeta_c_range': args.zeta_c_range,
                    'zeta_b_range': args.zeta_b_range,
                    'held_zeta_b': None if args.zeta_b_range else study.held_zeta_b,
                    'optima': [optimum.to_dict() for optimum in study.optima]})
    else:
        print(f'{objective.kind} ({objective.unit}) at {objective.point}, {objective.track}, '
              f'{objective.band_hz[0]:g}-{objective.band_hz[1]:g} Hz')
        print(' V (km/h)   ζ_b     ζ_c     minimum')
        for optimum in study.optima:
            flag = '' if optimum.interior else '  (at the range end: widen the range)'
            print(f'{optimum.speed_mps * 3.6:9.1f} {optimum.zeta_b:7.3f} {optimum.zeta_c:7.3f} '
                  f'{optimum.value:10.4g}{flag}')
    if plot:
        plot_damping_map(study, plot)
        print(f'plot: {plot}', file=sys.stderr)
    return 0
