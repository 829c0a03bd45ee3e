"""
One ride_vibration_node per coach, with simulated or surveyed track and one recorder.

``ros2 launch ride_vibration ride_vibration.launch.py coaches:=coach7,coach8 simulate:=true``
starts a node in each namespace, a ``telemetry_sim`` beside each (``simulate``), or a
``track_server`` on the survey ``track_file`` beside each (the speed then comes from the
train), and with ``record:=DIR`` one ``record`` of every coach's topics into the bag ``DIR``.
Every executable ends cleanly on Ctrl-C (``process has finished cleanly``).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = 'ride_vibration'
#: What ``record`` records per coach: the node's inputs and outputs (recorder.DEFAULT_TOPICS).
TOPICS = ('speed', 'track/vertical_irregularity', 'track/vertical_profile', 'position_fix',
          'carbody/imu/center', 'carbody/imu/front', 'carbody/imu/rear',
          'carbody/accel/center', 'carbody/accel/front', 'carbody/accel/rear',
          'carbody/accel/uncovered', 'chainage', 'ride_comfort', '/diagnostics',
          'suspension_health', 'track_quality', '/clock')
ARGUMENTS = {
    'coaches': ('', 'comma-separated coach namespaces (empty: one coach, no namespace)'),
    'simulate': ('false', 'true: a telemetry_sim per coach (speed and simulated track)'),
    'track_file': ('', 'a survey file: a track_server per coach serves it (instead of '
                   'simulated track)'),
    'record': ('', 'a bag directory: one recorder of every coach\'s topics'),
    'params_file': ('', 'ROS parameter file of the nodes (empty: their defaults)'),
    'vehicle_params_file': ('', 'vehicle parameter YAML of the nodes and simulators '
                            '(empty: the reference vehicle)'),
}


def _coaches(text: str) -> list[str]:
    """Return the namespaces, '' for the one coach without namespace."""
    names = [name.strip().strip('/') for name in text.split(',') if name.strip().strip('/')]
    return ['/' + name for name in names] or ['']


def _true(text: str) -> bool:
    return text.strip().lower() in ('true', '1', 'yes', 'on')


def _actions(context):
    """Build the processes from the arguments' values."""
    value = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
    params = [value['params_file']] if value['params_file'] else []
    vehicle = ({'vehicle_params_file': value['vehicle_params_file']}
               if value['vehicle_params_file'] else {})
    if value['track_file'] and _true(value['simulate']):
        raise RuntimeError('simulate:=true and track_file are exclusive: each coach has one '
                           'source of track (telemetry_sim takes a survey itself, as its '
                           'track_file parameter)')
    actions = []
    coaches = _coaches(value['coaches'])
    for namespace in coaches:
        actions.append(Node(package=PACKAGE, executable='ride_vibration_node',
                            namespace=namespace, parameters=[*params, vehicle],
                            output='screen'))
        if value['track_file']:
            actions.append(Node(package=PACKAGE, executable='track_server',
                                namespace=namespace,
                                parameters=[{'track_file': value['track_file']}, vehicle],
                                output='screen'))
        if _true(value['simulate']):
            actions.append(Node(package=PACKAGE, executable='telemetry_sim',
                                namespace=namespace, parameters=[vehicle], output='screen'))
    if value['record']:
        topics = sorted({topic if topic.startswith('/') else f'{namespace}/{topic}'
                         for namespace in coaches for topic in TOPICS})
        actions.append(Node(package=PACKAGE, executable='record', output='screen',
                            arguments=['--out', value['record'], '--topics', *topics]))
    return actions


def generate_launch_description() -> LaunchDescription:
    """Declare the arguments; the processes follow from their values."""
    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, description=text)
          for name, (default, text) in ARGUMENTS.items()),
        OpaqueFunction(function=_actions),
    ])
