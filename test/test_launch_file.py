"""
launch/ride_vibration.launch.py, checked without ``launch`` (not on PyPI).

Its imports, its arguments and the executables and topics it names, read from its source.
"""

from __future__ import annotations

import ast
import pathlib
import sys

REPO = pathlib.Path(__file__).resolve().parents[1]
LAUNCH = REPO / 'launch' / 'ride_vibration.launch.py'
DOCUMENTED = {'coaches', 'simulate', 'track_file', 'record', 'params_file',
              'vehicle_params_file'}


def _tree(path: pathlib.Path) -> ast.Module:
    return ast.parse(path.read_text(), str(path))


def _constant(tree: ast.Module, name: str):
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == name for t in node.targets):
            return ast.literal_eval(node.value)
    raise AssertionError(f'{name} not found')


def test_imports_only_launch_launch_ros_and_the_standard_library():
    names = set()
    for node in ast.walk(_tree(LAUNCH)):
        if isinstance(node, ast.Import):
            names |= {alias.name.split('.')[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            names.add((node.module or '').split('.')[0])
    assert {'launch', 'launch_ros'} <= names
    assert names - {'launch', 'launch_ros'} <= set(sys.stdlib_module_names), names


def test_declares_exactly_the_documented_arguments():
    arguments = _constant(_tree(LAUNCH), 'ARGUMENTS')
    assert set(arguments) == DOCUMENTED
    readme = (REPO / 'docs' / 'node.md').read_text()
    section = readme[readme.index('ride_vibration.launch.py'):][:3000]
    assert all(f'`{name}' in section for name in DOCUMENTED), section


def test_names_only_installed_executables_and_the_recorders_topics():
    scripts = set()
    for node in ast.walk(_tree(REPO / 'setup.py')):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and ' = ' in \
                node.value and ':' in node.value:
            scripts.add(node.value.split(' = ')[0])
    named = {kw.value.value for node in ast.walk(_tree(LAUNCH)) if isinstance(node, ast.Call)
             for kw in node.keywords if kw.arg == 'executable'}
    assert named == {'ride_vibration_node', 'telemetry_sim', 'track_server', 'record'}
    assert named <= scripts, scripts
    from ride_vibration.ros.recorder import DEFAULT_TOPICS
    assert _constant(_tree(LAUNCH), 'TOPICS') == DEFAULT_TOPICS


def test_setup_installs_the_launch_folder():
    calls = [node for node in ast.walk(_tree(REPO / 'setup.py')) if isinstance(node, ast.Call)
             and getattr(node.func, 'id', '') == 'tree']
    assert 'launch' in {ast.literal_eval(call.args[0]) for call in calls}
