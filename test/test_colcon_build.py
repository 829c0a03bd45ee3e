"""
After ``colcon build`` the executables are found the way ``ros2 run`` finds them, and run.

The package is copied (without .venv, build outputs or tests) into ``src/`` of a temporary
workspace and built there with colcon from PyPI, so the working tree is never written to.
``ros2 run PKG EXE`` is ``ament_index_python.get_package_prefix(PKG)`` then the one
executable file ``<prefix>/lib/PKG/EXE``; the test resolves both executables so, starts them
with the installed parameter file, waits for the node's accelerations over DDS, and stops
them by signalling their process groups (``ros2 run`` would ignore a SIGINT to itself).
"""

from __future__ import annotations

import os
import pathlib
import shutil
import signal
import subprocess
import sys

import pytest

from node_testing import Probe
from ros_testing import REPO, start_process, stop_process

PACKAGE = 'ride_vibration'
EXECUTABLES = ('ride_vibration_node', 'telemetry_sim', 'track_server')
IGNORE = shutil.ignore_patterns('.venv', '.git', 'build', 'install', 'log', 'test',
                                '__pycache__', '*.egg-info', '.pytest_cache', 'demo_output')


@pytest.fixture
def workspace(tmp_path, ros_env):
    """Build the package with colcon into tmp_path; return the install prefix of it."""
    src = tmp_path / 'src' / PACKAGE
    shutil.copytree(REPO, src, ignore=IGNORE)
    colcon = pathlib.Path(sys.executable).with_name('colcon')
    result = subprocess.run(
        [str(colcon), '--log-base', str(tmp_path / 'log'), 'build', '--base-paths',
         str(tmp_path / 'src'), '--build-base', str(tmp_path / 'build'), '--install-base',
         str(tmp_path / 'install'), '--event-handlers', 'console_direct-'],
        cwd=tmp_path, env=ros_env, capture_output=True, text=True, timeout=180)
    assert result.returncode == 0, result.stdout + result.stderr
    assert '1 package finished' in result.stdout
    return tmp_path / 'install' / PACKAGE


def _sourced(env: dict[str, str], prefix: pathlib.Path) -> dict[str, str]:
    """``env`` as after sourcing the workspace's local_setup: the prefix first."""
    env = dict(env)
    site = prefix / 'lib' / f'python{sys.version_info[0]}.{sys.version_info[1]}' / \
        'site-packages'
    for key, path in (('AMENT_PREFIX_PATH', prefix), ('PYTHONPATH', site)):
        env[key] = os.pathsep.join(p for p in (str(path), env.get(key, '')) if p)
    return env


def _interrupt_group(proc: subprocess.Popen) -> tuple[int, str, str]:
    """SIGINT the process group once (as a terminal's Ctrl-C would); kill it if it hangs."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
    try:
        out, err = proc.communicate(timeout=15)
    except subprocess.TimeoutExpired:
        return stop_process(proc, signal.SIGKILL)
    return proc.returncode, out, err


def test_colcon_install_resolves_and_runs(workspace, ros_env, ros_context, monkeypatch):
    env = _sourced(ros_env, workspace)
    monkeypatch.setenv('AMENT_PREFIX_PATH', env['AMENT_PREFIX_PATH'])
    from ament_index_python.packages import get_package_prefix, get_package_share_directory
    prefix = pathlib.Path(get_package_prefix(PACKAGE))
    assert prefix == workspace
    executables = {}
    for name in EXECUTABLES:
        found = [p for p in (prefix / 'lib' / PACKAGE).iterdir()
                 if p.name == name and p.is_file() and os.access(p, os.X_OK)]
        assert len(found) == 1, name
        executables[name] = found[0]
    params_file = pathlib.Path(get_package_share_directory(PACKAGE)) / 'config' / \
        'ride_vibration.yaml'
    assert params_file.is_file()
    assert (params_file.parents[1] / 'launch' / 'ride_vibration.launch.py').is_file()
    # The installed code is the one that runs, not the working tree's.
    origin = subprocess.run([sys.executable, '-c', 'import ride_vibration.ros.node as m; '
                             'print(m.__file__)'], env=env, capture_output=True, text=True,
                            cwd=workspace, timeout=60)
    assert origin.stdout.strip().startswith(str(prefix)), origin.stdout + origin.stderr
    shebang = executables['ride_vibration_node'].read_text().splitlines()[0]
    assert shebang.startswith('#!') and 'python' in shebang

    node = start_process([str(executables['ride_vibration_node']), '--ros-args',
                          '--params-file', str(params_file)], env)
    sim = start_process([str(executables['telemetry_sim']), '--ros-args',
                         '-p', 'profile_preload:=0.2'], env)
    probe = Probe(ros_context)
    try:
        probe.subscribe_outputs()
        probe.wait_matched(timeout=40.0)
        probe.spin_until(lambda: len(probe.accel['center']) >= 20, 40.0, 'node output')
    finally:
        results = [_interrupt_group(proc) for proc in (sim, node)]
        probe.close()
    for code, _, err in results:
        assert code == 0, err
        assert 'Traceback' not in err
