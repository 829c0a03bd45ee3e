"""
The flooder of test_node_floods.py: ``ride_vibration.ros.flooder``, run as a script.

``python flood_publisher.py KIND COUNT [--from M --to M] [--before S] [--after S]``.
"""

import sys

from ride_vibration.ros.flooder import main

if __name__ == '__main__':
    sys.exit(main())
