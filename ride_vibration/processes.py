"""
Child ROS processes of the demo, the benches and the tests: isolated, and stopped cleanly.

Every ROS process the project starts stays on this machine
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``), on a ``ROS_DOMAIN_ID`` that no other process
of the project holds at the same time (an ``fcntl`` lock per domain, so parallel runs never
see each other's traffic) and logs to a folder of the caller's. No rclpy here.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import time
from typing import Iterator, Sequence

LOCK_DIR = pathlib.Path(tempfile.gettempdir()) / 'ride_vibration_ros_domains'
#: Domains with a valid port mapping on Linux that the project uses.
DOMAIN_IDS = range(10, 100)


@contextlib.contextmanager
def ros_domain(preferred: int | None = None) -> Iterator[int]:
    """Hold a ROS_DOMAIN_ID that no other process of the project holds; ``preferred`` first."""
    LOCK_DIR.mkdir(exist_ok=True)
    start = os.getpid() * 7919 + time.monotonic_ns()
    order = [preferred] if preferred in DOMAIN_IDS else []
    order += [DOMAIN_IDS[(start + i) % len(DOMAIN_IDS)] for i in range(len(DOMAIN_IDS))]
    for domain in order:
        handle = open(LOCK_DIR / f'{domain}.lock', 'w')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            continue
        try:
            yield domain
        finally:
            handle.close()
        return
    raise RuntimeError(f'no free ROS_DOMAIN_ID in {DOMAIN_IDS.start}..{DOMAIN_IDS.stop - 1}')


def requested_domain() -> int | None:
    """Return ``ROS_DOMAIN_ID`` of this environment if it is one of DOMAIN_IDS."""
    try:
        domain = int(os.environ.get('ROS_DOMAIN_ID', ''))
    except ValueError:
        return None
    return domain if domain in DOMAIN_IDS else None


def ros_environment(domain: int, log_dir: str | os.PathLike) -> dict[str, str]:
    """Return os.environ for a child ROS process on ``domain``, logging to ``log_dir``."""
    env = dict(os.environ)
    # A child re-runs the ROS wheels' bootstrap itself.
    env.pop('_ROS_WHEELS_BOOTSTRAP_COMPLETE', None)
    env.pop('LD_LIBRARY_PATH', None)
    env.pop('ROS_LOCALHOST_ONLY', None)
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_DOMAIN_ID=str(domain),
               ROS_LOG_DIR=str(log_dir), PYTHONUNBUFFERED='1', MPLBACKEND='Agg')
    return env


def python_module(module: str, *args: str) -> list[str]:
    """Return the command line that runs ``python -m module args`` with this interpreter."""
    return [sys.executable, '-m', module, *args]


def start_process(args: Sequence[str], env: dict[str, str],
                  log: str | os.PathLike | None = None, **kwargs) -> subprocess.Popen:
    """
    Start ``args`` in its own process group (so signals reach it and its children).

    Output goes to ``log`` (stdout and stderr together) if given, else to text pipes that
    :func:`stop_process` returns.
    """
    if log is None:
        return subprocess.Popen(list(args), env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, start_new_session=True,
                                **kwargs)
    with open(log, 'w') as handle:
        return subprocess.Popen(list(args), env=env, stdout=handle, stderr=subprocess.STDOUT,
                                start_new_session=True, **kwargs)


def stop_process(proc: subprocess.Popen, sig: int = signal.SIGINT,
                 timeout: float = 15.0) -> tuple[int, str, str]:
    """
    Send ``sig`` to the process group, wait; SIGKILL the group if it hangs.

    Return (exit code, stdout, stderr); -9 for a process that had to be killed, '' for output
    that went to a log file.
    """
    if proc.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, sig)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
        return -9, out or '', err or ''
    return proc.returncode, out or '', err or ''
