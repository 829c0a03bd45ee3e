"""
``fleet`` checks its inputs before it starts a Dask cluster: one line, exit 2, in well under 1 s.

A cluster of one worker takes 5-15 s to start on this machine and prints a progress line; an
input refused after it would show as a slow case with more than one line on stderr. The
threshold (1.5 s, in-process) sits far below a cluster start and above the checks' cost.
"""

from __future__ import annotations

import contextlib
import io
import os
import time

import pytest

from ride_vibration.analysis.fleet_paths import check_bags
from ride_vibration.cli import main
from ride_vibration.errors import RideVibrationError

#: Seconds a refused fleet run may take: well below the start of a one-worker cluster.
REFUSED_WITHIN_S = 1.5


@pytest.fixture()
def paths(tmp_path) -> dict:
    """Return a bag-like folder (one .mcap in it) and inputs that are no bag at all."""
    bag = tmp_path / 'bag'
    bag.mkdir()
    (bag / 'bag_0.mcap').write_bytes(b'')  # a bag by its name: its row says why it fails
    (tmp_path / 'folder').mkdir()
    os.mkfifo(tmp_path / 'fifo.mcap')
    (tmp_path / 'binary').write_bytes(bytes(range(256)) * 16)
    (tmp_path / 'empty').write_text('')
    (tmp_path / 'vehicle.yaml').write_text('car_body: [1, 2\n')
    return {name: str(tmp_path / name) for name in
            ('bag', 'folder', 'fifo.mcap', 'binary', 'empty', 'vehicle.yaml')} | {
                'root': tmp_path}


def _refused(argv: list[str]) -> str:
    """Run ``fleet argv`` in-process; assert exit 2, one line, fast; return the line."""
    err = io.StringIO()
    start = time.monotonic()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        try:
            code = main(['fleet', *argv, '--workers', '1'])
        except SystemExit as exc:
            code = exc.code
    elapsed = time.monotonic() - start
    lines = err.getvalue().strip().splitlines()
    assert code == 2 and len(lines) == 1, (code, err.getvalue())
    assert not lines[0].startswith('fleet:'), lines  # no progress line: no cluster started
    assert elapsed < REFUSED_WITHIN_S, (argv, elapsed)
    return lines[0]


@pytest.mark.parametrize('name', ['folder', 'fifo.mcap', 'binary', 'empty', 'missing'])
def test_no_bag_among_the_inputs_is_refused_before_a_cluster(paths, name):
    out = paths['root'] / 'out'
    line = _refused([str(paths['root'] / name), '--out', str(out)])
    assert name in line and ('not a bag' in line or 'no such file' in line), line
    assert not out.exists()


def test_bad_config_and_out_are_refused_before_a_cluster(paths):
    out = str(paths['root'] / 'out')
    assert 'not valid YAML' in _refused([paths['bag'], '--out', out,
                                         '--config', paths['vehicle.yaml']])
    assert 'not a regular file' in _refused([paths['bag'], '--out', out,
                                             '--config', paths['fifo.mcap']])
    line = _refused([paths['bag'], '--out', os.path.join(paths['empty'], 'out')])
    assert '--out' in line and 'cannot create' in line, line


@pytest.mark.parametrize('option, value, bound', [
    ('--group-by', '', 'custom_data key'),
    ('--group-by', 'a\nb', 'printable'),
    ('--drift-ratio', '1e300', 'within 1-100'),
    ('--drift-ratio', '1', 'must be > 1'),
    ('--section-m', '1e300', 'within 1-1e+07 m'),
    ('--min-runs', '1e19', 'within 1-100000'),
    ('--worst', '1e6', 'within 1-10000'),
    ('--scheduler', '', 'must name a scheduler'),
])
def test_option_outside_its_bound_names_the_bound(paths, option, value, bound):
    line = _refused([paths['bag'], '--out', str(paths['root'] / 'out'), option, value])
    assert option in line and bound in line, line


def test_a_path_that_is_no_bag_beside_a_bag_keeps_its_row(paths):
    check_bags([paths['bag'], paths['folder'], paths['binary']])  # the run goes on
    with pytest.raises(RideVibrationError, match='and 2 more paths'):
        check_bags([paths['folder'], paths['binary'], paths['fifo.mcap']])
