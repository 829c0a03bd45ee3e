"""Shared pytest fixtures: an isolated ROS 2 environment per test that starts processes."""

from __future__ import annotations

import os
import pathlib
import subprocess
import sys

# The in-process tests run the commands as their executables run them: on one BLAS thread
# (ride_vibration.executable), set before anything imports numpy.
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

import pytest  # noqa: E402

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

from ros_testing import ros_domain, ros_environment  # noqa: E402

#: Fixtures whose tests start real ROS processes (or colcon); the rule of the ``ros`` tier.
PROCESS_FIXTURES = frozenset({'ros_env', 'ros_module_env'})
#: Lanes of the process tier under pytest-xdist: each runs its modules one test after another.
ROS_LANES = 2
#: Fixture scopes that a module's tests share (built once per worker that runs them).
SHARED_SCOPES = frozenset({'module', 'class', 'package'})


def pytest_collection_modifyitems(items):
    """
    Mark ``ros`` every test that needs an isolated ROS domain: the process tier; group for xdist.

    Under pytest-xdist (``make test``: ``--dist loadgroup``, scopes in collection order) the
    process tier's modules are dealt in file order to ROS_LANES groups, put first, so that
    each lane runs on a worker of its own: at most ROS_LANES ROS process groups run at once,
    beside the in-process tests (mostly sleeping: their streams run in real time). A module
    whose tests share a module-scoped fixture is one group, so the fixture is built once;
    every other in-process test is scheduled alone, which balances the workers.
    """
    ros_modules = set()
    for item in items:
        if PROCESS_FIXTURES & set(getattr(item, 'fixturenames', ())):
            item.add_marker(pytest.mark.ros)
            ros_modules.add(item.module.__name__)
    lanes = {module: f'ros-lane-{i % ROS_LANES}' for i, module in enumerate(sorted(ros_modules))}
    for item in items:
        module = item.module.__name__
        if module in lanes:
            item.add_marker(pytest.mark.xdist_group(lanes[module]))
        elif _shares_a_fixture(item):
            item.add_marker(pytest.mark.xdist_group(module))
    order = {lane: i for i, lane in enumerate(sorted(set(lanes.values())))}
    items.sort(key=lambda item: order.get(lanes.get(item.module.__name__), len(order)))


def _shares_a_fixture(item) -> bool:
    info = getattr(item, '_fixtureinfo', None)
    if info is None:
        return False
    return any(defs[-1].scope in SHARED_SCOPES for defs in info.name2fixturedefs.values())


@pytest.fixture
def ros_env(tmp_path):
    """Environment (dict) for child ROS processes on a domain this test holds alone."""
    with ros_domain() as domain:
        yield ros_environment(domain, tmp_path / 'ros_log')


@pytest.fixture(scope='module')
def ros_module_env(tmp_path_factory):
    """Hold an isolated ROS domain for a whole module (as ``ros_env``, one per module)."""
    with ros_domain() as domain:
        yield ros_environment(domain, tmp_path_factory.mktemp('ros_log'))


@pytest.fixture
def ros_context(ros_env, monkeypatch):
    """Yield an initialised rclpy context in this test process, on the test's own domain."""
    rclpy = pytest.importorskip('rclpy')
    for key in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID', 'ROS_LOG_DIR'):
        monkeypatch.setenv(key, ros_env[key])
    context = rclpy.Context()
    rclpy.init(context=context)
    yield context
    rclpy.shutdown(context=context)


@pytest.fixture
def small_disk(tmp_path):
    """Mount a 2 MiB tmpfs (root only, as CI runs); skip where that is not allowed."""
    mount = tmp_path / 'disk'
    mount.mkdir()
    done = subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=2m', 'tmpfs', str(mount)],
                          capture_output=True)
    if done.returncode:
        pytest.skip('cannot mount a tmpfs here (not root)')
    try:
        yield mount
    finally:
        subprocess.run(['umount', '-l', str(mount)], check=True)
