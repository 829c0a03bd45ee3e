"""
Write a vehicle parameter file in which estimated values carry their provenance.

``identify`` and ``calibrate`` start from a nominal vehicle file (the reference one by
default), replace the entries they estimated with ``{value, unit, provenance}`` naming the
source (a bag, a modes file), the method and the interval, and keep every other entry and its
provenance as it was. The file written is loaded back before it is kept, so what is written
is always a valid parameter file.
"""

from __future__ import annotations

import copy
import os
import pathlib
from typing import Any, Mapping

import yaml

from ride_vibration import safe_yaml
from ride_vibration.errors import RideVibrationError
from ride_vibration.output_file import atomic_output
from ride_vibration.params import (OPTIONAL, REAR_OPTIONAL, REAR_SECTION, SCHEMA, VehicleParams,
                                   config_dir, load_params)

#: name -> unit of every entry a file may hold, by section.
UNITS = {**{s: dict(u) for s, u in SCHEMA.items()}, REAR_SECTION: dict(REAR_OPTIONAL)}
for _section, _units in OPTIONAL.items():
    UNITS.setdefault(_section, {}).update(_units)
#: The alternative of each damping entry (a file gives one of the pair).
_PAIRS = {'zeta_c': 'c_zc', 'c_zc': 'zeta_c', 'zeta_b': 'c_zb', 'c_zb': 'zeta_b'}


def nominal_mapping(path: str | os.PathLike | None) -> dict[str, Any]:
    """Return the parsed nominal vehicle file (the reference vehicle when ``path`` is None)."""
    path = pathlib.Path(path) if path is not None else config_dir() / 'reference_vehicle.yaml'
    data = safe_yaml.load_file(path)
    if not isinstance(data, Mapping):
        raise RideVibrationError(f'{path}: not a vehicle parameter file')
    return copy.deepcopy(dict(data))


def with_entries(data: Mapping[str, Any], entries: Mapping[tuple[str, str], tuple[float, str]],
                 name: str | None = None,
                 remove: tuple[tuple[str, str], ...] = ()) -> dict[str, Any]:
    """
    Return ``data`` with (section, name) -> (value, provenance) entries set, units from schema.

    A damping entry replaces its alternative (``zeta_c`` replaces ``c_zc``); ``remove`` drops
    entries (and their alternatives); an empty ``rear_bogie`` section is dropped.
    """
    out = copy.deepcopy(dict(data))
    for section, key in remove:
        block = dict(out.get(section) or {})
        block.pop(key, None)
        block.pop(_PAIRS.get(key, ''), None)
        out[section] = block
    for (section, key), (value, provenance) in entries.items():
        unit = UNITS.get(section, {}).get(key)
        if unit is None:
            raise RideVibrationError(f'no parameter {section}.{key} in a vehicle file')
        block = dict(out.get(section) or {})
        block.pop(_PAIRS.get(key, ''), None)
        block[key] = {'value': float(value), 'unit': unit, 'provenance': provenance}
        out[section] = block
    for section in list(out):
        if section == REAR_SECTION and not out[section]:
            del out[section]
    if name is not None:
        out['name'] = name
    return out


def write_vehicle(data: Mapping[str, Any], path: str | os.PathLike,
                  header: str = '') -> VehicleParams:
    """Write ``data`` as YAML to ``path`` (comment ``header`` on top); return it loaded back."""
    text = ''.join(f'# {line}\n' for line in header.splitlines())
    text += yaml.safe_dump(dict(data), sort_keys=False, allow_unicode=True, width=100)
    with atomic_output(path, '--write-config') as tmp:
        pathlib.Path(tmp).write_text(text, encoding='utf-8')
        return load_params(tmp)
