# Parameters of ride_vibration_node (ROS 2 params-file format), used by `make demo`:
#   ros2 run ride_vibration ride_vibration_node --ros-args --params-file config/ride_vibration.yaml
# Units are SI; docs/node.md documents each parameter (meaning, unit, default, range). Each
# comment gives the unit [in brackets] and the range lo..hi; every name, default, unit and range
# is tested equal to the node's table (ride_vibration/live/node_parameters.py).
# Only zeta_b and zeta_c can be changed while the node runs (ros2 param set ...).
# Keyed by the wildcard /** (not the bare node name) so that it applies to the node under any
# namespace or name, e.g. one node per coach: --ros-args -r __ns:=/coach7 --params-file ...
/**:
  ros__parameters:
    vehicle_params_file: ''       # '' = the packaged reference vehicle (reference_vehicle.yaml)
    zeta_b: 0.22                  # primary damping ratio, eq 46 [1] 0..2; changeable at run time
    zeta_c: 0.12                  # secondary damping ratio, eq 46 [1] 0..2; changeable at run time
    model_rate: 1000              # exact discrete model steps per second [Hz] 100..10000
    output_rate: 200              # carbody/accel/* samples per second [Hz] 1..10000; divides model_rate
    tick_rate: 100.0              # timer rate that catches the model up with the clock [Hz] 10..1000
    chainage_origin: 0.0          # carbody-centre chainage at the model start [m] -1e9..1e9
    max_speed: 100.0              # speeds above are rejected as absurd (360 km/h) [m/s] 1..300
    speed_timeout: 0.5            # speed older than this is stale: held, flagged ERROR [s] 0.01..3600
    max_catchup: 1.0              # a clock leap longer than this restarts the model [s] 0.05..60
    profile_max_gap: 1.0          # widest sample spacing still interpolated [m] 0.001..1000
    profile_max_length: 20000.0   # longest profile span kept [m] 10..1e7
    profile_resolution: 0.01      # closer samples merge: <= 2e6 stored (32 MB) [m] 1e-4..1
    min_lookahead: 10.0           # WARN below this much profile ahead of the leading axle [m] 0..1e5
    comfort_window: 5.0           # Cc_z / Sperling window [s] 1..600
    comfort_period: 1.0           # ride_comfort period [s] 0.1..60
    weighting: wb-en12299         # comfort weighting variant: wb-en12299 or wb-iso
    diagnostics_period: 1.0       # /diagnostics period [s] 0.1..60
    chainage_rate: 20.0           # rate of the chainage estimate on `chainage` [Hz] 10..1000
    # Position fixes (position_fix): the thresholds are this project's choice: a balise or
    # map-matched GNSS fix is good to ~1 m, a 1 %-off odometer drifts 10 m per km.
    fix_slew_max: 20.0            # a fix this close to the estimate is slewed in, no jump [m] 0.01..1e5
    fix_reanchor_max: 2000.0      # up to this: re-anchor (model restarted, flagged), beyond: rejected as absurd [m] 0.02..1e7
    fix_max_age: 10.0             # fixes stamped longer ago are rejected as stale [s] 0.01..3600
    hardware_id: ''               # '' = carbody, prefixed by the namespace (coach7/carbody)
    imu_gravity_removed: false    # true: carbody/imu/* already remove gravity; false: REP 145
    imu_saturation: 156.9064      # IMU readings this large are clipped, rejected (16 g) [m/s^2] 1..1e4
    health_min_observation: 60.0  # suspension_health raises nothing before this much running [s] 10..3600
    health_window: 60.0           # suspension_health compares band energies over this [s] 10..3600
    health_hold: 10.0             # its evidence holds this long to raise or clear a level [s] 0..600
    track_section_m: 200.0        # track_quality sections, multiples of this in chainage [m] 50..2000
    use_sim_time: false           # true: follow /clock (e.g. a replayed bag)
