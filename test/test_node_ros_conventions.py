"""
ROS conventions of a real workspace (issue 11), with real node processes over DDS.

Two nodes, one per coach (``-r __ns:=/coach7``, ``/coach8``), started with the packaged params
file (edited only in one value, so that the test sees that the file applied): statuses named
by the fully qualified node name, per-coach hardware ids, run-time changes the node cannot
honour refused with the reason, a hand-poked speed (zero stamp) taken as now, the
type-description service only where the user asks for it. A vehicle that passes the file
format but would fail later is refused at start with one line.
"""

from __future__ import annotations

import pathlib
import re
import signal

import pytest

from node_testing import Probe
from ride_vibration.params import config_dir
from ros_testing import python_module, start_process, stop_process

rclpy = pytest.importorskip('rclpy')
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import TwistStamped  # noqa: E402
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import GetParameters, SetParameters  # noqa: E402

COACHES = ('/coach7', '/coach8')
ZETA_C_IN_FILE = 0.31


def _params_file(tmp_path: pathlib.Path) -> pathlib.Path:
    """Return the packaged params file with zeta_c changed (its keys and layout kept)."""
    text = (config_dir() / 'ride_vibration.yaml').read_text()
    edited, count = re.subn(r'(?m)^(\s+zeta_c:\s*)[0-9.]+', rf'\g<1>{ZETA_C_IN_FILE}', text)
    assert count == 1
    path = tmp_path / 'ride_vibration.yaml'
    path.write_text(edited)
    return path


def _value(kind: int, **value) -> ParameterValue:
    return ParameterValue(type=kind, **value)


def _call(probe: Probe, client, request, what: str):
    probe.spin_until(lambda: client.wait_for_service(timeout_sec=0.0), 30.0, what)
    future = client.call_async(request)
    probe.spin_until(future.done, 10.0, what)
    return future.result()


def _set(probe: Probe, node: str, name: str, value: ParameterValue):
    client = probe.node.create_client(SetParameters, f'{node}/set_parameters')
    request = SetParameters.Request(parameters=[Parameter(name=name, value=value)])
    return _call(probe, client, request, f'{node}/set_parameters').results[0]


def test_namespaced_nodes_follow_ros_conventions(ros_env, ros_context, tmp_path):
    params = _params_file(tmp_path)
    nodes = [start_process(python_module(
        'ride_vibration.ros.node', '--ros-args', '-r', f'__ns:={ns}', '--params-file',
        str(params), '-p', 'diagnostics_period:=0.5',
        *(['-p', 'start_type_description_service:=true'] if ns == '/coach8' else [])),
        ros_env) for ns in COACHES]
    probe = Probe(ros_context)
    statuses: dict[str, tuple[str, dict]] = {}

    def on_diag(msg) -> None:
        for status in msg.status:
            statuses[status.name] = (status.hardware_id, status.message,
                                     {kv.key: kv.value for kv in status.values})
    try:
        probe.node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 50)
        names = {ns: f'{ns}/ride_vibration_node' for ns in COACHES}
        model = {ns: f'{names[ns]}: model and clock' for ns in COACHES}
        probe.spin_until(lambda: all(m in statuses for m in model.values()), 40.0,
                         'the model status of both coaches')
        for ns in COACHES:
            hardware, _, values = statuses[model[ns]]
            assert hardware == f'{ns.strip("/")}/carbody'
            assert float(values['zeta_c']) == pytest.approx(ZETA_C_IN_FILE)  # the /** file
            assert f'{names[ns]}: speed input' in statuses

        # A speed poked by hand (ros2 topic pub leaves the stamp zero), 20 times a second.
        speed = probe.node.create_publisher(TwistStamped, '/coach7/speed', 10)
        probe.node.create_timer(0.05, lambda: speed.publish(TwistStamped()))

        def poked() -> bool:
            values = statuses.get(f'{names["/coach7"]}: speed input', ('', '', {}))[2]
            return int(values.get('accepted', 0)) >= 20
        probe.spin_until(poked, 20.0, 'hand-poked speeds accepted')
        values = statuses[f'{names["/coach7"]}: speed input'][2]
        assert int(values['rejected_duplicate_stamp']) == 0
        assert int(values['zero_stamps_taken_as_now']) >= int(values['accepted']) - 1

        # Run-time changes the node cannot honour are refused, with the reason.
        node7 = names['/coach7']
        sim_time = _set(probe, node7, 'use_sim_time',
                        _value(ParameterType.PARAMETER_BOOL, bool_value=True))
        assert not sim_time.successful
        assert 'use_sim_time' in sim_time.reason and 'restart' in sim_time.reason
        hardware = _set(probe, node7, 'hardware_id',
                        _value(ParameterType.PARAMETER_STRING, string_value='x'))
        assert not hardware.successful and hardware.reason
        damping = _set(probe, node7, 'zeta_c',
                       _value(ParameterType.PARAMETER_DOUBLE, double_value=0.2))
        assert damping.successful, damping.reason
        client = probe.node.create_client(GetParameters, f'{node7}/get_parameters')
        got = _call(probe, client, GetParameters.Request(names=['use_sim_time']), 'get')
        assert got.values[0].bool_value is False  # unchanged

        # The type-description service only where the user asked for it.
        services = dict(probe.node.get_service_names_and_types())
        assert f'{names["/coach8"]}/get_type_description' in services
        assert f'{names["/coach7"]}/get_type_description' not in services
        assert all(node.poll() is None for node in nodes)
    finally:
        results = [stop_process(node, signal.SIGINT) for node in nodes]
        probe.close()
    for code, _, err in results:
        assert code == 0 and 'Traceback' not in err, err


@pytest.mark.parametrize('mass', ['1e300', '1e-300'])
def test_a_vehicle_that_would_fail_later_is_refused_at_start(ros_env, tmp_path, mass):
    text = (config_dir() / 'reference_vehicle.yaml').read_text()
    edited, count = re.subn(r'(m_c:\s*\{value:\s*)[0-9.e+]+', rf'\g<1>{mass}', text)
    assert count == 1
    vehicle = tmp_path / 'vehicle.yaml'
    vehicle.write_text(edited)
    proc = start_process(python_module(
        'ride_vibration.ros.node', '--ros-args', '-p', f'vehicle_params_file:={vehicle}'),
        ros_env)
    try:
        _, err = proc.communicate(timeout=60)
    finally:
        stop_process(proc, signal.SIGKILL)
    lines = [line for line in err.splitlines() if line.strip()]
    assert proc.returncode == 2, err
    assert 'Traceback' not in err and len(lines) == 1, err
    assert lines[0].startswith('ride_vibration_node: error:') and 'm_c' in lines[0], err
