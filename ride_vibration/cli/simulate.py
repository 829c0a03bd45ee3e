"""
``ride-vibration simulate``: a synthetic session written straight to a bag, no ROS needed.

The bag holds what recording telemetry_sim and the node would give (see
:mod:`ride_vibration.analysis.session`): speed, the track profile, the three carbody
accelerations at the output rate, ride_comfort about once a second and the node's model
status on /diagnostics, far faster than real time.
"""

from __future__ import annotations

import argparse
import datetime
import sys
import time

from ride_vibration.analysis.session import (PROFILE_FORMS, START_NS, SessionOptions,
                                             SpeedProfile, generate_session, survey_start)
from ride_vibration.analysis.session_bag import CHAINAGE_RATE_HZ, write_session
from ride_vibration.cli.common import (add_command, bounded_float, finite_float, line_name,
                                       positive_float, print_json, rate_hz)
from ride_vibration.limits import BAG_MESSAGES, MODEL_STEPS, PROFILE_SAMPLES, Demand
from ride_vibration.cli.measured_options import add_measured_arguments, measurement
from ride_vibration.cli.model_options import add_vehicle_arguments, speed_kmh, vehicle
from ride_vibration.comfort.digital import MAX_FS_HZ
from ride_vibration.errors import RideVibrationError
from ride_vibration.live.pipeline import PipelineConfig
from ride_vibration.track.spectra import TRACK_NAMES
from ride_vibration.track.spatial_psd import band_note, survey_fit
from ride_vibration.track.survey import read_survey
from ride_vibration.units import NS


#: An argparse type: speed messages per second; below 1/speed_timeout the node would stop
#: its model between two of them when the bag is replayed.
speed_rate = bounded_float(1.0 / PipelineConfig.speed_timeout, MAX_FS_HZ, 'Hz')


def start_time(text: str) -> int:
    """Parse an ISO 8601 date or time (UTC unless it gives an offset); return ns since 1970."""
    try:
        when = datetime.datetime.fromisoformat(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected an ISO 8601 time such as '
                                         f'2024-01-01T00:00:00Z, got {text!r}') from None
    if when.tzinfo is None:
        when = when.replace(tzinfo=datetime.timezone.utc)
    if not 1970 <= when.astimezone(datetime.timezone.utc).year <= 2200:
        raise argparse.ArgumentTypeError(f'must lie in the years 1970-2200, got {text!r}')
    epoch = datetime.datetime(1970, 1, 1, tzinfo=datetime.timezone.utc)
    return (when - epoch) // datetime.timedelta(microseconds=1) * (NS // 10**6)


def demands(args: argparse.Namespace) -> list[Demand]:
    """
    Return the work the options ask for, checked against the limits before ``run``.

    The profile spans the distance run at the top speed (the node's ``max_speed`` for a
    speed profile) plus the look-ahead; the bag holds speed, accelerations, profile, comfort,
    diagnostics and chainage (and the IMUs with ``--measured``) at their rates.
    """
    top_speed = args.speed_kmh / 3.6 if args.speed_kmh else PipelineConfig.max_speed
    profile = (top_speed * args.duration + SessionOptions.lookahead_m) / \
        SessionOptions.profile_spacing_m
    profile_messages = (profile if args.profile_form == 'samples'
                        else args.duration / SessionOptions.segment_period_s)
    rates = (args.speed_rate + 3 * args.output_rate + 2 / SessionOptions.comfort_period_s
             + CHAINAGE_RATE_HZ + (3 * args.imu_rate if args.measured else 0))
    return [Demand(MODEL_STEPS, args.duration * args.model_rate, '--duration × --model-rate'),
            Demand(PROFILE_SAMPLES, profile, '--duration × speed / profile spacing'),
            Demand(BAG_MESSAGES, args.duration * rates + profile_messages,
                   '--duration × the message rates')]


def add_parser(subparsers) -> None:
    """Register the subcommand."""
    parser = add_command(subparsers, 'simulate', run,
                         'write a synthetic session (inputs, accelerations, comfort) to a bag',
                         'Simulate a session offline and write it as a rosbag2 MCAP bag with '
                         'the topics, types and frames of telemetry_sim and the node. Speed '
                         'profile CSV: a header naming t (s) and speed_kmh or speed_mps; t '
                         'strictly increasing; speed linear between rows, held beyond them.',
                         demands=demands)
    speed = parser.add_mutually_exclusive_group(required=True)
    speed.add_argument('--speed-kmh', type=speed_kmh, help='constant train speed, km/h')
    speed.add_argument('--speed-profile', metavar='FILE.csv',
                       help='speed against time: columns t and speed_kmh or speed_mps')
    parser.add_argument('--duration', type=positive_float, required=True, metavar='S',
                        help='session length, s')
    parser.add_argument('--track', choices=TRACK_NAMES, default='ore-good',
                        help='track irregularity spectrum of the synthetic profile '
                             '(default ore-good)')
    parser.add_argument('--seed', type=int, default=1, help='profile seed (default 1)')
    parser.add_argument('--track-file', metavar='FILE',
                        help='run on a surveyed line instead of a synthetic one: a survey CSV '
                             '(chainage_m|chainage_km, eta_m|eta_mm or left_*/right_*) or a bag '
                             'of track/vertical_profile (replaces --track and --seed)')
    parser.add_argument('--start-time', type=start_time, default=START_NS, metavar='ISO8601',
                        help='stamp of the first speed message, e.g. 2024-03-01T08:00:00Z '
                             '(UTC unless an offset is given; default 2024-01-01T00:00:00Z)')
    parser.add_argument('--line', type=line_name, metavar='NAME',
                        help='the line\'s name, written into the bag\'s metadata (custom_data '
                             '"line"), by which fleet groups its track map')
    parser.add_argument('--start-chainage', type=finite_float, metavar='M',
                        help='carbody-centre chainage on the line at the start, m (default: '
                             'the first with every axle on the survey)')
    add_vehicle_arguments(parser, speed=False)
    parser.add_argument('--model-rate', type=rate_hz, default=1000, metavar='HZ',
                        help='model steps per second (default 1000)')
    parser.add_argument('--output-rate', type=rate_hz, default=200, metavar='HZ',
                        help='acceleration samples per second, must divide the model rate '
                             '(default 200)')
    parser.add_argument('--speed-rate', type=speed_rate, default=50.0, metavar='HZ',
                        help='speed messages per second (default 50)')
    parser.add_argument('--profile-form', choices=PROFILE_FORMS, default='segments',
                        help='segments: PointCloud2 on track/vertical_profile every 0.5 s '
                             '(default); samples: one PointStamped per sample')
    parser.add_argument('--compression', choices=('zstd', 'none'), default='zstd',
                        help='MCAP chunk compression (default zstd)')
    parser.add_argument('--out', required=True, metavar='BAG',
                        help='bag directory to create (must not exist)')
    parser.add_argument('--json', action='store_true', help='print what was written as JSON')
    add_measured_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Simulate and write the bag."""
    start = time.perf_counter()
    speed = (SpeedProfile.from_csv(args.speed_profile) if args.speed_profile
             else SpeedProfile.constant(args.speed_kmh / 3.6))
    params = vehicle(args)
    survey = read_survey(args.track_file) if args.track_file else None
    if args.start_chainage is not None and survey is None:
        raise RideVibrationError('--start-chainage needs --track-file')
    origin = (0.0 if survey is None else args.start_chainage
              if args.start_chainage is not None else survey_start(params, survey))
    options = SessionOptions(duration_s=args.duration, speed=speed, track=args.track,
                             seed=args.seed, model_rate=args.model_rate,
                             output_rate=args.output_rate, speed_rate=args.speed_rate,
                             profile_form=args.profile_form, chainage_origin_m=origin,
                             survey=survey, start_ns=args.start_time)
    session = generate_session(params, options)
    track = (f'{args.track} seed {args.seed}' if survey is None
             else f'{survey.source} from {origin:.1f} m')
    note = (band_note(survey_fit(survey).band, float(session.speed_mps.mean()))
            if survey is not None else None)
    measured = measurement(args, session, params)
    counts = write_session(session, args.out,
                           None if args.compression == 'none' else args.compression, measured,
                           args.line)
    elapsed = time.perf_counter() - start
    if args.json:
        print_json({'bag': args.out, 'duration_s': args.duration, 'elapsed_s': elapsed,
                    'messages': counts, 'zeta_b': params.zeta_b, 'zeta_c': params.zeta_c,
                    'track': args.track if survey is None else None,
                    'seed': args.seed if survey is None else None,
                    'track_file': survey.describe() if survey else None,
                    'start_chainage_m': origin, 'band_note': note,
                    'measured': measured.description() if measured else None})
    else:
        print(f'{args.out}: {args.duration:g} s session ({session.accel.shape[0]} samples per '
              f'point at {args.output_rate} Hz, model {args.model_rate} Hz, '
              f'zeta_b {params.zeta_b:g}, zeta_c {params.zeta_c:g}, {track}) in '
              f'{elapsed:.2f} s')
        for topic, count in counts.items():
            print(f'  {topic:<32} {count}')
    if session.uncovered_steps:
        print(f'warning: {session.uncovered_steps} model steps without profile under an axle',
              file=sys.stderr)
    if note:
        print(f'warning: {note}', file=sys.stderr)
    return 0
