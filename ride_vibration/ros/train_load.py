"""
The train bench's load generator: every coach's inputs from one process.

``python -m ride_vibration.ros.train_load COACHES [--imu-rate HZ] [--subscribers K]`` runs
one :class:`~ride_vibration.ros.telemetry_sim.TelemetrySim` per coach, in namespaces
``/coach1`` … ``/coachN`` (seed K for coach K), on one executor: speed at 50 Hz, profile
segments every 0.5 s, three IMUs at ``--imu-rate``. It starts publishing once every one of its
publishers has ``--subscribers`` matched subscriptions (the coach's node and the recorder: the
recorder then holds every message from the first), and prints what each coach sent as one
JSON line (``train_load_sent``: namespace -> telemetry_sim's counts) on SIGINT or SIGTERM.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Sequence

from ride_vibration.ros import init_rclpy, print_json_line, without_ros_args
from ride_vibration.stopping import STOP

#: Most coaches of one generator (and of one run of the train bench).
MAX_COACHES = 16
#: Longest wait for the subscribers, s.
MATCH_TIMEOUT_S = 120.0


def namespace(coach: int) -> str:
    """Return the namespace of coach ``coach`` (from 1)."""
    return f'/coach{coach}'


def _publishers(sim) -> list:
    return [sim.speed_pub, sim.profile_pub, *getattr(sim, 'imu_pubs', {}).values()]


def main(args: Sequence[str] | None = None) -> int:
    """Publish every coach's inputs until SIGINT or SIGTERM; print what was sent."""
    argv = list(sys.argv if args is None else ['train_load', *args])
    parser = argparse.ArgumentParser(prog='train_load', description=__doc__.splitlines()[1])
    parser.add_argument('coaches', type=int)
    parser.add_argument('--imu-rate', type=int, default=200)
    parser.add_argument('--subscribers', type=int, default=2)
    options = parser.parse_args(without_ros_args(argv)[1:])
    if not 1 <= options.coaches <= MAX_COACHES:
        sys.stderr.write(f'train_load: error: coaches must be in 1..{MAX_COACHES}\n')
        return 2
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from ride_vibration.ros.telemetry_sim import TelemetrySim

    STOP.running()
    init_rclpy(argv)
    # No parameter services: fewer entities in every wait of the one executor.
    sims = [TelemetrySim(namespace=namespace(k), start_parameter_services=False,
                         parameter_overrides=[Parameter('seed', value=k),
                                              Parameter('imu_rate', value=options.imu_rate)])
            for k in range(1, options.coaches + 1)]
    executor = SingleThreadedExecutor()
    code = 0
    try:
        deadline = time.monotonic() + MATCH_TIMEOUT_S
        while not STOP and any(pub.get_subscription_count() < options.subscribers
                               for sim in sims for pub in _publishers(sim)):
            if time.monotonic() > deadline:
                sys.stderr.write(f'train_load: error: fewer than {options.subscribers} '
                                 f'subscribers after {MATCH_TIMEOUT_S:g} s\n')
                code = 1
                break
            time.sleep(0.05)
        for sim in sims:
            executor.add_node(sim)
        while not STOP and code == 0:
            executor.spin_once(timeout_sec=0.1)
    finally:
        print_json_line({'train_load_sent': {sim.get_namespace(): sim.sent for sim in sims}})
        executor.shutdown(timeout_sec=0.0)
        for sim in sims:
            sim.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
