"""
Typed, validated vehicle parameter set of the paper's vehicle-track model.

A parameter file is YAML with sections of ``{value, unit, provenance}`` entries (see
``config/reference_vehicle.yaml``). Units are checked, every value must be finite and
positive (``c_thc`` may be zero), and unknown names are errors, so a typo never silently
falls back to a default. Vertical damping is given either by the paper's ratios (eq 46) or
by explicit c-values.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
from typing import Any, Mapping

import yaml

from ride_vibration.errors import ParameterError

#: Section -> {name: unit} of every required parameter.
SCHEMA: dict[str, dict[str, str]] = {
    'geometry': {'L': 'm', 'two_a_c': 'm', 'two_a_b': 'm', 'h_c': 'm', 'h_b1': 'm', 'h_b2': 'm'},
    'carbody': {'m_c': 'kg', 'EI': 'N*m^2', 'zeta_m': '1'},
    'bogie': {'m_b': 'kg', 'i_b': 'm'},
    'wheelset': {'m_o': 'kg'},
    'secondary_suspension': {'k_zc': 'N/m', 'k_xc': 'N/m', 'c_xc': 'N*s/m',
                             'k_thc': 'N*m/rad', 'c_thc': 'N*m*s/rad'},
    'primary_suspension': {'k_zb': 'N/m', 'k_xb': 'N/m', 'c_xb': 'N*s/m'},
    'track': {'m_s': 'kg', 'k_zs': 'N/m', 'c_zs': 'N*s/m', 'k_H': 'N/m'},
}
#: Optional entries and their units.
OPTIONAL: dict[str, dict[str, str]] = {
    'carbody': {'J_c': 'kg*m^2'},
    'damping': {'zeta_c': '1', 'zeta_b': '1', 'c_zc': 'N*s/m', 'c_zb': 'N*s/m'},
}
#: Parameters allowed to be zero (an undamped element).
MAY_BE_ZERO = frozenset({'c_thc', 'c_xc', 'c_xb', 'c_zs', 'zeta_m', 'zeta_c', 'zeta_b',
                         'c_zc', 'c_zb'})


def config_dir() -> pathlib.Path:
    """
    Return the package's ``config/`` folder: in the source tree or ``share/`` of an install.

    A source checkout (or editable install) has it beside the Python package; ``colcon build``
    and ``setup.py install`` put it under ``<prefix>/share/ride_vibration/config``.
    """
    here = pathlib.Path(__file__).resolve().parent
    candidates = [here.parent / 'config']
    candidates += [parent / 'share' / 'ride_vibration' / 'config' for parent in here.parents]
    for candidate in candidates:
        if (candidate / 'reference_vehicle.yaml').is_file():
            return candidate
    raise ParameterError('cannot find the ride_vibration config folder (looked in '
                         f'{candidates[0]} and <prefix>/share/ride_vibration/config)')


@dataclasses.dataclass(frozen=True)
class VehicleParams:
    """
    The model's parameters in SI units (names as in the paper and ``model-notes.md``).

    Stiffness and damping values follow the paper's "per" convention: ``2*k_zc`` per bogie,
    ``2*k_zb`` per wheelset, ``2*k_zs`` and ``2*k_H`` per wheelset on the track side.
    """

    L: float
    two_a_c: float
    two_a_b: float
    h_c: float
    h_b1: float
    h_b2: float
    m_c: float
    J_c: float
    EI: float
    zeta_m: float
    m_b: float
    i_b: float
    m_o: float
    k_zc: float
    c_zc: float
    k_xc: float
    c_xc: float
    k_thc: float
    c_thc: float
    k_zb: float
    c_zb: float
    k_xb: float
    c_xb: float
    m_s: float
    k_zs: float
    c_zs: float
    k_H: float
    name: str = 'vehicle'

    @property
    def a_c(self) -> float:
        """Half the bogie-centre distance, m."""
        return self.two_a_c / 2

    @property
    def a_b(self) -> float:
        """Half the bogie wheelbase, m."""
        return self.two_a_b / 2

    @property
    def J_b(self) -> float:
        """Bogie pitch inertia J_b = m_b i_b², kg·m²."""
        return self.m_b * self.i_b ** 2

    @property
    def zeta_c(self) -> float:
        """Secondary vertical damping ratio, eq 46: ζ_c = c_zc / √(k_zc m_c)."""
        return self.c_zc / math.sqrt(self.k_zc * self.m_c)

    @property
    def zeta_b(self) -> float:
        """Primary vertical damping ratio, eq 46: ζ_b = c_zb / √(k_zb m_b)."""
        return self.c_zb / math.sqrt(self.k_zb * self.m_b)

    def with_damping(self, zeta_b: float | None = None,
                     zeta_c: float | None = None) -> 'VehicleParams':
        """Return a copy with c_zb and/or c_zc set from damping ratios by eq 46."""
        changes = {}
        if zeta_b is not None:
            changes['c_zb'] = _ratio(zeta_b, 'zeta_b') * math.sqrt(self.k_zb * self.m_b)
        if zeta_c is not None:
            changes['c_zc'] = _ratio(zeta_c, 'zeta_c') * math.sqrt(self.k_zc * self.m_c)
        return dataclasses.replace(self, **changes)

    def undamped(self) -> 'VehicleParams':
        """Return a copy with every damper (suspension, track, structural) set to zero."""
        return dataclasses.replace(self, c_zc=0.0, c_zb=0.0, c_xc=0.0, c_thc=0.0, c_xb=0.0,
                                   c_zs=0.0, zeta_m=0.0)

    def __post_init__(self) -> None:
        """Validate that geometry is consistent (bogies inside the carbody, axles apart)."""
        for field in dataclasses.fields(self):
            if field.name == 'name':
                continue
            _check_value(field.name, getattr(self, field.name))
        if not self.two_a_c + self.two_a_b < self.L:
            raise ParameterError('geometry: the axles must lie under the carbody (2a_c + 2a_b '
                                 f'= {self.two_a_c + self.two_a_b} m, L = {self.L} m)')
        if not self.two_a_b < self.two_a_c:
            raise ParameterError('geometry: the wheelbase 2a_b must be shorter than the '
                                 'bogie distance 2a_c')


def _ratio(value: float, name: str) -> float:
    _check_value(name, value)
    if value > 10:
        raise ParameterError(f'{name} = {value} is not a plausible damping ratio (0..10)')
    return float(value)


def _check_value(name: str, value: Any, where: str | None = None) -> None:
    where = where or name
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f'parameter {where!r} must be a number, got {value!r}')
    if not math.isfinite(value):
        raise ParameterError(f'parameter {where!r} must be finite, got {value!r}')
    if value < 0 or (value == 0 and name not in MAY_BE_ZERO):
        raise ParameterError(f'parameter {where!r} must be positive, got {value!r}')


def _entry(section: str, name: str, raw: Any, unit: str) -> float:
    where = f'{section}.{name}'
    if not isinstance(raw, Mapping) or 'value' not in raw:
        raise ParameterError(f'{where}: expected a mapping with "value", "unit" and '
                             f'"provenance", got {raw!r}')
    unknown = set(raw) - {'value', 'unit', 'provenance'}
    if unknown:
        raise ParameterError(f'{where}: unknown key(s) {sorted(unknown)}')
    if str(raw.get('unit')) != unit:
        raise ParameterError(f'{where}: unit must be {unit!r}, got {raw.get("unit")!r}')
    if not str(raw.get('provenance', '')).strip():
        raise ParameterError(f'{where}: a provenance is required')
    value = raw['value']
    if isinstance(value, str):  # YAML 1.1 reads "3.2e9" (no dot) as a string
        try:
            value = float(value)
        except ValueError:
            raise ParameterError(f'{where}: value must be a number, got {value!r}') from None
    _check_value(name, value, where)
    return float(value)


def params_from_mapping(data: Mapping[str, Any]) -> VehicleParams:
    """Build and validate a :class:`VehicleParams` from a parsed parameter file."""
    if not isinstance(data, Mapping):
        raise ParameterError('parameter file: expected a mapping of sections at the top level')
    sections = set(SCHEMA) | set(OPTIONAL)
    unknown = set(data) - sections - {'name'}
    if unknown:
        raise ParameterError(f'parameter file: unknown section(s) {sorted(unknown)}; '
                             f'expected {sorted(sections)}')
    values: dict[str, float] = {}
    for section in sorted(sections):
        block = data.get(section) or {}
        if not isinstance(block, Mapping):
            raise ParameterError(f'{section}: expected a mapping, got {block!r}')
        required = SCHEMA.get(section, {})
        optional = OPTIONAL.get(section, {})
        extra = set(block) - set(required) - set(optional)
        if extra:
            raise ParameterError(f'{section}: unknown parameter(s) {sorted(extra)}; '
                                 f'expected {sorted(required) + sorted(optional)}')
        for name, unit in {**required, **optional}.items():
            if name in block:
                values[name] = _entry(section, name, block[name], unit)
            elif name in required:
                raise ParameterError(f'{section}.{name} ({unit}) is missing')
    values.setdefault('J_c', values['m_c'] * values['L'] ** 2 / 12)
    damping = {name: values.pop(name) for name in ('zeta_c', 'zeta_b', 'c_zc', 'c_zb')
               if name in values}
    for level in ('c', 'b'):
        given = [n for n in (f'zeta_{level}', f'c_z{level}') if n in damping]
        if len(given) != 1:
            raise ParameterError(f'damping: give exactly one of zeta_{level} or c_z{level}, '
                                 f'got {given or "neither"}')
    c_zc = damping.get('c_zc', 0.0)
    c_zb = damping.get('c_zb', 0.0)
    params = VehicleParams(c_zc=c_zc, c_zb=c_zb, name=str(data.get('name', 'vehicle')),
                           **values)
    return params.with_damping(zeta_b=damping.get('zeta_b'), zeta_c=damping.get('zeta_c'))


def load_params(path: str | pathlib.Path | None = None) -> VehicleParams:
    """Load a parameter file (default: the packaged reference vehicle)."""
    path = pathlib.Path(path) if path is not None else config_dir() / 'reference_vehicle.yaml'
    try:
        text = path.read_text()
    except OSError as exc:
        raise ParameterError(f'cannot read parameter file {path}: {exc.strerror}') from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ParameterError(f'parameter file {path} is not valid YAML: {exc}') from None
    try:
        return params_from_mapping(data)
    except ParameterError as exc:
        raise ParameterError(f'{path}: {exc}') from None


def reference_params() -> VehicleParams:
    """Return the reference vehicle of ``config/reference_vehicle.yaml`` (ζ_b 0.22, ζ_c 0.12)."""
    return load_params()
