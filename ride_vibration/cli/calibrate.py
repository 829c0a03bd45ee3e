"""``ride-vibration calibrate --modes FILE``: stiffnesses from measured modal frequencies."""

from __future__ import annotations

import argparse
import pathlib

from ride_vibration.analysis.calibrate import (DEFAULT_FIT, FITTABLE, MODE_KEYS, calibrate,
                                               read_modes)
from ride_vibration.analysis.vehicle_file import nominal_mapping, with_entries, write_vehicle
from ride_vibration.cli.common import add_command, print_json, write_config_path
from ride_vibration.params import load_params


def _names(text: str) -> tuple[str, ...]:
    names = tuple(part.strip() for part in text.split(',') if part.strip())
    unknown = [n for n in names if n not in FITTABLE]
    if unknown or not names:
        raise argparse.ArgumentTypeError(f'expected names of {", ".join(FITTABLE)}, got '
                                         f'{text!r}')
    return names


def add_parser(subparsers) -> None:
    """Register the subcommand."""
    parser = add_command(
        subparsers, 'calibrate', run,
        'fit the stiffnesses that measured modal frequencies determine',
        'From measured undamped modal frequencies (a YAML "modes:" list of {name, '
        'frequency_hz, uncertainty_hz}) and the masses and dimensions of --config, fit the '
        f'parameters of --fit (default {",".join(DEFAULT_FIT)}, as the reference vehicle was '
        'fitted) by weighted least squares on log frequency; refuse when the frequencies do '
        'not determine them. Mode names: ' + ', '.join(MODE_KEYS) + '.')
    parser.add_argument('--modes', required=True, metavar='FILE.yaml',
                        help='measured modal frequencies')
    parser.add_argument('--config', metavar='FILE',
                        help='vehicle file with the known masses and dimensions, and the '
                             'starting values (default: the reference UIC-Z1 coach)')
    parser.add_argument('--fit', type=_names, default=DEFAULT_FIT, metavar='NAMES',
                        help=f'comma-separated parameters to fit (default '
                             f'{",".join(DEFAULT_FIT)}; any of {",".join(FITTABLE)})')
    parser.add_argument('--write-config', metavar='FILE.yaml',
                        help='write --config with the fitted values and their provenance')
    parser.add_argument('--json', action='store_true', help='print the result as JSON')


def run(args: argparse.Namespace) -> int:
    """Calibrate and report."""
    write_config_path(args.write_config)
    nominal = load_params(args.config)
    result = calibrate(nominal, read_modes(args.modes), args.fit)
    source = pathlib.Path(args.modes).resolve()
    if args.write_config:
        entries = {}
        for name, value in result.values.items():
            sigma = result.std[name]
            spread = f', 1-sigma {sigma:.4g}' if sigma is not None else ''
            entries[(FITTABLE[name], name)] = (value, (
                f'calibrated from the modes file {source} by ride-vibration calibrate '
                f'(weighted least squares on log frequency, {len(result.modes)} modes'
                f'{spread})'))
        write_vehicle(with_entries(nominal_mapping(args.config), entries,
                                   name=f'{nominal.name}, calibrated to {source.name}'),
                      args.write_config,
                      f'Written by ride-vibration calibrate from {source}.\n'
                      'Not determined by the frequencies (values of the starting file kept): '
                      + ', '.join(result.undetermined) + '.')
    if args.json:
        print_json({'modes_file': args.modes, **result.summary(),
                    'config_written': args.write_config})
        return 0
    print(f'{args.modes}: {len(result.modes)} modes, fitted {", ".join(result.values)}')
    for name, value in result.values.items():
        sigma = result.std[name]
        print(f'  {name:<6} {value:12.6g}' + (f'   1-sigma {sigma:.3g}' if sigma else ''))
    print(f'  {"mode":<28} {"measured Hz":>11} {"fitted Hz":>10} {"residual":>9}')
    for m in result.modes:
        print(f'  {m["mode"]:<28} {m["measured_hz"]:11.3f} {m["fitted_hz"]:10.3f} '
              f'{m["residual_percent"]:8.3f} %')
    print('  not determined by these frequencies:')
    for name, why in result.undetermined.items():
        print(f'    {name}: {why}')
    for note in result.notes:
        print(f'  note: {note}')
    if args.write_config:
        print(f'  vehicle file: {args.write_config}')
    return 0
