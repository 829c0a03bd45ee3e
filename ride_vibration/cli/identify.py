"""
``ride-vibration identify BAG``: the damping that best explains measured accelerations.

The bag needs the recorded inputs (speed, track profile) and at least one of the measured
``carbody/imu/*`` topics; the track spectrum is never assumed (see
:mod:`ride_vibration.analysis.identify`).
"""

from __future__ import annotations

import argparse
import pathlib
import time

from ride_vibration.analysis.identify import (IdentifyOptions, identify, plot_identification,
                                              vehicle_entries)
from ride_vibration.analysis.vehicle_file import nominal_mapping, with_entries, write_vehicle
from ride_vibration.bag import open_bag
from ride_vibration.cli.common import (add_command, plot_path, positive_float, print_json,
                                       write_config_path)
from ride_vibration.params import load_params


def add_parser(subparsers) -> None:
    """Register the subcommand."""
    parser = add_command(
        subparsers, 'identify', run,
        'identify the vertical damping (zeta_c, zeta_b, per bogie) from measured accelerations',
        'Fit the damping ratios of eq 46 (front and rear bogie separately where the data '
        'tell them apart) so that the model, driven by the recorded speed and track profile, '
        'explains the measured carbody accelerations (carbody/imu/*, sensor_msgs/Imu). '
        'Spectral log-PSD fit with a jointly estimated track level and sensor noise: the '
        'track spectrum is not needed. 95 %% intervals by jackknife over stretches of the '
        'record. Stiffnesses, masses and the other dampers are held at --config\'s values.')
    parser.add_argument('bag', metavar='BAG', help='rosbag2 bag directory (or .mcap file)')
    parser.add_argument('--config', metavar='FILE',
                        help='nominal vehicle file (default: the reference UIC-Z1 coach)')
    parser.add_argument('--fmin', type=positive_float, default=0.5, metavar='HZ',
                        help='lowest frequency of the fit (default 0.5)')
    parser.add_argument('--fmax', type=positive_float, default=20.0, metavar='HZ',
                        help='highest frequency of the fit (default 20)')
    parser.add_argument('--segment', type=positive_float, default=40.96, metavar='S',
                        help='Welch segment length, s (default 40.96: 0.024 Hz resolution)')
    parser.add_argument('--per-bogie', choices=('auto', 'yes', 'no'), default='auto',
                        help='front/rear values: where determined (auto, default), always, '
                             'never')
    parser.add_argument('--plot', metavar='FILE.png', help='measured vs fitted PSD per point')
    parser.add_argument('--write-config', metavar='FILE.yaml',
                        help='write the nominal vehicle with the identified damping and its '
                             'provenance')
    parser.add_argument('--json', action='store_true', help='print the result as JSON')


def run(args: argparse.Namespace) -> int:
    """Identify and report."""
    start = time.perf_counter()
    plot_path(args.plot)
    write_config_path(args.write_config)
    nominal = load_params(args.config)
    options = IdentifyOptions(fmin=args.fmin, fmax=args.fmax, segment_s=args.segment,
                              per_bogie=args.per_bogie)
    with open_bag(args.bag) as reader:
        result = identify(reader, nominal, options)
    source = f'bag {pathlib.Path(args.bag).resolve()}'
    if args.plot:
        plot_identification(result, args.plot, f'identify {pathlib.Path(args.bag).name}')
    if args.write_config:
        entries, remove = vehicle_entries(result, source, (args.fmin, args.fmax))
        data = with_entries(nominal_mapping(args.config), entries, remove=remove,
                            name=f'{nominal.name}, damping identified from '
                                 f'{pathlib.Path(args.bag).name}')
        write_vehicle(data, args.write_config,
                      f'Written by ride-vibration identify from {source}.\n'
                      f'Not determined by these data (nominal kept): '
                      f'{", ".join(result.undetermined)}.')
    summary = {'bag': args.bag, **result.summary(), 'elapsed_s': time.perf_counter() - start,
               'plot': args.plot, 'config_written': args.write_config}
    if args.json:
        print_json(summary)
        return 0
    print(f'{args.bag}: {result.used_s:.0f} s, {result.segments} segments, points '
          f'{", ".join(result.points)}, {args.fmin:g}-{args.fmax:g} Hz')
    for name, e in result.estimates.items():
        if e.determined:
            print(f'  {name:<14} {e.value:.4f}   95 % interval {e.low:.4f} .. {e.high:.4f}')
        else:
            print(f'  {name:<14} not determined ({e.note})')
    t = result.track_level
    print(f'  track level    {t.value:.3f}   95 % interval {t.low:.3f} .. {t.high:.3f} '
          '(1 = the recorded profile as it is)')
    print('  residual       ' + ', '.join(f'{p} {r:.2f} dB' for p, r in
                                          result.residual_db.items()) + ' r.m.s.')
    print(f'  not determined by these data: {", ".join(result.undetermined)}')
    for note in result.notes:
        print(f'  note: {note}')
    if args.plot:
        print(f'  plot: {args.plot}')
    if args.write_config:
        print(f'  vehicle file: {args.write_config}')
    return 0
