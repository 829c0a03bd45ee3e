"""
ride_vibration: real-time carbody vertical vibration and ride comfort for railway vehicles.

The numerical core (``params``, ``model``, ``track``, ``comfort``, ``analysis``) and the bag
I/O (``bag``) need only numpy/scipy (and rosbags/mcap for bags); ``ros`` holds the rclpy nodes.
"""

__version__ = '0.1.0'
