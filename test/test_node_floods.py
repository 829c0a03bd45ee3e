"""
Floods of each input kind: the node stays within its memory bound and counts what it sheds.

A real node process, driven by this test process: a stored profile and speed at 50 Hz, then
a flood on one input — 10⁵ speed messages, 10⁵ single profile samples, or dense clouds of
20 000 samples at scattered chainages inside the kept span. Whatever arrives, the node's
outputs stay finite and ordered, its resident memory stays within the bound its parameters
set (``PipelineConfig.max_profile_samples``, 16 bytes a sample, plus the middleware's
fixed-depth queues), what it could not take is counted, and it stops cleanly.
"""

from __future__ import annotations

import json
import signal
import sys
import time

import numpy as np
import pytest

from node_testing import Probe, accel_arrays
from ride_vibration.live.pipeline import PROFILE_SAMPLE_BYTES, PipelineConfig
from ride_vibration.track.profile import synthesize_profile
from ride_vibration.track.spectra import track_spectrum
from ros_testing import REPO, StallWitness, python_module, start_process, stop_process

rclpy = pytest.importorskip('rclpy')
from geometry_msgs.msg import AccelStamped, TwistStamped  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from sensor_msgs.msg import PointCloud2  # noqa: E402

from ride_vibration.ros.conversions import (ACCEL_QOS, cloud_from_profile,  # noqa: E402
                                            twist_from_speed)

pytestmark = pytest.mark.slow  # ~20-30 s each on this 2-core machine
SPEED = 30.0
NS = 1_000_000_000
FLOOD = 100_000
#: Resident memory the node may add beyond the profile bound: interpreter and middleware
#: allocations, the fixed-depth input queues (5000 samples, 50 clouds).
SLACK_MB = 40.0


def _rss_mb(pid: int) -> float:
    with open(f'/proc/{pid}/status') as handle:
        for line in handle:
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024
    raise AssertionError('no VmRSS')


class Session:
    """The node, this test's steady inputs, its outputs with arrival times, RSS samples."""

    def __init__(self, ros_env, ros_context, *node_args: str, steady_speed: bool = True
                 ) -> None:
        self.env = ros_env
        self.witness = StallWitness(ros_env)
        self.node = start_process(python_module(
            'ride_vibration.ros.node', '--ros-args', '-p', 'diagnostics_period:=0.5',
            *node_args), ros_env)
        self.probe = probe = Probe(ros_context)
        probe.subscribe_outputs()
        self.arrivals: list[float] = []
        probe.node.create_subscription(AccelStamped, 'carbody/accel/center',
                                       lambda msg: self.arrivals.append(time.monotonic()),
                                       ACCEL_QOS)
        self.cloud_pub = probe.node.create_publisher(PointCloud2, 'track/vertical_profile', 50)
        self.publishers = [self.cloud_pub]
        if steady_speed:  # else the flooder is the one speed publisher
            speed_pub = probe.node.create_publisher(TwistStamped, 'speed', 100)
            probe.node.create_timer(0.02, lambda: speed_pub.publish(serialize_message(
                twist_from_speed(time.time_ns(), SPEED))))
            self.publishers.append(speed_pub)
        self.rss: list[float] = []
        probe.node.create_timer(0.1, lambda: self.rss.append(_rss_mb(self.node.pid)))
        self.flood_start = 0

    def store_profile(self) -> None:
        """Store a profile covering the whole run."""
        self.probe.wait_matched(self.publishers, 40.0)
        chainage, eta = synthesize_profile(track_spectrum('ore-good'), 1500.0, 0.25, seed=4,
                                           start_m=-30.0)
        self.probe.store_profile(self.cloud_pub, cloud_from_profile(0, chainage, eta),
                                 chainage.size)

    def running(self) -> None:
        """Wait for a steady output, note the RSS before the flood."""
        self.probe.spin_until(lambda: len(self.probe.accel['center']) >= 400, 30.0, 'outputs')
        self.probe.spin_for(1.0)
        self.rss_before = max(self.rss[-5:])
        self.flood_start = len(self.arrivals)

    def flood(self, *args: str) -> dict:
        """Run the flooder to its end (spinning meanwhile); return what it sent."""
        flooder = start_process([sys.executable, str(REPO / 'test' / 'flood_publisher.py'),
                                 *args], self.env)
        try:
            self.probe.spin_until(lambda: flooder.poll() is not None, 120.0, 'the flood')
        finally:
            code, out, err = stop_process(flooder, signal.SIGKILL)
        assert code == 0, err
        return json.loads(out.strip().splitlines()[-1])

    def values(self, name: str) -> dict[str, str]:
        status = self.probe.status(name)
        return status[2] if status else {}

    def here(self) -> float:
        return float(self.values('model and clock').get('chainage_m', 0.0))

    def check(self, bound_mb: float) -> None:
        """
        Stop the node; RSS within the bound; outputs finite, each stamp after the last.

        Behaviour only, with bounds that hold on a loaded machine by design. The cadence under
        a flood (output gaps, the node's lag, a model restart after a stall) is a timing
        figure: ``ride-vibration bench --only floods`` measures its distribution. It is
        printed here for the log, not asserted.
        """
        assert self.node.poll() is None, 'the node died under the flood'
        code, _, err = stop_process(self.node, signal.SIGINT)
        self.probe.close()
        stall = self.witness.stop()
        assert code == 0 and 'Traceback' not in err, err
        grown = max(self.rss) - self.rss_before
        assert grown < bound_mb + SLACK_MB, f'RSS grew {grown:.0f} MB (bound {bound_mb:.1f})'
        stamps, values = accel_arrays(self.probe.accel['center'])
        assert stamps.size > 400 and np.isfinite(values).all()
        assert (np.diff(stamps) > 0).all(), 'an output stamp went back or repeated'
        gap = float(np.diff(self.arrivals[self.flood_start:]).max())
        lag = max(float(entry['model and clock'][2]['lag_max_ms'])
                  for entry in self.probe.diagnostics if 'model and clock' in entry)
        print(f'node lag up to {lag:.0f} ms; longest output gap {gap * 1e3:.0f} ms, RSS '
              f'{self.rss_before:.0f} MB before, grew {grown:.1f} MB (bound {bound_mb:.1f} + '
              f'{SLACK_MB:g} MB); the machine stalled up to {stall * 1e3:.0f} ms; model '
              f'restarts {self.values("model and clock")["clock_jumps_forward"]}')


def _bound_mb(**config) -> float:
    """Profile memory bound: the stored samples, three copies at the peak of an update."""
    return 3 * PROFILE_SAMPLE_BYTES * PipelineConfig(**config).max_profile_samples() / 2 ** 20


def test_a_speed_flood_is_shed_and_counted(ros_env, ros_context):
    session = Session(ros_env, ros_context, steady_speed=False)
    try:
        session.store_profile()
        # --before: the node runs (400 outputs, 2 s, and 1 s more) before the flood starts;
        # --after: steady speed after the burst, so that a loss at its end is a gap the node
        # sees (50 messages do that: 3 s only waited longer).
        flooder = start_process([sys.executable, str(REPO / 'test' / 'flood_publisher.py'),
                                 'speed', str(FLOOD), '--before', '4', '--after', '1'],
                                session.env)
        session.running()
        session.probe.spin_until(lambda: flooder.poll() is not None, 120.0, 'the flood')
        code, out, err = stop_process(flooder)
        assert code == 0, err
        sent = json.loads(out.strip().splitlines()[-1])['sent']
        session.probe.spin_until(lambda: int(session.values('speed input').get(
            'received', 0)) == sent, 10.0, 'every speed message accounted for')
        values = session.values('speed input')
        assert int(values['accepted']) + sum(
            int(v) for k, v in values.items() if k.startswith('rejected_')) == sent
    finally:
        session.check(_bound_mb())


def test_a_flood_of_single_profile_samples_is_taken_at_the_tick(ros_env, ros_context):
    config = {'profile_max_length': 2000.0}
    session = Session(ros_env, ros_context, '-p', 'profile_max_length:=2000.0')
    try:
        session.store_profile()
        session.running()
        before = int(session.values('track profile input')['received'])
        here = session.here()
        sent = session.flood('points', str(FLOOD), '--from', str(here + 20.0),
                             '--to', str(here + 400.0))['sent']
        end = time.monotonic() + 10.0
        while int(session.values('track profile input').get('received', 0)) < before + sent \
                and time.monotonic() < end:
            session.probe.spin_for(0.1)
        values = session.values('track profile input')
        assert int(values['received']) == before + sent, (before, sent, values)
        assert int(values['stored_samples']) <= int(values['max_stored_samples'])
        session.probe.spin_for(1.0)
    finally:
        session.check(_bound_mb(**config))


def test_dense_scattered_clouds_stay_within_the_memory_bound(ros_env, ros_context):
    """Issue 12's case: 20 000-sample clouds at scattered chainages, five a second."""
    config = {'profile_max_length': 500.0, 'profile_resolution': 0.05}
    session = Session(ros_env, ros_context, '-p', 'profile_max_length:=500.0',
                      '-p', 'profile_resolution:=0.05')
    try:
        session.store_profile()
        session.running()
        here = session.here()
        session.flood('clouds', '60', '--from', str(here), '--to', str(here + 480.0))
        session.probe.spin_for(1.0)
        values = session.values('track profile input')
        assert int(values['stored_samples']) <= int(values['max_stored_samples']) == \
            PipelineConfig(**config).max_profile_samples()
        assert int(values['received']) >= 10 ** 6, values  # the flood arrived
        # Every sample is accounted for: stored, or rejected with its reason.
        rejected = sum(int(v) for k, v in values.items() if k.startswith('rejected_'))
        assert int(values['received']) == int(values['accepted']) + rejected, values
        # And it merged: far more than the buffer holds (10 002 samples) landed on samples
        # already stored. How many depends on how far the train ran during the flood (the
        # rest fall behind it): 518 k quiet, 330 k in a loaded run.
        assert int(values['rejected_duplicate']) + int(values['replaced']) > 10 ** 5, values
    finally:
        session.check(_bound_mb(**config))
