# Parameters of ride_vibration_node (ROS 2 params-file format), used by `make demo`:
#   ros2 run ride_vibration ride_vibration_node --ros-args --params-file config/ride_vibration.yaml
# Units are SI; the README documents each parameter (meaning, unit, default, range).
# Only zeta_b and zeta_c can be changed while the node runs (ros2 param set ...).
# Keyed by the wildcard /** (not the bare node name) so that it applies to the node under any
# namespace or name, e.g. one node per coach: --ros-args -r __ns:=/coach7 --params-file ...
/**:
  ros__parameters:
    vehicle_params_file: ''     # '' = the packaged reference vehicle (reference_vehicle.yaml)
    zeta_b: 0.22                # primary vertical damping ratio, eq 46 [1], 0..2
    zeta_c: 0.12                # secondary vertical damping ratio, eq 46 [1], 0..2
    model_rate: 1000            # exact discrete model steps per second [Hz], 100..10000
    output_rate: 200            # carbody/accel/* samples per second [Hz]; divides model_rate
    tick_rate: 100.0            # timer rate that catches the model up with the clock [Hz]
    chainage_origin: 0.0        # carbody-centre chainage at the model start [m]
    max_speed: 100.0            # speeds above are rejected as absurd [m/s] (360 km/h)
    speed_timeout: 0.5          # speed older than this is stale: held, flagged ERROR [s]
    max_catchup: 1.0            # a clock leap longer than this restarts the model [s]
    profile_max_gap: 1.0        # widest sample spacing still interpolated [m]
    profile_max_length: 20000.0 # longest profile span kept [m]
    profile_resolution: 0.01    # closer samples merge: <= 2e6 stored (32 MB) [m]
    min_lookahead: 10.0         # WARN below this much profile ahead of the leading axle [m]
    comfort_window: 5.0         # Cc_z / Sperling window [s]
    comfort_period: 1.0         # ride_comfort period [s]
    weighting: wb-en12299       # comfort weighting variant
    diagnostics_period: 1.0     # /diagnostics period [s]
    hardware_id: ''             # '' = carbody, prefixed by the namespace (coach7/carbody)
    chainage_rate: 20.0         # rate of the chainage estimate on `chainage` [Hz], 10..1000
    # Position fixes (position_fix): the thresholds are this project's choice (issue 9): a
    # balise or map-matched GNSS fix is good to ~1 m, a 1 %-off odometer drifts 10 m per km.
    fix_slew_max: 20.0          # a fix this close to the estimate is slewed in, no jump [m]
    fix_reanchor_max: 2000.0    # up to this: re-anchor (model restarted, flagged); beyond:
                                # rejected as absurd [m]
    fix_max_age: 10.0           # fixes stamped longer ago are rejected as stale [s]
    use_sim_time: false         # true: follow /clock (e.g. a replayed bag)
