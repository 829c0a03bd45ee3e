"""Units shared by every layer: stamps are integer nanoseconds (ROS time, bags, the model grid)."""

#: Nanoseconds per second.
NS = 1_000_000_000
