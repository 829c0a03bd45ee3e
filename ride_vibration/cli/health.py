"""``ride-vibration health BAG``: the suspension_health monitor replayed over a recording."""

from __future__ import annotations

import argparse

from ride_vibration import topics as tp
from ride_vibration.analysis.health import health_timeline
from ride_vibration.bag import open_bag
from ride_vibration.cli.common import add_command, print_json
from ride_vibration.params import load_params

LEVEL_NAMES = {tp.OK: 'OK', tp.WARN: 'WARN', tp.ERROR: 'ERROR', tp.STALE: 'STALE'}


def add_parser(subparsers) -> None:
    """Register the subcommand."""
    parser = add_command(
        subparsers, 'health', run,
        'replay the suspension_health monitor over a bag with measured accelerations',
        'Compare the measured carbody accelerations (carbody/imu/*) with the predicted ones '
        '(carbody/accel/*) in the suspension bands (bounce 0.8-2 Hz, bogie 5.5-10.5 Hz), '
        'second by second, as the node\'s monitor does (live/suspension_health.py): band '
        'ratios with their confidence, WARN/ERROR only on evidence (held, with hysteresis, '
        'after a minimum observation time, never at low speed or over a profile gap), and the '
        'effective damping that explains the ratios. No track spectrum is needed.')
    parser.add_argument('bag', metavar='BAG', help='rosbag2 bag directory (or .mcap file)')
    parser.add_argument('--config', metavar='FILE',
                        help='the vehicle the node modelled (default: the reference coach)')
    parser.add_argument('--json', action='store_true', help='print the result as JSON')


def run(args: argparse.Namespace) -> int:
    """Replay and report the level changes and the final status."""
    with open_bag(args.bag) as reader:
        timeline = health_timeline(reader, load_params(args.config))
    changes = [(float(t), LEVEL_NAMES[int(lv)], msg) for i, (t, lv, msg) in
               enumerate(zip(timeline.t_s, timeline.levels, timeline.messages))
               if i == 0 or lv != timeline.levels[i - 1]]
    final = timeline.final
    if args.json:
        print_json({'bag': args.bag, 'points': list(timeline.points),
                    'first_alarm_s': timeline.first_alarm_s(),
                    'changes': [{'t_s': t, 'level': lv, 'message': m} for t, lv, m in changes],
                    'final': {**final, 'level': LEVEL_NAMES[final['level']]},
                    'notes': timeline.notes})
        return 0
    print(f'{args.bag}: suspension_health over '
          f'{timeline.t_s[-1] if timeline.t_s.size else 0:.0f} s, points '
          f'{", ".join(timeline.points)}')
    for t, level, message in changes:
        print(f'  {t:7.0f} s  {level:<5} {message}')
    print(f'  final: {LEVEL_NAMES[final["level"]]}: {final["message"]}')
    for note in timeline.notes:
        print(f'  note: {note}')
    return 0
