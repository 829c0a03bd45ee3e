"""
Bench of ``identify``: a 10-minute measured session at 200 km/h (rear damper halved).

Target: identify on a 10-minute bag in at most 30 s. The peer, measured in the
same run, is writing that session (``simulate --measured``); CPU seconds beside wall seconds,
as the machines are shared.
"""

from __future__ import annotations

import pathlib
import tempfile
import time

from ride_vibration.analysis.identify import identify
from ride_vibration.analysis.measured import measure
from ride_vibration.analysis.session import SessionOptions, SpeedProfile, generate_session
from ride_vibration.analysis.session_bag import write_session
from ride_vibration.bag import open_bag
from ride_vibration.live.imu_sensor import ImuOptions
from ride_vibration.params import reference_params

DURATION_S = 600.0


def bench_identify() -> dict[str, float]:
    """Return wall/CPU seconds of simulating and identifying a 10-minute measured session."""
    nominal = reference_params()
    true = nominal.with_bogie_damping(2, zeta_c=0.06)
    with tempfile.TemporaryDirectory() as tmp:
        bag = pathlib.Path(tmp) / 'session'
        wall, cpu = time.perf_counter(), time.process_time()
        session = generate_session(nominal, SessionOptions(
            duration_s=DURATION_S, speed=SpeedProfile.constant(200 / 3.6), seed=5))
        write_session(session, bag, measured=measure(session, true, ImuOptions(seed=5)))
        sim_wall, sim_cpu = time.perf_counter() - wall, time.process_time() - cpu
        wall, cpu = time.perf_counter(), time.process_time()
        with open_bag(bag) as reader:
            result = identify(reader, nominal)
        id_wall, id_cpu = time.perf_counter() - wall, time.process_time() - cpu
    rear = result.estimates.get('zeta_c_rear')
    return {'identify_10min_s': id_wall, 'identify_10min_cpu_s': id_cpu,
            'identify_target_s': 30.0,
            'identify_peer_simulate_10min_s': sim_wall,
            'identify_peer_simulate_10min_cpu_s': sim_cpu,
            'identify_zeta_c_rear_true_0.06': rear.value if rear and rear.value else float('nan')}
