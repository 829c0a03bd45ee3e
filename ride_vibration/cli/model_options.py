"""Options shared by the subcommands that run the vehicle model."""

from __future__ import annotations

import argparse

from ride_vibration.cli.common import non_negative_float, positive_float
from ride_vibration.params import VehicleParams, load_params


def add_vehicle_arguments(parser: argparse.ArgumentParser, speed: bool = True) -> None:
    """``--config``, ``--zeta-b``, ``--zeta-c`` and (optionally) ``--speed-kmh``."""
    if speed:
        parser.add_argument('--speed-kmh', type=positive_float, required=True,
                            help='train speed, km/h')
    parser.add_argument('--config', metavar='FILE',
                        help='vehicle parameter file (default: the reference UIC-Z1 coach)')
    parser.add_argument('--zeta-b', type=non_negative_float,
                        help='primary damping ratio ζ_b, eq 46 (default: from the config)')
    parser.add_argument('--zeta-c', type=non_negative_float,
                        help='secondary damping ratio ζ_c, eq 46 (default: from the config)')


def vehicle(args: argparse.Namespace) -> VehicleParams:
    """Load the vehicle of ``--config`` with the damping of ``--zeta-b/--zeta-c`` applied."""
    return load_params(args.config).with_damping(zeta_b=args.zeta_b, zeta_c=args.zeta_c)


def speed_mps(args: argparse.Namespace) -> float:
    """Return ``--speed-kmh`` in m/s."""
    return args.speed_kmh / 3.6
