"""
Helpers for tests that start real ROS 2 processes (see ``ride_vibration.processes``).

Every ROS process a test starts stays on this machine, on a ``ROS_DOMAIN_ID`` that no other
process of the project holds at the same time, and logs to a temporary folder.
"""

from __future__ import annotations

import pathlib

from ride_vibration.processes import (python_module, ros_domain, ros_environment,
                                      start_process, stop_process)
from ride_vibration.stall_witness import StallWitness

REPO = pathlib.Path(__file__).resolve().parents[1]

__all__ = ['REPO', 'StallWitness', 'python_module', 'ros_domain', 'ros_environment',
           'start_process', 'stop_process']
