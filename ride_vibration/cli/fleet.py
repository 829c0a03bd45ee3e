"""
``ride-vibration fleet``: many bags on Dask, a comfort map of the line, coaches that drift.

Every bag is one task running the ``analyze`` core (no per-bag plots) on a local cluster of
worker processes, or on a user's scheduler (``--scheduler tcp://host:8786``: the workers read
the bags at the paths given, so those must be readable there). Progress on stderr; the
report (see :mod:`ride_vibration.analysis.fleet_report`) is written into ``--out`` even when
the run is stopped. Exit 0 when at least one bag was analysed, 2 when none was, 130 after
SIGINT (Ctrl-C) and 143 after SIGTERM, whenever they come
(:mod:`ride_vibration.analysis.fleet_signals`): the report of the bags done is written
first, then one line says so.
"""

from __future__ import annotations

import argparse
import sys

from ride_vibration.analysis.coaches import DRIFT_RATIO
from ride_vibration.analysis.fleet_bag import COACH_KEY, FleetOptions
from ride_vibration.analysis.fleet_paths import check_bags, find_bags
from ride_vibration.analysis.fleet_scheduler import parse_scheduler, scheduler_url
from ride_vibration.analysis.fleet_signals import Interrupted, StopSignals
from ride_vibration.analysis.fleet_report import FILES, fleet_report, write_fleet_outputs
from ride_vibration.analysis.report import AnalysisOptions
from ride_vibration.analysis.report_files import json_safe
from ride_vibration.cli.track_estimate import section_m
from ride_vibration.cli.common import (add_command, bounded_float, bounded_int, line_name,
                                       output_folder, print_json, printable_name)
from ride_vibration.limits import LOCAL_WORKERS, SECTIONS, Demand
from ride_vibration.comfort.monitor import VERTICAL_WEIGHTINGS
from ride_vibration.errors import RideVibrationError
from ride_vibration.params import POINTS, load_params
from ride_vibration.track.spectra import TRACK_NAMES


#: The widest --drift-ratio: a coach at 100× (40 dB) the fleet is a broken sensor, not drift.
MAX_DRIFT_RATIO = 100.0
#: The longest --section-m: longer than any line (10 000 km), the whole line in one section.
MAX_SECTION_M = 1e7
#: The most --min-runs (far more runs of a line than any fleet records).
MAX_MIN_RUNS = 100_000
#: The most --workers (a scheduler's: a local cluster is bounded by limits.LOCAL_WORKERS).
MAX_WORKERS = 10_000
#: The longest --group-by key (a metadata.yaml custom_data key).
MAX_KEY_LENGTH = 200
#: The longest --line pattern (a path pattern: PATH_MAX).
MAX_LINE_GLOB = 4096
#: The longest --timeout: an hour (a scheduler that takes longer to answer is not there).
MAX_TIMEOUT_S = 3600.0
#: --timeout's default (analysis.fleet.CONNECT_TIMEOUT_S, which imports Dask).
CONNECT_TIMEOUT_S = 20.0

_workers = bounded_int(1, MAX_WORKERS, 'workers')
_bounded_ratio = bounded_float(1.0, MAX_DRIFT_RATIO, '(ratio)')


def _ratio(text: str) -> float:
    value = _bounded_ratio(text)
    if value == 1:
        raise argparse.ArgumentTypeError(f'must be > 1, got {text!r}')
    return value


def metadata_key(text: str) -> str:
    """Parse a metadata.yaml custom_data key: not empty, one line, at most MAX_KEY_LENGTH."""
    return printable_name(text, 'a metadata.yaml custom_data key', 'key', MAX_KEY_LENGTH)


def line_glob(text: str) -> tuple[str, str]:
    """Parse ``--line NAME=GLOB``: a line's name and a shell pattern of its bags' paths."""
    name, sep, pattern = text.partition('=')
    if not sep or not pattern.strip():
        raise argparse.ArgumentTypeError(f'must be NAME=GLOB, e.g. north=/data/north/*, got '
                                         f'{text[:80]!r}')
    if len(pattern) > MAX_LINE_GLOB or not pattern.isprintable():
        raise argparse.ArgumentTypeError(f'the pattern must be printable and at most '
                                         f'{MAX_LINE_GLOB} characters, got {pattern[:40]!r}')
    return line_name(name), pattern


def scheduler_address(text: str) -> str:
    """Parse a --scheduler address: tcp://host[:port] or host:port (fleet_scheduler.SCHEMES)."""
    try:
        return scheduler_url(*parse_scheduler(text))
    except RideVibrationError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def add_parser(subparsers) -> None:
    """Register the subcommand."""
    parser = add_command(subparsers, 'fleet', run,
                         'many bags on Dask: comfort map of the line, coaches that drift',
                         'Analyse many session bags on Dask (one task per bag, the analyze '
                         'core without plots): per bag the comfort, per chainage section the '
                         'comfort over all runs, per coach the drift against the rest; bags '
                         'with carbody IMUs also give the track-estimate D1/D2 per section '
                         '(median, min-max, trend over the runs\' start times). '
                         'Without --scheduler a local cluster of worker processes; with it, '
                         'the workers of that scheduler, which must be able to read the bags '
                         'at the paths given (the paths are sent, never the bags).',
                         demands=lambda args: [] if args.scheduler or not args.workers else [
                             Demand(LOCAL_WORKERS, args.workers, '--workers')])
    parser.add_argument('bags', nargs='+', metavar='BAG|DIR|GLOB',
                        help='bag directories or .mcap files, folders holding bags, or globs')
    parser.add_argument('--out', metavar='DIR', required=True, help='output folder')
    parser.add_argument('--scheduler', type=scheduler_address, metavar='ADDRESS',
                        help='a running Dask scheduler, tcp://host[:port] (default: a local '
                             'cluster)')
    parser.add_argument('--timeout', type=bounded_float(0.1, MAX_TIMEOUT_S, 's'),
                        default=CONNECT_TIMEOUT_S, metavar='S',
                        help='seconds to reach the --scheduler and read its handshake '
                             f'(default {CONNECT_TIMEOUT_S:g})')
    parser.add_argument('--workers', type=_workers, metavar='N',
                        help='local worker processes (default: one per CPU); with --scheduler, '
                             'wait for N workers before starting')
    parser.add_argument('--section-m', type=bounded_float(1.0, MAX_SECTION_M, 'm'),
                        default=100.0, metavar='M',
                        help='chainage section length of the line map (default 100 m)')
    parser.add_argument('--track-section-m', type=section_m, default=200.0, metavar='M',
                        help='section length of the track estimate of bags with IMUs, as '
                             'track-estimate\'s --section-m (default 200 m)')
    parser.add_argument('--min-runs', type=bounded_int(1, MAX_MIN_RUNS, 'runs'), default=3,
                        metavar='N',
                        help='sections with fewer runs are marked (default 3)')
    parser.add_argument('--worst', type=bounded_int(1, int(SECTIONS.maximum), 'sections'),
                        default=10, metavar='N',
                        help='worst sections listed per point (default 10)')
    parser.add_argument('--group-by', type=metadata_key, default=COACH_KEY, metavar='KEY',
                        help='metadata.yaml custom_data key naming the coach (default '
                             f'{COACH_KEY!r}; bags without it: their folder\'s name)')
    parser.add_argument('--line', type=line_glob, action='append', default=[],
                        metavar='NAME=GLOB', dest='lines',
                        help='bags whose path (or a folder above it) matches the shell pattern '
                             'GLOB (relative: from the current folder) ran on line NAME '
                             '(repeatable, the first match wins; else a '
                             'bag\'s metadata "line", else one unnamed line): the track map '
                             'is per line')
    parser.add_argument('--drift-ratio', type=_ratio, default=DRIFT_RATIO, metavar='R',
                        help='a coach stands out above R or below 1/R times the fleet on '
                             f'the same sections (default {DRIFT_RATIO:g})')
    parser.add_argument('--track', choices=TRACK_NAMES,
                        help='track spectrum of the theory figures (default: as analyze)')
    parser.add_argument('--weighting', choices=VERTICAL_WEIGHTINGS, default='wb-en12299',
                        help='comfort weighting (default wb-en12299)')
    parser.add_argument('--config', metavar='FILE',
                        help='vehicle parameter file, readable by the workers (default: the '
                             'reference UIC-Z1 coach)')
    parser.add_argument('--json', action='store_true', help='print the report as JSON')


class _Progress:
    """Progress lines on stderr: each bag on a terminal, else every few seconds."""

    def __init__(self) -> None:
        self._tty = sys.stderr.isatty()
        self._last = -1.0

    def started(self, cluster: dict) -> None:
        dashboard = cluster['dashboard'] or cluster['dashboard_note']
        print(f'fleet: {cluster["workers"]} workers on {cluster["scheduler"]}; dashboard: '
              f'{dashboard}', file=sys.stderr, flush=True)

    def __call__(self, p) -> None:
        final = p.done == p.total
        if not (self._tty or final or p.done == 1 or p.elapsed_s - self._last >= 5.0):
            return
        self._last = p.elapsed_s
        line = (f'fleet: {p.done}/{p.total} bags, {p.failed} failed, {p.retried} retried, '
                f'{p.bags_per_s:.2f} bags/s, {p.elapsed_s:.0f} s')
        end = '\n' if final or not self._tty else ''
        sys.stderr.write(('\r' if self._tty else '') + line + end)
        sys.stderr.flush()


def run(args: argparse.Namespace) -> int:
    """Run the fleet and write the report; on SIGINT or SIGTERM, the report of the bags done."""
    with StopSignals() as stop:
        try:
            with stop.armed():      # every input checked before a cluster starts (seconds)
                paths = find_bags(args.bags, note=lambda text: print(
                    f'ride-vibration fleet: note: {text}', file=sys.stderr))
                check_bags(paths)
                if args.config is not None:
                    load_params(args.config)
                output_folder(args.out, '--out')
        except Interrupted:
            print(f'ride-vibration fleet: {stop.name}: stopped before any bag was started; '
                  'no report', file=sys.stderr)
            return stop.exit_code
        return _run(args, paths, stop)


def _run(args: argparse.Namespace, paths: list[str], stop: StopSignals) -> int:
    options = FleetOptions(AnalysisOptions(track=args.track, weighting=args.weighting,
                                           config=args.config),
                           section_m=args.section_m, group_by=args.group_by,
                           track_section_m=args.track_section_m)
    from ride_vibration.analysis.fleet import run_fleet     # Dask: only for this command

    reports: list[dict] = []

    def write(fleet) -> None:
        """Write the report before the cluster closes: a slow or signalled close keeps it."""
        info = {**fleet.cluster, 'bags_total': fleet.total, 'interrupted': fleet.interrupted,
                'startup_s': fleet.startup_s, 'wall_s': fleet.wall_s,
                'bags_per_s': len(fleet.results) / fleet.wall_s if fleet.wall_s else None}
        reports.append(fleet_report(fleet.results, info, fleet.retries, options,
                                    args.min_runs, args.worst, args.drift_ratio,
                                    tuple(args.lines)))
        write_fleet_outputs(reports[-1], args.out)

    progress = _Progress()
    fleet = run_fleet(paths, options, args.scheduler, args.workers, progress, progress.started,
                      write, args.timeout, stop)
    report = reports[-1]
    if args.json:
        print_json(json_safe(report))
    else:
        _print_report(report, args.out)
    if stop.signum is not None:
        print(f'ride-vibration fleet: {stop.name}: stopped; the report of the '
              f'{len(fleet.results)} bags done (of {fleet.total}) is in {args.out}/',
              file=sys.stderr)
        return stop.exit_code
    if not report['run']['bags_ok']:
        raise RideVibrationError(f'none of the {fleet.total} bags could be analysed (see '
                                 f'{args.out}/bags.csv)')
    return 0


def _print_report(report: dict, out: str) -> None:
    run_info = report['run']
    print(f'{run_info["bags_ok"]} of {run_info["bags_total"]} bags analysed, '
          f'{run_info["bags_failed"]} failed, {run_info["retried_tasks"]} retried after a '
          f'worker died; {run_info["wall_s"]:.1f} s on {run_info["workers"]} workers')
    if run_info.get('retry_note'):
        print(run_info['retry_note'])
    for bag in report['bags']:
        if not bag['ok']:
            print(f'failed: {bag["path"]}: {bag["error"]}')
    integrated = run_info['chainage_sources'].get('integrated from speed', 0)
    if integrated:
        print(f'{integrated} bags have no chainage topic: their chainage is integrated from '
              'the speed (flagged in bags.csv)')
    print(f'worst {run_info["section_m"]:g}-m sections by median weighted r.m.s. (m/s²):')
    for point in POINTS:
        worst = report['worst_sections'][point][:3]
        listed = ', '.join(f'{w["start_m"]:.0f}-{w["end_m"]:.0f} m {w["weighted_rms_median"]:.3f}'
                           f'{" (few runs)" if w["few_runs"] else ""}' for w in worst)
        print(f'  {point:<7}{listed or "-"}')
    coaches = report['coaches']
    if coaches['stand_out']:
        for o in coaches['stand_out']:
            print(f'coach {o["coach"]} stands out ({o["point"]}): {o["drift_ratio"]:.2f} × the '
                  f'fleet on {o["shared_sections"]} shared sections ({o["direction"]})')
    else:
        print(f'no coach stands out ({len(coaches["coaches"])} coaches, drift ratio within '
              f'{coaches["threshold"]:g}×)')
    for o in coaches['damping_stand_out']:
        print(f'coach {o["coach"]} stands out in identified {o["parameter"]}: '
              f'{o["coach_median"]:.3f} against {o["fleet_median"]:.3f} for the fleet '
              f'(× {o["ratio"]:.2f}, {o["bags"]} bags)')
    print(f'measured accelerations: {coaches["measured"]}')
    _print_track(report['track'])
    print(f'files: {out}/ ({", ".join(FILES)})')


def _print_track(track: dict) -> None:
    """Print per line the worst track sections by median D1 (then D2), with spread and trend."""
    if not track['runs']:
        print(f'track: no estimate ({track["bags_without_imus"]} bags without IMUs, '
              f'{track["runs_failed"]} estimates failed)')
        return
    print(f'track: {track["runs"]} runs with IMUs on {len(track["lines"])} line(s) '
          f'({track["bags_without_imus"]} bags without, {track["runs_failed"]} failed)'
          + (f'; {track["unnamed_line"]}' if track['unnamed_line'] else ''))
    for entry in track['lines']:
        name = 'the unnamed line' if entry['line'] is None else f'line {entry["line"]}'
        print(f'worst {track["section_m"]:g}-m track sections of {name} by median D1 (mm; '
              f'min-max over the runs; trend ± standard error, mm/month), {entry["runs"]} '
              'runs:')
        worst = entry['worst_sections'][:5]
        for w in worst:
            print(f'  {w["start_m"]:.0f}-{w["end_m"]:.0f} m  '
                  + '  '.join(_track_cell(w, band) for band in track['bands']))
        why = dict.fromkeys(w[f'{b}_trend_reason'] for w in worst for b in track['bands']
                            if w[f'{b}_median_mm'] is not None and w[f'{b}_trend_reason'])
        if why:
            print(f'  no trend where -: {"; ".join(why)}')


def _track_cell(w: dict, band: str) -> str:
    """Return one band of a worst section: median (min-max, runs, trend), or - without one."""
    median = w[f'{band}_median_mm']
    if median is None:
        return f'{band.upper()} -'
    trend = w[f'{band}_trend_mm_per_month']
    return (f'{band.upper()} {median:.2f} ({w[f"{band}_min_mm"]:.2f}-{w[f"{band}_max_mm"]:.2f}'
            f', {w[f"{band}_runs"]} runs, trend '
            + (f'{trend:+.3f} ± {w[f"{band}_trend_se_mm_per_month"]:.3f})' if trend is not None
               else '-)'))
