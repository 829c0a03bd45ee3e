"""
A witness of machine stalls for timing tests: sleeps 5 ms at a time, reports its oversleeps.

A timing bound in a test (the node's lag under a flood) measures the node and the machine
together, and on a shared virtual machine the whole machine sometimes stops for a few hundred
ms. This peer, run beside the node and doing nothing else, tells the two apart: a stall it
saw too was the machine's. Until SIGINT or SIGTERM; then one JSON line on stdout:
``longest_stall_s`` (its longest oversleep) and ``stalls`` (oversleeps over 50 ms).
"""

from __future__ import annotations

import json
import signal
import time

PERIOD_S = 0.005
NOTED_S = 0.05


def main() -> None:
    """Sleep in PERIOD_S steps until told to stop; print what it overslept."""
    stop = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.append(True))
    longest, stalls = 0.0, 0
    last = time.monotonic()
    while not stop:
        time.sleep(PERIOD_S)
        now = time.monotonic()
        late = now - last - PERIOD_S
        longest = max(longest, late)
        stalls += late > NOTED_S
        last = now
    print(json.dumps({'longest_stall_s': longest, 'stalls': stalls}), flush=True)


if __name__ == '__main__':
    main()
