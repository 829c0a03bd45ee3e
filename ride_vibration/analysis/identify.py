"""
Damping identification from measured carbody accelerations and the recorded inputs.

The question: which vertical damping (ζ_c, ζ_b of eq 46, front and rear bogie separately
where the data tell them apart) makes the model explain what the IMUs measured?

Method (spectral, so that chainage need only be approximately right):

1. The recorded speed and track profile give the four axle irregularities η₁..η₄ (eq 2) at
   the model rate, as the node computes them; they are anti-alias decimated to the analysis
   rate, as are the measured accelerations (gravity and sensor bias removed).
2. Over Hann-windowed segments (Welch), the measured auto-spectra S_p(f) at each point p and
   the 4×4 cross-spectra S_ηη(f) of the axle inputs are formed per segment.
3. The model's spectrum at p is α·h_p S_ηη h_pᴴ + N_p, with h_p(f) the acceleration response
   to each axle (the coupled per-bogie model, ``model/coupled.py``), α a jointly estimated
   track level (the recorded profile's scale may be off: a track-geometry car's transfer
   function, a different measuring base) and N_p each sensor's white noise floor. The track
   spectrum is never assumed: only its *recorded* shape enters, and its level is estimated.
4. ζ's, log α and log N_p minimise Σ (log S_p − log model)² over the band (the log makes the
   Welch scatter the same at every frequency and level). The constant log bias of a Welch
   estimate is absorbed by α and N_p.
5. Confidence intervals: delete-a-group jackknife over groups of consecutive segments
   (independent stretches of track), t quantile with G − 1 degrees of freedom.

What the data cannot determine is said, not guessed: a front/rear split whose 95 % interval
is wider than ±``PER_BOGIE_TOLERANCE`` of the value is reported as one value for both bogies,
and a level whose common interval is wider than ±``DETERMINED_TOLERANCE`` is withheld.
Stiffnesses, masses, the longitudinal and track damping and the carbody's structural damping
ζ_m are held at the nominal vehicle's values (``calibrate`` fits stiffnesses from modes).
"""

from __future__ import annotations

import dataclasses
import math
from fractions import Fraction

import numpy as np
import scipy.optimize
import scipy.signal
import scipy.stats

from ride_vibration.analysis.identify_inputs import RecordedInputs, axle_input_series, read_inputs
from ride_vibration.analysis.measured import MeasuredSignals, read_measured, working_points
from ride_vibration.bag import BagReader
from ride_vibration.errors import RideVibrationError
from ride_vibration.model import coupled
from ride_vibration.model.points import point_positions
from ride_vibration.params import POINTS, REAR_SECTION, VehicleParams
from ride_vibration.plotting import figure, save_figure
from ride_vibration.units import NS

#: A front/rear split is reported when each 95 % half-width is within this share of its value.
PER_BOGIE_TOLERANCE = 0.25
#: A level (ζ_c or ζ_b) is reported when its 95 % half-width is within this share.
DETERMINED_TOLERANCE = 0.5
LEVELS = ('zeta_c', 'zeta_b')
ZETA_LOG_RANGE = (math.log(1e-4), math.log(5.0))
#: A point whose median band power is below this share of the loudest point's is not read.
DEAD_SENSOR = 1e-12
#: Frequencies of the Welch grid the band must hold: a log-PSD fit of up to four ratios, a
#: level and a noise floor per point needs more values than unknowns at every point.
MIN_BAND_BINS = 8
SIDES = ('front', 'rear')
METHOD = ('log-PSD fit of the measured accelerations to the coupled model driven by the '
          'recorded axle inputs (jointly estimated track level and sensor noise), '
          'delete-a-group jackknife 95 % intervals')


@dataclasses.dataclass(frozen=True)
class IdentifyOptions:
    """Band (Hz), analysis rate (Hz), Welch segment (s), jackknife groups, structure."""

    fmin: float = 0.5
    fmax: float = 20.0
    analysis_rate: int = 100
    segment_s: float = 40.96
    groups: int = 8
    model_rate: int = 1000
    per_bogie: str = 'auto'    # auto: split where the data determine it; yes; no

    def __post_init__(self) -> None:
        """Validate (one-line errors)."""
        if not (0 < self.fmin < self.fmax < self.analysis_rate / 2.5):
            raise RideVibrationError(f'the band must satisfy 0 < fmin < fmax < '
                                     f'{self.analysis_rate / 2.5:g} Hz, got {self.fmin:g}..'
                                     f'{self.fmax:g}')
        if (self.fmax - self.fmin) * self.segment_s < MIN_BAND_BINS:
            raise RideVibrationError(
                f'the band {self.fmin:g}-{self.fmax:g} Hz is narrower than {MIN_BAND_BINS} '
                f'steps of the {1 / self.segment_s:.3g} Hz resolution of {self.segment_s:g}-s '
                f'segments: widen it to at least {MIN_BAND_BINS / self.segment_s:.3g} Hz')
        if self.segment_s * self.fmin < 4:
            raise RideVibrationError(f'segments of {self.segment_s:g} s resolve too few '
                                     f'periods of {self.fmin:g} Hz (need >= 4)')
        if self.groups < 3:
            raise RideVibrationError('the jackknife needs at least 3 groups')
        if self.per_bogie not in ('auto', 'yes', 'no'):
            raise RideVibrationError(f'per_bogie must be auto, yes or no, got {self.per_bogie!r}')


@dataclasses.dataclass
class Spectra:
    """Per-segment spectra in the band: measured (seg, f, point), inputs (seg, f, 4, 4)."""

    f_hz: np.ndarray
    measured: np.ndarray
    inputs: np.ndarray
    points: tuple[str, ...]
    segment_s: float
    used_s: float
    notes: list[str]


@dataclasses.dataclass
class Estimate:
    """One identified value with its 95 % interval; ``value`` None when not determined."""

    value: float | None
    low: float | None
    high: float | None
    determined: bool
    note: str = ''

    def as_dict(self) -> dict:
        """Return a JSON-ready dict."""
        return dataclasses.asdict(self)


@dataclasses.dataclass
class Identification:
    """Result of :func:`identify`: estimates, fit quality, spectra to plot, what it assumed."""

    estimates: dict[str, Estimate]       # 'zeta_c', 'zeta_c_front', ... as reported
    structure: dict[str, str]            # level -> 'per_bogie' | 'common'
    track_level: Estimate
    noise_psd: dict[str, float]
    residual_db: dict[str, float]
    f_hz: np.ndarray
    measured_psd: np.ndarray
    fitted_psd: np.ndarray
    points: tuple[str, ...]
    segments: int
    used_s: float
    undetermined: list[str]
    notes: list[str]
    params: VehicleParams

    def summary(self) -> dict:
        """Return what was found, JSON-ready (no spectra)."""
        return {'estimates': {k: e.as_dict() for k, e in self.estimates.items()},
                'structure': self.structure, 'track_level': self.track_level.as_dict(),
                'noise_psd': self.noise_psd, 'residual_db': self.residual_db,
                'points': list(self.points),
                'segments': self.segments, 'used_s': self.used_s,
                'undetermined': self.undetermined, 'notes': self.notes, 'method': METHOD}


# -- data ----------------------------------------------------------------------------------


def resample(x: np.ndarray, rate: float, target: int) -> np.ndarray:
    """Anti-alias resample ``x`` (along axis 0) from ``rate`` to ``target`` Hz (polyphase)."""
    ratio = Fraction(target / rate).limit_denominator(1000)
    if abs(float(ratio) * rate - target) > 1e-6 * target:
        raise RideVibrationError(f'cannot resample {rate:g} Hz to {target} Hz')
    if ratio == 1:
        return x
    return scipy.signal.resample_poly(x, ratio.numerator, ratio.denominator, axis=0)


def _segment_ffts(x: np.ndarray, n: int, window: np.ndarray) -> np.ndarray:
    """Return the windowed FFTs of half-overlapping segments of x (samples, channels)."""
    starts = np.arange(0, x.shape[0] - n + 1, n // 2)
    segs = np.stack([scipy.signal.detrend(x[a:a + n], axis=0) for a in starts])
    return np.fft.rfft(segs * window[None, :, None], axis=1), starts


def spectra(measured: MeasuredSignals, inputs: RecordedInputs, params: VehicleParams,
            options: IdentifyOptions, source: object) -> Spectra:
    """
    Return the per-segment measured and input spectra in the band.

    Of arrays, not a bag (:func:`identify` reads one): ``source`` names the recording in
    messages.
    """
    points = working_points(measured, source, 'identify from')
    notes = list(measured.notes)
    y, u, cov = _common_series(measured, inputs, params, options, points, notes, source)
    fa, n = options.analysis_rate, len(u)
    nper = int(round(options.segment_s * fa))
    if n < 2 * nper:
        raise RideVibrationError(f'{source}: {n / fa:.0f} s of measurements; identify '
                                 f'needs at least {2 * nper / fa:.0f} s (two segments)')
    window = scipy.signal.get_window('hann', nper)
    scale = 2.0 / (fa * np.sum(window ** 2))              # one-sided density, per Hz
    Y, starts = _segment_ffts(y, nper, window)
    U, _ = _segment_ffts(u, nper, window)
    f = np.fft.rfftfreq(nper, 1.0 / fa)
    band = (f >= options.fmin) & (f <= options.fmax)
    if band.sum() < MIN_BAND_BINS:  # the segment rounded to whole samples
        raise RideVibrationError(f'{options.fmin:g}-{options.fmax:g} Hz holds {band.sum()} '
                                 f'frequencies of {nper / fa:g}-s segments; the fit needs '
                                 f'{MIN_BAND_BINS}: widen the band')
    whole = np.array([cov[a:a + nper].all() for a in starts])
    if not whole.all():
        notes.append(f'{int((~whole).sum())} of {whole.size} segments left out: the recorded '
                     'profile does not reach every axle there')
    if whole.sum() < 2:
        raise RideVibrationError(f'{source}: fewer than two segments with the recorded '
                                 'profile under every axle')
    Y, points = _sensing_points(Y[whole][:, band], points, source, options, notes)
    U = U[whole][:, band]
    if not np.all(np.abs(U).sum(axis=(0, 2)) > 0):
        raise RideVibrationError(f'{source}: the recorded profile under the axles has no '
                                 f'content in {options.fmin:g}-{options.fmax:g} Hz: nothing '
                                 'to identify against')
    return Spectra(f[band], scale * np.abs(Y) ** 2,
                   scale * U[:, :, :, None] * np.conj(U[:, :, None, :]), points,
                   nper / fa, float(whole.sum()) * nper / fa / 2 + nper / fa / 2, notes)


def _common_series(measured: MeasuredSignals, inputs: RecordedInputs, params: VehicleParams,
                   options: IdentifyOptions, points: tuple[str, ...], notes: list[str],
                   source: object) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return the points (n, p), axle inputs (n, 4) and profile coverage (n) where all read."""
    t0 = max(int(measured.stamps_ns[p][0]) for p in points)
    t1 = min(int(measured.stamps_ns[p][-1]) for p in points)
    fa = options.analysis_rate
    series = []
    for p in points:
        keep = (measured.stamps_ns[p] >= t0) & (measured.stamps_ns[p] <= t1)
        series.append(resample(measured.accel[p][keep], measured.rate_hz[p], fa))
    eta, covered, more = axle_input_series(inputs, params, t0, t1 + NS // options.model_rate,
                                           options.model_rate, source)
    notes += more
    u = resample(eta, options.model_rate, fa)
    step = options.model_rate // fa if options.model_rate % fa == 0 else None
    if step is None:
        raise RideVibrationError(f'the analysis rate {fa} Hz must divide the model rate '
                                 f'{options.model_rate} Hz')
    n = min(min(len(s) for s in series), len(u))
    cov = covered[:len(covered) - len(covered) % step].reshape(-1, step).all(axis=1)[:n]
    return np.column_stack([s[:n] for s in series]), u[:n], cov


def _sensing_points(Y: np.ndarray, points: tuple[str, ...], path: object,
                    options: IdentifyOptions,
                    notes: list[str]) -> tuple[np.ndarray, tuple[str, ...]]:
    """Return the measured spectra and points less the sensors with no content in the band."""
    # A stuck sensor leaves only rounding: far below the others (and zero bins would break
    # the log fit).
    level = np.median(np.abs(Y) ** 2, axis=(0, 1))
    alive = [j for j in range(len(points))
             if level[j] > DEAD_SENSOR * level.max() and np.all(np.abs(Y[:, :, j]) > 0)]
    if len(alive) == len(points):
        return Y, points
    dead = [p for j, p in enumerate(points) if j not in alive]
    if not alive:
        raise RideVibrationError(f'{path}: no measured acceleration has content in '
                                 f'{options.fmin:g}-{options.fmax:g} Hz (dead sensors?)')
    notes.append(f'{", ".join(dead)} left out: no content in {options.fmin:g}-'
                 f'{options.fmax:g} Hz (a dead or clipped sensor?)')
    return Y[:, :, alive], tuple(points[j] for j in alive)


# -- model and fit -------------------------------------------------------------------------


def _names(structure: dict[str, str]) -> list[str]:
    out = []
    for level in LEVELS:
        out += [f'{level}_{side}' for side in SIDES] if structure[level] == 'per_bogie' \
            else [level]
    return out


def vehicle_with(nominal: VehicleParams, values: dict[str, float]) -> VehicleParams:
    """Return the nominal vehicle with the damping ``values`` (reported names) applied."""
    params = nominal
    for bogie, side in ((1, 'front'), (2, 'rear')):
        kw = {level: values.get(f'{level}_{side}', values.get(level)) for level in LEVELS}
        params = params.with_bogie_damping(bogie, **kw)
    return params


def model_psd(params: VehicleParams, f_hz: np.ndarray, inputs: np.ndarray,
              points: tuple[str, ...]) -> np.ndarray:
    """Return h_p S_ηη h_pᴴ (f, point): the model's acceleration PSD for the input spectra."""
    omega = 2 * np.pi * f_hz
    x = point_positions(params)[[POINTS.index(p) for p in points]]
    h = -omega[:, None, None] ** 2 * coupled.axle_transfer(params, omega, x)
    return ((h @ inputs) * np.conj(h)).sum(axis=-1).real


class _Fit:
    """The log-PSD least squares for one structure and one set of segments."""

    def __init__(self, nominal: VehicleParams, sp: Spectra, structure: dict[str, str],
                 segments: np.ndarray) -> None:
        self.nominal, self.sp, self.structure = nominal, sp, structure
        self.names = _names(structure)
        self.measured = sp.measured[segments].mean(axis=0)
        self.inputs = sp.inputs[segments].mean(axis=0)
        self.log_measured = np.log(self.measured)
        self._cache: dict[tuple, np.ndarray] = {}

    def unpack(self, theta: np.ndarray) -> tuple[dict[str, float], float, np.ndarray]:
        k = len(self.names)
        # Ratios held in 1e-4..5 (a flat residual beyond: an undetermined ratio stops there
        # and its jackknife interval says so), levels within the floating-point range.
        zeta = np.exp(np.clip(theta[:k], ZETA_LOG_RANGE[0], ZETA_LOG_RANGE[1]))
        rest = np.exp(np.clip(theta[k:], -700.0, 700.0))
        return dict(zip(self.names, zeta)), float(rest[0]), rest[1:]

    def physical(self, theta: np.ndarray) -> np.ndarray:
        """Return [ratios, level, noise floors] of θ as one array."""
        values, level, noise = self.unpack(theta)
        return np.concatenate([list(values.values()), [level], noise])

    def predicted(self, theta: np.ndarray) -> np.ndarray:
        values, level, noise = self.unpack(theta)
        key = tuple(theta[:len(self.names)])
        psd = self._cache.get(key)
        if psd is None:   # the Jacobian's level and noise columns reuse the model
            if len(self._cache) > 16:
                self._cache.clear()
            psd = self._cache[key] = model_psd(vehicle_with(self.nominal, values),
                                               self.sp.f_hz, self.inputs, self.sp.points)
        return level * psd + noise[None, :]

    def residual(self, theta: np.ndarray) -> np.ndarray:
        return (self.log_measured - np.log(self.predicted(theta))).ravel()

    def start(self) -> np.ndarray:
        zeta = [self.nominal.zeta_c if n.startswith('zeta_c') else self.nominal.zeta_b
                for n in self.names]
        psd = model_psd(self.nominal, self.sp.f_hz, self.inputs, self.sp.points)
        level = float(np.median(self.measured / psd))
        noise = np.maximum(np.percentile(self.measured, 5, axis=0) / 10, 1e-12)
        return np.log(np.concatenate([zeta, [level], noise]))

    def solve(self, theta0: np.ndarray) -> np.ndarray:
        # Levenberg-Marquardt (MINPACK): the log parameters need no bounds, and its QR
        # steps are far cheaper than the bounded trust region's SVDs here.
        result = scipy.optimize.least_squares(self.residual, theta0, method='lm', x_scale=1.0,
                                              diff_step=1e-4, xtol=1e-8, ftol=1e-10)
        return result.x


def _jackknife(nominal: VehicleParams, sp: Spectra, structure: dict[str, str],
               groups: int, theta: np.ndarray) -> tuple[np.ndarray, float]:
    """Return the jackknife standard errors of exp(θ) and the t quantile (95 %)."""
    nseg = sp.measured.shape[0]
    g = min(groups, nseg)
    label = np.arange(nseg) * g // nseg
    replicas = []
    for i in range(g):
        fit = _Fit(nominal, sp, structure, label != i)
        replicas.append(fit.physical(fit.solve(theta)))
    replicas = np.array(replicas)
    se = np.sqrt((g - 1) / g * ((replicas - replicas.mean(axis=0)) ** 2).sum(axis=0))
    return se, float(scipy.stats.t.ppf(0.975, g - 1))


def _fit_structure(nominal: VehicleParams, sp: Spectra, structure: dict[str, str],
                   groups: int) -> tuple[_Fit, np.ndarray, np.ndarray, float]:
    fit = _Fit(nominal, sp, structure, np.ones(sp.measured.shape[0], bool))
    theta = fit.solve(fit.start())
    se, t = _jackknife(nominal, sp, structure, groups, theta)
    return fit, theta, se, t


def identify(reader: BagReader, nominal: VehicleParams,
             options: IdentifyOptions = IdentifyOptions()) -> Identification:
    """Identify ζ_c and ζ_b (per bogie where determined) from a bag with IMU topics."""
    measured = read_measured(reader)
    sp = spectra(measured, read_inputs(reader), nominal, options, reader.path)
    return identify_spectra(sp, nominal, options)


def identify_spectra(sp: Spectra, nominal: VehicleParams,
                     options: IdentifyOptions = IdentifyOptions()) -> Identification:
    """Identify from prepared spectra (see :func:`identify`)."""
    notes = list(sp.notes)
    split = 'common' if options.per_bogie == 'no' else 'per_bogie'
    structure = {level: split for level in LEVELS}
    fit, theta, se, t = _fit_structure(nominal, sp, structure, options.groups)
    if options.per_bogie == 'auto':
        merged = dict(structure)
        for level in LEVELS:
            if structure[level] != 'per_bogie':
                continue
            values = fit.unpack(theta)[0]
            for side in SIDES:
                i = fit.names.index(f'{level}_{side}')
                if t * se[i] > PER_BOGIE_TOLERANCE * values[f'{level}_{side}']:
                    merged[level] = 'common'
        if merged != structure:
            for level in LEVELS:
                if merged[level] != structure[level]:
                    notes.append(f'{level}: front and rear not told apart within ±'
                                 f'{PER_BOGIE_TOLERANCE:.0%} by these data: one value for both')
            structure = merged
            fit, theta, se, t = _fit_structure(nominal, sp, structure, options.groups)
    estimates, undetermined = {}, []
    values, _, noise = fit.unpack(theta)
    for i, name in enumerate(fit.names):
        value = values[name]
        half = t * se[i]
        ok = half <= DETERMINED_TOLERANCE * value
        if ok:
            estimates[name] = Estimate(value, max(value - half, 0.0), value + half, True)
        else:
            estimates[name] = Estimate(None, None, None, False,
                                       f'95 % interval ±{half:.3g} wider than ±'
                                       f'{DETERMINED_TOLERANCE:.0%} of {value:.3g}')
            undetermined.append(name)
    for level in LEVELS:
        if structure[level] == 'common':
            undetermined += [f'{level}_{side}' for side in SIDES]
    k = len(fit.names)
    level = float(fit.physical(theta)[k])
    track = Estimate(level, max(level - t * se[k], 0.0), level + t * se[k], True,
                     'recorded profile scale that best explains the measurements (1 = as '
                     'recorded)')
    predicted = fit.predicted(theta)
    resid = 10 * np.log10(fit.measured / predicted)
    nseg = sp.measured.shape[0]
    return Identification(
        estimates, structure, track, dict(zip(sp.points, noise.tolist())),
        {p: float(np.sqrt(np.mean(resid[:, j] ** 2))) for j, p in enumerate(sp.points)},
        sp.f_hz, fit.measured, predicted,
        sp.points, nseg, sp.used_s, undetermined + NOT_IDENTIFIED, notes,
        vehicle_with(nominal, {n: e.value for n, e in estimates.items() if e.determined}))


#: Held at the nominal values: the spectra do not separate them from the damping ratios.
NOT_IDENTIFIED = ['stiffnesses (k_zc, k_zb, k_xc, k_xb, k_thc; see calibrate)',
                  'structural damping zeta_m', 'longitudinal damping c_xc, c_xb',
                  'track damping c_zs']


def vehicle_entries(result: Identification, source: str,
                    band: tuple[float, float]) -> tuple[dict, tuple]:
    """
    Return the (section, name) -> (value, provenance) entries and removals for the file.

    A per-bogie level writes the front value under ``damping`` and the rear under
    ``rear_bogie``; a common one writes ``damping`` and drops a rear override; an
    undetermined level keeps the nominal entries.
    """
    entries, remove = {}, []
    for level in LEVELS:
        names = ([(f'{level}_front', 'damping'), (f'{level}_rear', REAR_SECTION)]
                 if result.structure[level] == 'per_bogie' else [(level, 'damping')])
        if not all(result.estimates[name].determined for name, _ in names):
            continue
        for name, section in names:
            e = result.estimates[name]
            entries[(section, level)] = (e.value, (
                f'identified from {source} by ride-vibration identify ({METHOD}); '
                f'95 % interval {e.low:.4g}..{e.high:.4g}; {result.used_s:.0f} s, '
                f'{band[0]:g}-{band[1]:g} Hz, {result.segments} segments'))
        if len(names) == 1:
            remove.append((REAR_SECTION, level))
    return entries, tuple(remove)


def plot_identification(result: Identification, path: str, title: str) -> None:
    """Write the measured and fitted PSD of each point (log scale) to ``path`` (PNG)."""
    fig = figure(figsize=(8, 2.6 * len(result.points) + 0.6), layout='constrained')
    axes = fig.subplots(len(result.points), 1, sharex=True, squeeze=False)[:, 0]
    for j, (ax, point) in enumerate(zip(axes, result.points)):
        ax.semilogy(result.f_hz, result.measured_psd[:, j], label='measured', lw=0.8)
        ax.semilogy(result.f_hz, result.fitted_psd[:, j], label='fitted model', lw=1.2)
        ax.set_ylabel('PSD, (m/s²)²/Hz')
        ax.set_title(f'{point}: residual {result.residual_db[point]:.2f} dB r.m.s.',
                     fontsize=9)
        ax.grid(True, which='both', alpha=0.3)
        ax.legend(fontsize=8)
    axes[-1].set_xlabel('frequency, Hz')
    fig.suptitle(title, fontsize=10)
    save_figure(fig, path, dpi=110)
