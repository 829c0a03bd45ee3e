"""``ride-vibration demo``: the node and the telemetry simulator live, comfort printed as it goes.

Starts ``telemetry_sim`` (200 km/h, high-quality ORE track) and ``ride_vibration_node`` (with
``config/ride_vibration.yaml``) as separate processes on this machine only
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``), on ``ROS_DOMAIN_ID`` (if set to 10..99, else
one derived from the process id) with a temporary ``ROS_LOG_DIR`` unless one is set, listens
to ``ride_comfort`` and prints each point's comfort once a second. After ``--duration`` seconds
(or Ctrl-C / SIGTERM) it stops both processes (SIGINT, then SIGKILL of their process group if
they hang) and writes ``comfort.csv`` and ``summary.json`` to ``--out``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import time

from ride_vibration.cli.common import add_command, positive_float
from ride_vibration.errors import RideVibrationError

SPEED_KMH = 200.0
TRACK = 'ore-good'
POINTS = ('carbody_center', 'carbody_front', 'carbody_rear')
COLUMNS = ('time_s', 'point', 'Cc_z', 'N_MV_z', 'N_MV_z_partial', 'Sperling_Wz',
           'rms_weighted', 'en12299_class', 'warming_up')


def add_parser(subparsers) -> None:
    """Register ``demo``."""
    parser = add_command(subparsers, 'demo', run,
                         'run telemetry_sim and ride_vibration_node live and print comfort',
                         __doc__.split('\n\n')[1].replace('\n', ' '))
    parser.add_argument('--out', default='demo_output', help='output folder (default '
                        'demo_output)')
    parser.add_argument('--duration', type=positive_float, default=30.0,
                        help='seconds of live run after the first comfort message (default 30)')


class _StopFlag:
    """Record SIGINT/SIGTERM; the main loop then stops the children and returns.

    A flag, not an exception: nothing is raised inside rclpy's executor.
    """

    def __init__(self) -> None:
        self.signal: int | None = None

    def __call__(self, signum, frame) -> None:
        self.signal = signum


def _environment(log_dir: str) -> dict[str, str]:
    env = dict(os.environ)
    env.pop('_ROS_WHEELS_BOOTSTRAP_COMPLETE', None)
    env.pop('LD_LIBRARY_PATH', None)
    env.pop('ROS_LOCALHOST_ONLY', None)
    try:
        domain = int(env.get('ROS_DOMAIN_ID', ''))
    except ValueError:
        domain = -1
    if not 10 <= domain <= 99:
        domain = 10 + os.getpid() % 90
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_DOMAIN_ID=str(domain),
               PYTHONUNBUFFERED='1')
    env.setdefault('ROS_LOG_DIR', log_dir)
    return env


def _start(module: str, args: list[str], env: dict[str, str],
           log: pathlib.Path) -> subprocess.Popen:
    handle = open(log, 'w')
    proc = subprocess.Popen([sys.executable, '-m', module, *args], env=env, stdout=handle,
                            stderr=subprocess.STDOUT, start_new_session=True)
    handle.close()
    return proc


def _stop(proc: subprocess.Popen, timeout: float = 10.0) -> int:
    """SIGINT, wait; SIGKILL the process group if it hangs. Return the exit code."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        return -9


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
    return f't={t:5.1f} s | ' + ' | '.join(parts) + warm


def _num(text: str, digits: int) -> str:
    try:
        value = float(text)
    except ValueError:
        return '-'
    return '-' if math.isnan(value) else f'{value:.{digits}f}'


def run(args: argparse.Namespace) -> int:
    """Run the live demo; 0 when both processes ran and stopped cleanly."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray

    from ride_vibration.params import config_dir
    from ride_vibration.ros.conversions import STATUS_QOS, values_of

    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    params_file = config_dir() / 'ride_vibration.yaml'
    if not params_file.is_file():
        raise RideVibrationError(f'missing node parameter file {params_file}')
    temp = tempfile.TemporaryDirectory(prefix='ride_vibration_demo_')
    env = _environment(temp.name)
    for key in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID', 'ROS_LOG_DIR'):
        os.environ[key] = env[key]
    speed = SPEED_KMH / 3.6
    print(f'ride-vibration demo: {SPEED_KMH:g} km/h on {TRACK}, {args.duration:g} s, '
          f'ROS_DOMAIN_ID={env["ROS_DOMAIN_ID"]}, logs in {out}/', flush=True)
    stop = _StopFlag()
    previous = {sig: signal.signal(sig, stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    procs: dict[str, subprocess.Popen] = {}
    rows: list[dict[str, str]] = []
    codes: dict[str, int] = {}
    interrupted = False
    context = rclpy.Context()
    try:
        procs['ride_vibration_node'] = _start(
            'ride_vibration.ros.node', ['--ros-args', '--params-file', str(params_file)],
            env, out / 'ride_vibration_node.log')
        procs['telemetry_sim'] = _start(
            'ride_vibration.ros.telemetry_sim',
            ['--ros-args', '-p', f'speed:={speed}', '-p', f'track:={TRACK}',
             '-p', 'profile_form:=segments'], env, out / 'telemetry_sim.log')
        rclpy.init(context=context)
        listener = rclpy.create_node('ride_vibration_demo', context=context)
        inbox: list = []
        listener.create_subscription(DiagnosticArray, 'ride_comfort', inbox.append, STATUS_QOS)
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(listener)
        start = None
        deadline = time.monotonic() + 60.0
        while stop.signal is None:
            executor.spin_once(timeout_sec=0.1)
            for name, proc in procs.items():
                if proc.poll() is not None:
                    raise RideVibrationError(f'{name} exited early with code {proc.returncode}'
                                             f' (see {out / (name + ".log")})')
            while inbox:
                statuses = {s.hardware_id: values_of(s) for s in inbox.pop(0).status}
                if not all(point in statuses and statuses[point] for point in POINTS):
                    continue  # the model has not produced output yet
                start = start if start is not None else time.monotonic()
                t = time.monotonic() - start
                batch = [_row(t, point, statuses[point]) for point in POINTS]
                rows.extend(batch)
                print(_line(t, batch), flush=True)
            now = time.monotonic()
            if start is None and now > deadline:
                raise RideVibrationError('no comfort estimate within 60 s of the start')
            if start is not None and now - start >= args.duration:
                break
        interrupted = stop.signal is not None
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if interrupted:
            print('ride-vibration demo: interrupted, stopping', flush=True)
        for name in ('telemetry_sim', 'ride_vibration_node'):
            if name in procs:
                codes[name] = _stop(procs[name])
        rclpy.try_shutdown(context=context)
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        _write(out, rows, codes, {name: proc.pid for name, proc in procs.items()},
               args.duration)
        temp.cleanup()
    clean = all(code == 0 for code in codes.values())
    print(f'ride-vibration demo: {len(rows) // 3} comfort updates; exit codes '
          + ', '.join(f'{name} {code}' for name, code in codes.items())
          + f'; wrote {out}/comfort.csv and {out}/summary.json', flush=True)
    if interrupted:
        return 130
    return 0 if clean and rows else 1


def _write(out: pathlib.Path, rows: list[dict[str, str]], codes: dict[str, int],
           pids: dict[str, int], duration: float) -> None:
    with open(out / 'comfort.csv', 'w', newline='') as handle:
        writer = csv.DictWriter(handle, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    final = {}
    for row in rows[-3:]:
        final[row['point']] = {key: row[key] for key in COLUMNS if key != 'point'}
    summary = {'speed_kmh': SPEED_KMH, 'track': TRACK, 'duration_s': duration,
               'comfort_updates': len(rows) // 3, 'final': final, 'exit_codes': codes,
               'pids': pids}
    (out / 'summary.json').write_text(json.dumps(summary, indent=1) + '\n')
