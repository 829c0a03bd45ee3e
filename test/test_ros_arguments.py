"""
A bad ROS argument (``--params-file``, ``-p name:=``) is one line and exit 2, every executable.

rcl refuses them inside ``rclpy.init`` (or ``remove_ros_args``) with an RCLError and its own
log line; each executable answers with one line naming the argument instead of a traceback.
Each kind of bad argument reaches both paths (``rclpy.init`` in ``run_node``, and
``remove_ros_args`` in record and replay); all start at once, each refusing before it creates
any ROS entity.
"""

from __future__ import annotations

import pathlib

from ros_testing import python_module, start_process

EXECUTABLES = {
    'ride_vibration_node': ('ride_vibration.ros.node',),
    'telemetry_sim': ('ride_vibration.ros.telemetry_sim',),
    'track_server': ('ride_vibration.ros.track_server',),
    'record': ('ride_vibration.ros.recorder', '--out', '{tmp}/bag'),
    'replay': ('ride_vibration.ros.player', str(pathlib.Path(__file__).resolve().parents[1]
                                                / 'bags' / 'sample_session')),
}

#: (executable, case): every executable, every case, each case through both paths.
PAIRS = [('ride_vibration_node', 'params-file invalid'),
         ('ride_vibration_node', 'params-file missing'),
         ('telemetry_sim', 'params-file aliases'), ('track_server', 'empty override'),
         ('record', 'params-file missing'), ('record', 'empty override'),
         ('replay', 'params-file binary'), ('replay', 'params-file invalid')]


def _bad_arguments(tmp: pathlib.Path) -> dict[str, tuple[list[str], str]]:
    """Return name -> (ROS arguments, what the line must quote)."""
    (tmp / 'invalid.yaml').write_text('a: [\n')
    (tmp / 'aliases.yaml').write_text('a: &a [1, 2]\nb: [*a, *a, *a]\n')
    (tmp / 'binary.yaml').write_bytes(bytes(range(256)) * 8)
    files = {name: str(tmp / f'{name}.yaml') for name in ('invalid', 'aliases', 'binary')}
    files['missing'] = str(tmp / 'missing.yaml')
    cases = {f'params-file {name}': (['--params-file', path], path)
             for name, path in files.items()}
    cases['empty override'] = (['-p', 'track_file:='], 'track_file:=')
    return cases


def test_bad_ros_arguments_are_one_line_and_exit_2(ros_env, tmp_path):
    cases = _bad_arguments(tmp_path)
    procs = {}
    for exe, case in PAIRS:
        module, *args = EXECUTABLES[exe]
        ros_args, quoted = cases[case]
        args = [a.format(tmp=tmp_path / f'{exe}-{len(procs)}') for a in args]
        procs[exe, case] = quoted, start_process(
            python_module(module, *args, '--ros-args', *ros_args), ros_env)
    failures = []
    for (exe, case), (quoted, proc) in procs.items():
        out, err = proc.communicate(timeout=120)
        lines = err.strip().splitlines()
        if not (proc.returncode == 2 and len(lines) == 1 and lines[0].startswith(
                f'{exe}: error: ') and quoted in lines[0]):
            failures.append((exe, case, proc.returncode, err[-600:]))
    assert not failures, failures
    assert not list(tmp_path.glob('record-*/bag')), 'record created a bag before refusing'
