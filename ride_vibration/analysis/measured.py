"""
Measured carbody accelerations: what three IMUs on a *true* vehicle would report, and back.

``simulate --measured`` runs a true vehicle (it may differ from the nominal one the node
models: a worn damper on one bogie, another coach) on the session's recorded inputs and
samples it as accelerometers do: at the IMU rate, with white sensor noise, a constant bias per
sensor, and gravity included (REP 145: an accelerometer at rest reports +9.80665 m/s² up).
``read_measured`` reads such topics from any bag, removes gravity and the bias (the mean: a
dynamic carbody acceleration has none) and returns the vertical signals per point.

The sensor model is simple on purpose: no anti-alias filter before the sampler (the carbody
passes nothing near the IMU rate), no scale-factor error, no cross-axis coupling; the
sensors share the model's clock (stamps on the model's step grid).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ride_vibration import topics as tp
from ride_vibration.analysis.session import Session, run_model, step_chainage, step_times
from ride_vibration.bag import BagReader, BagWriter, encode_rows
from ride_vibration.errors import RideVibrationError
from ride_vibration.live.imu_sensor import (IMU_RATE_RANGE, SATURATION, ImuOptions, fault_message,
                                            sensor_fault)
from ride_vibration.live.pipeline import PipelineConfig
from ride_vibration.params import POINTS, VehicleParams
from ride_vibration.track.profile import ProfileBuffer
from ride_vibration.units import NS


@dataclasses.dataclass
class MeasuredImu:
    """IMU samples: stamps (ns) and linear_acceleration.z (n, points), gravity included."""

    options: ImuOptions
    true_params: VehicleParams
    stamps_ns: np.ndarray
    accel_z: np.ndarray
    bias: np.ndarray

    def description(self) -> dict:
        """Return what made these measurements (for the bag's custom_data; not read back)."""
        p, o = self.true_params, self.options
        return {'true_vehicle': p.name, 'rate_hz': o.rate_hz, 'noise_rms': o.noise_rms,
                'bias_rms': o.bias_rms, 'seed': o.seed, 'points': list(o.points),
                'true_zeta': {side: dict(zip(('zeta_b', 'zeta_c'), p.bogie_zeta(bogie)))
                              for side, bogie in (('front', 1), ('rear', 2))}}

    def add_topics(self, bag: BagWriter) -> None:
        """Declare the ``carbody/imu/*`` topics of the measured points."""
        for point in self.options.points:
            bag.add_topic(tp.IMU[point], tp.IMU_TYPE, tp.INPUT_QOS)

    def write_slice(self, bag: BagWriter, lo: int, hi: int) -> None:
        """Write the IMU messages stamped in [lo, hi) (sensor_msgs/Imu, only z measured)."""
        a, b = np.searchsorted(self.stamps_ns, [lo, hi], 'left')
        if b <= a:
            return
        stamps = self.stamps_ns[a:b]
        variance = self.options.noise_rms ** 2
        for i, point in enumerate(self.options.points):
            # Covariance element 0 = −1: no orientation, no angular rate (sensor_msgs/Imu).
            bag.write_rows(tp.IMU[point], stamps, encode_rows(
                tp.IMU_TYPE, stamps, {'linear_acceleration.z': self.accel_z[a:b, i],
                                      'orientation_covariance[0]': -1.0,
                                      'angular_velocity_covariance[0]': -1.0,
                                      'linear_acceleration_covariance[8]': variance},
                tp.IMU_FRAMES[point]))


def measure(session: Session, true_params: VehicleParams, options: ImuOptions) -> MeasuredImu:
    """Run the true vehicle on the session's published inputs; sample it as the IMUs do."""
    opt = session.options
    config = PipelineConfig(model_rate=opt.model_rate, output_rate=options.rate_hz) \
        if opt.model_rate % options.rate_hz == 0 else None
    if config is None:
        raise RideVibrationError(f'IMU rate {options.rate_hz} Hz must divide the model rate '
                                 f'{opt.model_rate} Hz')
    steps_ns = step_times(int(opt.start_ns), int(round(opt.duration_s * opt.model_rate)),
                          opt.model_rate)
    s = step_chainage(steps_ns, session.speed_ns, session.speed_mps, opt.chainage_origin_m,
                      opt.model_rate)
    buffer = ProfileBuffer(max_gap_m=config.profile_max_gap)
    buffer.add(session.profile_x, session.profile_z)
    run = run_model(true_params, config, steps_ns, s, buffer)
    columns = [POINTS.index(point) for point in options.points]
    rng = np.random.default_rng([options.seed, 10])
    bias = rng.normal(scale=options.bias_rms, size=len(columns))
    noise = rng.normal(scale=options.noise_rms, size=(run.stamps_ns.size, len(columns)))
    accel = run.accel[:, columns] + tp.GRAVITY + bias + noise
    return MeasuredImu(options, true_params, run.stamps_ns, accel, bias)


@dataclasses.dataclass
class MeasuredSignals:
    """
    Vertical dynamic accelerations per measured point: stamps (ns), values (m/s²).

    ``faults`` names the points whose sensor measured nothing (:func:`sensor_fault`): they
    have no stamps or values.
    """

    stamps_ns: dict[str, np.ndarray]
    accel: dict[str, np.ndarray]
    rate_hz: dict[str, float]
    notes: list[str]
    #: Per point: the bridged gaps (longer than two intervals) as (last before, first after)
    #: stamps, ns, shape (n, 2).
    gaps_ns: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)
    faults: dict[str, str] = dataclasses.field(default_factory=dict)


def read_measured(reader: BagReader) -> MeasuredSignals:
    """
    Return the measured points of a bag on uniform grids, gravity and sensor bias removed.

    Removing each signal's mean removes gravity (REP 145: included) and the bias alike, so a
    sensor that already removes gravity needs no option here. Samples are ordered by header
    stamp; non-finite ones, saturated ones (at or beyond ``SATURATION``, as the node rejects
    them) and repeated stamps are dropped and counted in ``notes``. The
    samples are interpolated (linearly) onto a uniform grid at the median rate rounded to a
    whole Hz from the first stamp: jitter and the odd lost sample cost nothing below 20 Hz;
    gaps longer than two intervals are counted in ``notes``. A point without a topic is
    absent; none at all is an error. A sensor that measured nothing (:func:`sensor_fault`)
    is named in ``faults`` and ``notes`` and has no signal.
    """
    found = _imu_topics(reader)
    data = reader.read_arrays_many(imu_requests(reader))
    stamps, accel, rates, notes, gaps_ns, faults = {}, {}, {}, [], {}, {}
    for point, name in found.items():
        # Copies, sorts and interpolations only where they change something (an hour of
        # three IMUs at 500 Hz is 5.4 million samples).
        t = data[name]['header.stamp'].astype(np.int64, copy=False)
        z = data[name]['linear_acceleration.z'].astype(float, copy=False)
        fault = sensor_fault(z)
        if fault is not None:
            faults[point] = fault
            continue
        t, z, steps = _valid_samples(point, t, z, notes)
        if t.size < 2:
            raise RideVibrationError(f'{reader.path}: {name} has fewer than two samples')
        stamps[point], z, rates[point], gaps_ns[point] = _on_uniform_grid(
            f'{reader.path}: {name}', point, t, z, steps, notes)
        accel[point] = z - z.mean()
    if faults:
        notes.append(f'{", ".join(faults)} left out: {fault_message(faults)}')
    return MeasuredSignals(stamps, accel, rates, notes, gaps_ns, faults)


def imu_requests(reader: BagReader) -> dict[str, list[str]]:
    """Return what ``read_measured`` reads: each ``carbody/imu/*`` topic -> its fields."""
    return {name: ['header.stamp', 'linear_acceleration.z']
            for name in _imu_topics(reader).values()}


def _imu_topics(reader: BagReader) -> dict[str, str]:
    """Return point -> the bag's ``carbody/imu/*`` topic of it (sensor_msgs/Imu only)."""
    topics = {name: info.msgtype for name, info in reader.topics.items()}
    found = {point: tp.find_topic(topics, tp.IMU[point]) for point in POINTS}
    found = {p: name for p, name in found.items() if name and topics[name] == tp.IMU_TYPE}
    if not found:
        raise RideVibrationError(f'{reader.path}: no measured accelerations (carbody/imu/* as '
                                 f'{tp.IMU_TYPE})')
    return found


def _valid_samples(point: str, t: np.ndarray, z: np.ndarray,
                   notes: list[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return the samples by stamp, less the non-finite, saturated and repeated; their steps."""
    steps = np.diff(t)
    if np.any(steps < 0):
        order = np.argsort(t, kind='stable')
        t, z = t[order], z[order]
        steps = np.diff(t)
    with np.errstate(invalid='ignore'):
        keep = (np.isfinite(z) & (np.abs(z) < SATURATION)
                & np.concatenate(([True], steps > 0)))
    if not keep.all():
        notes.append(f'{point}: {int((~keep).sum())} samples dropped (not finite, '
                     'saturated or repeated stamps)')
        t, z = t[keep], z[keep]
        steps = np.diff(t)
    return t, z, steps


def _on_uniform_grid(what: str, point: str, t: np.ndarray, z: np.ndarray, steps: np.ndarray,
                     notes: list[str]) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
    """Return the grid stamps at the median rate, ``z`` on them, the rate and the gaps."""
    step = float(np.median(steps))
    rate = float(round(NS / step))
    lo, hi = IMU_RATE_RANGE
    if not lo <= rate <= hi:
        raise RideVibrationError(f'{what} at {rate:g} Hz; measured accelerations must be '
                                 f'sampled at {lo:g}..{hi:g} Hz')
    wide = np.flatnonzero(steps > 2 * step)
    if wide.size:
        notes.append(f'{point}: {int(wide.size)} gaps longer than two sample intervals, '
                     'bridged by interpolation')
    whole = int(rate)
    offsets = (np.arange(int((t[-1] - t[0]) * whole // NS) + 1, dtype=np.int64) * NS) \
        // whole
    if offsets.size != t.size or np.any(offsets != t - t[0]):   # not on the grid yet
        z = np.interp(offsets.astype(float), (t - t[0]).astype(float), z)
    return t[0] + offsets, z, rate, np.column_stack((t[wide], t[wide + 1]))


def working_points(measured: MeasuredSignals, path: object, purpose: str) -> tuple[str, ...]:
    """Return the points whose sensor measured; with none, one line naming every fault."""
    points = tuple(p for p in POINTS if p in measured.accel)
    if not points:
        raise RideVibrationError(f'{path}: {fault_message(measured.faults)}: no measured '
                                 f'acceleration to {purpose}')
    return points
