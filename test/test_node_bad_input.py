"""
Bad input never stops the node: each problem is named in /diagnostics, counted, recovered.

The node runs on ``use_sim_time``; the test publishes /clock (10 ms of sim time per 10 ms),
speed and the profile itself and walks through: no profile at all, bad speed samples (NaN,
negative, absurd, duplicate stamp, out-of-order stamp), IMU samples stamped far from the
clock or in another frame beside a steady 100-Hz IMU, a profile with a gap and non-finite
samples, a clock jump back (bag loop), then good input again, and last a /clock that stops.
"""

from __future__ import annotations

import math
import signal

import numpy as np
from geometry_msgs.msg import TwistStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, PointCloud2

from node_testing import Probe, accel_arrays
from ride_vibration import topics
from ride_vibration.ros.conversions import cloud_from_profile, ns_to_stamp, twist_from_speed
from ride_vibration.track.profile import synthesize_profile
from ride_vibration.track.spectra import track_spectrum
from ros_testing import python_module, start_process, stop_process

SPEED = 30.0
NS = 1_000_000_000


class Scenario:
    """The test's telemetry: /clock and the centre IMU every tick, speed every other tick."""

    def __init__(self, probe: Probe) -> None:
        node = probe.node
        self.clock_pub = node.create_publisher(Clock, '/clock', 10)
        self.speed_pub = node.create_publisher(TwistStamped, 'speed', 50)
        self.cloud_pub = node.create_publisher(PointCloud2, 'track/vertical_profile', 10)
        self.imu_pub = node.create_publisher(Imu, 'carbody/imu/center', 50)
        #: Extra IMU messages to send, one a tick: (stamp offset from the clock ns, frame).
        self.imu_injected: list[tuple[int, str]] = []
        self.sim_ns = 1000 * NS
        self.last_stamp = self.sim_ns
        self.ticks = 0
        self.injected: list[tuple[str, float]] = []
        self.clock_on = True
        node.create_timer(0.01, self.tick)

    def tick(self) -> None:
        if not self.clock_on:
            return
        self.sim_ns += NS // 100
        self.clock_pub.publish(Clock(clock=ns_to_stamp(self.sim_ns)))
        self.imu(self.sim_ns, topics.IMU_FRAMES['center'])
        if self.imu_injected:
            offset, frame = self.imu_injected.pop(0)
            self.imu(self.sim_ns + offset, frame)
        self.ticks += 1
        if self.ticks % 2:
            return
        if self.injected:
            kind, value = self.injected.pop(0)
            stamp = {'duplicate': self.last_stamp, 'old': self.last_stamp - NS // 20}.get(
                kind, self.sim_ns)
            self.speed_pub.publish(twist_from_speed(stamp, value))
            return
        self.last_stamp = self.sim_ns
        self.speed_pub.publish(twist_from_speed(self.sim_ns, SPEED))

    def imu(self, stamp_ns: int, frame: str) -> None:
        msg = Imu()
        msg.header.stamp = ns_to_stamp(stamp_ns)
        msg.header.frame_id = frame
        msg.linear_acceleration.z = topics.GRAVITY
        self.imu_pub.publish(msg)


def _profile(start: float, length: float, gap: tuple[float, float] | None = None,
             n_nan: int = 0) -> tuple[np.ndarray, np.ndarray]:
    chainage, eta = synthesize_profile(track_spectrum('ore-good'), length, 0.25, seed=3,
                                       start_m=start)
    if gap is not None:
        keep = (chainage < gap[0]) | (chainage > gap[1])
        chainage, eta = chainage[keep], eta[keep]
    eta = eta.copy()
    eta[len(eta) - n_nan:] = math.nan  # the far end: rejected, never reached
    return chainage, eta


def test_bad_input_is_rejected_named_counted_and_recovered(ros_env, ros_context):
    node = start_process(python_module(
        'ride_vibration.ros.node', '--ros-args', '-p', 'use_sim_time:=true',
        '-p', 'diagnostics_period:=0.5', '-p', 'max_speed:=90.0'), ros_env)
    probe = Probe(ros_context)
    try:
        probe.subscribe_outputs()
        scenario = Scenario(probe)
        probe.wait_matched([scenario.clock_pub, scenario.speed_pub, scenario.cloud_pub], 40.0)

        def status(name):
            return probe.status(name) or (-1, '', {})

        # 1. No profile at all: the model runs on zero excitation, flagged ERROR.
        probe.spin_until(lambda: len(probe.accel['center']) >= 100, 30.0, 'outputs')
        level, message, _ = status('track profile input')
        assert level == 2 and 'no profile' in message
        assert np.all(accel_arrays(probe.accel['center'])[1] == 0.0)  # honest: no excitation

        # 2. Bad speed samples: each rejected, counted, named.
        scenario.injected += [('nan', math.nan), ('inf', math.inf), ('negative', -5.0),
                              ('absurd', 150.0), ('duplicate', SPEED), ('old', SPEED)]
        reasons = ('non_finite', 'negative', 'above_max', 'duplicate_stamp', 'out_of_order')
        seen = set()

        def all_speed_rejections_named() -> bool:
            level, message, values = status('speed input')
            seen.update(r for r in reasons if r in message and level >= 1)
            return seen == set(reasons) and all(
                int(values.get(f'rejected_{r}', 0)) >= 1 for r in reasons)
        probe.spin_until(all_speed_rejections_named, 15.0, 'every speed rejection named')
        assert int(status('speed input')[2]['rejected_non_finite']) == 2
        probe.spin_until(lambda: status('speed input')[0] == 0, 10.0, 'speed OK again')

        # 2b. IMU samples stamped 1e6 s and 1e5 s ahead, at 0, and in the front IMU's frame,
        # beside the steady centre IMU: each rejected and counted, the IMU goes on.
        def imu(key: str) -> int:
            return int(status('measured inputs')[2].get(f'center_{key}', -1))
        probe.spin_until(lambda: imu('accepted') > 50, 15.0, 'the centre IMU accepted')
        scenario.imu_injected += [(10 ** 6 * NS, topics.IMU_FRAMES['center']),
                                  (10 ** 5 * NS, topics.IMU_FRAMES['center']),
                                  (-scenario.sim_ns, topics.IMU_FRAMES['center']),
                                  (0, topics.IMU_FRAMES['front'])]
        probe.spin_until(lambda: (imu('rejected_future'), imu('rejected_stale'),
                                  imu('rejected_frame')) == (2, 1, 1), 15.0,
                         'the bad IMU samples counted')
        level, message, _ = status('measured inputs')
        assert level == 1 and 'center 100 Hz (4 rejected)' in message, message
        accepted = imu('accepted')
        probe.spin_until(lambda: imu('accepted') >= accepted + 100, 15.0,
                         'the centre IMU accepted after them')
        assert imu('rejected_out_of_order') == 0 and imu('rate_changes') == 0

        # 3. A profile with a gap 60-80 m ahead and non-finite samples far ahead.
        here = float(status('model and clock')[2]['chainage_m'])
        chainage, eta = _profile(here - 12.0, 400.0, gap=(here + 60.0, here + 80.0), n_nan=7)
        scenario.cloud_pub.publish(cloud_from_profile(scenario.sim_ns, chainage, eta))
        probe.spin_until(lambda: int(status('track profile input')[2].get(
            'rejected_non_finite', 0)) == 7, 10.0, 'non-finite profile samples counted')
        probe.spin_until(lambda: 'gap' in status('track profile input')[1]
                         and status('track profile input')[0] == 2, 15.0, 'the gap named')
        probe.spin_until(lambda: status('track profile input')[0] == 0, 15.0,
                         'profile OK past the gap')
        assert int(status('track profile input')[2]['steps_uncovered']) > 0

        # 4. Clock jump back (bag loop): the model restarts from rest and says so.
        n_before = len(probe.accel['center'])
        last_stamp = probe.accel['center'][-1][0]
        scenario.sim_ns -= 20 * NS
        scenario.last_stamp = scenario.sim_ns
        probe.spin_until(lambda: int(status('model and clock')[2].get(
            'clock_jumps_back', 0)) == 1, 10.0, 'the jump back counted')
        assert 'jump back' in status('model and clock')[1] or \
            'jumped back' in status('model and clock')[2]['last_reset']
        # The profile went with the old session; good input returns.
        probe.spin_until(lambda: 'no profile' in status('track profile input')[1], 10.0,
                         'the restarted session to see no profile')
        chainage, eta = _profile(-30.0, 400.0)
        scenario.cloud_pub.publish(cloud_from_profile(scenario.sim_ns, chainage, eta))
        probe.spin_until(lambda: all(status(name)[0] == 0 for name in (
            'speed input', 'track profile input', 'model and clock')), 15.0,
            'every status OK again')
        probe.spin_until(lambda: len(probe.accel['center']) >= n_before + 200, 15.0,
                         'outputs after the restart')
        # 5. /clock stops (a bag's end, a paused player): not 'running, lag 0.0 ms', OK.
        scenario.clock_on = False
        probe.spin_until(lambda: 'clock stopped' in status('model and clock')[1]
                         and status('model and clock')[0] == 1, 10.0, 'the stopped clock named')
        assert float(status('model and clock')[2]['clock_stopped_s']) >= 1.0
        assert node.poll() is None  # it never stopped
    finally:
        code, _, err = stop_process(node, signal.SIGINT)
        probe.close()
    assert code == 0, err
    assert 'Traceback' not in err, err[-4000:]
    assert 'rejected' in err and 'clock jumped back' in err  # rate-limited warnings logged

    stamps, values = accel_arrays(probe.accel['center'])
    steps = np.diff(stamps)
    back = np.flatnonzero(steps < 0)
    assert back.size == 1 and back[0] >= n_before - 1  # one restart: the jump back
    assert stamps[back[0] + 1] < last_stamp            # the new session's model time
    assert np.all(np.delete(steps, back) == NS // 200)  # otherwise strictly at 200 Hz
    assert np.all(np.isfinite(values)) and np.abs(values).max() < 5.0  # state not corrupted
    assert np.abs(values[n_before + 100:]).max() > 0   # excitation again
