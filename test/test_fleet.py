"""
``ride-vibration fleet`` on Dask: one report, however and wherever it runs.

The same report on 1 and 2 workers and on a real scheduler (a killed worker included),
failed bags as rows, the bad stretch of a surveyed line found where it is, the odd coach
named (stop signals: test_fleet_signals.py).

The line is a survey CSV (ORE high-quality profile, 0-4000 m) whose irregularity is three
times larger over 2000-2500 m; bags are written by ``simulate --track-file`` at two speeds
for three coaches (one folder each), coach C with a third of the secondary damping.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import pathlib
import re
import signal
import socket
import subprocess
import sys
import time
import urllib.request

import numpy as np
import pytest

from ride_vibration.analysis import line_map
from ride_vibration.analysis.fleet import run_fleet
from ride_vibration import topics as tp
from ride_vibration.analysis.fleet_bag import FleetOptions, analyze_fleet_bag, sample_chainage
from ride_vibration.analysis.fleet_paths import find_bags
from ride_vibration.analysis.fleet_report import fleet_report
from ride_vibration.analysis.report import analyze_bag
from ride_vibration.bag import BagWriter, encode_rows, open_bag
from ride_vibration.cli import main
from ride_vibration.cli.fleet import _Progress
from ride_vibration.params import POINTS, load_params
from ride_vibration.processes import python_module, start_process, stop_process
from ride_vibration.track.profile import synthesize_profile
from ride_vibration.track.spectra import track_spectrum

BAD_M = (2000.0, 2500.0)
SPEEDS_KMH = (160, 200)
#: The first stamp of a hand-written bag, ns.
T0 = 1_700_000_000 * 10**9
#: Report entries that depend on how and where the run went, not on the bags.
RUN_SPECIFIC = ('worker', 'task_s', 'task_cpu_s', 'peak_rss_mb', 'retried')


@pytest.fixture(scope='module')
def line(tmp_path_factory) -> pathlib.Path:
    """Write the survey, the bags of coaches A, B, C and one corrupt bag; return the root."""
    root = tmp_path_factory.mktemp('line')
    x, z = synthesize_profile(track_spectrum('ore-good'), 4000.0, 0.25, 7)
    z = np.where((x >= BAD_M[0]) & (x < BAD_M[1]), 3.0 * z, z)
    survey = root / 'line.csv'
    np.savetxt(survey, np.column_stack([x, z]), delimiter=',', header='chainage_m,eta_m',
               comments='', fmt='%.6f')
    for coach, zeta_c in (('A', '0.12'), ('B', '0.12'), ('C', '0.04')):
        for kmh in SPEEDS_KMH:
            duration = 3700.0 / (kmh / 3.6)
            assert main(['simulate', '--speed-kmh', str(kmh), '--duration', f'{duration:.1f}',
                         '--track-file', str(survey), '--zeta-c', zeta_c,
                         '--out', str(root / 'bags' / f'coach{coach}' / f'run{kmh}')]) == 0
    corrupt = root / 'bags' / 'coachB' / 'corrupt'
    corrupt.mkdir()
    (corrupt / 'corrupt_0.mcap').write_bytes(b'\x89MCAP0\r\n' + os.urandom(4000))
    # A stray file beside the coach folders: a bag of its own, which hides none of them.
    (root / 'bags' / 'stray.mcap').write_bytes(b'\x89MCAP0\r\n' + os.urandom(100))
    return root


def _report(paths: list[str], workers: int | None = None, scheduler: str | None = None) -> dict:
    options = FleetOptions()
    run = run_fleet(paths, options, scheduler, workers)
    assert not run.interrupted and len(run.results) == len(paths)
    return fleet_report(run.results, dict(run.cluster), run.retries, options, 3, 10, 1.2)


def _content(report: dict) -> dict:
    """Return the report without what depends on the run (timing, workers, retries)."""
    bags = [{k: v for k, v in bag.items() if k not in RUN_SPECIFIC} for bag in report['bags']]
    return json.loads(json.dumps({'bags': bags, 'sections': report['sections'],
                                  'worst': report['worst_sections'],
                                  'coaches': report['coaches']}))


@pytest.fixture(scope='module')
def one_worker(line) -> dict:
    """Return the report of a local cluster of one worker process."""
    return _report(find_bags([str(line / 'bags')]), workers=1)


def test_run_sections_against_hand_values():
    """Section r.m.s., coverage rule and Cc_z pick on arrays worked out by hand."""
    s = np.arange(0.0, 300.0, 1.0)             # 1 m per sample, sections of 100 m
    aw = np.where(s < 100, 1.0, np.where(s < 200, 2.0, 3.0)) * np.where(s % 2, 1.0, -1.0)
    settled = s >= 40                           # the first 40 m in the warm-up
    cc_centre = np.array([50.0, 60.0, 150.0, 250.0])
    out = line_map.run_sections(s, aw, settled, np.full(s.size, 30.0),
                                np.array([0.5, 0.7, 0.9, 1.1]), cc_centre, 100.0)
    assert out['section'].tolist() == [0, 1, 2]      # 59 m of section 0 covered: >= 50 %
    assert np.allclose(out['weighted_rms'], [1.0, 2.0, 3.0])
    assert out['samples'].tolist() == [60, 100, 100]
    assert np.allclose(out['cc_z'], [0.7, 0.9, 1.1])  # the largest centred in each
    short = line_map.run_sections(s, aw, s >= 60, np.full(s.size, 30.0),
                                  np.array([0.5]), np.array([50.0]), 100.0)
    assert short['section'].tolist() == [1, 2]        # 39 m of section 0: dropped
    assert np.allclose(short['cc_z'], [0.5, 0.5])     # none centred there: the nearest


def _write_bag(path: pathlib.Path, chainage_origin: float | None, custom: dict | None = None,
               reanchor: tuple[int, float] | None = None) -> None:
    """
    Write 60 s at 20 m/s: speed, white-noise accelerations, /chainage if an origin is given.

    ``reanchor`` (stamp ns, jump m): the node re-anchored from the model step after that
    stamp, and recorded the chainage of that step too, as it does (docs/node.md).
    """
    t0, speed = T0, 20.0
    rng = np.random.default_rng(3)
    speed_ns = t0 + np.arange(0, 60 * 50) * (10**9 // 50)
    accel_ns = t0 + np.arange(0, 60 * 200) * (10**9 // 200)
    with BagWriter(path, custom_data=custom) as bag:
        bag.add_topic(tp.SPEED, tp.TWIST_TYPE, tp.INPUT_QOS)
        bag.write_rows(tp.SPEED, speed_ns, encode_rows(
            tp.TWIST_TYPE, speed_ns, {'twist.linear.x': np.full(speed_ns.size, speed)},
            tp.SPEED_FRAME))
        for point in POINTS:
            bag.add_topic(tp.ACCEL[point], tp.ACCEL_TYPE, tp.ACCEL_QOS)
            bag.write_rows(tp.ACCEL[point], accel_ns, encode_rows(
                tp.ACCEL_TYPE, accel_ns, {'accel.linear.z': rng.normal(0, 0.3, accel_ns.size)},
                tp.FRAMES[point]))
        if chainage_origin is not None:
            at = accel_ns[::10]                  # 20 Hz
            x = chainage_origin + speed * (at - t0) / 1e9
            if reanchor is not None:
                fix_ns, jump_m = reanchor
                at = np.sort(np.r_[at, fix_ns])
                x = chainage_origin + speed * (at - t0) / 1e9 + np.where(at > fix_ns, jump_m, 0)
            bag.add_topic(tp.CHAINAGE, tp.POINT_TYPE, tp.ACCEL_QOS)
            bag.write_rows(tp.CHAINAGE, at, encode_rows(tp.POINT_TYPE, at, {'point.x': x},
                                                        tp.TRACK_FRAME))


def test_chainage_and_coach_of_a_bag(tmp_path):
    """The recorded /chainage places the sections; without it the speed's integral does."""
    _write_bag(tmp_path / 'with', 5000.0, {'vehicle': '61 80 29-91 001-3'})
    _write_bag(tmp_path / 'without', None)
    by_vehicle = FleetOptions(group_by='vehicle')
    recorded = analyze_fleet_bag(0, str(tmp_path / 'with'), by_vehicle)
    integrated = analyze_fleet_bag(1, str(tmp_path / 'without'), by_vehicle)
    assert recorded.ok and integrated.ok, (recorded.error, integrated.error)
    # The coach: the --group-by metadata key where the bag has it, else the folder's name.
    assert (recorded.coach, recorded.coach_source) == ('61 80 29-91 001-3', 'metadata vehicle')
    assert (integrated.coach, integrated.coach_source) == (tmp_path.name, 'directory')
    assert recorded.row['chainage_source'] == 'recorded'
    assert integrated.row['chainage_source'] == 'integrated from speed'
    assert recorded.row['chainage_start_m'] == pytest.approx(5000.0)
    assert integrated.row['chainage_end_m'] == pytest.approx(20.0 * (60 - 1 / 200))
    # 1200 m run, Wb warm-up first: the centre's sections, recorded = integrated + 50.
    first = integrated.sections['center']['section']
    assert np.array_equal(recorded.sections['center']['section'], first + 50)
    # The same samples but for those on a section edge (float rounding) and the last 0.05 s
    # after the last /chainage message (not extrapolated).
    assert np.allclose(recorded.sections['center']['weighted_rms'][:-1],
                       integrated.sections['center']['weighted_rms'][:-1], rtol=1e-3)
    # The front point is a_c ahead of the centre, the rear a_c behind: the last sample's
    # centre is at 1199.9 m, so the rear's last section 1100-1200 m ends a_c short of it.
    a_c, end = load_params().a_c, 20.0 * (60 - 1 / 200)
    rear, front = integrated.sections['rear'], integrated.sections['front']
    assert rear['section'][-1] == 11 and rear['covered_m'][-1] == pytest.approx(
        end - a_c - 1100, abs=0.11)
    assert front['section'][-1] == 11 and front['covered_m'][-1] == pytest.approx(99.9, abs=0.11)


def test_a_reanchored_recording_places_its_samples_where_the_node_was(tmp_path):
    """
    A fix 30 m ahead: the centre jumps from 1295.03 m to 1325.03 m, the sections follow it.

    The node re-anchors from the step after 30.003 s (the last it computed, recorded with its
    chainage) and records at 20 Hz: the 9 outputs up to the next record (30.050 s) are 30 m
    on, not on a ramp across the jump; section 1200-1300 m ends at the jump, 1300-1400 m
    starts 25 m in, after it.
    """
    fix_ns, jump_m, origin = T0 + 30_003_000_000, 30.0, 694.97
    _write_bag(tmp_path / 'bag', origin, reanchor=(fix_ns, jump_m))
    analysis = analyze_bag(str(tmp_path / 'bag'))
    stamps = analysis.outputs.stamps_ns
    # Where the node was: 20 m/s from the origin, plus the jump after the fix.
    true_s = origin + 20.0 * (stamps - T0) / 1e9 + np.where(stamps > fix_ns, jump_m, 0.0)
    with open_bag(tmp_path / 'bag') as reader:
        chainage, source = sample_chainage(reader, analysis)
    assert source == 'recorded'
    between = (stamps > fix_ns) & (stamps < T0 + 30_050_000_000)
    assert np.count_nonzero(between) == 9
    inside = stamps <= T0 + 59_950_000_000     # the last record: none extrapolated after it
    assert np.array_equal(np.isfinite(chainage), inside)
    # Float rounding only: stamps relative to the first, chainage of ~1.3 km.
    np.testing.assert_allclose(chainage[between], true_s[between], rtol=0, atol=1e-6)
    np.testing.assert_allclose(chainage[inside], true_s[inside], rtol=0, atol=1e-6)
    sections = analyze_fleet_bag(0, str(tmp_path / 'bag'), FleetOptions()).sections['center']
    # Every sample 0.07 m off a 0.1-m grid: none on a section edge.
    for section in (12, 13):
        lo, hi = 100.0 * section, 100.0 * (section + 1)
        on = true_s[inside & (true_s >= lo) & (true_s < hi)]
        row = sections['section'] == section
        assert sections['samples'][row].tolist() == [on.size], section
        assert sections['covered_m'][row] == pytest.approx(on.max() - on.min(), abs=1e-6)
    assert on.size == 750 and on.min() == pytest.approx(1325.07)      # 1325.07-1399.97 m


@pytest.mark.slow  # 22 s in a loaded 2-core run
def test_only_the_fleet_module_imports_dask():
    """The CLI, the per-bag task and the report load without Dask; only analysis.fleet needs it."""
    code = ('import sys, ride_vibration.cli, ride_vibration.analysis.fleet_report; '
            'ride_vibration.cli.build_parser(); '
            'assert not any(m.split(".")[0] in ("dask", "distributed") for m in sys.modules)')
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


@pytest.mark.slow  # 55 s in a loaded 2-core run
def test_corrupt_bag_and_stray_mcap_are_one_failed_row_each(one_worker):
    bags = one_worker['bags']
    failed = sorted((b for b in bags if not b['ok']), key=lambda b: b['path'])
    assert len(bags) == 8 and len(failed) == 2
    assert failed[0]['path'].endswith('corrupt') and 'corrupt_0.mcap' in failed[0]['error']
    assert failed[1]['path'].endswith('stray.mcap') and 'stray.mcap' in failed[1]['error']
    assert all('\n' not in b['error'] for b in failed)
    assert sum(b['ok'] for b in bags) == 3 * len(SPEEDS_KMH)   # every run of the 3 coaches


@pytest.mark.slow  # 55 s in a loaded 2-core run
def test_bad_stretch_is_the_worst_sections(one_worker):
    """The five worst 100-m sections of every point lie on the rough 500 m (± the lag)."""
    for point, worst in one_worker['worst_sections'].items():
        starts = sorted(w['start_m'] for w in worst[:5])
        # The carbody response outlasts the rough track by about a second (the 1 Hz bounce
        # decays over ~2 s, ≤ 110 m at 200 km/h): the first section past it may rank.
        assert all(BAD_M[0] <= x < BAD_M[1] + 100.0 for x in starts), (point, starts)
        assert len({x for x in starts if x < BAD_M[1]}) >= 4, (point, starts)
        table = one_worker['sections'][point]
        rough = [m for x, m in zip(table['start_m'], table['weighted_rms_median'])
                 if BAD_M[0] <= x < BAD_M[1]]
        smooth = [m for x, m in zip(table['start_m'], table['weighted_rms_median'])
                  if x < BAD_M[0] - 300 or x > BAD_M[1] + 300]
        assert min(rough) > 1.5 * np.median(smooth), point
        assert all(r == 6 for r in table['runs'][3:-3]) and any(table['few_runs']) is False


@pytest.mark.slow  # 55 s in a loaded 2-core run
def test_the_underdamped_coach_stands_out(one_worker):
    coaches = one_worker['coaches']
    assert set(coaches['coaches']) == {'coachA', 'coachB', 'coachC'}
    named = {o['coach'] for o in coaches['stand_out']}
    assert named == {'coachC'}, coaches['stand_out']
    assert all(o['drift_ratio'] > 1.2 for o in coaches['stand_out'])
    for coach in ('coachA', 'coachB'):
        for p in coaches['coaches'][coach]['points'].values():
            assert 1 / 1.2 < p['drift_ratio'] < 1.2
    assert coaches['measured'].startswith('none') and not coaches['damping_stand_out']


@pytest.mark.slow  # Dask clusters started and stopped: ~10-40 s on 2 busy cores
def test_one_and_two_workers_give_the_same_report(line, one_worker):
    two = _report(find_bags([str(line / 'bags')]), workers=2)
    assert two['run']['workers'] == 2
    assert len({b['worker'] for b in two['bags']}) == 2
    assert _content(two) == _content(one_worker)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


@pytest.fixture(scope='module')
def cluster(tmp_path_factory):
    """Start ``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1."""
    logs = tmp_path_factory.mktemp('dask')
    port = _free_port()
    address = f'tcp://127.0.0.1:{port}'
    dask = str(pathlib.Path(sys.executable).with_name('dask'))     # the user's command
    env = dict(os.environ)
    procs = [start_process([dask, 'scheduler', '--host', '127.0.0.1', '--port', str(port),
                            '--no-dashboard'], env, logs / 'scheduler.log')]
    worker = [dask, 'worker', address, '--nthreads', '1', '--host', '127.0.0.1',
              '--no-dashboard']
    procs += [start_process(worker, env, logs / f'worker{i}.log') for i in range(2)]
    try:
        yield address
    finally:
        for proc in reversed(procs):
            stop_process(proc, signal.SIGTERM)


def _cli(args: list[str], timeout: float = 120.0) -> tuple[int, str, str]:
    proc = start_process(python_module('ride_vibration', 'fleet', *args), dict(os.environ))
    out, err = proc.communicate(timeout=timeout)
    return proc.returncode, out, err


@pytest.mark.slow  # Dask clusters started and stopped: ~10-40 s on 2 busy cores
def test_a_real_scheduler_gives_the_local_report(line, cluster, tmp_path, one_worker):
    code, out, err = _cli([str(line / 'bags'), '--out', str(tmp_path / 'remote'),
                           '--scheduler', cluster, '--workers', '2', '--json'])
    assert code == 0, err
    remote = json.loads(out)
    assert remote['run']['scheduler'] == cluster and remote['run']['workers'] == 2
    assert 'dashboard: none' in err and '8/8 bags' in err
    assert _content(remote) == _content(one_worker)
    assert json.loads((tmp_path / 'remote' / 'fleet.json').read_text()) == remote
    for name in ('bags.csv', 'sections.csv', 'coaches.csv', 'comfort_map.png', 'coaches.png'):
        assert (tmp_path / 'remote' / name).stat().st_size > 100


@pytest.mark.slow  # Dask clusters started and stopped: ~10-40 s on 2 busy cores
def test_a_worker_killed_mid_run_is_retried(line, cluster, tmp_path, one_worker):
    """SIGKILL the worker process running a bag: its nanny restarts it, Dask re-runs the bag."""
    from distributed import Client

    proc = start_process(python_module('ride_vibration', 'fleet', str(line / 'bags'),
                                       '--out', str(tmp_path / 'out'), '--scheduler', cluster,
                                       '--workers', '2'), dict(os.environ))
    killed = None
    with Client(cluster, timeout=10) as client:
        deadline = time.monotonic() + 60
        while killed is None and time.monotonic() < deadline:
            busy = [w for w, keys in client.processing().items()
                    if any(str(k).startswith('ride-vibration-fleet-') for k in keys)]
            if busy:
                killed = client.run(os.getpid, workers=busy[:1])[busy[0]]
                os.kill(killed, signal.SIGKILL)
            time.sleep(0.01)
    out, err = proc.communicate(timeout=120)
    assert killed is not None and proc.returncode == 0, err
    report = json.loads((tmp_path / 'out' / 'fleet.json').read_text())
    assert report['run']['retried_tasks'] >= 1 and report['run']['bags_done'] == 8
    assert any(b['retried'] for b in report['bags'])
    assert _content(report) == _content(one_worker)


@pytest.mark.slow  # the scheduler's cluster, started once for the module
def test_every_bag_failed_is_exit_2(tmp_path, capsys, cluster):
    bad = tmp_path / 'empty_bag'
    bad.mkdir()
    (bad / 'empty_0.mcap').write_bytes(b'')
    code = main(['fleet', str(bad), '--out', str(tmp_path / 'out'), '--scheduler', cluster])
    err = capsys.readouterr().err
    assert code == 2 and 'none of the 1 bags' in err and 'Traceback' not in err
    rows = (tmp_path / 'out' / 'bags.csv').read_text().splitlines()
    assert len(rows) == 2 and 'empty_0.mcap' in rows[1]
    assert math.isfinite(json.loads((tmp_path / 'out' / 'fleet.json').read_text())
                         ['run']['wall_s'])


@pytest.mark.slow  # Dask clusters started and stopped: ~10-40 s on 2 busy cores
def test_measured_coach_with_a_worn_damper_is_named(tmp_path, cluster):
    """Measured accelerations of a coach whose true ζ_c is half the others': identified, named."""
    for coach, seed, true_zeta_c in (('A', 1, '0.12'), ('B', 2, '0.12'), ('C', 3, '0.06')):
        assert main(['simulate', '--speed-kmh', '120', '--duration', '90', '--seed', str(seed),
                     '--measured', '--true-zeta-c', true_zeta_c,
                     '--out', str(tmp_path / f'coach{coach}' / 'run')]) == 0
    report = _report(find_bags([str(tmp_path)]), scheduler=cluster)
    coaches = report['coaches']
    assert coaches['measured'].startswith('3 of 3 bags')
    named = coaches['damping_stand_out']
    assert named and {o['coach'] for o in named} == {'coachC'}, named
    zeta_c = [o for o in named if o['parameter'].startswith('zeta_c')]
    assert zeta_c and all(0.3 < o['ratio'] < 0.75 for o in zeta_c), zeta_c
    over_time = coaches['coaches']['coachC']['damping_over_time']
    assert len(over_time) == 1 and over_time[0]['start_utc'].startswith('2024-01-01')


@pytest.mark.slow  # a local cluster started and stopped: a few seconds
def test_the_printed_dashboard_address_answers_while_the_cluster_is_up():
    """The address ``fleet`` prints is served (bokeh is a requirement): GET gives 200."""
    printed, answers = io.StringIO(), []

    def started(cluster: dict) -> None:
        with contextlib.redirect_stderr(printed):
            _Progress().started(cluster)
        found = re.search(r'dashboard: (http://\S+)', printed.getvalue())
        assert found, printed.getvalue()
        with urllib.request.urlopen(found.group(1), timeout=30) as answer:
            answers.append((answer.status, len(answer.read())))

    run = run_fleet([], FleetOptions(), workers=1, started=started)
    assert not run.interrupted and run.cluster['dashboard'] in printed.getvalue()
    assert len(answers) == 1 and answers[0][0] == 200 and answers[0][1] > 0, answers
