"""
The parameters of ``ride_vibration_node``, ROS-free: one row each, written once.

Each row holds a parameter's name, default, range, unit, description and whether it may change
while the node runs. The node declares its parameters and builds their descriptors from these
rows (ros/node.py, ros/descriptors.py); ``config/ride_vibration.yaml`` and the parameter table
of ``docs/node.md`` are tested equal to them (test/test_node_parameters.py). A default the
core owns (the pipeline's, the measured inputs', the health monitor's settings) is read from
the core's dataclass, so that the node, the offline tools and this table share one value.
"""

from __future__ import annotations

import dataclasses

from ride_vibration.comfort.monitor import VERTICAL_WEIGHTINGS
from ride_vibration.live.imu_stage import MeasuredConfig
from ride_vibration.live.pipeline import PipelineConfig
from ride_vibration.live.suspension_health import HealthConfig


@dataclasses.dataclass(frozen=True)
class NodeParameter:
    """One parameter: its default (None: the vehicle file's value), range, unit, meaning."""

    name: str
    default: bool | int | float | str | None
    minimum: int | float | None = None
    maximum: int | float | None = None
    unit: str = ''
    description: str = ''
    #: Whether the node accepts a new value while it runs (else it is read at start-up only).
    runtime: bool = False
    #: The accepted values of a text parameter (checked by the code that uses it).
    choices: tuple[str, ...] = ()

    @property
    def integer(self) -> bool:
        """Return whether the parameter is declared as an integer, with an integer range."""
        return isinstance(self.default, int) and not isinstance(self.default, bool)


def _damping(name: str, level: str) -> NodeParameter:
    """Return the row of a damping ratio, whose default is the vehicle file's (eq 46)."""
    return NodeParameter(name, None, 0.0, 2.0, '1',
                         f'{level} vertical damping ratio, eq 46; changeable while running '
                         '(re-discretises without a jump)', runtime=True)


#: Every parameter the node declares, in the order of the docs' table.
NODE_PARAMETERS: tuple[NodeParameter, ...] = (
    NodeParameter('vehicle_params_file', '', description=(
        'vehicle parameter YAML file; empty: the packaged reference vehicle '
        '(config/reference_vehicle.yaml)')),
    _damping('zeta_b', 'primary (bogie)'),
    _damping('zeta_c', 'secondary (carbody)'),
    NodeParameter('model_rate', PipelineConfig.model_rate, 100, 10000, 'Hz',
                  'model rate: exact discrete steps per second'),
    NodeParameter('output_rate', PipelineConfig.output_rate, 1, 10000, 'Hz',
                  'output rate of carbody/accel/*; must divide model_rate'),
    NodeParameter('tick_rate', 100.0, 10.0, 1000.0, 'Hz',
                  'timer rate at which the model catches up with the clock'),
    NodeParameter('chainage_origin', PipelineConfig.chainage_origin, -1e9, 1e9, 'm',
                  'carbody-centre chainage at the model start'),
    NodeParameter('max_speed', PipelineConfig.max_speed, 1.0, 300.0, 'm/s',
                  'speeds above this are rejected as absurd'),
    NodeParameter('speed_timeout', PipelineConfig.speed_timeout, 0.01, 3600.0, 's',
                  'speed older than this is stale (held, flagged ERROR)'),
    NodeParameter('max_catchup', PipelineConfig.max_catchup, 0.05, 60.0, 's',
                  'a clock leap ahead longer than this restarts the model instead of computing '
                  'every step'),
    NodeParameter('profile_max_gap', PipelineConfig.profile_max_gap, 0.001, 1000.0, 'm',
                  'widest spacing of profile samples still interpolated; wider is a gap (zero '
                  'excitation, flagged)'),
    NodeParameter('profile_max_length', PipelineConfig.profile_max_length, 10.0, 1e7, 'm',
                  'longest profile span kept in memory'),
    NodeParameter('profile_resolution', PipelineConfig.profile_resolution, 1e-4, 1.0, 'm',
                  'profile samples closer than this merge (the newest kept): at most '
                  'profile_max_length / profile_resolution samples are stored, 16 B each'),
    NodeParameter('min_lookahead', PipelineConfig.min_lookahead, 0.0, 1e5, 'm',
                  'WARN when less profile than this lies ahead of the leading axle'),
    NodeParameter('comfort_window', PipelineConfig.comfort_window, 1.0, 600.0, 's',
                  'window of the continuous comfort Cc_z and Sperling Wz'),
    NodeParameter('comfort_period', PipelineConfig.comfort_period, 0.1, 60.0, 's',
                  'period of ride_comfort messages (and comfort updates)'),
    NodeParameter('weighting', PipelineConfig.weighting, choices=VERTICAL_WEIGHTINGS, description=(
        'vertical comfort weighting of the comfort estimators: wb-en12299 or wb-iso')),
    NodeParameter('diagnostics_period', 1.0, 0.1, 60.0, 's', 'period of /diagnostics messages'),
    NodeParameter('chainage_rate', 20.0, 10.0, 1000.0, 'Hz',
                  'rate of the chainage estimate on chainage'),
    NodeParameter('fix_slew_max', PipelineConfig.fix_slew_max, 0.01, 1e5, 'm',
                  'a position fix this close to the estimate is slewed in (no jump); further '
                  're-anchors the model (flagged)'),
    NodeParameter('fix_reanchor_max', PipelineConfig.fix_reanchor_max, 0.02, 1e7, 'm',
                  'a position fix further than this from the estimate is rejected as absurd'),
    NodeParameter('fix_max_age', PipelineConfig.fix_max_age, 0.01, 3600.0, 's',
                  'a position fix stamped longer ago than this is rejected as stale'),
    NodeParameter('hardware_id', '', description=(
        'hardware id of the /diagnostics statuses; empty: carbody, prefixed by the namespace '
        '(coach7/carbody under /coach7)')),
    NodeParameter('imu_gravity_removed', MeasuredConfig.gravity_removed, description=(
        'true: carbody/imu/* already remove gravity; false (REP 145): 9.80665 m/s^2 is removed '
        'from them')),
    NodeParameter('imu_saturation', MeasuredConfig.saturation, 1.0, 1e4, 'm/s^2',
                  'IMU readings at or beyond this magnitude are clipped and rejected (default '
                  '+-16 g)'),
    NodeParameter('health_min_observation', HealthConfig.min_observation_s, 10.0, 3600.0, 's',
                  'suspension_health raises nothing before this much accepted running'),
    NodeParameter('health_window', HealthConfig.window_s, 10.0, 3600.0, 's',
                  'suspension_health compares band energies over this much running'),
    NodeParameter('health_hold', HealthConfig.hold_s, 0.0, 600.0, 's',
                  'suspension_health evidence must hold this long to raise or clear a level'),
    NodeParameter('track_section_m', MeasuredConfig.track_section_m, 50.0, 2000.0, 'm',
                  'length of the track_quality sections (multiples of it in line chainage), '
                  'estimated from the IMUs once the carbody centre has left each'),
)

#: rclpy's own parameters of the node, documented beside its own (rclpy declares them).
RCLPY_PARAMETERS: tuple[NodeParameter, ...] = (
    NodeParameter('start_type_description_service', False, description=(
        "rclpy's ~/get_type_description service; the node turns it off unless set")),
    NodeParameter('use_sim_time', False, description='follow /clock instead of the system '
                  'clock'),
)

#: name -> row of every parameter the node declares.
BY_NAME: dict[str, NodeParameter] = {p.name: p for p in NODE_PARAMETERS}
#: Names of the parameters that may change while the node runs.
RUNTIME_NAMES: tuple[str, ...] = tuple(p.name for p in NODE_PARAMETERS if p.runtime)
