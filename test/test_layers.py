"""
Layers import down only (docs/architecture.md), checked on the source: no rclpy needed to run this.

From the bottom: the foundations (the package's top-level modules), then bag and comfort (on
the foundations alone), track (on bag: a survey may be a bag), model (on track's profile),
then live, analysis, ros, bench (the benchmarks: they start ros's processes, some use rclpy
themselves) and cli. Each module imports only its own layer and those below; nothing below
``ros`` imports ROS. Every import counts, one inside a function too (a lazy
import is still a dependency), so the layers have no cycle.
"""

from __future__ import annotations

import ast
import pathlib

import pytest

PACKAGE = pathlib.Path(__file__).resolve().parents[1] / 'ride_vibration'
#: Each layer and the layers it may import besides its own, bottom up.
BELOW = {'foundations': ()}
BELOW['bag'] = ('foundations',)
BELOW['comfort'] = ('foundations',)
BELOW['track'] = ('foundations', 'bag')
BELOW['model'] = BELOW['track'] + ('track',)
BELOW['live'] = BELOW['model'] + ('model', 'comfort')
BELOW['analysis'] = BELOW['live'] + ('live',)
BELOW['ros'] = BELOW['analysis'] + ('analysis',)
BELOW['bench'] = BELOW['ros'] + ('ros',)
BELOW['cli'] = BELOW['bench'] + ('bench',)
ROS = ('rclpy', 'rcl_interfaces', 'builtin_interfaces', 'std_msgs', 'geometry_msgs',
       'sensor_msgs', 'nav_msgs', 'diagnostic_msgs')


def _module(path: pathlib.Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix('').parts
    return '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)


def _imports(path: pathlib.Path, module: str) -> list[str]:
    """Return every module ``path`` (module ``module``) imports, wherever the statement is."""
    package = module if path.name == '__init__.py' else module.rpartition('.')[0]
    names = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ''
            if node.level:
                parent = package.split('.')[:len(package.split('.')) - node.level + 1]
                base = '.'.join(parent + ([base] if base else []))
            names.append(base)
            names += [f'{base}.{alias.name}' for alias in node.names
                      if _is_module(f'{base}.{alias.name}')]
    return names


def _is_module(name: str) -> bool:
    path = PACKAGE.parent.joinpath(*name.split('.'))
    return path.with_suffix('.py').is_file() or (path / '__init__.py').is_file()


def _layer(module: str) -> str:
    """Return the layer of a module of the package (``__main__`` is the command line)."""
    parts = module.split('.')
    if parts[1:] == ['__main__']:
        return 'cli'
    return parts[1] if len(parts) > 1 and parts[1] in BELOW else 'foundations'


def _upward(module: str, imported: list[str]) -> list[str]:
    """Return what ``module`` imports from a layer above its own, or ROS below ``ros``."""
    layer = _layer(module)
    allowed = (layer,) + BELOW[layer]
    wrong = [name for name in imported
             if (name == 'ride_vibration' or name.startswith('ride_vibration.'))
             and _layer(name) not in allowed]
    if 'ros' not in allowed:
        wrong += [name for name in imported if name.split('.')[0] in ROS]
    return wrong


MODULES = sorted(PACKAGE.rglob('*.py'))


@pytest.mark.parametrize('path', MODULES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_each_module_imports_only_its_own_layer_and_below(path):
    module = _module(path)
    wrong = _upward(module, _imports(path, module))
    assert not wrong, f'{module} ({_layer(module)}) imports {sorted(set(wrong))}'


def test_every_subpackage_has_a_layer():
    folders = {p.parent.name for p in PACKAGE.glob('*/__init__.py')}
    assert folders == set(BELOW) - {'foundations'}


def test_the_check_can_fail(tmp_path):
    # A synthetic track module that imports analysis inside a function, and live from ros.
    source = tmp_path / 'survey.py'
    source.write_text('def f():\n    from ride_vibration.analysis import session_bag\n'
                      '    import rclpy\n')
    found = _upward('ride_vibration.track.survey',
                    _imports(source, 'ride_vibration.track.survey'))
    assert found == ['ride_vibration.analysis', 'ride_vibration.analysis.session_bag', 'rclpy']
    assert _upward('ride_vibration.comfort.monitor', ['ride_vibration.bag']) == \
        ['ride_vibration.bag']
    assert _upward('ride_vibration.live.pipeline', ['ride_vibration.analysis.session']) == \
        ['ride_vibration.analysis.session']
    assert _upward('ride_vibration.topics', ['ride_vibration.model.points']) == \
        ['ride_vibration.model.points']
    assert _upward('ride_vibration.ros.node', ['ride_vibration.cli.common', 'rclpy']) == \
        ['ride_vibration.cli.common']
    assert _upward('ride_vibration.cli.common', ['ride_vibration.ros.node', 'rclpy']) == []
    assert _upward('ride_vibration.ros.node', ['ride_vibration.bench.common']) == \
        ['ride_vibration.bench.common']
    assert _upward('ride_vibration.bench.node', ['ride_vibration.cli.common', 'rclpy']) == \
        ['ride_vibration.cli.common']
    assert _upward('ride_vibration.cli.bench', ['ride_vibration.bench.train']) == []
