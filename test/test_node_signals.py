"""
SIGINT and SIGTERM stop every executable cleanly: exit 0, no traceback, within 2 s.

The first two run ride_vibration_node and telemetry_sim together until the node publishes
accelerations (so each is inside its spin, with timers and traffic in flight), then the
signal goes to each process; the last runs the stops bench's racing patterns once, every
executable's cycle of a pattern at once.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import pytest

from node_testing import Probe
from ros_testing import python_module, start_process, stop_process


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_signal_stops_both_cleanly(sig, ros_env, ros_context):
    node = start_process(python_module('ride_vibration.ros.node'), ros_env)
    sim = start_process(python_module(
        'ride_vibration.ros.telemetry_sim', '--ros-args', '-p', 'profile_form:=samples',
        '-p', 'profile_preload:=0.2'), ros_env)
    probe = Probe(ros_context)
    try:
        probe.subscribe_outputs()
        probe.wait_matched(timeout=40.0)
        probe.spin_until(lambda: len(probe.accel['center']) >= 50, 40.0, 'node output')
        assert node.poll() is None and sim.poll() is None
    finally:
        sim_code, sim_out, sim_err = stop_process(sim, sig)
        node_code, _, node_err = stop_process(node, sig)
        probe.close()
    assert node_code == 0, node_err
    assert sim_code == 0, sim_err
    for err in (node_err, sim_err):
        assert 'Traceback' not in err and 'Error' not in err, err
    sent = json.loads(sim_out.strip().splitlines()[-1])['telemetry_sim_sent']
    assert sent['speed'] > 0 and sent['profile_samples'] > 0


def test_every_executable_survives_repeated_and_racing_signals(tmp_path, ros_env):
    """
    One cycle of the patterns that killed processes: in start-up, racing, under launch.

    Each pattern's six cycles run at once (each executable in its own namespace). The bench
    takes its own domains; ``ros_env`` puts the test in the process tier.
    """
    from ride_vibration.bench.stops import bench_stops

    figures = bench_stops(cycles=1, patterns=('startup_twice', 'sigint_sigterm',
                                              'launch_ctrl_c'), keep=tmp_path, together=True)
    unclean = {k: v for k, v in figures.items()
               if k.startswith('stops_') and isinstance(v, str) and v != 'clean=1'
               and k != 'stops_logs'}
    assert figures['stops_unclean'] == 0 and not unclean, (
        unclean, {p.name: p.read_text()[-2000:] for p in tmp_path.glob('*-*-*.log')})


@pytest.mark.parametrize('script, module, user, expected', [
    ('ride_vibration_node', 'ride_vibration.ros', None, '1'),
    ('ride_vibration_node', 'ride_vibration.ros', '3', '3'),
    ('ride-vibration', 'ride_vibration.cli', None, '1'),
    ('my_analysis', 'ride_vibration.cli', None, 'unset')])
def test_executables_run_one_blas_thread_unless_told(tmp_path, script, module, user, expected):
    """An executable's idle BLAS threads would spin beside other processes: one thread."""
    path = tmp_path / script
    path.write_text(f'import os\nimport {module}\n'
                    'print(os.environ.get("OPENBLAS_NUM_THREADS", "unset"))\n')
    env = {k: v for k, v in os.environ.items() if k != 'OPENBLAS_NUM_THREADS'}
    if user is not None:
        env['OPENBLAS_NUM_THREADS'] = user
    result = subprocess.run([sys.executable, str(path)], env=env, capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == [expected]


@pytest.mark.parametrize('script, ends', [('ride_vibration_node', True), ('my_tool', False)])
def test_an_executable_ends_once_main_returns(tmp_path, script, ends):
    """
    In its own process a returned main ends it: exit code, output and atexit handlers kept.

    Without the interpreter's teardown: an object freed only by it says nothing. Anywhere
    else (here a script of the user's) the decorated main only returns.
    """
    path = tmp_path / script
    path.write_text(
        'import atexit, sys\n'
        'import ride_vibration.ros\n'
        'from ride_vibration.executable import ends_process\n'
        'class Freed:\n'
        '    def __del__(self):\n'
        '        sys.stdout.write("torn down ")\n'
        'kept = Freed()\n'
        'atexit.register(lambda: sys.stdout.write("atexit ran "))\n'
        '@ends_process("ride_vibration_node")\n'
        'def main():\n'
        '    sys.stdout.write("unflushed ")\n'
        '    return 3\n'
        'sys.exit(main())\n')
    result = subprocess.run([sys.executable, str(path)], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 3, result.stderr
    assert result.stdout.split() == (['unflushed', 'atexit', 'ran'] if ends else
                                     ['unflushed', 'atexit', 'ran', 'torn', 'down'])
