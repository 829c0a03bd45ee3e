"""
Layers import down only (docs/architecture.md), checked on the source: no rclpy needed to run this.

The core (model, track, comfort, analysis, bag and the package's top-level modules) knows
nothing of ROS and nothing of the command line; ``ros/`` may use the core, never the command
line; ``cli/`` may drive both. Imports inside functions count too (a lazy import is still a
dependency).
"""

from __future__ import annotations

import ast
import pathlib

import pytest

PACKAGE = pathlib.Path(__file__).resolve().parents[1] / 'ride_vibration'
ROS = ('rclpy', 'rcl_interfaces', 'builtin_interfaces', 'std_msgs', 'geometry_msgs',
       'sensor_msgs', 'nav_msgs', 'diagnostic_msgs', 'ride_vibration.ros')
COMMAND_LINE = ('ride_vibration.cli', 'ride_vibration.__main__')


def _imports(path: pathlib.Path) -> list[str]:
    names = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            names.append(node.module or '')
    return names


def _layer(path: pathlib.Path) -> str:
    part = path.relative_to(PACKAGE).parts
    return part[0] if len(part) > 1 else 'top'


def _forbidden(layer: str) -> tuple[str, ...]:
    return {'cli': (), 'ros': COMMAND_LINE}.get(layer, ROS + COMMAND_LINE)


@pytest.mark.parametrize('path', sorted(PACKAGE.rglob('*.py')),
                         ids=lambda p: str(p.relative_to(PACKAGE)))
def test_each_module_imports_only_its_own_layer_and_below(path):
    if path.name == '__main__.py' and path.parent == PACKAGE:
        return  # ``python -m ride_vibration`` is the command line
    forbidden = _forbidden(_layer(path))
    wrong = [name for name in _imports(path)
             if any(name == f or name.startswith(f + '.') for f in forbidden)]
    assert not wrong, f'{path.relative_to(PACKAGE)} ({_layer(path)}) imports {wrong}'


def test_the_check_can_fail():
    assert _forbidden('track') == ROS + COMMAND_LINE and 'ride_vibration.cli' in _forbidden('ros')
    assert _imports(PACKAGE / 'cli' / '__init__.py'), 'the walk finds imports'
    assert any(name.startswith('rclpy') for name in _imports(PACKAGE / 'ros' / 'node.py'))
