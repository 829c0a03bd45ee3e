"""
Bench of ``fleet``: 40 simulated ten-minute bags on 1 and 2 Dask workers against a plain loop.

All in one run, in this order: the plain loop in this process over the same per-bag work
(``analyze_fleet_bag``: the analyze core and the sections) and over ``analyze_bag`` alone,
then the fleet on a local cluster of 1 and of 2 worker processes. Fleet wall times are given
with and without the cluster's start (``*_tasks_s``: from the first submit to the last
result); the scaling is the ratio of the task times. Peak memory is each worker process's
peak RSS after its bags (VmHWM), beside its peak after its first bag: bounded by one bag, it
does not grow with the fleet. The load average at the start and at the end says how busy the
shared machine was.
"""

from __future__ import annotations

import os
import pathlib
import tempfile
import time

from ride_vibration.analysis.fleet import run_fleet
from ride_vibration.analysis.fleet_bag import FleetOptions, analyze_fleet_bag, peak_rss_mb
from ride_vibration.analysis.report import analyze_bag
from ride_vibration.analysis.session import SessionOptions, SpeedProfile, generate_session
from ride_vibration.analysis.session_bag import write_session
from ride_vibration.params import load_params

BAGS = 40
BAG_S = 600.0
SPEED_MPS = 200 / 3.6


def bench_fleet(bags: int = BAGS) -> dict:
    """Return the fleet figures (see the module docstring)."""
    params = load_params()
    figures: dict[str, object] = {'fleet_load_avg_start': os.getloadavg()[0],
                                  'fleet_cpus': os.cpu_count()}
    with tempfile.TemporaryDirectory() as tmp:
        root = pathlib.Path(tmp)
        paths = []
        for i in range(bags):
            path = root / f'coach{i % 4}' / f'run{i:02d}'
            options = SessionOptions(duration_s=BAG_S, speed=SpeedProfile.constant(SPEED_MPS),
                                     seed=1 + i)
            write_session(generate_session(params, options), path)
            paths.append(str(path))
        figures['fleet_bags'] = bags
        figures['fleet_bag_mb'] = sum(f.stat().st_size for f in pathlib.Path(paths[0]).iterdir()
                                      ) / 1e6
        options = FleetOptions()
        start, cpu = time.perf_counter(), time.process_time()
        loop = [analyze_fleet_bag(i, p, options) for i, p in enumerate(paths)]
        figures['fleet_loop_s'] = time.perf_counter() - start
        figures['fleet_loop_cpu_s'] = time.process_time() - cpu
        start = time.perf_counter()
        for p in paths:
            analyze_bag(p)
        figures['fleet_loop_analyze_only_s'] = time.perf_counter() - start
        figures['fleet_loop_peak_rss_mb'] = peak_rss_mb()
        for workers in (1, 2):
            run = run_fleet(paths, options, workers=workers)
            figures[f'fleet_{workers}w_ok'] = sum(r.ok for r in run.results)
            figures[f'fleet_{workers}w_same_as_loop'] = [r.row for r in run.results] == [
                r.row for r in loop]
            figures[f'fleet_{workers}w_s'] = run.wall_s
            figures[f'fleet_{workers}w_tasks_s'] = run.wall_s - run.startup_s
            figures[f'fleet_{workers}w_peak_rss_mb_per_worker'] = max(
                r.peak_rss_mb for r in run.results)
            # VmHWM only grows: a worker's smallest figure is the one after its first bag.
            firsts: dict[int, float] = {}
            for r in run.results:
                firsts[r.pid] = min(firsts.get(r.pid, r.peak_rss_mb), r.peak_rss_mb)
            figures[f'fleet_{workers}w_peak_rss_mb_after_first_bag'] = max(firsts.values())
            figures[f'fleet_{workers}w_task_cpu_s'] = sum(r.task_cpu_s for r in run.results)
    figures['fleet_scaling_2w_vs_1w'] = figures['fleet_1w_tasks_s'] / figures['fleet_2w_tasks_s']
    figures['fleet_2w_vs_loop'] = figures['fleet_loop_s'] / figures['fleet_2w_s']
    figures['fleet_load_avg_end'] = os.getloadavg()[0]
    figures['fleet_note'] = (f'{bags} simulated {BAG_S / 60:g}-min bags (200 km/h, 200 Hz '
                             'output): plain loop in one process vs fleet on a LocalCluster '
                             'of 1 and 2 worker processes (with and without the cluster start); '
                             'scaling target >= 1.7x on 2 cores')
    return figures
