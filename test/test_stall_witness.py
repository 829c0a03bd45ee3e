"""The stall witness of the timing tests sees a stop of its machine, and nothing otherwise."""

from __future__ import annotations

import os
import signal
import time

from ros_testing import StallWitness


def test_the_witness_sees_a_stop_and_only_a_stop():
    quiet = StallWitness(dict(os.environ))
    time.sleep(0.5)
    assert quiet.stop() < 0.2
    stopped = StallWitness(dict(os.environ))
    time.sleep(0.3)  # python started and sleeping
    os.killpg(stopped.pid, signal.SIGSTOP)  # what a paused virtual machine does to it
    time.sleep(0.4)
    os.killpg(stopped.pid, signal.SIGCONT)
    time.sleep(0.1)
    assert 0.35 < stopped.stop() < 2.0
