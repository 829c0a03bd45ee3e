"""
``ride-vibration bench``: the project's performance figures, as a table or JSON.

A benchmark, not a timed test: these machines are shared and noisy, so each figure comes with
the peer it should be compared against, measured in the same run.
"""

from __future__ import annotations

import argparse
import importlib

from ride_vibration.cli.common import add_command, bounded_float, bounded_int, print_json
from ride_vibration.ros.bench_floods import FLOODS
from ride_vibration.ros.bench_train import COACHES
from ride_vibration.ros.train_load import MAX_COACHES

#: name -> 'module:function' returning a dict of figures.
BENCHES = {
    'model': 'ride_vibration.model.bench:bench_model',
    'comfort': 'ride_vibration.comfort.bench:bench_comfort',
    'damping': 'ride_vibration.analysis.damping:bench_damping',
    'bag': 'ride_vibration.bag.bench:bench_bag',
    'node': 'ride_vibration.ros.bench:bench_node_variants',
    'analysis': 'ride_vibration.analysis.bench:bench_analysis',
    'track': 'ride_vibration.track.bench:bench_track',
    'track_server': 'ride_vibration.ros.bench_track_server:bench_track_server',
    'fleet': 'ride_vibration.analysis.fleet_bench:bench_fleet',
    'identify': 'ride_vibration.analysis.identify_bench:bench_identify',
    'track_estimate': 'ride_vibration.analysis.track_estimate_bench:bench_track_estimate',
}
#: Groups run only when named with --only: they take many minutes of real time.
LONG_BENCHES = {
    'demo-900': 'ride_vibration.cli.demo_bench:bench_demo_long',
    'stops': 'ride_vibration.ros.bench_stops:bench_stops',
    'floods': 'ride_vibration.ros.bench_floods:bench_floods',
    'train': 'ride_vibration.ros.bench_train:bench_train',
}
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
    figures: dict[str, object] = {}
    for name in args.only or BENCHES:
        module, function = {**BENCHES, **LONG_BENCHES}[name].split(':')
        kwargs = OPTIONS[name](args) if name in OPTIONS else {}
        figures.update(getattr(importlib.import_module(module), function)(**kwargs))
    if args.json:
        print_json(figures)
    else:
        for key, value in figures.items():
            print(f'{key:<28} {value:.4g}' if isinstance(value, float) else
                  f'{key:<28} {value}')
    return 0
