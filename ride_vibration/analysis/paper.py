"""
The paper's Figs 2-5 and its findings, each measured as a number on this implementation.

Conventions (the paper leaves them open; held fixed here):

- *Undamped* means every damper zero (suspension, longitudinal, track and structural:
  ``VehicleParams.undamped``); *reference* ζ_b = 0.22, ζ_c = 0.12; *doubled* 0.44 / 0.24.
- Fig 4: ζ_b is held at the reference 0.22 while ζ_c sweeps 0.01-1.0; the response is read
  at the paper's 1.17 Hz and 8.2 Hz (the model's modes lie within 0.15 % of them).
- A "level" comparison over a frequency range uses the geometric mean of the ratio of two
  response curves in third-octave bands, so that undamped resonance spikes and
  geometric-filtering zeros (both singular on any grid) do not decide it.
- Bending-dominated window: on the ORE high-quality track, the centre acceleration PSD's
  peak in the bending band 7-9.5 Hz over its peak in the bounce band 0.5-2 Hz, swept over
  speed in 1 km/h steps; the window is where that ratio exceeds 1 (edges interpolated).
- Rear-bogie dip: the 0.5-20 Hz band r.m.s. of the acceleration above each bogie over the
  same speed sweep; the dip is an interior local minimum of the rear curve while the front
  one rises monotonically.
"""

from __future__ import annotations

import dataclasses
import pathlib

import numpy as np
import scipy.optimize

from ride_vibration.analysis.damping import (carbody_transfer, interior_minimum,
                                             point_responses)
from ride_vibration.model.beam import carbody_modes
from ride_vibration.model.modes import natural_modes
from ride_vibration.model.points import point_positions, point_weights
from ride_vibration.model.response import (acceleration_psd, acceleration_response, band_rms,
                                           displacement_response)
from ride_vibration.output_file import write_output_text
from ride_vibration.params import POINTS, VehicleParams
from ride_vibration.plotting import figure, save_figure
from ride_vibration.track.spectra import track_spectrum

REFERENCE = (0.22, 0.12)            #: (ζ_b, ζ_c)
DOUBLED = (0.44, 0.24)
SPEEDS_KMH = (100.0, 200.0)
FIG4_FREQUENCIES_HZ = (1.17, 8.2)
FIG4_ZETA_C = np.linspace(0.01, 1.0, 100)
BOUNCE_BAND_HZ = (0.5, 2.0)
BENDING_BAND_HZ = (7.0, 9.5)
RMS_BAND_HZ = (0.5, 20.0)
SWEEP_KMH = np.arange(80.0, 231.0, 1.0)
TRACK = 'ore-good'
#: The paper's ten undamped frequencies (section 4), Hz.
PAPER_FREQUENCIES = (
    ('symmetric', 'low (carbody) bounce', 1.17),
    ('symmetric', 'bogie forward', 3.76),
    ('symmetric', 'high (bogie) bounce', 6.61),
    ('symmetric', 'carbody symmetric bending', 8.20),
    ('symmetric', 'bogie pitch', 9.63),
    ('antisymmetric', 'low (carbody) pitch', 1.46),
    ('antisymmetric', 'bogie forward', 3.81),
    ('antisymmetric', 'bogie antisymmetric bounce', 6.66),
    ('antisymmetric', 'high (bogie) pitch', 9.61),
    ('antisymmetric', 'carbody antisymmetric bending', 22.25),
)
_FIG_F = np.linspace(0.02, 25.0, 1250)
_SWEEP_F = np.geomspace(0.3, 25.0, 1200)


@dataclasses.dataclass(frozen=True)
class Finding:
    """One finding of the paper and what this implementation gives for it."""

    claim: str          #: the paper's statement (docs/model-notes.md)
    measure: str        #: how it is measured here
    value: str          #: the number(s)
    reproduced: bool
    note: str = ''      #: why not, or what to keep in mind


def _kmh(speed_kmh: float) -> float:
    return speed_kmh / 3.6


def third_octave_ratio(f_hz: np.ndarray, numerator: np.ndarray,
                       denominator: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return third-octave band centres and the geometric-mean ratio of two curves per band."""
    edges = 2.0 ** (np.arange(np.floor(3 * np.log2(f_hz[0])),
                              np.ceil(3 * np.log2(f_hz[-1])) + 1) / 3)
    centres, ratios = [], []
    for low, high in zip(edges[:-1], edges[1:]):
        keep = (f_hz >= low) & (f_hz < high)
        if keep.sum() >= 3:
            centres.append(np.sqrt(low * high))
            ratios.append(np.exp(np.mean(np.log(numerator[keep] / denominator[keep]))))
    return np.array(centres), np.array(ratios)


def crossover_hz(centres: np.ndarray, ratios: np.ndarray) -> float:
    """Return the frequency of the last upward crossing of ratio 1 (log-interpolated)."""
    above = ratios > 1
    rises = np.flatnonzero(~above[:-1] & above[1:])
    if not len(rises) or not above[rises[-1] + 1:].all():
        return float('nan')
    k = rises[-1]
    t = -np.log(ratios[k]) / (np.log(ratios[k + 1]) - np.log(ratios[k]))
    return float(centres[k] * (centres[k + 1] / centres[k]) ** t)


def fig4_curves(params: VehicleParams) -> dict[float, np.ndarray]:
    """Return |ω²H̄| at the centre, shaped (2 frequencies, ζ_c), per speed (km/h)."""
    f = np.array(FIG4_FREQUENCIES_HZ)
    transfer = carbody_transfer(params, [(REFERENCE[0], z) for z in FIG4_ZETA_C], f)
    h = point_responses(params, transfer, [_kmh(v) for v in SPEEDS_KMH])[:, :, 0, :]
    magnitude = (2 * np.pi * f) ** 2 * np.abs(h)                # (ζ_c, speeds, f)
    return {v: magnitude[:, s, :].T for s, v in enumerate(SPEEDS_KMH)}


def bending_minimum(params: VehicleParams, speed_kmh: float) -> float | None:
    """Return the ζ_c minimising the centre response at 8.2 Hz strictly inside 0.01-1, or None."""
    curve = fig4_curves(params)[speed_kmh][1]
    k = interior_minimum(curve)
    if k is None:
        return None

    def cost(zeta_c: float) -> float:
        damped = params.with_damping(zeta_b=REFERENCE[0], zeta_c=zeta_c)
        return float(np.abs(acceleration_response(damped, _kmh(speed_kmh),
                                                  [FIG4_FREQUENCIES_HZ[1]])[0, 0]))

    bounds = (FIG4_ZETA_C[k - 1], FIG4_ZETA_C[k + 1])
    return float(scipy.optimize.minimize_scalar(cost, bounds=bounds, method='bounded',
                                                options={'xatol': 1e-5}).x)


def speed_sweep(params: VehicleParams) -> dict[str, np.ndarray]:
    """Return the ORE-track sweep: bending/bounce peak ratio (centre), band r.m.s. per point."""
    f = _SWEEP_F
    speeds = SWEEP_KMH / 3.6
    h = point_responses(params, carbody_transfer(params, [(params.zeta_b, params.zeta_c)], f),
                        speeds)[0]
    spectrum = track_spectrum(TRACK)
    track = np.array([spectrum.G_f(f, v) for v in speeds])
    psd = (2 * np.pi * f) ** 4 * np.abs(h) ** 2 * track[:, None, :]     # (speeds, 3, f)
    bounce = (f >= BOUNCE_BAND_HZ[0]) & (f <= BOUNCE_BAND_HZ[1])
    bending = (f >= BENDING_BAND_HZ[0]) & (f <= BENDING_BAND_HZ[1])
    ratio = psd[:, 0, bending].max(axis=1) / psd[:, 0, bounce].max(axis=1)
    rms = band_rms(f, psd.reshape(-1, len(f)), *RMS_BAND_HZ).reshape(len(speeds), 3)
    return {'speed_kmh': SWEEP_KMH, 'bending_to_bounce': ratio, 'rms': rms}


def speed_window(speed_kmh: np.ndarray, ratio: np.ndarray) -> list[tuple[float, float]]:
    """Return the speed intervals where ratio > 1, edges linearly interpolated."""
    above = ratio > 1
    edges = []
    for k in np.flatnonzero(above[1:] != above[:-1]):
        t = (1 - ratio[k]) / (ratio[k + 1] - ratio[k])
        edges.append(float(speed_kmh[k] + t * (speed_kmh[k + 1] - speed_kmh[k])))
    if above[0]:
        edges.insert(0, float(speed_kmh[0]))
    if above[-1]:
        edges.append(float(speed_kmh[-1]))
    return list(zip(edges[::2], edges[1::2]))


def _finding_centre_symmetric(params: VehicleParams) -> Finding:
    _, anti = point_weights(params, carbody_modes(params), point_positions(params))
    relative = np.abs(anti[0]).max() / np.abs(anti[1:]).max()
    return Finding('At the carbody centre only the symmetric modes contribute.',
                   'largest antisymmetric weight at x = L/2 (lever arm L/2 − x, X₃(L/2)) '
                   'relative to above the bogies (eqs 41, 43)',
                   f'{relative:.1e}', relative < 1e-9)


def _finding_front_rear(params: VehicleParams) -> Finding:
    f = _FIG_F[_FIG_F >= 0.5]
    undamped = np.abs(displacement_response(params.undamped(), _kmh(200), f))
    damped = np.abs(displacement_response(params, _kmh(200), f))
    same = np.max(np.abs(undamped[1] - undamped[2]) / undamped[1])
    spread = np.max(np.abs(20 * np.log10(damped[1] / damped[2])))
    return Finding('Undamped, the response above the front and the rear bogie is identical; '
                   'with damping it differs.',
                   '200 km/h, 0.5-25 Hz: max |H_front − H_rear|/|H_front| undamped; '
                   'max |20 log₁₀(H_front/H_rear)| at reference damping',
                   f'undamped {same:.1e}; damped up to {spread:.1f} dB',
                   same < 1e-6 and spread > 1.0)


def _finding_crossover(params: VehicleParams) -> Finding:
    f = np.geomspace(0.5, 25.0, 4000)
    undamped = np.abs(displacement_response(params.undamped(), _kmh(200), f))
    damped = np.abs(displacement_response(params, _kmh(200), f))
    crossings, worst_low = [], 0.0
    for point in range(3):
        centres, ratios = third_octave_ratio(f, damped[point], undamped[point])
        crossings.append(crossover_hz(centres, ratios))
        worst_low = max(worst_low, ratios[centres < 10].max())
    ok = all(10.0 <= c <= 14.0 for c in crossings)
    value = ', '.join(f'{p} {c:.1f} Hz' for p, c in zip(POINTS, crossings))
    return Finding('Damping lowers the response below ≈ 12 Hz and raises it above.',
                   '200 km/h, reference vs undamped |H̄|: third-octave geometric-mean ratio; '
                   'the frequency above which it stays > 1 (up to 25 Hz)',
                   f'crossover {value}; largest band ratio below 10 Hz {worst_low:.2f}', ok,
                   'below the crossover damping lowers the resonances but fills the '
                   'geometric-filtering zeros, so a few bands between them (2-5 Hz) '
                   'rise slightly, as the paper says ("levels off the filtering")')


def _finding_fig4(params: VehicleParams) -> list[Finding]:
    curves = fig4_curves(params)
    falling = {v: bool(np.all(np.diff(curves[v][0]) < 0)) for v in SPEEDS_KMH}
    bounce = Finding('At the low-bounce resonance the centre response falls monotonically as '
                     'ζ_c grows.',
                     '|ω²H̄| at the centre, 1.17 Hz, ζ_c 0.01-1.0, ζ_b = 0.22, strictly '
                     'decreasing at 100 and 200 km/h',
                     ', '.join(f'{v:g} km/h: {"decreasing" if d else "not monotone"} '
                               f'({curves[v][0][0]:.0f} → {curves[v][0][-1]:.0f} (m/s²)/m)'
                               for v, d in falling.items()),
                     all(falling.values()))
    minima = {v: bending_minimum(params, v) for v in SPEEDS_KMH}
    described = {v: 'none (minimum at the range end)' if z is None else f'ζ_c = {z:.3f}'
                 for v, z in minima.items()}
    text = ', '.join(f'{v:g} km/h: {d}' for v, d in described.items())
    at_200 = minima[200.0]
    bending = Finding('At the bending resonance a ζ_c minimises the centre response at some '
                      'speeds (200 km/h: about 0.36), not at others (none at 100 km/h).',
                      '|ω²H̄| at the centre, 8.2 Hz, interior minimum in ζ_c 0.01-1.0 '
                      '(bounded Brent refinement), ζ_b = 0.22',
                      text, minima[100.0] is None and at_200 is not None
                      and abs(at_200 - 0.36) <= 0.04)
    return [bounce, bending]


def _finding_doubled(params: VehicleParams) -> Finding:
    f = np.geomspace(0.3, 25.0, 4000)
    bounce = (f >= BOUNCE_BAND_HZ[0]) & (f <= BOUNCE_BAND_HZ[1])
    bending = (f >= BENDING_BAND_HZ[0]) & (f <= BENDING_BAND_HZ[1])
    high = f >= 15.0
    parts, ok = [], True
    for v in SPEEDS_KMH:
        ref = np.abs(acceleration_response(params.with_damping(*REFERENCE), _kmh(v), f))
        dbl = np.abs(acceleration_response(params.with_damping(*DOUBLED), _kmh(v), f))
        bounce_ratio = dbl[:, bounce].max(axis=1) / ref[:, bounce].max(axis=1)
        high_ratio = np.exp(np.mean(np.log(dbl[:, high] / ref[:, high]), axis=1))
        bend_ratio = dbl[0, bending].max() / ref[0, bending].max()
        ok &= bool(np.all(bounce_ratio < 1) and np.all(high_ratio > 1))
        ok &= bool(bend_ratio > 1) if v == 100.0 else bool(bend_ratio < 1)
        parts.append(f'{v:g} km/h: bounce peak ×{bounce_ratio.min():.2f}-'
                     f'{bounce_ratio.max():.2f}, > 15 Hz ×{high_ratio.min():.2f}-'
                     f'{high_ratio.max():.2f}, centre bending peak ×{bend_ratio:.2f}')
    return Finding('Doubling both damping ratios (0.44/0.24) lowers the bounce peak, raises '
                   'the response above ≈ 15 Hz, raises the centre bending-range peak at '
                   '100 km/h and lowers it at 200 km/h.',
                   'doubled/reference |ω²H̄|: 0.5-2 Hz peak (3 points), geometric mean over '
                   '15-25 Hz (3 points), centre 7-9.5 Hz peak', '; '.join(parts), ok,
                   'the parameters the ten frequencies leave free (lever arms, k_θc, c_xc) were '
                   'chosen so that these Fig. 3 findings hold (docs/model-notes.md): a check of '
                   'that choice, not an independent reproduction')


def _finding_window(sweep: dict[str, np.ndarray]) -> Finding:
    windows = speed_window(sweep['speed_kmh'], sweep['bending_to_bounce'])
    ok = (len(windows) == 1 and 145 <= windows[0][0] <= 160 and 165 <= windows[0][1] <= 180)
    text = '; '.join(f'{a:.0f}-{b:.0f} km/h' for a, b in windows) or 'none'
    peak = sweep['speed_kmh'][np.argmax(sweep['bending_to_bounce'])]
    return Finding('Under the ORE spectrum the centre PSD is dominated by the low bounce, '
                   'except in a speed window around ≈ 155-170 km/h where bending dominates.',
                   'ORE high-quality track, 80-230 km/h: centre PSD peak 7-9.5 Hz / peak '
                   '0.5-2 Hz > 1', f'window {text}, largest ratio at {peak:.0f} km/h '
                   f'({sweep["bending_to_bounce"].max():.2f})', ok,
                   'the paper\'s text centres the window on 170 km/h; the window depends on '
                   'the bands chosen for "bounce" and "bending"')


def _finding_rear_dip(sweep: dict[str, np.ndarray]) -> Finding:
    rms = sweep['rms']
    k = interior_minimum(rms[:, 2])
    front_rises = bool(np.all(np.diff(rms[:, 1]) > 0))
    at = 'none' if k is None else f'{sweep["speed_kmh"][k]:.0f} km/h ({rms[k, 2]:.3f} m/s²)'
    ok = k is not None and 105 <= sweep['speed_kmh'][k] <= 135 and front_rises
    front = 'rises monotonically' if front_rises else 'not monotone'
    return Finding('Above the rear bogie the PSD has a filtering dip near ≈ 120 km/h; above '
                   'the front bogie it rises with speed.',
                   'ORE high-quality track, 80-230 km/h: 0.5-20 Hz r.m.s. above each bogie; '
                   'interior minimum of the rear, monotone front',
                   f'rear minimum {at}; front {front} '
                   f'({rms[0, 1]:.3f} → {rms[-1, 1]:.3f} m/s²)', ok)


def findings(params: VehicleParams, sweep: dict[str, np.ndarray] | None = None) -> list[Finding]:
    """Measure every finding of the paper (docs/model-notes.md) on ``params`` (its damping)."""
    sweep = speed_sweep(params) if sweep is None else sweep
    return [_finding_centre_symmetric(params), _finding_front_rear(params),
            _finding_crossover(params), *_finding_fig4(params), _finding_doubled(params),
            _finding_window(sweep), _finding_rear_dip(sweep)]


def frequency_table(params: VehicleParams) -> list[dict]:
    """Return the paper's ten frequencies against this model's (named by kinetic energy)."""
    modes = natural_modes(params)
    rows = []
    for system, name, paper in PAPER_FREQUENCIES:
        model = min((m.frequency_hz for m in modes if m.system == system and m.name == name),
                    key=lambda value: abs(value - paper))
        rows.append({'system': system, 'mode': name, 'paper_hz': paper, 'model_hz': model,
                     'error_percent': 100 * (model - paper) / paper})
    return rows


_LABELS = {'center': 'in the centre', 'front': 'above the front bogie',
           'rear': 'above the rear bogie'}
_RESPONSE = 'response factor |H̄_c| (m/m)'
_ACCELERATION = 'acceleration response factor ((m/s²)/m)'
_PSD = 'acceleration PSD ((m/s²)²/Hz)'
_FREQUENCY = 'frequency (Hz)'


def _save(fig, path: pathlib.Path) -> str:
    fig.tight_layout()
    save_figure(fig, path, dpi=100)
    return str(path)


def plot_fig2(params: VehicleParams, path: pathlib.Path) -> str:
    """Fig 2: |H̄_c| at 200 km/h, undamped vs reference, (a) centre, (b) above the bogies."""
    undamped = np.abs(displacement_response(params.undamped(), _kmh(200), _FIG_F))
    damped = np.abs(displacement_response(params.with_damping(*REFERENCE), _kmh(200), _FIG_F))
    fig = figure(figsize=(8, 8))
    a, b = fig.subplots(2, 1, sharex=True)
    a.semilogy(_FIG_F, undamped[0], 'k:', label='ζ_c = 0, ζ_b = 0')
    a.semilogy(_FIG_F, damped[0], 'k-', label='ζ_c = 0.12, ζ_b = 0.22')
    b.semilogy(_FIG_F, undamped[1], 'k:', label='ζ_c = 0, ζ_b = 0')
    b.semilogy(_FIG_F, damped[1], 'b-.', label='above the front bogie, ζ_c = 0.12, ζ_b = 0.22')
    b.semilogy(_FIG_F, damped[2], 'r--', label='above the rear bogie, ζ_c = 0.12, ζ_b = 0.22')
    for axis, title in ((a, '(a) in the centre'), (b, '(b) above the two bogies')):
        axis.set(ylabel=_RESPONSE, title=f'Fig. 2 {title}, V = 200 km/h', ylim=(1e-4, 1e2))
        axis.grid(True, alpha=0.3)
        axis.legend(fontsize=8)
    b.set_xlabel(_FREQUENCY)
    return _save(fig, path)


def plot_fig3(params: VehicleParams, path: pathlib.Path) -> str:
    """Fig 3: |ω²H̄| at 100 and 200 km/h, reference vs doubled damping, three points."""
    fig = figure(figsize=(11, 10))
    axes = fig.subplots(3, 2, sharex=True)
    for col, v in enumerate(SPEEDS_KMH):
        ref = np.abs(acceleration_response(params.with_damping(*REFERENCE), _kmh(v), _FIG_F))
        dbl = np.abs(acceleration_response(params.with_damping(*DOUBLED), _kmh(v), _FIG_F))
        for row, point in enumerate(POINTS):
            axis = axes[row, col]
            axis.semilogy(_FIG_F, ref[row], 'k-', label='ζ_b = 0.22, ζ_c = 0.12')
            axis.semilogy(_FIG_F, dbl[row], 'k:', label='ζ_b = 0.44, ζ_c = 0.24')
            axis.set(title=f'({"abc"[row]}) {_LABELS[point]}, V = {v:g} km/h',
                     ylabel=_ACCELERATION, ylim=(1e-1, 3e3))
            axis.grid(True, alpha=0.3)
            axis.legend(fontsize=8)
    for axis in axes[-1]:
        axis.set_xlabel(_FREQUENCY)
    fig.suptitle('Fig. 3 Influence of suspension damping on the carbody acceleration response')
    return _save(fig, path)


def plot_fig4(params: VehicleParams, path: pathlib.Path) -> str:
    """Fig 4: centre |ω²H̄| at 1.17 Hz and 8.2 Hz against ζ_c (ζ_b = 0.22)."""
    curves = fig4_curves(params)
    fig = figure(figsize=(11, 4.5))
    axes = fig.subplots(1, 2)
    for k, (axis, f, tag) in enumerate(zip(axes, FIG4_FREQUENCIES_HZ,
                                           ('low resonance bounce', 'symmetrical bending'))):
        for v, style in zip(SPEEDS_KMH, ('k-', 'k--')):
            axis.plot(FIG4_ZETA_C, curves[v][k], style, label=f'V = {v:g} km/h')
            z = bending_minimum(params, v) if k == 1 else None
            if z is not None:
                axis.plot(z, np.interp(z, FIG4_ZETA_C, curves[v][k]), 'ro',
                          label=f'minimum ζ_c = {z:.2f}')
        axis.set(xlabel='ζ_c', ylabel=_ACCELERATION,
                 title=f'({"ab"[k]}) {tag} ({f:g} Hz), ζ_b = 0.22')
        axis.grid(True, alpha=0.3)
        axis.legend(fontsize=8)
    fig.suptitle('Fig. 4 Influence of the suspension damping on the centre acceleration')
    return _save(fig, path)


def plot_fig5(params: VehicleParams, path: pathlib.Path) -> str:
    """Fig 5: acceleration PSD at 100 and 200 km/h on the ORE high-quality track."""
    spectrum = track_spectrum(TRACK)
    f = _FIG_F[_FIG_F >= 0.2]
    psd = {v: acceleration_psd(params, _kmh(v), f, spectrum) for v in SPEEDS_KMH}
    fig = figure(figsize=(11, 10))
    axes = fig.subplots(3, 2)
    for row, point in enumerate(POINTS):
        for col, (log, prime) in enumerate(((True, ''), (False, "'"))):
            axis = axes[row, col]
            for v, style in zip(SPEEDS_KMH, ('k-', 'k:')):
                (axis.semilogy if log else axis.plot)(f, psd[v][row], style,
                                                      label=f'V = {v:g} km/h')
            axis.set(title=f'({"abc"[row]}{prime}) {_LABELS[point]}', ylabel=_PSD,
                     xlabel=_FREQUENCY, xlim=(0, 25) if log else (0, 12))
            if log:
                axis.set_ylim(1e-6, 1)
            axis.grid(True, alpha=0.3)
            axis.legend(fontsize=8)
    fig.suptitle('Fig. 5 Acceleration power spectral density, ORE high-quality track '
                 '(A = 4.032e-7 rad·m); left log scale, right linear')
    return _save(fig, path)


def plot_sweep(sweep: dict[str, np.ndarray], path: pathlib.Path) -> str:
    """Plot the speed sweep behind the geometric-filtering findings."""
    v = sweep['speed_kmh']
    fig = figure(figsize=(8, 8))
    a, b = fig.subplots(2, 1, sharex=True)
    a.semilogy(v, sweep['bending_to_bounce'], 'k-')
    a.axhline(1.0, color='r', lw=0.8)
    for low, high in speed_window(v, sweep['bending_to_bounce']):
        a.axvspan(low, high, color='orange', alpha=0.3, label=f'bending dominates '
                                                              f'{low:.0f}-{high:.0f} km/h')
    a.set(ylabel='centre PSD peak 7-9.5 Hz / peak 0.5-2 Hz',
          title='Geometric filtering on the ORE high-quality track')
    a.legend(fontsize=8)
    for k, style in zip(range(3), ('k-', 'b-.', 'r--')):
        b.plot(v, sweep['rms'][:, k], style, label=_LABELS[POINTS[k]])
    b.set(xlabel='V (km/h)', ylabel='acceleration r.m.s. 0.5-20 Hz (m/s²)')
    b.legend(fontsize=8)
    for axis in (a, b):
        axis.grid(True, alpha=0.3)
    return _save(fig, path)


def findings_markdown(rows: list[Finding], table: list[dict], figures: list[str]) -> str:
    """Return the findings page: every finding with its number, the frequency table."""
    count = sum(row.reproduced for row in rows)
    lines = ['# Dumitriu (vertical suspension): what this implementation reproduces', '',
             f'{count} of {len(rows)} findings reproduced. Reference vehicle of '
             '`config/reference_vehicle.yaml` (ζ_b = 0.22, ζ_c = 0.12 unless stated); '
             'the measures are defined in `ride_vibration/analysis/paper.py`.', '',
             '| finding (paper) | measured here | this implementation | reproduced |',
             '|---|---|---|---|']
    for row in rows:
        verdict = 'yes' if row.reproduced else '**NO**'
        value = row.value + (f' — {row.note}' if row.note else '')
        cells = [text.replace('|', '\\|') for text in (row.claim, row.measure, value)]
        lines.append(f'| {" | ".join(cells)} | {verdict} |')
    not_reproduced = [row for row in rows if not row.reproduced]
    if not_reproduced:
        lines += ['', '## Not reproduced', '']
        lines += [f'- {row.claim} Measured: {row.value}. {row.note}' for row in not_reproduced]
    lines += ['', '## Natural frequencies (undamped)', '',
              '| system | mode | paper (Hz) | model (Hz) | error (%) |', '|---|---|---|---|---|']
    lines += [f'| {r["system"]} | {r["mode"]} | {r["paper_hz"]:.2f} | {r["model_hz"]:.3f} | '
              f'{r["error_percent"]:+.2f} |' for r in table]
    lines += ['', 'The parameter set is fitted to these ten frequencies '
              '(docs/model-notes.md): their agreement is a check of the fit, not an '
              'independent confirmation.', '',
              '## Figures', '']
    lines += [f'![{pathlib.Path(p).stem}]({pathlib.Path(p).name})' for p in figures]
    return '\n'.join(lines) + '\n'


def write_paper(params: VehicleParams, out_dir: str | pathlib.Path) -> dict:
    """Write Figs 2-5, the speed sweep and ``findings.md`` to ``out_dir``; return a summary."""
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sweep = speed_sweep(params)
    figures = [plot_fig2(params, out / 'fig2_response_factor.png'),
               plot_fig3(params, out / 'fig3_acceleration_response.png'),
               plot_fig4(params, out / 'fig4_damping.png'),
               plot_fig5(params, out / 'fig5_acceleration_psd.png'),
               plot_sweep(sweep, out / 'speed_sweep_filtering.png')]
    rows = findings(params, sweep)
    table = frequency_table(params)
    page = out / 'findings.md'
    write_output_text(page, findings_markdown(rows, table, figures))
    return {'figures': figures, 'page': str(page),
            'findings': [dataclasses.asdict(row) for row in rows], 'frequencies': table}
