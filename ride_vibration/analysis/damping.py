"""
The suspension damping that minimises carbody vibration: objective maps and an optimiser.

Objective (one number per speed and damping pair): a weighted band r.m.s. of the carbody
acceleration PSD of eq 45 on a track spectrum (default the paper's high-quality ORE track),
over ``band_hz`` (default 0.5–20 Hz, the carbody ride range), at one reference point or, for
``point='all'``, the **largest** of the three (the worst seat governs a design):

- ``rms``: a = √∫ G_ca df, m/s² (unweighted);
- ``n_mv_z``: 6·√∫ |W_b|² G_ca df, the **stationary frequency-domain estimate** of the vertical
  part of EN 12299's N_MV (6·a_ZP95^Wb): for a stationary Gaussian record every 5 s window has
  this r.m.s. in expectation, so it is the model value, not a measured 95th percentile;
- ``wz``: Sperling's Wz in its spectral form (2∫B²G_a df)^0.15, G_a in (cm/s²)²/Hz
  (``comfort.sperling``).

All three are integrated over the same band, on a log-spaced grid (0.4 % steps) that
resolves the lightly damped resonances down to ζ ≈ 0.02.

Speed only changes where the track is sampled, never the matrices (model-notes), so the
carbody transfer from each system's two inputs (eqs 36-37) is solved once per damping pair
and serves every speed: a 14-speed × 50-damping map costs 50 frequency-batched solves.

The optimiser brackets the minimum on the map's grid (robust against several local minima)
and refines it by bounded scalar minimisation (Brent) in ζ_c, or bounded Nelder–Mead in
(ζ_b, ζ_c) when a ζ_b range is given. With ζ_c alone ζ_b stays at the vehicle's value. A
minimum is *interior* only when it lies strictly inside the range; one at an end is
reported as such (the true optimum lies outside the range, or there is none).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np
import scipy.optimize

from ride_vibration.comfort.sperling import sperling_filter_response
from ride_vibration.comfort.weighting import weighting_response
from ride_vibration.errors import RideVibrationError
from ride_vibration.model.assembly import antisymmetric_system, symmetric_system
from ride_vibration.model.beam import carbody_modes
from ride_vibration.model.points import harmonic_system_inputs, point_positions, point_weights
from ride_vibration.model.response import band_rms, system_transfer
from ride_vibration.params import POINTS, VehicleParams
from ride_vibration.plotting import figure, save_figure
from ride_vibration.track.spectra import track_spectrum

#: Objectives, their units, and the point choices ('all': the largest of the three points).
OBJECTIVES = {'rms': 'm/s²', 'n_mv_z': '1', 'wz': '1'}
POINT_CHOICES = POINTS + ('all',)
DEFAULT_BAND_HZ = (0.5, 20.0)
DEFAULT_ZETA_C_RANGE = (0.02, 0.8)
#: Ratio of neighbouring frequencies of the objective's grid.
GRID_RATIO = 1.004
_CM2 = 1.0e4  # (m/s²)² to (cm/s²)²


@dataclasses.dataclass(frozen=True)
class Objective:
    """What is minimised: kind, point, track and frequency band (see the module doc)."""

    kind: str = 'rms'
    point: str = 'center'
    track: str = 'ore-good'
    band_hz: tuple[float, float] = DEFAULT_BAND_HZ
    weighting: str = 'wb-en12299'

    def __post_init__(self) -> None:
        """Refuse unknown names and an empty or non-positive band."""
        if self.kind not in OBJECTIVES:
            raise RideVibrationError(f'unknown objective {self.kind!r}; choose one of '
                                     f'{", ".join(OBJECTIVES)}')
        if self.point not in POINT_CHOICES:
            raise RideVibrationError(f'unknown point {self.point!r}; choose one of '
                                     f'{", ".join(POINT_CHOICES)}')
        track_spectrum(self.track)  # raises naming the valid choices
        low, high = self.band_hz
        if not (math.isfinite(low) and math.isfinite(high) and 0 < low < high):
            raise RideVibrationError(f'the band must satisfy 0 < fmin < fmax, got {low}..{high}')

    @property
    def unit(self) -> str:
        """Return the unit of the objective's value."""
        return OBJECTIVES[self.kind]

    def frequencies(self) -> np.ndarray:
        """Return the log-spaced integration grid over the band, Hz."""
        low, high = self.band_hz
        count = int(math.ceil(math.log(high / low) / math.log(GRID_RATIO))) + 1
        return np.geomspace(low, high, count)

    def weight(self, f_hz: np.ndarray) -> np.ndarray:
        """Return the squared weighting applied to the acceleration PSD at ``f_hz``."""
        if self.kind == 'n_mv_z':
            return np.abs(weighting_response(self.weighting, f_hz)) ** 2
        if self.kind == 'wz':
            return _CM2 * np.abs(sperling_filter_response(f_hz)) ** 2
        return np.ones_like(f_hz)

    def value(self, weighted_rms: np.ndarray) -> np.ndarray:
        """Return the objective from the weighted band r.m.s. √∫|W|²G_ca df."""
        if self.kind == 'n_mv_z':
            return 6.0 * weighted_rms
        if self.kind == 'wz':
            return (2.0 * weighted_rms ** 2) ** 0.15
        return weighted_rms


@dataclasses.dataclass(frozen=True)
class CarbodyTransfer:
    """
    Speed-independent carbody transfer for several damping pairs at frequencies ``f_hz``.

    ``symmetric[d, k]`` (2 × 2) maps the symmetric inputs [η₁⁺, η₂⁺] to [p₁⁺, p₂⁺] = [z_c, T₂]
    at f_hz[k] for damping pair d; ``antisymmetric`` likewise maps [η₁⁻, η₂⁻] to [θ_c, T₃].
    """

    f_hz: np.ndarray
    symmetric: np.ndarray
    antisymmetric: np.ndarray
    weights: tuple[np.ndarray, np.ndarray]   #: eq 41 point weights (3, 2) of each system


def carbody_transfer(params: VehicleParams, pairs: Sequence[tuple[float, float]],
                     f_hz: np.ndarray) -> CarbodyTransfer:
    """Solve the two systems once per (ζ_b, ζ_c) pair, batched over frequency (eqs 14-33)."""
    f_hz = np.asarray(f_hz, dtype=float)
    omega = 2 * np.pi * f_hz
    sym, anti = [], []
    for zeta_b, zeta_c in pairs:
        damped = params.with_damping(zeta_b=zeta_b, zeta_c=zeta_c)
        sym.append(system_transfer(symmetric_system(damped), omega))
        anti.append(system_transfer(antisymmetric_system(damped), omega))
    weights = point_weights(params, carbody_modes(params), point_positions(params))
    return CarbodyTransfer(f_hz, np.array(sym), np.array(anti), weights)


def point_responses(params: VehicleParams, transfer: CarbodyTransfer,
                    speeds_mps: Sequence[float],
                    split: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """
    Return H̄_c of eq 41 at the POINTS, shaped (pairs, speeds, 3, frequencies).

    With ``split`` return the symmetric and antisymmetric parts separately (they add to H̄_c).
    """
    omega = 2 * np.pi * transfer.f_hz
    inputs = [harmonic_system_inputs(params, omega, speed) for speed in speeds_mps]
    parts = []
    systems = (transfer.symmetric, transfer.antisymmetric)
    for k, (weights, system) in enumerate(zip(transfer.weights, systems)):
        at_points = weights @ system                                  # (pairs, f, 3, 2)
        excitation = np.array([pair[k] for pair in inputs])[..., None]  # (speeds, f, 2, 1)
        parts.append(np.moveaxis((at_points[:, None] @ excitation[None])[..., 0], -1, -2))
    return tuple(parts) if split else parts[0] + parts[1]


def _objective_values(params: VehicleParams, pairs: Sequence[tuple[float, float]],
                      speeds_mps: Sequence[float], objective: Objective) -> np.ndarray:
    """Return the objective shaped (pairs, speeds)."""
    f = objective.frequencies()
    h = point_responses(params, carbody_transfer(params, pairs, f), speeds_mps)
    spectrum = track_spectrum(objective.track)
    track = np.array([spectrum.G_f(f, speed) for speed in speeds_mps])
    psd = (2 * np.pi * f) ** 4 * np.abs(h) ** 2 * track[None, :, None, :] * objective.weight(f)
    values = objective.value(band_rms(f, psd.reshape(-1, len(f))).reshape(psd.shape[:3]))
    if objective.point == 'all':
        return values.max(axis=2)
    return values[:, :, POINTS.index(objective.point)]


def objective_map(params: VehicleParams, speeds_mps: Sequence[float],
                  zeta_c: Sequence[float], zeta_b: Sequence[float] | None = None,
                  objective: Objective = Objective()) -> np.ndarray:
    """
    Return the objective over ζ_c × speed, or ζ_b × ζ_c × speed when ``zeta_b`` is given.

    Without ``zeta_b`` the vehicle's own ζ_b is held.
    """
    zb = [params.zeta_b] if zeta_b is None else list(zeta_b)
    pairs = [(b, c) for b in zb for c in zeta_c]
    values = _objective_values(params, pairs, speeds_mps, objective)
    values = values.reshape(len(zb), len(zeta_c), len(speeds_mps))
    return values[0] if zeta_b is None else values


def interior_minimum(values: np.ndarray) -> int | None:
    """Return the index of the smallest value if it lies strictly inside, else None."""
    values = np.asarray(values, dtype=float)
    k = int(np.argmin(values))
    return k if 0 < k < len(values) - 1 and values[k] < min(values[0], values[-1]) else None


@dataclasses.dataclass(frozen=True)
class DampingOptimum:
    """The damping that minimises the objective at one speed."""

    speed_mps: float
    zeta_b: float
    zeta_c: float
    value: float
    interior: bool   #: strictly inside the searched range (in every searched ratio)

    def to_dict(self) -> dict:
        """Return a JSON-ready dict (speed also in km/h)."""
        return {'speed_kmh': self.speed_mps * 3.6, **dataclasses.asdict(self)}


@dataclasses.dataclass(frozen=True)
class DampingStudy:
    """An objective map over speed × damping and the optimum at each speed."""

    objective: Objective
    speeds_mps: np.ndarray
    zeta_c: np.ndarray
    zeta_b: np.ndarray | None          #: None: ζ_b held at ``held_zeta_b``
    held_zeta_b: float
    values: np.ndarray                 #: (ζ_c, speeds) or (ζ_b, ζ_c, speeds)
    optima: list[DampingOptimum]


def _inside(x: float, low: float, high: float, tolerance: float) -> bool:
    return low + tolerance < x < high - tolerance


def _refine_1d(params: VehicleParams, speed: float, objective: Objective, grid: np.ndarray,
               column: np.ndarray, zeta_b: float, xatol: float) -> DampingOptimum:
    k = int(np.argmin(column))
    low, high = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]

    def cost(zc: float) -> float:
        return float(_objective_values(params, [(zeta_b, zc)], [speed], objective)[0, 0])

    result = scipy.optimize.minimize_scalar(cost, bounds=(low, high), method='bounded',
                                            options={'xatol': xatol})
    best_x, best_f = (result.x, result.fun) if result.fun <= column[k] else (grid[k], column[k])
    interior = (interior_minimum(column) is not None
                and _inside(best_x, grid[0], grid[-1], 2 * xatol))
    return DampingOptimum(float(speed), zeta_b, float(best_x), float(best_f), bool(interior))


def _refine_2d(params: VehicleParams, speed: float, objective: Objective, zb: np.ndarray,
               zc: np.ndarray, plane: np.ndarray, xatol: float) -> DampingOptimum:
    i, j = np.unravel_index(np.argmin(plane), plane.shape)
    bounds = [(zb[max(i - 1, 0)], zb[min(i + 1, len(zb) - 1)]),
              (zc[max(j - 1, 0)], zc[min(j + 1, len(zc) - 1)])]

    def cost(x: np.ndarray) -> float:
        return float(_objective_values(params, [(x[0], x[1])], [speed], objective)[0, 0])

    result = scipy.optimize.minimize(cost, [zb[i], zc[j]], method='Nelder-Mead', bounds=bounds,
                                     options={'xatol': xatol, 'fatol': np.inf})
    if result.fun <= plane[i, j]:
        (best_b, best_c), best_f = result.x, result.fun
    else:
        best_b, best_c, best_f = zb[i], zc[j], plane[i, j]
    interior = (0 < i < len(zb) - 1 and 0 < j < len(zc) - 1
                and _inside(best_b, zb[0], zb[-1], 2 * xatol)
                and _inside(best_c, zc[0], zc[-1], 2 * xatol))
    return DampingOptimum(float(speed), float(best_b), float(best_c), float(best_f),
                          bool(interior))


def _grid(bounds: tuple[float, float], count: int, name: str) -> np.ndarray:
    low, high = bounds
    if not (math.isfinite(low) and math.isfinite(high) and 0 <= low < high <= 10):
        raise RideVibrationError(f'{name} range must satisfy 0 <= A < B <= 10, got {low}:{high}')
    if count < 3:
        raise RideVibrationError(f'the {name} grid needs at least 3 values, got {count}')
    return np.linspace(low, high, count)


def optimise_damping(params: VehicleParams, speeds_mps: Sequence[float],
                     objective: Objective = Objective(),
                     zeta_c_range: tuple[float, float] = DEFAULT_ZETA_C_RANGE,
                     zeta_b_range: tuple[float, float] | None = None,
                     n_zeta_c: int = 50, n_zeta_b: int = 12,
                     xatol: float = 1e-4) -> DampingStudy:
    """Map the objective and find, per speed, the ζ_c (and ζ_b, if ranged) minimising it."""
    speeds = np.asarray(speeds_mps, dtype=float)
    if speeds.ndim != 1 or not len(speeds) or not np.all(np.isfinite(speeds) & (speeds > 0)):
        raise RideVibrationError('speeds must be finite and positive')
    zc = _grid(zeta_c_range, n_zeta_c, 'zeta_c')
    zb = None if zeta_b_range is None else _grid(zeta_b_range, n_zeta_b, 'zeta_b')
    values = objective_map(params, speeds, zc, zb, objective)
    if zb is None:
        optima = [_refine_1d(params, v, objective, zc, values[:, s], params.zeta_b, xatol)
                  for s, v in enumerate(speeds)]
    else:
        optima = [_refine_2d(params, v, objective, zb, zc, values[:, :, s], xatol)
                  for s, v in enumerate(speeds)]
    return DampingStudy(objective, speeds, zc, zb, params.zeta_b, values, optima)


def plot_damping_map(study: DampingStudy, path: str) -> None:
    """Write a PNG map of the objective over speed × ζ_c with the optimum at each speed."""
    # A 2-D study shows, at each (speed, ζ_c), the best value over ζ_b.
    values = study.values if study.zeta_b is None else study.values.min(axis=0)
    kmh = study.speeds_mps * 3.6
    objective = study.objective
    fig = figure(figsize=(8, 5), layout='constrained')
    ax = fig.add_subplot()
    # Speed dominates the level; relative to each speed's minimum the ζ_c structure shows.
    mesh = ax.pcolormesh(kmh, study.zeta_c, values / values.min(axis=0), shading='nearest',
                         cmap='viridis', vmin=1.0, vmax=1.5)
    fig.colorbar(mesh, ax=ax, label=f'{objective.kind} at {objective.point} / minimum at that '
                                    'speed')
    inside = [o for o in study.optima if o.interior]
    ends = [o for o in study.optima if not o.interior]
    ax.plot([o.speed_mps * 3.6 for o in study.optima], [o.zeta_c for o in study.optima],
            'w-', lw=1)
    ax.plot([o.speed_mps * 3.6 for o in inside], [o.zeta_c for o in inside], 'wo',
            label='optimum ζ_c (interior)')
    if ends:
        ax.plot([o.speed_mps * 3.6 for o in ends], [o.zeta_c for o in ends], 'rx',
                label='minimum at the range end')
    held = ('ζ_b optimised' if study.zeta_b is not None
            else f'ζ_b = {study.held_zeta_b:.2f}')
    low, high = objective.band_hz
    ax.set(xlabel='V (km/h)', ylabel='ζ_c',
           title=f'{objective.kind}, {objective.track}, {low:g}–{high:g} Hz, {held}')
    ax.legend(loc='upper right', fontsize=8)
    save_figure(fig, path, dpi=110)
