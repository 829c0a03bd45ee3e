"""``ride-vibration demo``: both processes live, comfort printed, clean exit, no orphans."""

from __future__ import annotations

import json
import os
import signal
import subprocess

import pytest

from ros_testing import python_module, start_process, stop_process


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:
        with open(f'/proc/{pid}/stat') as handle:
            return handle.read().rsplit(')', 1)[1].split()[0] != 'Z'
    except FileNotFoundError:
        return False


@pytest.mark.parametrize('sig', [None, signal.SIGTERM], ids=['to-the-end', 'SIGTERM'])
def test_demo_runs_and_leaves_no_orphans(sig, tmp_path, ros_env):
    out = tmp_path / 'demo'
    demo = start_process(python_module('ride_vibration', 'demo', '--out', str(out),
                                       '--duration', '3'), ros_env)
    if sig is None:
        try:
            stdout, stderr = demo.communicate(timeout=90)
        except subprocess.TimeoutExpired:
            stop_process(demo, signal.SIGINT)
            raise
        assert demo.returncode == 0, stdout + stderr
    else:
        line = ''
        while 'center:' not in line:  # the first live comfort line
            line = demo.stdout.readline()
            assert line or demo.poll() is None, demo.stderr.read()
        code, stdout, stderr = stop_process(demo, sig, timeout=30)
        assert code == 130, stdout + stderr
        assert 'interrupted' in stdout
    assert 'Traceback' not in stderr
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['exit_codes'] == {'telemetry_sim': 0, 'ride_vibration_node': 0}
    assert not any(_alive(pid) for pid in summary['pids'].values())
    rows = (out / 'comfort.csv').read_text().splitlines()
    assert rows[0].startswith('time_s,point,Cc_z')
    if sig is None:
        assert summary['comfort_updates'] >= 3
        assert stdout.count('center:') >= 3 and 'rear:' in stdout
