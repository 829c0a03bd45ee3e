"""``ride-vibration modes``: the undamped natural frequencies, each mode named."""

from __future__ import annotations

import argparse

from ride_vibration.cli.common import add_command, print_json
from ride_vibration.cli.model_options import vehicle
from ride_vibration.model.modes import natural_modes


def add_parser(subparsers) -> None:
    """Register the subcommand."""
    parser = add_command(subparsers, 'modes', run,
                         'undamped natural frequencies of the vehicle-track model',
                         'Undamped natural modes of both 10-DOF systems and eq 34, each named '
                         'by where its kinetic energy is (frequencies in Hz).')
    parser.add_argument('--config', metavar='FILE',
                        help='vehicle parameter file (default: the reference UIC-Z1 coach)')
    parser.add_argument('--json', action='store_true', help='print JSON on stdout')


def run(args: argparse.Namespace) -> int:
    """Print the mode table or its JSON."""
    args.zeta_b = args.zeta_c = None
    modes = natural_modes(vehicle(args))
    if args.json:
        print_json({'modes': [{'system': m.system, 'name': m.name,
                               'frequency_hz': m.frequency_hz} for m in modes]})
        return 0
    print(f'{"system":<14} {"frequency (Hz)":>14}  mode')
    for mode in modes:
        print(f'{mode.system:<14} {mode.frequency_hz:14.3f}  {mode.name}')
    return 0
