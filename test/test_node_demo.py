"""``ride-vibration demo``: three processes live, comfort printed, the bag analysed, no orphans."""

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
                                       '--duration', '6'), ros_env)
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
        assert code == 0, stdout + stderr  # a stop the user asked for is a clean end
        assert 'interrupted' in stdout
    assert 'Traceback' not in stderr
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['exit_codes'] == {'telemetry_sim': 0, 'ride_vibration_node': 0,
                                     'record': 0}
    assert not any(_alive(pid) for pid in summary['pids'].values())
    rows = (out / 'comfort.csv').read_text().splitlines()
    assert rows[0].startswith('time_s,point,Cc_z')
    # The recorder was stopped cleanly either way: its bag is closed (metadata.yaml).
    bag = out / 'session_bag'
    assert summary['session_bag'] == str(bag)
    assert (bag / 'metadata.yaml').is_file() and list(bag.glob('*.mcap'))
    if sig is None:
        assert summary['comfort_updates'] >= 6
        assert stdout.count('center:') >= 6 and 'rear:' in stdout
        analysis = out / 'analysis'
        report = json.loads((analysis / 'summary.json').read_text())
        # Each printed update is a ride_comfort message published after the model caught up
        # with its time, the messages at least 1 s apart, the first after the model started:
        # the bag holds at least (updates - 1) s of output, less one 5-ms sample (the run
        # goes on --duration s from the first update, but the node's last tick before its
        # stop can come late on a loaded machine: 1201 samples, 6.000 s, were seen once).
        assert report['duration_s'] >= summary['comfort_updates'] - 1 - 0.005
        assert report['speed']['mean_kmh'] == pytest.approx(200)
        for point in ('center', 'front', 'rear'):
            comfort = report['points'][point]['comfort']
            assert comfort['weighted_rms_mps2'] > 0 and comfort['sperling_wz'] > 0
            png = analysis / f'psd_{point}.png'
            assert png.stat().st_size > 1000 and str(png) in stdout
            line = next(x for x in stdout.splitlines() if x.strip().startswith(f'{point}: Cc_z'))
            assert 'weighted rms 0.' in line and 'Sperling Wz' in line, line
        assert str(analysis / 'comfort.png') in stdout
        assert summary['analysis']['summary.json'] == str(analysis / 'summary.json')
    else:
        assert 'analysis skipped' in stdout and not (out / 'analysis').exists()
        assert summary['analysis'] is None
