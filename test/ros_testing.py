"""
Helpers for tests that start real ROS 2 processes (see ``ride_vibration.processes``).

Every ROS process a test starts stays on this machine, on a ``ROS_DOMAIN_ID`` that no other
process of the project holds at the same time, and logs to a temporary folder.
"""

from __future__ import annotations

import json
import pathlib
import signal
import sys

from ride_vibration.processes import (python_module, ros_domain, ros_environment,
                                      start_process, stop_process)

REPO = pathlib.Path(__file__).resolve().parents[1]

__all__ = ['REPO', 'StallWitness', 'python_module', 'ros_domain', 'ros_environment',
           'start_process', 'stop_process']


class StallWitness:
    """A peer process that only sleeps (``stall_witness.py``): how long the machine stopped."""

    def __init__(self, env: dict[str, str]) -> None:
        """Start the witness."""
        self._proc = start_process([sys.executable, str(REPO / 'test' / 'stall_witness.py')],
                                   env)
        self.longest_s: float | None = None

    @property
    def pid(self) -> int:
        """Return the witness's process id (its process group's too)."""
        return self._proc.pid

    def stop(self) -> float:
        """Stop it (once); return its longest oversleep, s."""
        if self.longest_s is None:
            code, out, err = stop_process(self._proc, signal.SIGTERM)
            assert code == 0, err
            self.longest_s = float(json.loads(out.strip().splitlines()[-1])['longest_stall_s'])
        return self.longest_s
