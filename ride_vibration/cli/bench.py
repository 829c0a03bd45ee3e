"""
``ride-vibration bench``: the project's performance figures, as a table or JSON.

The options and the output only; the groups and what they measure are
:mod:`ride_vibration.bench`'s.
"""

from __future__ import annotations

import argparse

from ride_vibration.bench import BENCHES, LONG_BENCHES, run_benches
from ride_vibration.bench.floods import FLOODS
from ride_vibration.bench.train import COACHES
from ride_vibration.cli.common import add_command, bounded_float, bounded_int, print_json
from ride_vibration.ros.train_load import MAX_COACHES

#: group -> its keyword arguments from the command line.
OPTIONS = {'stops': lambda args: {'cycles': args.cycles},
           'floods': lambda args: {'runs': args.runs, 'floods': args.floods},
           'train': lambda args: {'coaches': args.coaches, 'seconds': args.seconds}}


def _floods(text: str) -> tuple[str, ...]:
    names = tuple(part.strip() for part in text.split(',') if part.strip())
    if not names or any(name not in FLOODS for name in names):
        raise argparse.ArgumentTypeError(f'expected names of {", ".join(FLOODS)}, got '
                                         f'{text!r}')
    return names


def _coaches(text: str) -> tuple[int, ...]:
    try:
        counts = tuple(int(part) for part in text.split(',') if part.strip())
    except ValueError:
        counts = ()
    if not counts or any(not 1 <= n <= MAX_COACHES for n in counts):
        raise argparse.ArgumentTypeError(f'expected comma-separated coach counts in '
                                         f'1..{MAX_COACHES}, got {text!r}')
    return counts


def add_parser(subparsers) -> None:
    """Register the subcommand."""
    parser = add_command(subparsers, 'bench', run, 'performance figures of the fast paths')
    parser.add_argument('--only', nargs='+', choices=sorted({**BENCHES, **LONG_BENCHES}),
                        metavar='GROUP',
                        help=f'run only these groups ({", ".join(BENCHES)}; and, only when '
                             f'named, {", ".join(LONG_BENCHES)})')
    parser.add_argument('--cycles', type=bounded_int(1, 100000, 'cycles'), default=3, metavar='N',
                        help='stops: cycles of each signal pattern for each executable '
                             '(default 3)')
    parser.add_argument('--runs', type=bounded_int(1, 10000, 'runs'), default=10, metavar='N',
                        help='floods: runs of each flood, each against a fresh node '
                             '(default 10)')
    parser.add_argument('--floods', type=_floods, default=FLOODS, metavar='KINDS',
                        help=f'floods: comma-separated floods to run (default '
                             f'{",".join(FLOODS)})')
    parser.add_argument('--coaches', type=_coaches, default=COACHES, metavar='N,N',
                        help=f'train: coach counts, one run each (default '
                             f'{",".join(map(str, COACHES))})')
    parser.add_argument('--seconds', type=bounded_float(1.0, 3600.0, 'seconds'), default=20.0,
                        metavar='S', help='train: measured seconds of each run (default 20)')
    parser.add_argument('--json', action='store_true', help='print JSON on stdout')


def run(args: argparse.Namespace) -> int:
    """Run the selected benchmarks and print their figures."""
    names = args.only or list(BENCHES)
    figures = run_benches(names, {name: OPTIONS[name](args) for name in names
                                  if name in OPTIONS})
    if args.json:
        print_json(figures)
    else:
        for key, value in figures.items():
            print(f'{key:<28} {value:.4g}' if isinstance(value, float) else
                  f'{key:<28} {value}')
    return 0
