"""ROS 2 shell of ride_vibration: the node, the telemetry simulator, conversions, bench."""
