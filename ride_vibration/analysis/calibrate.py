"""
Calibrate a coach's stiffnesses to its measured modal frequencies, as the reference was fitted.

The reference vehicle's EI, k_zc, k_xc, k_zb and i_b were fitted to the paper's ten undamped
frequencies (docs/model-notes.md, "Parameter set"); masses and dimensions were known. ``calibrate``
does the same for another coach: from a small YAML of measured modes (name, frequency, optional
uncertainty) and the known masses and dimensions of ``--config``, it fits the chosen
parameters by weighted least squares on log frequency (relative errors; weights
1/(σ_f/f)² when uncertainties are given), with the modes of ``model/modes.py`` named by
their kinetic energy, never by rank.

It refuses, in one line, a problem the frequencies do not determine: fewer frequencies than
parameters, a parameter no given mode depends on, or parameters whose effects on the given
frequencies cannot be told apart (a near-singular sensitivity matrix). The parameters it does
not fit keep ``--config``'s values; which of them the frequencies do depend on (and so would be
confounded with the fitted ones) is reported.
"""

from __future__ import annotations

import dataclasses
import math
import re
from typing import Any

import numpy as np
import scipy.optimize

from ride_vibration import safe_yaml
from ride_vibration.errors import RideVibrationError
from ride_vibration.limits import MODAL_FREQUENCY_HZ, MODAL_UNCERTAINTY
from ride_vibration.model.modes import natural_modes
from ride_vibration.params import VehicleParams

#: Parameters calibrate may fit, with their vehicle-file section (all stiffness-like or, for
#: i_b, an inertia that only the bogie pitch frequencies see).
FITTABLE = {'EI': 'carbody', 'k_zc': 'secondary_suspension', 'k_xc': 'secondary_suspension',
            'k_thc': 'secondary_suspension', 'k_zb': 'primary_suspension',
            'k_xb': 'primary_suspension', 'i_b': 'bogie', 'k_zs': 'track', 'k_H': 'track'}
#: What the reference vehicle was fitted with (docs/model-notes.md).
DEFAULT_FIT = ('EI', 'k_zc', 'k_xc', 'k_zb', 'i_b')
#: Also reported when not fitted: values that move the frequencies (chosen in model-notes).
OTHERS = ('k_thc', 'k_xb', 'k_zs', 'k_H', 'h_c', 'h_b1', 'h_b2')
#: Mode keys of a modes file -> (system, model mode name).
MODE_KEYS = {
    'bounce': ('symmetric', 'low (carbody) bounce'),
    'pitch': ('antisymmetric', 'low (carbody) pitch'),
    'bogie_forward': ('symmetric', 'bogie forward'),
    'bogie_forward_antisymmetric': ('antisymmetric', 'bogie forward'),
    'bogie_bounce': ('symmetric', 'high (bogie) bounce'),
    'bogie_antisymmetric_bounce': ('antisymmetric', 'bogie antisymmetric bounce'),
    'first_bending': ('symmetric', 'carbody symmetric bending'),
    'bogie_pitch': ('symmetric', 'bogie pitch'),
    'bogie_antisymmetric_pitch': ('antisymmetric', 'high (bogie) pitch'),
    'antisymmetric_bending': ('antisymmetric', 'carbody antisymmetric bending'),
}
ALIASES = {'symmetric_bending': 'first_bending', 'bending': 'first_bending',
           'second_bending': 'antisymmetric_bending',
           'high_bogie_pitch': 'bogie_antisymmetric_pitch',
           'high_bogie_bounce': 'bogie_bounce', 'low_bounce': 'bounce', 'low_pitch': 'pitch'}
#: Relative 1-σ uncertainty assumed for a frequency given without one (a modal test's
#: typical 0.5 %), for the determinability check only.
DEFAULT_UNCERTAINTY = 0.005
#: A fitted parameter must be fixed by the frequencies to within this (1 σ, relative).
DETERMINED_WITHIN = 0.25
#: A parameter whose largest log-sensitivity is below this moves no given frequency.
SENSITIVITY_LIMIT = 1e-3
#: A parameter not fitted whose effect is less than this share outside the fitted
#: parameters' effects is reported as confounded with them.
CONFOUNDED_SHARE = 0.3


@dataclasses.dataclass(frozen=True)
class MeasuredMode:
    """One measured mode: its key (``MODE_KEYS``), frequency and 1-σ uncertainty (Hz)."""

    key: str
    frequency_hz: float
    uncertainty_hz: float | None


@dataclasses.dataclass
class Calibration:
    """The fitted values, per-mode residuals and what the frequencies leave undetermined."""

    values: dict[str, float]
    std: dict[str, float | None]
    modes: list[dict[str, Any]]
    undetermined: dict[str, str]
    params: VehicleParams
    notes: list[str]

    def summary(self) -> dict:
        """Return what was found, JSON-ready."""
        return {'fitted': {name: {'value': v, 'std': self.std[name]}
                           for name, v in self.values.items()},
                'modes': self.modes, 'undetermined': self.undetermined, 'notes': self.notes}


def _key(text: str) -> str:
    key = re.sub(r'[^a-z0-9]+', '_', str(text).strip().lower()).strip('_')
    return ALIASES.get(key, key)


def read_modes(path: str) -> list[MeasuredMode]:
    """
    Read a modes file: ``modes:`` a list of {name, frequency_hz, uncertainty_hz (optional)}.

    Names are the keys of ``MODE_KEYS`` (spaces, hyphens and case do not matter; aliases such
    as "first bending" or "symmetric bending" are accepted). One-line errors name the entry.
    """
    data = safe_yaml.load_file(path)
    if not isinstance(data, dict) or not isinstance(data.get('modes'), list):
        raise RideVibrationError(f'{path}: expected "modes:" with a list of '
                                 '{name, frequency_hz, uncertainty_hz}')
    out, seen = [], set()
    for i, entry in enumerate(data['modes'], start=1):
        where = f'{path}: mode {i}'
        if not isinstance(entry, dict) or 'name' not in entry or 'frequency_hz' not in entry:
            raise RideVibrationError(f'{where}: needs name and frequency_hz')
        unknown = set(entry) - {'name', 'frequency_hz', 'uncertainty_hz'}
        if unknown:
            raise RideVibrationError(f'{where}: unknown key(s) {sorted(unknown)}')
        key = _key(entry['name'])
        if key not in MODE_KEYS:
            raise RideVibrationError(f'{where}: unknown mode {entry["name"]!r}; known: '
                                     f'{", ".join(MODE_KEYS)}')
        if key in seen:
            raise RideVibrationError(f'{where}: mode {key} given twice')
        seen.add(key)
        f = _positive(entry['frequency_hz'], f'{where}: frequency_hz')
        lo, hi = MODAL_FREQUENCY_HZ
        if not lo <= f <= hi:
            raise RideVibrationError(f'{where}: frequency_hz {f:g} is outside {lo:g}-{hi:g} Hz, '
                                     "where a vehicle's modes lie")
        sigma = entry.get('uncertainty_hz')
        if sigma is not None:
            sigma = _positive(sigma, f'{where}: uncertainty_hz')
            lo, hi = MODAL_UNCERTAINTY
            if not lo * f <= sigma <= hi * f:
                raise RideVibrationError(f'{where}: uncertainty_hz {sigma:g} is outside '
                                         f'{lo:g}-{hi:g} times the frequency ({f:g} Hz)')
        out.append(MeasuredMode(key, f, sigma))
    if not out:
        raise RideVibrationError(f'{path}: no modes')
    return out


def _positive(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not math.isfinite(value) or value <= 0:
        raise RideVibrationError(f'{where} must be a finite positive number, got {value!r}')
    return float(value)


def model_frequencies(params: VehicleParams, keys: list[str]) -> np.ndarray:
    """Return the undamped frequency (Hz) of each mode key, found by system and name."""
    modes = natural_modes(params)
    out = []
    for key in keys:
        system, name = MODE_KEYS[key]
        found = [m.frequency_hz for m in modes if m.system == system and m.name == name]
        if len(found) != 1:
            raise RideVibrationError(f'the model has {len(found)} modes named {name!r} '
                                     f'({system}) for these parameters: cannot match {key}')
        out.append(found[0])
    return np.array(out)


def _with(params: VehicleParams, names: tuple[str, ...], log_values: np.ndarray) -> VehicleParams:
    return dataclasses.replace(params, **dict(zip(names, np.exp(log_values).tolist())))


def sensitivities(params: VehicleParams, keys: list[str], names: tuple[str, ...],
                  step: float = 1e-4) -> np.ndarray:
    """Return ∂ log f / ∂ log p (modes × parameters), central differences."""
    base = np.log([getattr(params, n) for n in names])
    columns = []
    for j in range(len(names)):
        up, down = base.copy(), base.copy()
        up[j] += step
        down[j] -= step
        columns.append((np.log(model_frequencies(_with(params, names, up), keys))
                        - np.log(model_frequencies(_with(params, names, down), keys)))
                       / (2 * step))
    return np.column_stack(columns)


def _check_determined(J: np.ndarray, names: tuple[str, ...], keys: list[str],
                      relative_sigma: np.ndarray) -> None:
    """
    Refuse, in one line, a fit the given frequencies cannot determine.

    Fewer frequencies than parameters; a parameter no given mode depends on; or one that the
    frequencies, at their uncertainty (``DEFAULT_UNCERTAINTY`` where none is given), fix only
    to worse than ±``DETERMINED_WITHIN`` (1 σ, relative): a weak or collinear sensitivity.
    """
    if len(keys) < len(names):
        raise RideVibrationError(f'under-determined: {len(keys)} frequencies for '
                                 f'{len(names)} parameters ({", ".join(names)}); give more '
                                 'modes or fit fewer parameters (--fit)')
    blind = [n for j, n in enumerate(names) if np.abs(J[:, j]).max() < SENSITIVITY_LIMIT]
    if blind:
        raise RideVibrationError(f'under-determined: no given mode depends on '
                                 f'{", ".join(blind)} ({", ".join(keys)} given)')
    Jw = J / relative_sigma[:, None]
    try:
        spread = np.sqrt(np.diag(np.linalg.inv(Jw.T @ Jw)))
    except np.linalg.LinAlgError:
        spread = np.full(len(names), np.inf)
    loose = [f'{n} to ±{100 * spread[j]:.0f} %' for j, n in enumerate(names)
             if not spread[j] <= DETERMINED_WITHIN]
    if loose:
        raise RideVibrationError(f'under-determined: the given frequencies (at their '
                                 f'uncertainty) fix only {", ".join(loose)}; add modes that '
                                 'depend on them or fit fewer parameters (--fit)')


def calibrate(nominal: VehicleParams, measured: list[MeasuredMode],
              fit: tuple[str, ...] = DEFAULT_FIT) -> Calibration:
    """Fit ``fit`` of ``nominal`` to the measured frequencies; refuse when under-determined."""
    if not nominal.is_symmetric:
        raise RideVibrationError('calibrate needs identical front and rear bogies (its modes '
                                 'are those of the symmetric/antisymmetric split)')
    unknown = [n for n in fit if n not in FITTABLE]
    if unknown or len(set(fit)) != len(fit) or not fit:
        raise RideVibrationError(f'--fit takes distinct names of {", ".join(FITTABLE)}, got '
                                 f'{", ".join(fit) or "none"}')
    keys = [m.key for m in measured]
    f_meas = np.array([m.frequency_hz for m in measured])
    given = [m.uncertainty_hz for m in measured]
    notes = []
    if all(s is not None for s in given):
        weight = f_meas / np.array(given)            # 1 / relative σ
    else:
        weight = np.ones(len(keys))
        if any(s is not None for s in given):
            notes.append('uncertainty given for some modes only: all weighted equally')
    sigma = np.array([DEFAULT_UNCERTAINTY if s is None else s / f
                      for s, f in zip(given, f_meas)])
    _check_determined(sensitivities(nominal, keys, fit), fit, keys, sigma)

    def residual(log_values: np.ndarray) -> np.ndarray:
        params = _with(nominal, fit, log_values)
        return weight * (np.log(model_frequencies(params, keys)) - np.log(f_meas))

    start = np.log([getattr(nominal, n) for n in fit])
    result = scipy.optimize.least_squares(residual, start, method='lm', xtol=1e-12,
                                          ftol=1e-12, diff_step=1e-6)
    params = _with(nominal, fit, result.x)
    J = sensitivities(params, keys, fit)
    _check_determined(J, fit, keys, sigma)
    f_fit = model_frequencies(params, keys)
    values = {n: float(getattr(params, n)) for n in fit}
    std: dict[str, float | None] = {n: None for n in fit}
    dof = len(keys) - len(fit)
    if all(s is not None for s in given) or dof > 0:
        Jw = weight[:, None] * J
        cov = np.linalg.inv(Jw.T @ Jw)
        if not all(s is not None for s in given):   # σ from the scatter of the residuals
            cov *= float(np.sum(result.fun ** 2)) / dof
            notes.append(f'no uncertainties given: standard deviations from the residual '
                         f'scatter ({dof} degrees of freedom)')
        std = {n: float(values[n] * math.sqrt(cov[j, j])) for j, n in enumerate(fit)}
    else:
        notes.append('as many frequencies as parameters and no uncertainties: the fit is '
                     'exact and no interval can be given')
    modes = [{'mode': k, 'system': MODE_KEYS[k][0], 'model_name': MODE_KEYS[k][1],
              'measured_hz': float(fm), 'fitted_hz': float(ff),
              'residual_hz': float(ff - fm), 'residual_percent': float(100 * (ff / fm - 1))}
             for k, fm, ff in zip(keys, f_meas, f_fit)]
    return Calibration(values, std, modes, _undetermined(params, keys, fit, J), params, notes)


def _undetermined(params: VehicleParams, keys: list[str], fit: tuple[str, ...],
                  J: np.ndarray) -> dict[str, str]:
    """Say, for each parameter not fitted, why the frequencies leave it at the nominal value."""
    others = tuple(n for n in FITTABLE if n not in fit) + tuple(
        n for n in OTHERS if n not in fit and n not in FITTABLE)
    K = sensitivities(params, keys, others)
    basis, *_ = np.linalg.svd(J, full_matrices=False)
    out = {}
    for j, name in enumerate(others):
        column = K[:, j]
        size = float(np.abs(column).max())
        if size < SENSITIVITY_LIMIT:
            out[name] = 'no given mode depends on it'
            continue
        unexplained = column - basis @ (basis.T @ column)
        share = float(np.linalg.norm(unexplained) / np.linalg.norm(column))
        if share < CONFOUNDED_SHARE:
            out[name] = (f'confounded with the fitted parameters (log-sensitivity up to '
                         f'{size:.2g}, {100 * share:.0f} % of its effect separable): an error '
                         'in it moves the fitted values, not the residuals')
        else:
            out[name] = (f'held at the nominal value; partly separable (log-sensitivity up to '
                         f'{size:.2g}, {100 * share:.0f} % of its effect would show in the '
                         'residuals): fit it too (--fit) if its value is uncertain')
    out['damping'] = 'undamped frequencies: no damping value follows (see identify)'
    out['masses, dimensions'] = 'known inputs (--config)'
    return out
