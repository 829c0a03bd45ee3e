"""
``ride-vibration bench --only train`` on a one-coach train: its figures hang together.

Behaviour only, no timing: the run ends with exit 0 and every process it started exited 0,
the figures of the coach are all there, the recorder holds no more than was sent and the
probe saw the node's outputs. A bad ``--coaches`` is one line and exit 2.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from ride_vibration.bench.train import ROW
from ride_vibration.cli import main

#: Wall-clock bound of the one-coach run: the node's start on a loaded machine is most of it.
RUN_TIMEOUT_S = 300


def test_one_coach_figures_are_consistent(ros_env):
    """One coach for 3 s: every figure present, received <= sent, every process exited 0."""
    done = subprocess.run(
        [sys.executable, '-m', 'ride_vibration', 'bench', '--only', 'train', '--coaches', '1',
         '--seconds', '3', '--json'], env=ros_env, capture_output=True, text=True,
        timeout=RUN_TIMEOUT_S)
    assert done.returncode == 0, done.stderr[-3000:]
    figures = json.loads(done.stdout)
    lines = [line.split() for line in done.stderr.splitlines()]
    assert list(ROW) in lines, done.stderr[-3000:]
    # One row, for the one coach (a process's log may be quoted around it).
    rows = [cells for cells in lines if len(cells) == len(ROW) and cells[0].isdigit()]
    assert [cells[0] for cells in rows] == ['1']
    for key in ROW[1:]:
        assert f'train_N1_{key}' in figures, key
    assert len(figures['train_N1_node_cpu_percent']) == 1
    # Exit 0 on SIGINT; a traceback after it (``unclean_exits``) is a figure, not asserted:
    # the node's multiprocessing resource tracker sometimes prints one (docs/performance.md).
    assert figures['train_N1_nonzero_exits'] == 0, figures['train_N1_unclean']
    assert figures['train_N1_unclean_exits'] >= figures['train_N1_nonzero_exits']
    sent = figures['train_N1_recorder_inputs_sent']
    received = figures['train_N1_recorder_inputs_received']
    # Speed at 50 Hz and IMUs at 200 Hz over at least the 3 s window.
    assert sent >= 3 * (50 + 3 * 200)
    assert 0 < received <= sent
    assert figures['train_N1_recorder_lost'] == sent - received
    assert (figures['train_N1_recorder_lost_on'] == 'none') == (received == sent)
    # Three points of each centre sample the probe received. How many arrive in the 3-s
    # wall-clock window depends on the node's share of the cores (a rate is a bench figure):
    # the behaviour is that outputs arrived, three points each.
    probed = figures['train_N1_recorder_outputs_probed']
    assert probed % 3 == 0 and probed >= 3
    assert 0 <= figures['train_N1_recorder_outputs_missing'] <= probed
    assert figures['train_N1_lag_p99_ms'] >= figures['train_N1_lag_median_ms']
    assert figures['train_N1_gap_max_ms'] > 0


def test_bad_coach_count_is_one_line(capsys, monkeypatch):
    """--coaches 0 (or a word) is refused before anything starts: one line, exit 2."""
    def no_process(*args, **kwargs):
        raise AssertionError(f'a process started: {args}')
    monkeypatch.setattr(subprocess, 'Popen', no_process)
    for value in ('0', 'two', '1,17'):
        with pytest.raises(SystemExit) as refused:
            main(['bench', '--only', 'train', '--coaches', value])
        assert refused.value.code == 2, value
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1, err
        assert '--coaches' in err
