"""Options shared by the subcommands that run the vehicle model."""

from __future__ import annotations

import argparse

from ride_vibration.cli.common import bounded_float
from ride_vibration.params import MAX_DAMPING_RATIO, VehicleParams, load_params

#: Train speeds accepted (km/h): the rail record is 574.8 km/h; below 1 km/h the track
#: spectra at the frequencies asked for overflow (Ω = ω/V).
MIN_SPEED_KMH = 1.0
MAX_SPEED_KMH = 1000.0

#: An argparse type: a train speed in km/h within MIN_SPEED_KMH-MAX_SPEED_KMH.
speed_kmh = bounded_float(MIN_SPEED_KMH, MAX_SPEED_KMH, 'km/h')
#: An argparse type: a damping ratio of eq 46 (the range params accepts).
damping_ratio = bounded_float(0.0, MAX_DAMPING_RATIO, '')


def add_vehicle_arguments(parser: argparse.ArgumentParser, speed: bool = True) -> None:
    """``--config``, ``--zeta-b``, ``--zeta-c`` and (optionally) ``--speed-kmh``."""
    if speed:
        parser.add_argument('--speed-kmh', type=speed_kmh, required=True,
                            help='train speed, km/h')
    parser.add_argument('--config', metavar='FILE',
                        help='vehicle parameter file (default: the reference UIC-Z1 coach)')
    parser.add_argument('--zeta-b', type=damping_ratio,
                        help='primary damping ratio ζ_b, eq 46 (default: from the config)')
    parser.add_argument('--zeta-c', type=damping_ratio,
                        help='secondary damping ratio ζ_c, eq 46 (default: from the config)')


def vehicle(args: argparse.Namespace) -> VehicleParams:
    """Load the vehicle of ``--config`` with the damping of ``--zeta-b/--zeta-c`` applied."""
    return load_params(args.config).with_damping(zeta_b=args.zeta_b, zeta_c=args.zeta_c)


def speed_mps(args: argparse.Namespace) -> float:
    """Return ``--speed-kmh`` in m/s."""
    return args.speed_kmh / 3.6
