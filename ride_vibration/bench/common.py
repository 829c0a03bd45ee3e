"""What the benches measure with: best-of wall time, wall and CPU time, a process's CPU."""

from __future__ import annotations

import os
import time
from typing import Callable, Mapping

#: The variables of a private ROS domain a bench process takes on to join its processes.
ROS_VARIABLES = ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID', 'ROS_LOG_DIR')


def best_of(func: Callable[[], object], repeats: int) -> float:
    """Return the shortest wall time of ``repeats`` calls of ``func``, s."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        func()
        times.append(time.perf_counter() - start)
    return min(times)


def timed(func: Callable[[], object]) -> tuple[float, float]:
    """Return the wall and CPU seconds (this process) of one call of ``func``."""
    wall, cpu = time.perf_counter(), time.process_time()
    func()
    return time.perf_counter() - wall, time.process_time() - cpu


def cpu_seconds(pid: int) -> float:
    """Return the user + system CPU time of a process, s (Linux /proc)."""
    with open(f'/proc/{pid}/stat') as handle:
        fields = handle.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def join_ros_domain(env: Mapping[str, str]) -> None:
    """Put this process on the private ROS domain of ``env`` (before its rclpy context)."""
    for key in ROS_VARIABLES:
        os.environ[key] = env[key]
