"""
A carbody IMU, ROS-free: its options, range and rates, and the faults of one that measures nothing.

Shared by the live path (the node's measured-input stage, the suspension health monitor, the
simulated IMUs of ``telemetry_sim``) and the offline one (``simulate --measured``,
``read_measured``), so that both accept and reject the same readings.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ride_vibration import topics as tp
from ride_vibration.errors import RideVibrationError
from ride_vibration.params import POINTS

#: Default IMU rate (Hz), white noise r.m.s. (m/s², the level the tests use) and the r.m.s. of
#: each sensor's constant bias (m/s²).
IMU_RATE = 500
IMU_NOISE = 0.02
IMU_BIAS = 0.05
#: Rates the node accepts for a measured input, Hz.
IMU_RATE_RANGE = (100.0, 2000.0)
#: Default range of the sensor: ±16 g, the largest range of common MEMS accelerometers, m/s².
SATURATION = 16.0 * tp.GRAVITY
#: A reading that varies by less than this r.m.s. (m/s²) measures nothing: a carbody in motion
#: moves by 0.01-1 m/s² and the quietest MEMS accelerometer's noise is above 1e-4 m/s².
FROZEN_RMS = 1e-6


@dataclasses.dataclass(frozen=True)
class ImuOptions:
    """The sensors: rate (Hz, must divide the model rate), noise and bias r.m.s. (m/s²)."""

    rate_hz: int = IMU_RATE
    noise_rms: float = IMU_NOISE
    bias_rms: float = IMU_BIAS
    seed: int = 1
    points: tuple[str, ...] = POINTS

    def __post_init__(self) -> None:
        """Validate rate, noise and points (one-line errors)."""
        lo, hi = IMU_RATE_RANGE
        if not lo <= self.rate_hz <= hi:
            raise RideVibrationError(f'IMU rate must be {lo:g}..{hi:g} Hz, got {self.rate_hz!r}')
        for name in ('noise_rms', 'bias_rms'):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise RideVibrationError(f'IMU {name} must be finite and >= 0, got {value!r}')
        unknown = set(self.points) - set(POINTS)
        if unknown or not self.points:
            raise RideVibrationError(f'IMU points must be some of {POINTS}, got {self.points}')


def sensor_fault(z: np.ndarray, saturation: float = SATURATION,
                 frozen: bool = True) -> str | None:
    """
    Return why the readings ``z`` (m/s²) measure nothing, or None when they may.

    Not finite or at or beyond ``saturation`` throughout: saturated (a clipped or broken
    reading); varying by less than ``FROZEN_RMS`` r.m.s. (checked when ``frozen``): frozen
    (a stuck sensor or a dead channel repeating one value). Either is a sensor fault, not a
    quiet ride.
    """
    z = np.asarray(z, dtype=float)
    if z.size == 0:
        return None
    with np.errstate(invalid='ignore'):
        usable = np.isfinite(z) & (np.abs(z) < saturation)
    if not usable.any():
        return (f'saturated: all {z.size} readings not finite or at or beyond '
                f'{saturation:g} m/s² (first {z[0]:g})')
    values = z[usable]
    if frozen and float(values.std()) < FROZEN_RMS:
        return (f'frozen at {values[0]:.6g} m/s² ({values.size} readings vary by less than '
                f'{FROZEN_RMS:g} m/s² r.m.s.)')
    return None


def fault_message(faults: dict[str, str]) -> str:
    """Return the one line that names each faulty sensor and its fault."""
    return 'sensor fault: ' + '; '.join(f'{point} IMU {why}' for point, why in faults.items())
