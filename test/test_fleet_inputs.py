"""
``fleet`` checks its inputs before it starts a Dask cluster: one line, exit 2, in well under 1 s.

A cluster of one worker takes 5-15 s to start on this machine and prints a progress line; an
input refused after it would show as a slow case with more than one line on stderr. The
threshold (1.5 s, in-process) sits far below a cluster start and above the checks' cost.
The folders (deep, wide, looped, a stray .mcap, brackets meant literally) and the
``--scheduler`` (other schemes; TCP peers on 127.0.0.1 that stay silent, answer junk or
close) are refused the same way, a peer within ``--timeout`` and a few seconds.
"""

from __future__ import annotations

import contextlib
import io
import os
import pathlib
import resource
import shutil
import socket
import struct
import subprocess
import sys
import threading
import time

import pytest

import ride_vibration.analysis.fleet  # noqa: F401 (Dask imported once, not in a timing)
from ride_vibration.analysis import fleet_paths
from ride_vibration.analysis.fleet_paths import check_bags, find_bags
from ride_vibration.cli import build_parser, main
from ride_vibration.errors import LimitError, RideVibrationError
from ride_vibration.limits import FOLDER_DEPTH, FOLDERS, Limit
from ride_vibration.processes import python_module

#: Seconds a refused fleet run may take: well below the start of a one-worker cluster.
REFUSED_WITHIN_S = 1.5
#: Folder levels of the deepest tree: past Python's recursion limit (1000), as reported.
DEEP = 1100


@pytest.fixture(scope='module', autouse=True)
def _subcommands_imported() -> None:
    """Import every subcommand's module once, outside the timings (the first main() would)."""
    build_parser()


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


def _refused(argv: list[str], within: float = REFUSED_WITHIN_S) -> str:
    """Run ``fleet argv`` in-process; assert exit 2, one line, ``within`` s; return the line."""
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
    assert elapsed < within, (argv, elapsed)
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


@pytest.fixture()
def deep_tree():
    """
    Return a maker of ``root/d/d/.../d/bag`` (``depth`` d's), each removed afterwards.

    Through dir_fd, so that no path grows long; removed here, since pytest's own clean-up of
    old temporary folders (shutil.rmtree, recursive) fails on a tree 1 100 deep, for every
    later pytest run on the machine.
    """
    made: list[pathlib.Path] = []

    def make(root: pathlib.Path, depth: int) -> pathlib.Path:
        root.mkdir()
        made.append(root)
        fd = os.open(root, os.O_RDONLY)
        try:
            for _ in range(depth):
                os.mkdir('d', dir_fd=fd)
                deeper = os.open('d', os.O_RDONLY, dir_fd=fd)
                os.close(fd)
                fd = deeper
            os.mkdir('bag', dir_fd=fd)
            os.close(os.open('bag/bag_0.mcap', os.O_CREAT | os.O_WRONLY, dir_fd=fd))
        finally:
            os.close(fd)
        return root

    yield make
    limit = sys.getrecursionlimit()
    sys.setrecursionlimit(limit + 4 * DEEP)     # rmtree recurses once a level
    try:
        for root in made:
            shutil.rmtree(root)
    finally:
        sys.setrecursionlimit(limit)


@pytest.mark.parametrize('depth', [FOLDER_DEPTH.maximum, DEEP])
def test_a_tree_deeper_than_the_limit_is_refused_in_one_line(tmp_path, deep_tree, depth):
    """The bag sits one level below ``depth`` folders: past the limit either way."""
    root = deep_tree(tmp_path / 'deep', int(depth))
    line = _refused([str(root), '--out', str(tmp_path / 'out')])
    assert 'folder levels; the limit is 100' in line and str(root) in line, line


def test_a_tree_at_the_limit_and_a_link_loop_are_walked(tmp_path, deep_tree):
    root = deep_tree(tmp_path / 'deep', int(FOLDER_DEPTH.maximum) - 1)   # the bag at level 100
    (root / 'loop').symlink_to(root)                                 # walked once
    found = [os.path.relpath(p, root) for p in find_bags([str(root)])]
    assert found == ['/'.join(['d'] * (int(FOLDER_DEPTH.maximum) - 1) + ['bag'])], found


def test_more_folders_than_the_limit_is_refused(tmp_path, monkeypatch):
    monkeypatch.setattr(fleet_paths, 'FOLDERS', Limit(FOLDERS.name, 20, FOLDERS.cost))
    for i in range(20):                   # the root and 20 folders below it: 21
        (tmp_path / 'wide' / f'f{i:02d}').mkdir(parents=True)
    with pytest.raises(LimitError, match='asks for 21 folders searched; the limit is 20'):
        find_bags([str(tmp_path / 'wide')])


def _bag(folder: pathlib.Path, metadata: bool = True) -> None:
    folder.mkdir(parents=True)
    (folder / f'{folder.name}_0.mcap').write_bytes(b'')
    if metadata:
        (folder / 'metadata.yaml').write_text('rosbag2_bagfile_information: {}\n')


def test_a_stray_mcap_beside_bag_folders_hides_none_of_them(tmp_path):
    """rosbag2's layouts: a folder with metadata.yaml is one bag, its subfolders its own."""
    _bag(tmp_path / 'coachA' / 'run1')
    _bag(tmp_path / 'coachA' / 'run1' / 'inner')           # inside a bag: not searched
    _bag(tmp_path / 'coachB' / 'run1', metadata=False)     # no metadata, nothing below: a bag
    (tmp_path / 'fake.mcap').write_bytes(b'not a bag')     # stray: a bag of its own
    (tmp_path / 'coachB' / 'notes.mcap').write_bytes(b'')  # beside a bag folder: its own
    found = [os.path.relpath(p, tmp_path) for p in find_bags([str(tmp_path)])]
    assert found == ['fake.mcap', 'coachA/run1', 'coachB/notes.mcap', 'coachB/run1'], found


def test_a_literal_path_is_taken_literally_and_a_glob_only_where_no_path_is(tmp_path):
    for name in ('coach[1]', 'coach1', 'coach2'):
        _bag(tmp_path / 'lit' / name)
    notes: list[str] = []
    literal = find_bags([str(tmp_path / 'lit' / 'coach[1]')], notes.append)
    assert literal == [str(tmp_path / 'lit' / 'coach[1]')] and not notes
    globbed = find_bags([str(tmp_path / 'lit' / 'coach[12]')], notes.append)
    assert globbed == [str(tmp_path / 'lit' / n) for n in ('coach1', 'coach2')]
    assert len(notes) == 1 and 'no such path; taken as a glob: 2 matches' in notes[0], notes
    line = _refused([str(tmp_path / 'lit' / 'coach[3]'), '--out', str(tmp_path / 'out')])
    assert 'no such path, and no file or folder matches it as a glob' in line, line


@pytest.mark.parametrize('address, says', [
    ('tls://127.0.0.1:8786', 'tls:// needs certificates'),
    ('wss://127.0.0.1:8786', 'wss:// needs certificates'),
    ('ucx://127.0.0.1:8786', 'ucx:// needs UCX-Py'),
    ('ws://127.0.0.1:8786', 'ws:// is not supported'),
    ('inproc://127.0.0.1/1/2', 'inproc:// exists only inside one process'),
    ('http://127.0.0.1:8786', 'http:// is not a Dask scheme'),
    ('tcp://:8786', 'not a tcp://host:port address'),
    ('tcp://127.0.0.1:99999', 'not a tcp://host:port address'),
    ('127.0.0.1:0', 'the port must be within 1-65535'),
    ('tcp://127.0.0.1:8786/path', 'not a tcp://host:port address'),
])
def test_a_scheduler_scheme_other_than_tcp_is_refused(paths, address, says):
    line = _refused([paths['bag'], '--out', str(paths['root'] / 'out'), '--scheduler', address])
    assert '--scheduler' in line and says in line, line


@pytest.fixture()
def peer():
    """Return a starter of a TCP server on 127.0.0.1 answering each connection as told."""
    servers: list[socket.socket] = []

    def start(answer: bytes | None, close: bool = False) -> str:
        server = socket.create_server(('127.0.0.1', 0))
        servers.append(server)

        def serve() -> None:
            held = []
            with contextlib.suppress(OSError):      # ends when the test closes the server
                while True:
                    conn, _ = server.accept()
                    held.append(conn)                # silent ones stay open, unanswered
                    if answer is not None:
                        conn.sendall(answer)
                    if close:
                        conn.close()
        threading.Thread(target=serve, daemon=True).start()
        return f'tcp://127.0.0.1:{server.getsockname()[1]}'

    yield start
    for server in servers:
        server.close()


#: --timeout of the peer tests, and the most a refusal may take beyond it (a Dask import).
PEER_TIMEOUT_S = 1.0
PEER_SLACK_S = 5.0


@pytest.mark.parametrize('answer, close, says', [
    (None, False, 'no answer from a Dask scheduler within --timeout 1 s'),
    (b'\xff' * 64, False, 'announces 18446744073709551615 bytes'),
    (b'HTTP/1.1 400 Bad Request\r\n\r\n', True, 'a Dask handshake has at most 65536'),
    (struct.pack('<Q', 16) + b'\xff' * 16, False, 'does not decode'),
    (struct.pack('<Q', 200) + b'\x00' * 10, True, 'closed the connection'),
    (b'', True, 'closed the connection'),
])
def test_a_peer_that_is_no_dask_scheduler_is_refused_within_the_timeout(
        paths, peer, answer, close, says):
    address = peer(answer, close)
    line = _refused([paths['bag'], '--out', str(paths['root'] / 'out'), '--scheduler',
                     address, '--timeout', str(PEER_TIMEOUT_S)],
                    within=PEER_TIMEOUT_S + PEER_SLACK_S)
    assert address in line and says in line, line


def test_a_refused_connection_is_refused_at_once(paths):
    with socket.socket() as s:        # a port just free: nothing listens there
        s.bind(('127.0.0.1', 0))
        port = s.getsockname()[1]
    line = _refused([paths['bag'], '--out', str(paths['root'] / 'out'), '--scheduler',
                     f'127.0.0.1:{port}', '--timeout', '30'], within=PEER_SLACK_S)
    assert 'cannot connect (Connection refused)' in line, line


@pytest.mark.slow  # 15 s in a loaded 2-core run
def test_junk_from_the_peer_allocates_nothing_under_a_memory_cap(paths, peer):
    """The 7-EiB answer, to a child capped at 2 GiB of address space: one line, exit 2."""
    def cap() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))

    address = peer(b'\xff' * 64)
    proc = subprocess.run(python_module('ride_vibration', 'fleet', paths['bag'], '--out',
                                        str(paths['root'] / 'out'), '--scheduler', address,
                                        '--timeout', '5'),
                          capture_output=True, text=True, timeout=120, preexec_fn=cap)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert 'not a Dask scheduler' in lines[0] and 'MemoryError' not in lines[0], lines
