"""
Helpers for tests that start real ROS 2 processes: isolated environments, clean shutdown.

Every ROS process a test starts stays on this machine (``ROS_AUTOMATIC_DISCOVERY_RANGE``),
on a ``ROS_DOMAIN_ID`` that no other test process holds at the same time (an ``fcntl``
lock per domain, so parallel pytest runs never see each other's traffic) and logs to a
temporary ``ROS_LOG_DIR``.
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
DOMAIN_IDS = range(10, 100)
REPO = pathlib.Path(__file__).resolve().parents[1]


@contextlib.contextmanager
def ros_domain() -> Iterator[int]:
    """Hold a ROS_DOMAIN_ID that no other process of this machine's tests holds."""
    LOCK_DIR.mkdir(exist_ok=True)
    start = (os.getpid() * 7919 + time.monotonic_ns()) % len(DOMAIN_IDS)
    for i in range(len(DOMAIN_IDS)):
        domain = DOMAIN_IDS[(start + i) % len(DOMAIN_IDS)]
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
    raise RuntimeError('no free ROS_DOMAIN_ID in 10..99')


def ros_environment(domain: int, log_dir: str | os.PathLike) -> dict[str, str]:
    """Return os.environ for a child ROS process on ``domain``, logging to ``log_dir``."""
    env = dict(os.environ)
    # A child re-runs the ROS wheels' bootstrap itself (ros-notes.md).
    env.pop('_ROS_WHEELS_BOOTSTRAP_COMPLETE', None)
    env.pop('LD_LIBRARY_PATH', None)
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_DOMAIN_ID=str(domain),
               ROS_LOG_DIR=str(log_dir), PYTHONUNBUFFERED='1', MPLBACKEND='Agg')
    env.pop('ROS_LOCALHOST_ONLY', None)
    return env


def start_process(args: Sequence[str], env: dict[str, str],
                  **kwargs) -> subprocess.Popen:
    """Start ``args`` in its own process group, stdout and stderr captured as text."""
    return subprocess.Popen(list(args), env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            **kwargs)


def python_module(module: str, *args: str) -> list[str]:
    """Command line that runs ``python -m module args`` with this interpreter."""
    return [sys.executable, '-m', module, *args]


def stop_process(proc: subprocess.Popen, sig: int = signal.SIGINT,
                 timeout: float = 15.0) -> tuple[int, str, str]:
    """
    Send ``sig`` to the process, wait for it; kill its group if it hangs.

    Return (exit code, stdout, stderr). A process that had to be killed returns -9.
    """
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
        return -9, out, err
    return proc.returncode, out, err
