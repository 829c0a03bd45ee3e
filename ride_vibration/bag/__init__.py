"""Bag I/O without rclpy: rosbag2 directories in MCAP storage, as ROS 2 Jazzy writes them."""

from ride_vibration.bag.cdr import decode_columns, encode_rows
from ride_vibration.bag.qos import RELIABLE, SENSOR_DATA
from ride_vibration.bag.reader import BagReader, bag_topics, open_bag
from ride_vibration.bag.recovery import RecoveryReport, recover_bag
from ride_vibration.bag.storage_file import BagRecoveryWarning
from ride_vibration.bag.writer import BagWriteError, BagWriter, default_bag_name

__all__ = [
    'BagReader', 'BagRecoveryWarning', 'BagWriteError', 'BagWriter', 'RELIABLE', 'RecoveryReport',
    'SENSOR_DATA', 'bag_topics', 'decode_columns', 'default_bag_name', 'encode_rows', 'open_bag',
    'recover_bag',
]
