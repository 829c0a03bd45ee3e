"""
``ride-vibration track-estimate BAG``: the line's longitudinal level from the carbody IMUs.

Needs ``carbody/imu/*``, ``speed`` and (for the line's chainage) ``chainage``; no track
profile (see :mod:`ride_vibration.analysis.track_estimate`). Writes into ``--out`` the
profile as a survey CSV (``profile.csv``, read by ``track-psd``, ``--track-file`` and
``track_server``), ``sections.csv`` and ``summary.json``.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import pathlib
import time

from ride_vibration import strict_json
from ride_vibration.analysis.report_files import output_dir
from ride_vibration.analysis.track_estimate import estimate_track, write_profile
from ride_vibration.analysis.track_estimate_plot import plot_track_estimate
from ride_vibration.bag import open_bag
from ride_vibration.cli.common import add_command, bounded_float, plot_path, print_json
from ride_vibration.model.track_inverse import BANDS
from ride_vibration.model.track_sections import EstimateOptions
from ride_vibration.output_file import write_output_text
from ride_vibration.params import load_params

#: An argparse type: a section length, m (10 m to 100 km).
section_m = bounded_float(10.0, 1e5, 'm')
SECTION_COLUMNS = ('start_m', 'end_m', 'coverage', 'speed_kmh',
                   *(f'{b.lower()}_{what}' for b in BANDS
                     for what in ('std_mm', 'uncertainty_mm', 'reason')))


def add_parser(subparsers) -> None:
    """Register the subcommand."""
    parser = add_command(
        subparsers, 'track-estimate', run,
        'estimate the line\'s vertical longitudinal level from the carbody IMUs',
        'Invert the vehicle model (--config, e.g. written by identify --write-config) on the '
        'measured carbody accelerations (carbody/imu/*) to estimate the vertical '
        'longitudinal level along the line\'s chainage: a survey CSV of the profile and, per '
        'section, the standard deviation in the EN 13848-1 bands D1 (3-25 m), D2 (25-70 m) and '
        'D3 (70-150 m) with an uncertainty, or the reason a band is not reported. No track '
        'profile is needed.')
    parser.add_argument('bag', metavar='BAG', help='rosbag2 bag directory (or .mcap file)')
    parser.add_argument('--config', metavar='FILE',
                        help='vehicle file (default: the reference UIC-Z1 coach)')
    parser.add_argument('--section-m', type=section_m, default=200.0, metavar='M',
                        help='section length, sections on its multiples in line chainage, m '
                             '(default 200)')
    parser.add_argument('--out', metavar='DIR',
                        help='output folder (default: ./<bag name>_track_estimate)')
    parser.add_argument('--plot', metavar='FILE.png',
                        help='level along the chainage and the per-section std')
    parser.add_argument('--json', action='store_true', help='print the result as JSON')


def _sections_csv(sections: list[dict]) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator='\n')
    writer.writerow(SECTION_COLUMNS)
    for sec in sections:
        writer.writerow(['' if sec[c] is None else f'{sec[c]:.6g}' if isinstance(sec[c], float)
                         else sec[c] for c in SECTION_COLUMNS])
    return out.getvalue()


def run(args: argparse.Namespace) -> int:
    """Estimate and report."""
    start = time.perf_counter()
    plot_path(args.plot)
    params = load_params(args.config)
    options = EstimateOptions(section_m=args.section_m)
    out = pathlib.Path(args.out or f'{pathlib.Path(args.bag).resolve().name}_track_estimate')
    existed = out.exists()
    output_dir(out)  # before the estimate: an output that cannot be made fails at once
    try:
        with open_bag(args.bag) as reader:
            result = estimate_track(reader, params, f'vehicle file {args.config}'
                                    if args.config else
                                    'the nominal reference vehicle (no --config)', options,
                                    recorded=bool(args.plot))
    except BaseException:
        if not existed:  # a refused bag leaves no empty output folder behind
            with contextlib.suppress(OSError):
                out.rmdir()
        raise
    profile = out / 'profile.csv'
    write_profile(result, profile, str(args.bag))
    write_output_text(out / 'sections.csv', _sections_csv(result.sections))
    if args.plot:
        plot_track_estimate(result, args.plot, f'track-estimate {pathlib.Path(args.bag).name}')
    summary = {'bag': str(args.bag), **result.summary(str(profile)),
               'files': {'profile': str(profile), 'sections': str(out / 'sections.csv'),
                         'summary': str(out / 'summary.json')},
               'plot': args.plot, 'elapsed_s': time.perf_counter() - start}
    write_output_text(out / 'summary.json', strict_json.dumps(summary) + '\n')
    if args.json:
        print_json(summary)
        return 0
    reported = [s for s in result.sections if any(s[f'{b.lower()}_std_mm'] is not None
                                                  for b in BANDS)]
    print(f'{args.bag}: {len(result.stretches)} stretch(es), {len(result.sections)} sections '
          f'of {args.section_m:g} m ({len(reported)} with a band reported)')
    for sec in reported:
        cells = []
        for band in BANDS:
            value = sec[f'{band.lower()}_std_mm']
            cells.append(f'{band} ' + (f'{value:.2f} ± {sec[f"{band.lower()}_uncertainty_mm"]:.2f}'
                                       if value is not None else '   -       '))
        print(f'  {sec["start_m"]:9.0f}-{sec["end_m"]:<9.0f} {"  ".join(cells)} mm')
    for note in result.notes:
        print(f'  note: {note}')
    print(f'  files: {out}/ (profile.csv, sections.csv, summary.json)'
          + (f', plot {args.plot}' if args.plot else ''))
    return 0
