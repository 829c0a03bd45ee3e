"""
The live layer, ROS-free: what ``ride_vibration_node`` and ``telemetry_sim`` run on a train.

The pipeline (model, chainage, comfort), its status, the measured-input (IMU) stage, the
suspension health monitor, the simulated IMUs of a true vehicle and the node's parameter table.
It builds on the model, track, comfort and bag layers; the offline ``analysis`` layer and the
ROS shell (``ros``) build on it.
"""
