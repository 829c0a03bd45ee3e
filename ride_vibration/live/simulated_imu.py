"""
Live IMUs of a *true* vehicle, ROS-free: what ``telemetry_sim`` publishes on carbody/imu/*.

The live twin of ``simulate --measured`` (analysis/measured.py): the true vehicle (it may
differ from the nominal one the node models, e.g. a worn rear damper) runs exact steps at
``model_rate`` on the profile the simulator publishes, at the simulator's own chainage (the
exact distance of its speed profile), and every ``model_rate / rate_hz``-th step is sampled
as an accelerometer: white noise, a constant bias per sensor, and gravity included (REP 145)
unless told otherwise. A clock leap of more than ``MAX_CATCHUP_S`` restarts the vehicle from
rest instead of computing every step.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from ride_vibration import topics as tp
from ride_vibration.errors import RideVibrationError
from ride_vibration.live.imu_sensor import ImuOptions
from ride_vibration.model.statespace import StreamingStepper
from ride_vibration.params import POINTS, VehicleParams
from ride_vibration.track.profile import ProfileBuffer, axle_offsets
from ride_vibration.units import NS

MODEL_RATE = 1000
MAX_CATCHUP_S = 1.0
#: Profile kept behind the rear axle, m.
KEEP_BEHIND_M = 5.0


def true_vehicle(nominal: VehicleParams, zeta_c: tuple[float, float],
                 zeta_b: tuple[float, float]) -> VehicleParams:
    """Return the nominal vehicle with (front, rear) damping ratios; a negative one: nominal."""
    vehicle = nominal
    for bogie in (1, 2):
        c, b = zeta_c[bogie - 1], zeta_b[bogie - 1]
        vehicle = vehicle.with_bogie_damping(bogie, zeta_b=b if b >= 0 else None,
                                             zeta_c=c if c >= 0 else None)
    return vehicle


class LiveImu:
    """The true vehicle, stepped as the clock goes, sampled as the IMUs of ``options``."""

    def __init__(self, true_params: VehicleParams, options: ImuOptions, origin_m: float,
                 gravity: bool = True, model_rate: int = MODEL_RATE) -> None:
        """Prepare the stepper, the sensors' bias and noise (seeded) and an empty profile."""
        if model_rate % options.rate_hz:
            raise RideVibrationError(f'imu_rate ({options.rate_hz} Hz) must divide '
                                     f'{model_rate} Hz')
        self.options, self.origin, self.rate = options, origin_m, model_rate
        self.true_params = true_params
        self._stepper = StreamingStepper(true_params, 1.0 / model_rate)
        self._offsets = axle_offsets(true_params.a_c, true_params.a_b)
        self._buffer = ProfileBuffer(max_gap_m=1.0)
        self._columns = [POINTS.index(p) for p in options.points]
        self._rng = np.random.default_rng([options.seed, 10])
        self.bias = self._rng.normal(scale=options.bias_rms, size=len(self._columns))
        self._offset = (tp.GRAVITY if gravity else 0.0) + self.bias
        self._decimation = model_rate // options.rate_hz
        self._k = 0
        self.samples = 0

    def add_profile(self, x: np.ndarray, z: np.ndarray) -> None:
        """Take profile samples the simulator published (chainage m, irregularity m)."""
        self._buffer.add(np.asarray(x, float), np.asarray(z, float))

    def advance(self, elapsed_ns: int, distance: Callable[[float], float]
                ) -> tuple[np.ndarray, np.ndarray]:
        """
        Step to ``elapsed_ns`` since the run's start; return (stamps since start ns, z).

        ``distance(t)`` is the distance run in ``t`` s; z is (n, points), m/s².
        """
        k_last = (elapsed_ns * self.rate) // NS
        if k_last - self._k > MAX_CATCHUP_S * self.rate:
            self._stepper.reset()
            self._k = k_last - k_last % self._decimation
        k = np.arange(self._k, k_last + 1, dtype=np.int64)
        if not k.size:
            return np.zeros(0, np.int64), np.zeros((0, len(self._columns)))
        self._k = int(k_last) + 1
        t_ns = (k * NS) // self.rate
        s = self.origin + np.array([distance(t / NS) for t in t_ns.tolist()])
        eta, _ = self._buffer.axle_inputs(s, self._offsets)
        y = self._stepper.step_block(eta)
        pick = k % self._decimation == 0
        noise = self._rng.normal(scale=self.options.noise_rms,
                                 size=(int(np.count_nonzero(pick)), len(self._columns)))
        self._buffer.discard_before(float(s[-1]) + float(self._offsets[-1]) - KEEP_BEHIND_M)
        self.samples += int(np.count_nonzero(pick))
        return t_ns[pick], y[pick][:, self._columns] + self._offset + noise
