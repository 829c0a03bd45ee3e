"""
A ``simulate --measured`` session in memory: what the bag would hold, without the bag.

The hour-long health tests and the ten-minute identify set test a monitor's or a fit's
property, not a bag's writing and reading: those are tested on bags, and one test in each
module shows that the bag and these arrays give the same result to the bit (the bag holds
float64 stamps, speeds, profile and accelerations, read back unchanged). Here the session is
built as ``simulate`` builds it (``generate_session``, then ``measure`` with the true vehicle
and the IMU options of the same seed) and handed over as the readers would return it.
"""

from __future__ import annotations

from ride_vibration.analysis.identify_inputs import RecordedInputs
from ride_vibration.analysis.measured import MeasuredImu, MeasuredSignals, measure
from ride_vibration.analysis.session import Session, SessionOptions, SpeedProfile, \
    generate_session
from ride_vibration.live.imu_sensor import IMU_NOISE, ImuOptions
from ride_vibration.params import VehicleParams, reference_params


def measured_session(speed_kmh: float, seed: int, duration_s: float,
                     zeta_c: tuple[float, float] | None = None,
                     zeta_b: tuple[float, float] | None = None,
                     noise: float = IMU_NOISE) -> tuple[VehicleParams, Session, MeasuredImu]:
    """
    Return the nominal vehicle, the session and its IMU samples, as ``simulate`` makes them.

    ``simulate --speed-kmh S --seed N --duration D --measured --imu-noise X
    --true-zeta-c FRONT,REAR --true-zeta-b FRONT,REAR`` on the default track (ore-good).
    """
    nominal = reference_params()
    session = generate_session(nominal, SessionOptions(
        duration_s=duration_s, speed=SpeedProfile.constant(speed_kmh / 3.6), seed=seed))
    true = nominal
    for bogie in (1, 2):
        true = true.with_bogie_damping(bogie, zeta_c=zeta_c[bogie - 1] if zeta_c else None,
                                       zeta_b=zeta_b[bogie - 1] if zeta_b else None)
    return nominal, session, measure(session, true, ImuOptions(noise_rms=noise, seed=seed))


def measured_signals(imu: MeasuredImu) -> MeasuredSignals:
    """Return the IMU samples as ``read_measured`` reads them back: each less its mean."""
    points = imu.options.points
    return MeasuredSignals({p: imu.stamps_ns for p in points},
                           {p: imu.accel_z[:, i] - imu.accel_z[:, i].mean()
                            for i, p in enumerate(points)},
                           {p: float(imu.options.rate_hz) for p in points}, [])


def recorded_inputs(session: Session) -> RecordedInputs:
    """Return the session's inputs as ``read_inputs`` reads them back from its bag."""
    return RecordedInputs(session.speed_ns, session.speed_mps, session.profile_x,
                          session.profile_z, session.options.chainage_origin_m)
