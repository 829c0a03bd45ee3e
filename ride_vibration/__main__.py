"""``python -m ride_vibration``: the same as the ``ride-vibration`` command."""

import sys

from ride_vibration.cli import main

sys.exit(main())
