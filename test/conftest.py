"""Shared pytest fixtures: an isolated ROS 2 environment per test that starts processes."""

from __future__ import annotations

import pathlib
import subprocess
import sys

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

from ros_testing import ros_domain, ros_environment  # noqa: E402

#: Fixtures whose tests start real ROS processes (or colcon); the rule of the ``ros`` tier.
PROCESS_FIXTURES = frozenset({'ros_env', 'ros_module_env'})


def pytest_collection_modifyitems(items):
    """
    Mark ``ros`` every test that needs an isolated ROS domain: the process tier.

    Under pytest-xdist (``make test``) a module runs on one worker, so its module-scoped
    fixtures are built once, and every module of the process tier runs on the same worker,
    one test after another: a ROS test shares the machine with at most one in-process
    test, never with another ROS process group.
    """
    ros_modules = set()
    for item in items:
        if PROCESS_FIXTURES & set(getattr(item, 'fixturenames', ())):
            item.add_marker(pytest.mark.ros)
            ros_modules.add(item.module.__name__)
    for item in items:
        module = item.module.__name__
        item.add_marker(pytest.mark.xdist_group('ros' if module in ros_modules else module))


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
