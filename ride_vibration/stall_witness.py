"""
A witness of machine stalls: a peer process that sleeps 5 ms at a time, reports its oversleeps.

A timing figure of a process (the node's output gaps under a flood) measures the process and
the machine together, and on a shared virtual machine the whole machine sometimes stops for a
few hundred ms. This peer, run beside the process and doing nothing else, tells the two apart:
a stall it saw too was the machine's. ``python -m ride_vibration.stall_witness`` runs until
SIGINT or SIGTERM; then one JSON line on stdout: ``longest_stall_s`` (its longest oversleep)
and ``stalls`` (oversleeps over 50 ms). No ROS here.
"""

from __future__ import annotations

import json
import signal
import time

PERIOD_S = 0.005
NOTED_S = 0.05


class StallWitness:
    """The witness as a child process: start it beside the process measured, stop it after."""

    def __init__(self, env: dict[str, str]) -> None:
        """Start the witness."""
        # Imported here: the witness process itself imports nothing more than it needs, so
        # that it sleeps, its handlers in, within moments of its start.
        from ride_vibration.processes import python_module, start_process
        self._proc = start_process(python_module('ride_vibration.stall_witness'), env)
        self.longest_s: float | None = None

    @property
    def pid(self) -> int:
        """Return the witness's process id (its process group's too)."""
        return self._proc.pid

    def stop(self) -> float:
        """Stop it (once); return its longest oversleep, s."""
        if self.longest_s is None:
            from ride_vibration.processes import stop_process
            code, out, err = stop_process(self._proc, signal.SIGTERM)
            if code != 0:
                raise RuntimeError(f'the stall witness failed ({code}): {err.strip()}')
            self.longest_s = float(json.loads(out.strip().splitlines()[-1])['longest_stall_s'])
        return self.longest_s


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
