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
"""

from __future__ import annotations

import os
import sys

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
    if name != COMMAND or sys.argv[1:2] == ['demo']:
        STOP.install()
    os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
