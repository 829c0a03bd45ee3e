"""
Typed, validated vehicle parameter set of the paper's vehicle-track model.

A parameter file is YAML with sections of ``{value, unit, provenance}`` entries (see
``config/reference_vehicle.yaml``). Units are checked, every value must be finite,
positive (dampers may be zero) and inside its unit's numerically sound range
(:data:`VALUE_RANGES`: a mass of 1e-300 kg is refused here, at load, not by a LinAlgError at
the first speed), and unknown names are errors, so a typo never silently
falls back to a default. Vertical damping is given either by the paper's ratios (eq 46) or
by explicit c-values. An optional ``rear_bogie`` section gives the rear bogie's suspension
values where they differ from the front's (a worn damper, a repaired bogie); the model then
uses the coupled assembly (``model/coupled.py``) instead of the symmetric/antisymmetric split.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
from typing import Any, Mapping

from ride_vibration import safe_yaml
from ride_vibration.errors import ParameterError, RideVibrationError

#: The carbody's reference points of the ride-comfort standards, in the model's output order
#: (the model, the topics, the comfort and health outputs all use it).
POINTS = ('center', 'front', 'rear')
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
#: Suspension values that may differ between the front (bogie 1) and rear (bogie 2) bogie.
BOGIE_FIELDS = ('k_zc', 'c_zc', 'k_xc', 'c_xc', 'k_thc', 'c_thc', 'k_zb', 'c_zb', 'k_xb',
                'c_xb')
#: The optional ``rear_bogie`` section: the rear bogie's values where they differ (units as in
#: the front's sections; damping as a ratio of eq 46 with the rear's stiffness, or as c).
REAR_SECTION = 'rear_bogie'
REAR_OPTIONAL = {**{name: unit for name, unit in {**SCHEMA['secondary_suspension'],
                                                  **SCHEMA['primary_suspension']}.items()},
                 **OPTIONAL['damping']}
#: Parameters allowed to be zero (an undamped element).
MAY_BE_ZERO = frozenset({'c_thc', 'c_xc', 'c_xb', 'c_zs', 'zeta_m', 'zeta_c', 'zeta_b',
                         'c_zc', 'c_zb'})
#: Largest damping ratio accepted (ζ_b, ζ_c of eq 46, ζ_m): 10 is far past critical.
MAX_DAMPING_RATIO = 10.0
#: Unit -> (smallest positive, largest) value accepted. Not a plausibility check of a rail
#: vehicle (the reference lies 4+ decades inside every range) but the range in which the
#: model stays numerically sound: test_params_limits runs the modes, the FRF and the ZOH
#: discretisation at the corners (all masses at one end, all stiffnesses at either) and
#: gets finite results; a mass of 1e-300 kg, by contrast, makes the eigenproblem fail.
VALUE_RANGES: dict[str, tuple[float, float]] = {
    'm': (1e-3, 1e3),
    'kg': (1e-2, 1e8),
    'kg*m^2': (1e-4, 1e12),
    'N*m^2': (1e2, 1e14),
    'N/m': (1e-1, 1e13),
    'N*m/rad': (1e-1, 1e13),
    'N*s/m': (1e-3, 1e12),
    'N*m*s/rad': (1e-3, 1e12),
    '1': (1e-6, MAX_DAMPING_RATIO),
}
#: Parameter name -> unit, of every entry a file may hold.
UNITS: dict[str, str] = {name: unit for block in (*SCHEMA.values(), *OPTIONAL.values())
                         for name, unit in block.items()}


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
    The model's parameters in SI units (names as in the paper and ``docs/model-notes.md``).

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
    #: The rear bogie's suspension values, (name, value) pairs of :data:`BOGIE_FIELDS`, where
    #: they may differ from the front's (the plain fields); empty for identical bogies.
    rear: tuple[tuple[str, float], ...] = ()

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
        """Secondary damping ratio of the front bogie (both if identical), eq 46."""
        return self.c_zc / math.sqrt(self.k_zc * self.m_c)

    @property
    def zeta_b(self) -> float:
        """Primary damping ratio of the front bogie (both if identical), eq 46."""
        return self.c_zb / math.sqrt(self.k_zb * self.m_b)

    def suspension(self, bogie: int) -> dict[str, float]:
        """Return the :data:`BOGIE_FIELDS` values of bogie 1 (front) or 2 (rear)."""
        front = {name: getattr(self, name) for name in BOGIE_FIELDS}
        if bogie == 1:
            return front
        if bogie != 2:
            raise ParameterError(f'bogie must be 1 (front) or 2 (rear), got {bogie!r}')
        return {**front, **dict(self.rear)}

    def bogie_zeta(self, bogie: int) -> tuple[float, float]:
        """Return (ζ_b, ζ_c) of bogie 1 or 2 by eq 46 with that bogie's stiffnesses."""
        s = self.suspension(bogie)
        return (s['c_zb'] / math.sqrt(s['k_zb'] * self.m_b),
                s['c_zc'] / math.sqrt(s['k_zc'] * self.m_c))

    @property
    def is_symmetric(self) -> bool:
        """Return True when both bogies have the same suspension (the eq 14-33 split holds)."""
        return self.suspension(1) == self.suspension(2)

    def with_damping(self, zeta_b: float | None = None,
                     zeta_c: float | None = None) -> 'VehicleParams':
        """Return a copy with c_zb and/or c_zc of both bogies set from ratios by eq 46."""
        params = self
        for bogie in (1, 2):
            params = params.with_bogie_damping(bogie, zeta_b=zeta_b, zeta_c=zeta_c)
        return params

    def with_bogie_damping(self, bogie: int, zeta_b: float | None = None,
                           zeta_c: float | None = None) -> 'VehicleParams':
        """Return a copy with one bogie's c_zb and/or c_zc set from ratios by eq 46."""
        s = self.suspension(bogie)
        changes = {}
        if zeta_b is not None:
            changes['c_zb'] = _ratio(zeta_b, 'zeta_b') * math.sqrt(s['k_zb'] * self.m_b)
        if zeta_c is not None:
            changes['c_zc'] = _ratio(zeta_c, 'zeta_c') * math.sqrt(s['k_zc'] * self.m_c)
        return self.with_bogie(bogie, **changes)

    def with_bogie(self, bogie: int, **values: float) -> 'VehicleParams':
        """Return a copy with :data:`BOGIE_FIELDS` values of bogie 1 or 2 changed."""
        unknown = set(values) - set(BOGIE_FIELDS)
        if bogie not in (1, 2):
            raise ParameterError(f'bogie must be 1 (front) or 2 (rear), got {bogie!r}')
        if unknown:
            raise ParameterError(f'not a bogie suspension value: {sorted(unknown)}')
        front, rear = self.suspension(1), self.suspension(2)
        (front if bogie == 1 else rear).update(values)
        differs = tuple((name, rear[name]) for name in BOGIE_FIELDS if rear[name] != front[name])
        return dataclasses.replace(self, rear=differs, **front)

    def undamped(self) -> 'VehicleParams':
        """Return a copy with every damper (suspension, track, structural) set to zero."""
        rear = tuple((name, value) for name, value in self.rear if not name.startswith('c_'))
        return dataclasses.replace(self, c_zc=0.0, c_zb=0.0, c_xc=0.0, c_thc=0.0, c_xb=0.0,
                                   c_zs=0.0, zeta_m=0.0, rear=rear)

    def __post_init__(self) -> None:
        """Validate that geometry is consistent (bogies inside the carbody, axles apart)."""
        for field in dataclasses.fields(self):
            if field.name in ('name', 'rear'):
                continue
            _check_value(field.name, getattr(self, field.name))
        rear = dict(self.rear)
        for name, value in rear.items():
            if name not in BOGIE_FIELDS:
                raise ParameterError(f'rear bogie: {name!r} is not one of {BOGIE_FIELDS}')
            _check_value(name, value, f'{REAR_SECTION}.{name}')
        object.__setattr__(self, 'rear', tuple(sorted(rear.items())))
        if not self.two_a_c + self.two_a_b < self.L:
            raise ParameterError('geometry: the axles must lie under the carbody (2a_c + 2a_b '
                                 f'= {self.two_a_c + self.two_a_b} m, L = {self.L} m)')
        if not self.two_a_b < self.two_a_c:
            raise ParameterError('geometry: the wheelbase 2a_b must be shorter than the '
                                 'bogie distance 2a_c')


def _ratio(value: float, name: str) -> float:
    if isinstance(value, (int, float)) and value > MAX_DAMPING_RATIO:
        raise ParameterError(f'{name} = {value} is not a plausible damping ratio '
                             f'(0..{MAX_DAMPING_RATIO:g})')
    _check_value(name, value)
    return float(value)


def _check_value(name: str, value: Any, where: str | None = None) -> None:
    """Refuse a value that is not a number, not finite, negative or outside its unit's range."""
    where = where or name
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f'parameter {where!r} must be a number, got {value!r}')
    if not math.isfinite(value):
        raise ParameterError(f'parameter {where!r} must be finite, got {value!r}')
    if value < 0 or (value == 0 and name not in MAY_BE_ZERO):
        raise ParameterError(f'parameter {where!r} must be positive, got {value!r}')
    unit = UNITS[name]
    low, high = VALUE_RANGES[unit]
    if value != 0 and not low <= value <= high:
        raise ParameterError(f'parameter {where!r} = {value:g} {unit} is outside '
                             f'{low:g}..{high:g} {unit}, where the model is numerically sound')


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
    unknown = set(data) - sections - {'name', REAR_SECTION}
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
    params = params.with_damping(zeta_b=damping.get('zeta_b'), zeta_c=damping.get('zeta_c'))
    return _with_rear(params, data.get(REAR_SECTION))


def _with_rear(params: VehicleParams, block: Any) -> VehicleParams:
    """
    Apply the ``rear_bogie`` section: the rear's values where given, the front's elsewhere.

    A rear damper not given keeps the front's c (the same part); a rear ratio ζ is turned
    into c by eq 46 with the rear's stiffness.
    """
    if block is None:
        return params
    if not isinstance(block, Mapping):
        raise ParameterError(f'{REAR_SECTION}: expected a mapping, got {block!r}')
    extra = set(block) - set(REAR_OPTIONAL)
    if extra:
        raise ParameterError(f'{REAR_SECTION}: unknown parameter(s) {sorted(extra)}; '
                             f'expected some of {sorted(REAR_OPTIONAL)}')
    values = {name: _entry(REAR_SECTION, name, block[name], unit)
              for name, unit in REAR_OPTIONAL.items() if name in block}
    for level in ('c', 'b'):
        if f'zeta_{level}' in values and f'c_z{level}' in values:
            raise ParameterError(f'{REAR_SECTION}: give zeta_{level} or c_z{level}, not both')
    ratios = {name: values.pop(name) for name in ('zeta_b', 'zeta_c') if name in values}
    params = params.with_bogie(2, **values)
    return params.with_bogie_damping(2, **ratios)


def load_params(path: str | pathlib.Path | None = None) -> VehicleParams:
    """Load a parameter file (default: the packaged reference vehicle)."""
    path = pathlib.Path(path) if path is not None else config_dir() / 'reference_vehicle.yaml'
    try:  # a regular file of at most safe_yaml.MAX_BYTES, its size checked before reading
        text = safe_yaml.read_text(path)
    except RideVibrationError as exc:
        raise ParameterError(f'cannot read parameter file {exc}') from None
    try:
        data = safe_yaml.load(text, f'parameter file {path}')
    except RideVibrationError as exc:
        raise ParameterError(str(exc)) from None
    try:
        return params_from_mapping(data)
    except ParameterError as exc:
        raise ParameterError(f'{path}: {exc}') from None


def reference_params() -> VehicleParams:
    """Return the reference vehicle of ``config/reference_vehicle.yaml`` (ζ_b 0.22, ζ_c 0.12)."""
    return load_params()
