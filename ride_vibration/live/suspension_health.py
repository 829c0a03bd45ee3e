"""
Suspension health, ROS-free: measured against predicted vibration in the suspension bands.

Alarms only on evidence.

The node predicts the carbody accelerations from the recorded profile; the IMUs measure them.
Both see the same track, so their ratio in a frequency band does not depend on the track
spectrum (it cancels), and because band energies are compared over a window of segments, not
samples, an approximately known chainage is enough. The bands come from the model's modes and
sensitivities (docs/measured.md, "Suspension health"):

- ``bounce`` 0.8-2.0 Hz: the carbody bounce (1.17 Hz) and pitch (1.46 Hz) on the secondary
  suspension. A halved ζ_c raises it 1.3-2× (per point and speed), a ζ_c 10 % high lowers it
  ~8 %; ζ_b moves it by < 8 %.
- ``bogie`` 5.5-10.5 Hz: bogie bounce and pitch (6.6, 9.6 Hz) and the first bending (8.2 Hz),
  where the primary suspension shows: a halved ζ_b raises it 1.2-1.6×, ζ_c by < 25 %.

Per band and point the monitor keeps, over the last ``window_s`` of accepted segments, the
ratio R = (measured − sensor noise) / predicted band energy and its confidence z = log R / se
(se from the scatter of the segments' log ratios). A level is raised only on evidence: R above
the threshold *and* z ≥ ``z_min``, held for ``hold_s`` of observation; it clears below
``clear_ratio`` held as long (hysteresis). Nothing is raised before ``min_observation_s`` of
accepted segments (warming up); a segment is not accepted below ``min_speed_mps`` or when
the profile did not reach every axle (zero excitation predicted over a gap).

A sensor that measures nothing is a fault, never health: a segment whose readings at a point
are not finite or saturated, or an accepted segment (the model predicts motion) in which they
are frozen (:func:`~ride_vibration.live.imu_sensor.sensor_fault`), makes the status ERROR
naming the sensor, from the first segment on (warming up or not), until an accepted segment
shows it measuring again.

The effective damping is estimated from the same ratios: with the track input seen through the
nominal model, S_η = S_pred/|H_nom|², a candidate vehicle's band energy is
∫ |H_cand|² S_η df, so ζ_c front and rear (from the bounce band at all points) and ζ_b (from
the bogie band) are the values whose predicted ratios match the measured ones — still without
the track spectrum.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque

import numpy as np
import scipy.optimize

from ride_vibration import topics as tp
from ride_vibration.errors import RideVibrationError
from ride_vibration.live.imu_sensor import SATURATION, fault_message, sensor_fault
from ride_vibration.model.points import point_positions
from ride_vibration.model.response import displacement_response
from ride_vibration.params import POINTS, VehicleParams

#: name -> (low, high) Hz; see the module docstring for the choice.
BANDS = {'bounce': (0.8, 2.0), 'bogie': (5.5, 10.5)}
#: Band where the carbody barely moves: measured minus predicted there is the sensor noise.
NOISE_BAND = (30.0, 60.0)
STATUS_NAME = 'suspension_health'


@dataclasses.dataclass(frozen=True)
class HealthConfig:
    """Rates (Hz), times (s), thresholds (ratios of band energy) of the monitor."""

    rate_hz: float = 200.0
    segment_s: float = 5.12
    window_s: float = 60.0
    min_observation_s: float = 60.0
    min_speed_mps: float = 10.0
    warn_ratio: float = 1.3
    error_ratio: float = 1.6
    clear_ratio: float = 1.15
    z_min: float = 4.0
    hold_s: float = 10.0
    estimate_period_s: float = 30.0

    def __post_init__(self) -> None:
        """Validate (one-line errors)."""
        if not self.rate_hz > 2 * NOISE_BAND[1]:
            raise RideVibrationError(f'suspension health needs an output rate above '
                                     f'{2 * NOISE_BAND[1]:g} Hz, got {self.rate_hz!r}')
        if not (0 < self.segment_s <= self.window_s <= self.min_observation_s * 10):
            raise RideVibrationError('suspension health: 0 < segment_s <= window_s')
        if not (1 < self.clear_ratio < self.warn_ratio < self.error_ratio):
            raise RideVibrationError('suspension health: need 1 < clear < warn < error ratio')


@dataclasses.dataclass
class _Segment:
    time_s: float
    speed: float
    predicted: dict[str, np.ndarray]   # band -> (points,) energy
    measured: dict[str, np.ndarray]
    spectrum: dict[str, np.ndarray]    # band -> (bins, points) predicted periodogram
    noise: np.ndarray                  # (points,) noise PSD estimate


class SuspensionHealth:
    """Streaming monitor: feed equal-length blocks on the output grid, read ``status()``."""

    def __init__(self, params: VehicleParams, points: tuple[str, ...],
                 config: HealthConfig = HealthConfig()) -> None:
        """Prepare the segment FFT for ``points`` (those with a sensor)."""
        unknown = set(points) - set(POINTS)
        if unknown or not points:
            raise RideVibrationError(f'suspension health: points must be some of {POINTS}')
        self.params, self.points, self.config = params, tuple(points), config
        self._columns = [POINTS.index(p) for p in self.points]
        self._n = int(round(config.segment_s * config.rate_hz))
        self._hop = self._n // 2
        self._window = np.hanning(self._n)
        self._scale = 2.0 / (config.rate_hz * np.sum(self._window ** 2))
        f = np.fft.rfftfreq(self._n, 1.0 / config.rate_hz)
        self._f = f
        self._bins = {b: (f >= lo) & (f <= hi) for b, (lo, hi) in BANDS.items()}
        self._noise_bins = (f >= NOISE_BAND[0]) & (f <= NOISE_BAND[1])
        self._buffers: list[np.ndarray] = []
        self._held = 0
        self._time_s = 0.0
        self._segments: deque[_Segment] = deque()
        self.observed_s = 0.0
        self.rejected = {'low speed': 0, 'profile gap': 0}
        self._levels = {(b, p): tp.OK for b in BANDS for p in self.points}
        self._since = {(b, p): 0.0 for b in BANDS for p in self.points}
        self._estimate: dict[str, float] = {}
        self._estimated_at = -math.inf
        #: point -> why its sensor measures nothing (see the module docstring).
        self.faults: dict[str, str] = {}
        self._lasting: dict[str, str] = {}

    def update(self, predicted: np.ndarray, measured: np.ndarray, speed_mps: np.ndarray,
               covered: np.ndarray) -> None:
        """Add samples: predicted (n, 3), measured (n, points), speed (n,), covered (n,)."""
        n = len(predicted)
        block = np.column_stack([np.asarray(predicted, float)[:, self._columns],
                                 np.asarray(measured, float).reshape(n, -1),
                                 np.asarray(speed_mps, float).reshape(n),
                                 np.asarray(covered, float).reshape(n)])
        self._buffers.append(block)
        self._held += n
        if self._held < self._n:
            return
        data = np.concatenate(self._buffers)
        start = 0
        while start + self._n <= len(data):
            self._segment(data[start:start + self._n])
            start += self._hop
        self._buffers, self._held = [data[start:]], len(data) - start

    def fault(self, point: str, why: str) -> None:
        """Report ``point``'s sensor as faulty for good (found by the caller's input checks)."""
        if point not in POINTS:
            raise RideVibrationError(f'suspension health: no point {point!r}')
        self._lasting[point] = why
        self.faults[point] = why

    def _check_sensors(self, seg: np.ndarray, accepted: bool) -> None:
        """Set or clear each point's fault from a segment; zero a saturated point's readings."""
        k = len(self.points)
        for j, point in enumerate(self.points):
            column = seg[:, k + j]
            # Frozen only where the model predicts motion: at rest a noiseless reading is one.
            why = sensor_fault(column, SATURATION, frozen=accepted)
            if why is not None:
                self.faults[point] = why
            elif accepted and point not in self._lasting:
                self.faults.pop(point, None)
            with np.errstate(invalid='ignore'):
                column[~(np.abs(column) < SATURATION)] = 0.0

    def _segment(self, seg: np.ndarray) -> None:
        k = len(self.points)
        cfg = self.config
        self._time_s += self._hop / cfg.rate_hz
        speed, covered = seg[:, 2 * k], seg[:, 2 * k + 1]
        seg = seg.copy()
        accepted = covered.min() >= 1 and speed.min() >= cfg.min_speed_mps
        self._check_sensors(seg, accepted)
        if covered.min() < 1:
            self.rejected['profile gap'] += 1
            return
        if speed.min() < cfg.min_speed_mps:
            self.rejected['low speed'] += 1
            return
        x = seg[:, :2 * k] - seg[:, :2 * k].mean(axis=0)
        psd = self._scale * np.abs(np.fft.rfft(x * self._window[:, None], axis=0)) ** 2
        pred, meas = psd[:, :k], psd[:, k:]
        df = self._f[1]
        noise = np.maximum(np.median(meas[self._noise_bins] - pred[self._noise_bins], axis=0),
                           0.0)
        segment = _Segment(self._time_s, float(speed.mean()),
                           {b: pred[m].sum(axis=0) * df for b, m in self._bins.items()},
                           {b: meas[m].sum(axis=0) * df for b, m in self._bins.items()},
                           {b: pred[m] for b, m in self._bins.items()}, noise)
        self._segments.append(segment)
        while self._segments[0].time_s <= self._time_s - cfg.window_s:
            self._segments.popleft()
        self.observed_s += self._hop / cfg.rate_hz
        self._advance(self._hop / cfg.rate_hz)

    def ratios(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Return band -> (R per point, z per point) over the window."""
        out = {}
        segs = list(self._segments)
        if not segs:
            return {b: (np.full(len(self.points), np.nan),) * 2 for b in BANDS}
        noise = np.mean([s.noise for s in segs], axis=0)
        for band, (lo, hi) in BANDS.items():
            pred = np.array([s.predicted[band] for s in segs])
            meas = np.array([s.measured[band] for s in segs]) - noise * (hi - lo)
            meas = np.maximum(meas, 1e-30)
            ratio = meas.sum(axis=0) / pred.sum(axis=0)
            logs = np.log(meas / pred)
            spread = logs.std(axis=0, ddof=1) if len(segs) > 2 else np.full(len(self.points),
                                                                            np.inf)
            se = spread / math.sqrt(max(len(segs) / 2, 1))    # half-overlapping segments
            with np.errstate(divide='ignore', invalid='ignore'):
                z = np.where(se > 0, np.log(ratio) / se, np.inf * np.sign(np.log(ratio)))
            out[band] = (ratio, z)
        return out

    def _advance(self, dt: float) -> None:
        """Move each (band, point) level by the evidence, with hold and hysteresis."""
        cfg = self.config
        if self.observed_s < cfg.min_observation_s:
            return
        for band, (ratio, z) in self.ratios().items():
            for j, point in enumerate(self.points):
                key = (band, point)
                level = self._levels[key]
                evident = z[j] >= cfg.z_min
                target = (tp.ERROR if evident and ratio[j] > cfg.error_ratio else
                          tp.WARN if evident and ratio[j] > cfg.warn_ratio else None)
                if target is not None and target > level:
                    self._since[key] += dt
                    if self._since[key] >= cfg.hold_s:
                        self._levels[key], self._since[key] = target, 0.0
                elif level > tp.OK and ratio[j] < cfg.clear_ratio:
                    self._since[key] += dt
                    if self._since[key] >= cfg.hold_s:
                        self._levels[key], self._since[key] = tp.OK, 0.0
                else:
                    self._since[key] = 0.0

    def effective_damping(self) -> dict[str, float]:
        """Return effective ζ_c front/rear and ζ_b matching the window's ratios (eq 46)."""
        segs = list(self._segments)
        if len(segs) < 3:
            return {}
        speed = float(np.mean([s.speed for s in segs]))
        ratios = self.ratios()
        x = point_positions(self.params)[self._columns]
        nominal = self.params

        # The track input through the nominal model, S_η = S_pred/|H_nom|², is smooth in a
        # band: a power law per point fitted on the segment bins, integrated on a fine grid
        # (the bounce peak at ζ_c = 0.06 is narrower than a bin).
        fine = {band: np.linspace(lo, hi, 160) for band, (lo, hi) in BANDS.items()}
        weight, nominal_h = {}, {}
        for band, m in self._bins.items():
            f = self._f[m]
            spectrum = np.mean([s.spectrum[band] for s in segs], axis=0)      # (bins, points)
            h_bins = np.abs(displacement_response(nominal, speed, f, x)).T ** 2
            slope, level = np.polyfit(np.log(f), np.log(spectrum / h_bins), 1)
            eta = np.exp(level[None, :] + slope[None, :] * np.log(fine[band])[:, None])
            nominal_h[band] = np.abs(displacement_response(nominal, speed, fine[band], x)).T ** 2
            weight[band] = eta

        def predicted_ratio(band: str, vehicle: VehicleParams) -> np.ndarray:
            h = np.abs(displacement_response(vehicle, speed, fine[band], x)).T ** 2
            return (weight[band] * h).sum(axis=0) / (weight[band] * nominal_h[band]).sum(axis=0)

        def misfit_c(z: np.ndarray) -> float:
            vehicle = nominal.with_bogie_damping(1, zeta_c=z[0]).with_bogie_damping(
                2, zeta_c=z[1])
            return float(np.sum((np.log(predicted_ratio('bounce', vehicle))
                                 - np.log(ratios['bounce'][0])) ** 2))

        # A coarse grid, then a local refinement: the band energies are not convex in ζ.
        grid = np.geomspace(0.03, 0.5, 9)
        pairs = [(a, b) for a in grid for b in grid] if len(self.points) > 1 else \
            [(a, a) for a in grid]
        best = min(pairs, key=lambda zz: misfit_c(np.array(zz)))
        if len(self.points) > 1:
            result = scipy.optimize.minimize(lambda lz: misfit_c(np.exp(lz)), np.log(best),
                                             method='Nelder-Mead',
                                             options={'xatol': 1e-3, 'fatol': 1e-8})
            zc = np.clip(np.exp(result.x), 0.01, 2.0)
        else:
            result = scipy.optimize.minimize_scalar(
                lambda lz: misfit_c(np.exp([lz, lz])), bracket=(math.log(best[0]) - 0.2,
                                                                math.log(best[0]) + 0.2))
            zc = np.clip(np.exp([result.x, result.x]), 0.01, 2.0)
        base = nominal.with_bogie_damping(1, zeta_c=zc[0]).with_bogie_damping(2, zeta_c=zc[1])

        def misfit_b(lz: float) -> float:
            vehicle = base.with_damping(zeta_b=float(np.exp(np.clip(lz, -4.6, 0.7))))
            return float(np.sum((np.log(predicted_ratio('bogie', vehicle))
                                 - np.log(ratios['bogie'][0])) ** 2))

        zb = float(np.exp(scipy.optimize.minimize_scalar(
            misfit_b, bounds=(math.log(0.02), math.log(1.5)), method='bounded').x))
        return {'zeta_c_front_eff': float(zc[0]), 'zeta_c_rear_eff': float(zc[1]),
                'zeta_b_eff': zb}

    def adopt_estimate(self, estimate: dict[str, float]) -> None:
        """Take an :meth:`effective_damping` computed elsewhere (the node's worker process)."""
        self._estimate = dict(estimate)
        self._estimated_at = self.observed_s

    def status(self) -> tuple[int, str, dict]:
        """Return (level, message, values) of the ``suspension_health`` status."""
        cfg = self.config
        warming = self.observed_s < cfg.min_observation_s
        values: dict[str, object] = {'observed_s': self.observed_s, 'warming_up': warming,
                                     'window_s': cfg.window_s,
                                     'rejected_low_speed': self.rejected['low speed'],
                                     'rejected_profile_gap': self.rejected['profile gap']}
        ratios = self.ratios()
        for band, (ratio, z) in ratios.items():
            for j, point in enumerate(self.points):
                values[f'{band}_{point}_ratio'] = float(ratio[j])
                values[f'{band}_{point}_z'] = float(z[j])
        # estimate_period_s = inf: never here (the node estimates in a worker process).
        if not warming and math.isfinite(cfg.estimate_period_s) and \
                self.observed_s - self._estimated_at >= cfg.estimate_period_s:
            self._estimate = self.effective_damping()
            self._estimated_at = self.observed_s
        values.update(self._estimate)
        for point in POINTS:
            if point in self.points or point in self.faults:
                values[f'{point}_sensor_fault'] = self.faults.get(point, '')
        if self.faults:
            return tp.ERROR, fault_message(self.faults), values
        level = max(self._levels.values())
        if warming:
            return tp.OK, (f'warming up: {self.observed_s:.0f} of {cfg.min_observation_s:g} s '
                           'observed'), values
        raised = [f'{band} band {ratios[band][0][self.points.index(point)]:.2f}x predicted at '
                  f'{point}' for (band, point), lv in self._levels.items() if lv > tp.OK]
        if not raised:
            return tp.OK, 'measured matches predicted in the suspension bands', values
        nominal_c = self.params.bogie_zeta(1)[1]
        hint = ''
        if self._estimate:
            front, rear = self._estimate['zeta_c_front_eff'], self._estimate['zeta_c_rear_eff']
            side = 'rear' if rear < front else 'front'
            hint = (f'; effective zeta_c front {front:.3f}, rear {rear:.3f} (nominal '
                    f'{nominal_c:.3f}): {side} secondary damping low' if min(front, rear)
                    < nominal_c / cfg.clear_ratio else
                    f'; effective zeta_b {self._estimate["zeta_b_eff"]:.3f}')
        return level, ', '.join(raised) + hint, values
