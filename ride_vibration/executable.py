"""
What this process is (an executable of the project, or a library user's), and its set-up.

An executable prepares itself before its seconds of imports. No ROS here.

An executable (the ROS executables and the ``ride-vibration`` command) installs its stop
handlers first (:mod:`ride_vibration.stopping`) and runs numpy's OpenBLAS on one thread
unless ``OPENBLAS_NUM_THREADS`` says otherwise. Its matrices are small (states, filter fits,
least-squares fits of a dozen unknowns), and OpenBLAS's idle threads spin: beside other
processes on a 2-core machine the comfort filter designs took 2.7 s instead of 0.036 s and
42 small ``lstsq`` 0.32 s instead of 0.016 s; quiet, a 600-s ``simulate --measured`` took
5.3-5.5 s of CPU on one thread against 6.8 s on two. It also made the node's start several
times slower, seconds in which a stop waits for the start to end. A library user's process
(``import ride_vibration``) is left as it is.

A ROS executable whose ``main`` has returned ends without the interpreter's teardown
(:func:`ends_process`): its node is destroyed, its context shut down (rcl's logging closed),
its bag closed, its threads joined and its atexit handlers run by then, and what is left
(freeing every module, then the C++ static destructors of rclpy and Fast DDS) took 0.4-0.5 s
of each stop on a quiet machine (the node: 15 ms from the signal to main's return, 420-520
ms to the exit; 40 ms without that teardown), seconds on a loaded one, and is where C++
threads end with ``terminate called without an active exception``.
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import functools
import os
import sys
from typing import Callable

from ride_vibration.stopping import STOP

#: ``python -m`` module -> console-script name of each ROS executable.
EXECUTABLE_MODULES = {
    'ride_vibration.ros.node': 'ride_vibration_node',
    'ride_vibration.ros.telemetry_sim': 'telemetry_sim',
    'ride_vibration.ros.track_server': 'track_server',
    'ride_vibration.ros.recorder': 'record',
    'ride_vibration.ros.player': 'replay',
}
#: The offline command's name (``python -m ride_vibration`` runs it too).
COMMAND = 'ride-vibration'
#: The exit code an executable's ``main`` returned (set by :func:`ends_process`).
_RETURNED: list[int] = []


def executable_name() -> str | None:
    """Return the console-script name this process runs as, or None in a library user's."""
    argv = getattr(sys, 'orig_argv', [])
    modules = {argv[i + 1] for i in range(len(argv) - 1) if argv[i] == '-m'}
    script = os.path.basename(sys.argv[0]) if sys.argv else ''
    if 'ride_vibration' in modules or script == COMMAND:
        return COMMAND
    for module, name in EXECUTABLE_MODULES.items():
        if module in modules or script == name:
            return name
    return None


def prepare_executable() -> None:
    """
    In an executable: stop handlers (the ROS executables and ``demo``), one BLAS thread.

    Called first of all, before numpy is imported (a stop during the imports ends the
    process at once, without a traceback).
    """
    name = executable_name()
    if name is None:
        return
    atexit.register(_exit_without_teardown)  # first registered: the last handler to run
    if name != COMMAND or sys.argv[1:2] == ['demo']:
        STOP.install()
    os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')


def ends_process(name: str) -> Callable[[Callable[..., int]], Callable[..., int]]:
    """
    Decorate the ``main`` of executable ``name``: in its own process, its return ends it.

    The exit comes after the threads' joins and the atexit handlers, without the teardown
    that follows (module docstring). Called anywhere else (a test, another executable),
    ``main`` only returns.
    """
    def decorate(main: Callable[..., int]) -> Callable[..., int]:
        @functools.wraps(main)
        def run(*args, **kwargs) -> int:
            code = main(*args, **kwargs)
            if executable_name() == name:
                _RETURNED.append(int(code))
            return code
        return run
    return decorate


def _exit_without_teardown() -> None:
    """Flush the output and exit once ``main`` has returned (the last atexit handler)."""
    if not _RETURNED:
        return  # an exception, or main never returned: the interpreter ends it as usual
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    with contextlib.suppress(Exception):
        ctypes.CDLL(None).fflush(None)  # C stdio buffers (what a C++ library printed)
    os._exit(_RETURNED[-1])
