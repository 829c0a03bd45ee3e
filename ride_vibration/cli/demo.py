"""
``ride-vibration demo``: a live session recorded, then analysed offline.

Starts ``ride_vibration_node`` (with ``config/ride_vibration.yaml``), ``record`` (the node's
inputs and outputs, into ``--out``/session_bag) and ``telemetry_sim`` (200 km/h,
high-quality ORE track) as separate processes on this machine only
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``), on ``ROS_DOMAIN_ID`` (if set to 10..99 and
free, else a free one: ``processes.ros_domain``) with a temporary ``ROS_LOG_DIR`` unless one
is set, listens
to ``ride_comfort`` and prints each point's comfort once a second. After ``--duration``
seconds it stops the three (SIGINT to each process group, the recorder last so that it
closes its bag on the last outputs; SIGKILL if one hangs), analyses the bag as ``analyze``
does into ``--out``/analysis (Welch PSD against eq 45, comfort, plots) and prints each
point's comfort summary and the plots. ``comfort.csv`` and ``summary.json`` in ``--out`` hold
the live comfort and the run's record. ``--scenario worn-damper`` adds the carbody IMUs of a
true vehicle whose rear secondary damper is worn (ζ_c halved, 0.06 instead of 0.12) and
prints the node's ``suspension_health`` on each line and at the end. Ctrl-C / SIGTERM
stops the processes (the bag is still closed) and skips the analysis.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import math
import os
import pathlib
import shutil
import subprocess
import tempfile
import time
from typing import TYPE_CHECKING, Iterator

from ride_vibration import strict_json, topics
from ride_vibration.cli.common import add_command, bounded_float
from ride_vibration.limits import LIVE_SECONDS, Demand
from ride_vibration.errors import RideVibrationError
from ride_vibration.output_file import open_output, write_output_text
from ride_vibration.stopping import STOP
from ride_vibration.processes import (python_module, requested_domain, ros_domain,
                                      ros_environment, start_process, stop_process)

if TYPE_CHECKING:  # the analysis is imported when the demo analyses, not at its start
    from ride_vibration.analysis.report_summary import ComfortSummary

SPEED_KMH = 200.0
TRACK = 'ore-good'
#: Frame ids of the points, the hardware ids of their ride_comfort statuses.
POINT_FRAMES = tuple(topics.FRAMES.values())
#: Children, in the order they are stopped (the recorder last: it closes the bag on the
#: node's last outputs, and stops draining once nothing comes any more).
CHILDREN = (topics.NODE_NAME, topics.SIM_NODE_NAME, 'record')
#: Seconds a child may take to exit after SIGINT (the recorder drains for up to 10 s).
STOP_TIMEOUT_S = {topics.NODE_NAME: 10.0, topics.SIM_NODE_NAME: 10.0, 'record': 20.0}
#: Seconds of profile segments (every 0.5 s, each from behind the rear axle) before the
#: train moves: on a busy machine the node's best-effort reader can match telemetry_sim's
#: writer a second or two after the recorder's, and would miss the first segments.
PROFILE_PRELOAD_S = 3.0
BAG_NAME = 'session_bag'
ANALYSIS_NAME = 'analysis'
#: comfort.csv: time, point, then every ride_comfort key of the contract.
COLUMNS = ('time_s', 'point', *(key for _, key in topics.COMFORT_FIELDS))


#: scenario -> (telemetry_sim parameters, node parameters). worn-damper: the true vehicle's
#: rear secondary damping halved, IMUs at 200 Hz; the health monitor observes 20 s (not 60)
#: and holds 5 s so that the alarm comes within a short demo.
SCENARIOS = {'nominal': ((), ()),
             'worn-damper': (('imu_rate:=200', 'true_zeta_c_rear:=0.06'),
                             ('health_min_observation:=20.0', 'health_window:=20.0',
                              'health_hold:=5.0'))}


def add_parser(subparsers) -> None:
    """Register ``demo``."""
    parser = add_command(subparsers, 'demo', run,
                         'run the node live, record the session, analyse it',
                         __doc__.split('\n\n')[1].replace('\n', ' '),
                         demands=lambda args: [Demand(LIVE_SECONDS, args.duration, '--duration')])
    parser.add_argument('--out', default='demo_output', help='output folder (default '
                        'demo_output)')
    parser.add_argument('--duration', type=bounded_float(1.0, math.inf, 's'), default=30.0,
                        help='seconds of live run after the first comfort message (default 30)')
    parser.add_argument('--scenario', choices=tuple(SCENARIOS), default='nominal',
                        help='nominal: no IMUs; worn-damper: IMUs of a vehicle with the rear '
                        'secondary damping halved, and the suspension_health alarm (give '
                        '--duration 60)')


def _fresh_bag_path(out: pathlib.Path) -> pathlib.Path:
    """Return ``out``/session_bag, removing an earlier demo's bag there (nothing else)."""
    bag = out / BAG_NAME
    if bag.is_dir():
        names = [p.name for p in bag.iterdir()]
        if not all(n == 'metadata.yaml' or n.endswith('.mcap') for n in names):
            raise RideVibrationError(f'{bag} exists and is not a bag: remove it or choose '
                                     'another --out')
        shutil.rmtree(bag)
    elif bag.exists():
        raise RideVibrationError(f'{bag} exists and is not a bag directory')
    return bag


def _row(t: float, name: str, values: dict[str, str]) -> dict[str, str]:
    row = {key: values.get(key, '') for key in COLUMNS}
    row.update(time_s=f'{t:.1f}', point=name)
    return row


def _line(t: float, rows: list[dict[str, str]]) -> str:
    parts = []
    for row in rows:
        point = row['point'].replace('carbody_', '')
        nmv = row['N_MV_z'] if row['N_MV_z'] not in ('', 'none') else row['N_MV_z_partial']
        partial = '' if row['N_MV_z'] not in ('', 'none') else '~'
        parts.append(f'{point:>6}: Cc_z {_num(row["Cc_z"], 3)} m/s2  N_MV,z {partial}'
                     f'{_num(nmv, 2)}  Wz {_num(row["Sperling_Wz"], 2)}  '
                     f'{row["en12299_class"] or "-"}')
    warm = '  (warming up)' if any(row['warming_up'] == 'true' for row in rows) else ''
    covered = min((_fraction(row['covered_fraction']) for row in rows), default=1.0)
    if covered < 1.0:  # the window holds samples predicted without profile
        withheld = all(_num(row['Cc_z'], 3) == '-' for row in rows)
        warm += (f'  NO TRACK PROFILE under an axle for {100 * (1 - covered):.0f} % of the '
                 'window: comfort ' + ('withheld' if withheld
                                       else 'of the covered stretch since the gap only'))
    return f't={t:5.1f} s | ' + ' | '.join(parts) + warm


def _fraction(text: str) -> float:
    """Return a covered_fraction value (1 when the node does not send one)."""
    try:
        return float(text)
    except ValueError:
        return 1.0


def _num(text: str, digits: int) -> str:
    try:
        value = float(text)
    except ValueError:
        return '-'
    return '-' if math.isnan(value) else f'{value:.{digits}f}'


def run(args: argparse.Namespace) -> int:
    """Run the live demo, then the analysis; 0 when all went through and stopped cleanly."""
    STOP.running()  # a stop request ends the live part; the children are stopped in order
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    bag = _fresh_bag_path(out)
    params_file = _node_params_file()
    with _ros_environment() as env:
        print(f'ride-vibration demo: {SPEED_KMH:g} km/h on {TRACK}, {args.duration:g} s, '
              f'scenario {args.scenario}, ROS_DOMAIN_ID={env["ROS_DOMAIN_ID"]}, logs in '
              f'{out}/', flush=True)
        live = _Live(out, env, args.scenario)
        try:
            interrupted = live.run(params_file, bag, args.duration)
        finally:
            live.stop_children()
            _write(out, live.rows, live.codes, live.pids, args.duration, bag, None,
                   live.health_summary())
    rows, codes = live.rows, live.codes
    if live.health is not None:
        print(f'ride-vibration demo: suspension_health {live.health_text()}', flush=True)
    print(f'ride-vibration demo: {len(rows) // 3} comfort updates; exit codes '
          + ', '.join(f'{name} {code}' for name, code in codes.items())
          + f'; wrote {out}/comfort.csv, {out}/summary.json and the bag {bag}', flush=True)
    if interrupted:
        print('ride-vibration demo: analysis skipped (interrupted)', flush=True)
        return 0
    if not (rows and all(code == 0 for code in codes.values())):
        return 1
    files = _analyse(bag, out / ANALYSIS_NAME)
    _write(out, rows, codes, live.pids, args.duration, bag, files, live.health_summary())
    return 0


def _node_params_file() -> pathlib.Path:
    """Return the packaged params file of the node (config/ride_vibration.yaml)."""
    from ride_vibration.params import config_dir
    params_file = config_dir() / 'ride_vibration.yaml'
    if not params_file.is_file():
        raise RideVibrationError(f'missing node parameter file {params_file}')
    return params_file


@contextlib.contextmanager
def _ros_environment() -> Iterator[dict[str, str]]:
    """Hold a free ROS domain and a log folder; set them here and for the children."""
    with tempfile.TemporaryDirectory(prefix='ride_vibration_demo_') as temp, \
            ros_domain(requested_domain()) as domain:
        env = ros_environment(domain, os.environ.get('ROS_LOG_DIR') or temp)
        for key in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID', 'ROS_LOG_DIR'):
            os.environ[key] = env[key]
        yield env


class _Live:
    """The live part: the children, a ride_comfort listener, the comfort rows printed."""

    def __init__(self, out: pathlib.Path, env: dict[str, str],
                 scenario: str = 'nominal') -> None:
        self.out, self.env = out, env
        sim, node = SCENARIOS[scenario]
        self.scenario_params = {topics.SIM_NODE_NAME: sim, topics.NODE_NAME: node}
        self.health = None  # the latest suspension_health DiagnosticStatus
        self.procs: dict[str, subprocess.Popen] = {}
        self.rows: list[dict[str, str]] = []
        self.codes: dict[str, int] = {}

    @property
    def pids(self) -> dict[str, int]:
        """Return the children's process ids."""
        return {name: proc.pid for name, proc in self.procs.items()}

    def run(self, params_file: pathlib.Path, bag: pathlib.Path, duration: float) -> bool:
        """Start the children, print comfort for ``duration`` s; return if interrupted."""
        import rclpy
        context = rclpy.Context()
        try:
            self._start(topics.NODE_NAME, 'ride_vibration.ros.node', '--ros-args',
                        '--params-file', str(params_file))
            self._start('record', 'ride_vibration.ros.recorder', '--out', str(bag))
            rclpy.init(context=context)
            self._listen(context)
            self._wait_for_recorder()
            if not STOP:
                self._start(topics.SIM_NODE_NAME, 'ride_vibration.ros.telemetry_sim',
                            '--ros-args', '-p', f'speed:={SPEED_KMH / 3.6}',
                            '-p', f'track:={TRACK}', '-p', 'profile_form:=segments',
                            '-p', f'profile_preload:={PROFILE_PRELOAD_S}')
            self._print_comfort(duration)
            interrupted = bool(STOP)
        finally:
            rclpy.try_shutdown(context=context)
        if interrupted:
            print('ride-vibration demo: interrupted, stopping', flush=True)
        return interrupted

    def _start(self, name: str, module: str, *args: str) -> None:
        extra = self.scenario_params.get(name, ())
        args = (*args, *(arg for value in extra for arg in ('-p', value)))
        self.procs[name] = start_process(python_module(module, *args), self.env,
                                         self.out / f'{name}.log')

    def _listen(self, context) -> None:
        """Subscribe to ride_comfort on a node of this process."""
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray

        from ride_vibration.ros.conversions import STATUS_QOS
        self.listener = rclpy.create_node('ride_vibration_demo', context=context)
        self.inbox: list = []
        self.listener.create_subscription(
            DiagnosticArray, topics.ros_name(topics.RIDE_COMFORT), self.inbox.append,
            STATUS_QOS)
        self.listener.create_subscription(
            DiagnosticArray, topics.ros_name(topics.SUSPENSION_HEALTH), self._on_health,
            STATUS_QOS)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=context)
        self.executor.add_node(self.listener)

    def _on_health(self, msg) -> None:
        self.health = msg.status[0] if msg.status else self.health

    def health_text(self) -> str:
        """Return the latest suspension_health as 'LEVEL: message' (levels of DiagnosticStatus)."""
        from ride_vibration.ros.conversions import level_of
        names = {topics.OK: 'OK', topics.WARN: 'WARN', topics.ERROR: 'ERROR',
                 topics.STALE: 'STALE'}
        return f'{names.get(level_of(self.health), "?")}: {self.health.message}'

    def health_summary(self) -> dict | None:
        """Return the latest suspension_health for summary.json (None without IMUs)."""
        if self.health is None:
            return None
        from ride_vibration.ros.conversions import level_of, values_of
        return {'level': level_of(self.health), 'message': self.health.message,
                'values': values_of(self.health)}

    def _spin(self) -> None:
        """Take what came for 0.1 s; raise if a child has exited early."""
        self.executor.spin_once(timeout_sec=0.1)
        for name, proc in self.procs.items():
            if proc.poll() is not None:
                raise RideVibrationError(f'{name} exited early with code {proc.returncode} '
                                         f'(see {self.out / (name + ".log")})')

    def _wait_for_recorder(self) -> None:
        """
        Wait until the recorder subscribes to the node's outputs and the node to its inputs.

        Then the recorder also finds telemetry_sim's topics as they appear, so the bag holds
        the whole session, and the node's subscriptions are in the graph before
        telemetry_sim looks for its subscribers (else the first, best-effort profile segment
        may reach only the recorder, and the node start without profile).
        """
        deadline = time.monotonic() + 60.0
        listener = self.listener
        while not STOP and not (
                listener.count_subscribers(topics.ACCEL['center'])
                and listener.count_subscribers(topics.SPEED)
                and listener.count_subscribers(topics.PROFILE_SEGMENTS)):
            self._spin()
            if time.monotonic() > deadline:
                raise RideVibrationError('record and the node did not subscribe within 60 s')

    def _print_comfort(self, duration: float) -> None:
        """Print and keep each ride_comfort update, for ``duration`` s from the first one."""
        from ride_vibration.ros.conversions import values_of
        start = None
        deadline = time.monotonic() + 60.0
        while not STOP:
            self._spin()
            while self.inbox:
                statuses = {s.hardware_id: values_of(s) for s in self.inbox.pop(0).status}
                if not all(point in statuses and statuses[point] for point in POINT_FRAMES):
                    continue  # the model has not produced output yet
                start = start if start is not None else time.monotonic()
                t = time.monotonic() - start
                batch = [_row(t, point, statuses[point]) for point in POINT_FRAMES]
                self.rows.extend(batch)
                health = '' if self.health is None else f' | health {self.health_text()}'
                print(_line(t, batch) + health, flush=True)
            now = time.monotonic()
            if start is None and now > deadline:
                raise RideVibrationError('no comfort estimate within 60 s of the start')
            if start is not None and now - start >= duration:
                return

    def stop_children(self) -> None:
        """Stop the children in CHILDREN's order (the recorder last: it closes the bag)."""
        for name in CHILDREN:
            if name in self.procs:
                self.codes[name] = stop_process(self.procs[name],
                                                timeout=STOP_TIMEOUT_S[name])[0]


def _analyse(bag: pathlib.Path, where: pathlib.Path) -> dict[str, str]:
    """Analyse the recorded bag as ``analyze`` does; print the comfort and the plots."""
    from ride_vibration.analysis.report import analyze_bag
    from ride_vibration.analysis.report_files import write_outputs

    print(f'ride-vibration demo: analysing {bag} into {where}/', flush=True)
    analysis = analyze_bag(str(bag))
    files = write_outputs(analysis, where)
    centre = analysis.points['center'].comfort
    weighting = centre.weighting if centre else '-'
    print(f'{bag}: {analysis.duration_s:.1f} s of model output at '
          f'{analysis.outputs.rate_hz:g} Hz, speed {analysis.speed.mean_kmh:.1f} km/h; comfort '
          f'({weighting}):')
    for point, result in analysis.points.items():
        print(f'  {point:>6}: {_comfort_text(result.comfort)}, band rms '
              f'{result.band_rms_measured_mps2:.4f} m/s2 ({_signed_db(result.band_rms_db)} vs '
              'eq 45)')
    for warning in analysis.warnings:
        print(f'  note: {warning}')
    print('plots:')
    for name, path in files.items():
        if name.endswith('.png'):
            print(f'  {path}')
    print(f'tables: {where}/ (summary.json, psd.csv, third_octave.csv, comfort.csv, '
          'comfort_blocks.csv)', flush=True)
    return files


def _comfort_text(c: ComfortSummary | None) -> str:
    """Return a point's comfort indices as the demo prints them ('-' where there is none)."""
    def num(value: float | None, digits: int) -> str:
        return _num(str(value), digits)
    if c is None:
        return 'Cc_z mean - max - m/s2, N_MV,z ~- (-), Sperling Wz - (-), weighted rms - m/s2'
    last = f'{c.n_mv_z[-1]:.2f}' if c.n_mv_z else f'~{num(c.n_mv_z_partial, 2)}'
    return (f'Cc_z mean {num(c.cc_z_mean_mps2, 3)} max {num(c.cc_z_max_mps2, 3)} m/s2, '
            f'N_MV,z {last} ({c.en12299_class or "-"}), Sperling Wz {num(c.sperling_wz, 2)} '
            f'({c.sperling_class or "-"}), weighted rms {num(c.weighted_rms_mps2, 3)} m/s2')


def _signed_db(value: float | None) -> str:
    if value is None or not math.isfinite(value):
        return '- dB'
    return f'{value:+.2f} dB'


def _write(out: pathlib.Path, rows: list[dict[str, str]], codes: dict[str, int],
           pids: dict[str, int], duration: float, bag: pathlib.Path,
           analysis: dict[str, str] | None, health: dict | None = None) -> None:
    with open_output(out / 'comfort.csv', newline='') as handle:
        writer = csv.DictWriter(handle, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    final = {}
    for row in rows[-3:]:
        final[row['point']] = {key: row[key] for key in COLUMNS if key != 'point'}
    summary = {'speed_kmh': SPEED_KMH, 'track': TRACK, 'duration_s': duration,
               'comfort_updates': len(rows) // 3, 'final': final, 'exit_codes': codes,
               'pids': pids, 'session_bag': str(bag), 'analysis': analysis,
               'suspension_health': health}
    write_output_text(out / 'summary.json', strict_json.dumps(summary) + '\n')
