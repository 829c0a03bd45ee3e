"""
The node's parameters are written once (ride_vibration/live/node_parameters.py).

The params file config/ride_vibration.yaml (its ``/**`` section) and the parameter table of
docs/node.md are read as text and compared with the table: the same names in the same order,
the same defaults (the damping ratios' from the packaged vehicle file), units, ranges and
run-time flags. Every setting of the pipeline is a parameter of the table, and the node
declares exactly the table's parameters with descriptors that say the same.
"""

from __future__ import annotations

import dataclasses
import re

import pytest

from ride_vibration import safe_yaml
from ride_vibration.live.node_parameters import (BY_NAME, NODE_PARAMETERS, RCLPY_PARAMETERS,
                                                 NodeParameter)
from ride_vibration.live.pipeline import PipelineConfig
from ride_vibration.params import reference_params
from ros_testing import REPO

PARAMS_FILE = REPO / 'config' / 'ride_vibration.yaml'
NODE_DOC = REPO / 'docs' / 'node.md'
RUNTIME = 'changeable at run time'
#: rclpy's parameters in the params file: the type-description service stays out of it (any
#: value there would be the user's explicit choice, ros/node.py).
IN_FILE = [*NODE_PARAMETERS, *(p for p in RCLPY_PARAMETERS if p.name == 'use_sim_time')]
DOCUMENTED = [*NODE_PARAMETERS, *RCLPY_PARAMETERS]


def _default(parameter: NodeParameter):
    """Return the default the node starts with (None: the packaged vehicle file's value)."""
    if parameter.default is None:
        return float(getattr(reference_params(), parameter.name))
    return parameter.default


def _same(value, default) -> bool:
    """Return whether ``value`` is ``default`` in value and type (a 100 is no double 100.0)."""
    return type(value) is type(default) and value == default


def _range_in_comment(comment: str) -> tuple[float, float] | None:
    match = re.search(r'(\S+)\.\.(\S+)', comment)
    if match is None:
        return None
    return float(match[1]), float(match[2].rstrip(';,'))


def file_differences(text: str) -> list[str]:
    """Return how the params file ``text`` departs from the table (empty: it does not)."""
    values = safe_yaml.load(text, 'params file')['/**']['ros__parameters']
    comments = dict(re.findall(r'(?m)^    (\w+):[^#\n]*#(.*)$', text))
    wrong = []
    if list(values) != [p.name for p in IN_FILE]:
        wrong.append(f'names {list(values)}')
    for parameter in IN_FILE:
        name = parameter.name
        if name not in values:
            continue
        if not _same(values[name], _default(parameter)):
            wrong.append(f'{name}: default {values[name]!r}')
        comment = comments.get(name, '')
        unit = re.search(r'\[([^\]]*)\]', comment)
        if (unit[1] if unit else '') != parameter.unit:
            wrong.append(f'{name}: unit in {comment!r}')
        bounds = (parameter.minimum, parameter.maximum) if parameter.minimum is not None \
            else None
        if _range_in_comment(comment) != bounds:
            wrong.append(f'{name}: range in {comment!r}')
        if (RUNTIME in comment) != parameter.runtime:
            wrong.append(f'{name}: run-time flag in {comment!r}')
    return wrong


def _docs_rows(text: str) -> list[list[str]]:
    """Return the cells of the parameter table of docs/node.md."""
    section = text[text.index('## Parameters of `ride_vibration_node`'):]
    table = section[section.index('| parameter |'):]
    lines = table[:table.index('\n\n')].splitlines()[2:]
    return [[cell.strip() for cell in line.strip('|').split(' | ')] for line in lines]


def _doc_value(cell: str):
    """Return a default as the docs write it: `''`, false, 0.22 (from the file), `wb-iso`."""
    cell = re.sub(r'\s*\(.*\)$', '', cell).strip('`')
    if cell == "''":
        return ''
    if cell in ('true', 'false'):
        return cell == 'true'
    try:
        return float(cell)
    except ValueError:
        return cell


def _doc_range(cell: str):
    """Return (lo, hi) of 0–2 or ±1e9 (text may follow), choices `a`, `b`, or None."""
    if cell.startswith('±'):
        return -float(cell[1:]), float(cell[1:])
    match = re.match(r'(-?[0-9.e+-]+)–(-?[0-9.e+-]+)', cell)
    if match:
        return float(match[1]), float(match[2])
    return tuple(re.findall(r'`([^`]+)`', cell)) or None


def docs_differences(text: str) -> list[str]:
    """Return how the docs' parameter table departs from the table (empty: it does not)."""
    rows = {row[0].strip('`'): row for row in _docs_rows(text)}
    wrong = []
    if list(rows) != [p.name for p in DOCUMENTED]:
        wrong.append(f'names {list(rows)}')
    for parameter in DOCUMENTED:
        name = parameter.name
        if name not in rows:
            continue
        _, default, unit, bounds, meaning = rows[name]
        value, expected = _doc_value(default), _default(parameter)
        if parameter.minimum is not None:  # a number: the docs write 100 for 100.0
            same = isinstance(value, float) and value == expected
        else:
            same = _same(value, expected)
        if not same:
            wrong.append(f'{name}: default {default}')
        if unit != (parameter.unit.replace('^2', '²') or '—'):
            wrong.append(f'{name}: unit {unit}')
        if parameter.minimum is not None:
            expected_range = (parameter.minimum, parameter.maximum)
        else:
            expected_range = parameter.choices or None
        if _doc_range(bounds) != expected_range:
            wrong.append(f'{name}: range {bounds}')
        if (RUNTIME in meaning) != parameter.runtime:
            wrong.append(f'{name}: run-time flag in {meaning!r}')
    return wrong


def test_the_params_file_says_the_tables_names_defaults_units_ranges_and_flags():
    assert file_differences(PARAMS_FILE.read_text()) == []


def test_the_docs_table_says_the_tables_names_defaults_units_ranges_and_flags():
    assert docs_differences(NODE_DOC.read_text()) == []


@pytest.mark.parametrize('edit', [
    (r'(?m)^(    max_speed:\s*)100\.0', r'\g<1>120.0', 'max_speed: default'),
    (r'(?m)^(    model_rate:\s*)1000', r'\g<1>1000.0', 'model_rate: default'),
    (r'(?m)^(    tick_rate:.*)\[Hz\]', r'\g<1>[s]', 'tick_rate: unit'),
    (r'(?m)^(    health_hold:.*)0\.\.600', r'\g<1>0..60', 'health_hold: range'),
    (r'(?m)^(    zeta_c:.*); changeable at run time', r'\g<1>', 'zeta_c: run-time flag'),
    (r'(?m)^    hardware_id:.*\n', '', 'names'),
])
def test_the_params_file_check_can_fail(edit):
    pattern, replacement, complaint = edit
    text, count = re.subn(pattern, replacement, PARAMS_FILE.read_text())
    assert count == 1
    assert any(line.startswith(complaint) for line in file_differences(text))


@pytest.mark.parametrize('edit', [
    ('| `comfort_window` | 5 |', '| `comfort_window` | 6 |', 'comfort_window: default'),
    ('| `imu_saturation` | 156.9064', '| `imu_saturation` | 156.9', 'imu_saturation: default'),
    ('| `max_speed` | 100 | m/s |', '| `max_speed` | 100 | km/h |', 'max_speed: unit'),
    ('| 0.01–1e5 |', '| 0.01–1e4 |', 'fix_slew_max: range'),
    ('| `wb-en12299`, `wb-iso` |', '| `wb-en12299` |', 'weighting: range'),
    ('ζ_c (eq 46); changeable at run time', 'ζ_c (eq 46)', 'zeta_c: run-time flag'),
    ('| `use_sim_time` | false |', '| `use_sim_time` | 0 |', 'use_sim_time: default'),
])
def test_the_docs_check_can_fail(edit):
    old, new, complaint = edit
    text = NODE_DOC.read_text()
    assert text.count(old) == 1
    assert any(line.startswith(complaint) for line in docs_differences(text.replace(old, new)))


def test_every_pipeline_setting_is_a_parameter_with_its_default():
    # The node builds PipelineConfig from the parameters of the same names: a setting without
    # one would stay at its default whatever the user sets.
    for field in dataclasses.fields(PipelineConfig):
        assert field.name in BY_NAME, field.name
        assert _same(BY_NAME[field.name].default, field.default), field.name


def test_the_node_declares_the_table_with_matching_descriptors(ros_context):
    from ride_vibration.ros.node import RideVibrationNode
    node = RideVibrationNode(context=ros_context)
    try:
        declared = set(node.get_parameters_by_prefix(''))
        assert declared == {p.name for p in DOCUMENTED}
        for parameter in NODE_PARAMETERS:
            descriptor = node.describe_parameter(parameter.name)
            assert _same(node.get_parameter(parameter.name).value, _default(parameter))
            assert descriptor.read_only == (not parameter.runtime), parameter.name
            assert descriptor.description == (f'{parameter.description} [{parameter.unit}]'
                                              if parameter.unit else parameter.description)
            ranges = [*descriptor.floating_point_range, *descriptor.integer_range]
            bounds = [(r.from_value, r.to_value) for r in ranges]
            assert bounds == ([(parameter.minimum, parameter.maximum)]
                              if parameter.minimum is not None else []), parameter.name
            assert bool(descriptor.integer_range) == parameter.integer, parameter.name
    finally:
        node.destroy_node()
