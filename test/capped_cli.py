"""
Test-only: command lines run in a child process under a memory cap and a time limit.

A request that would allocate gigabytes must be refused before it does; in-process, the
test would only see the allocation succeed (or the machine swap). The child sets
``RLIMIT_AS`` (address space, ``MEMORY_CAP`` by default) before it imports anything, then
runs each command line through ``cli.main`` in turn (the imports are paid once) under a
wall-clock alarm, and reports exit code, stdout, stderr and seconds per case as JSON.
``run_process_capped`` does the same for any other program (a ROS node).
"""

from __future__ import annotations

import dataclasses
import json
import resource
import subprocess
import sys
import textwrap
from typing import Sequence

#: Address space of the child: far under what the refused requests would need (GBs to TBs),
#: far above what the interpreter with numpy, scipy and matplotlib maps (~1 GB).
MEMORY_CAP = 2 << 30
#: Seconds one case may take (the machine is shared and loaded: generous; a refusal takes ms).
CASE_LIMIT_S = 60

_CHILD = textwrap.dedent('''
    import contextlib, io, json, resource, signal, sys, time
    cap, limit = int(sys.argv[1]), int(sys.argv[2])
    resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
    from ride_vibration.cli import build_parser, main
    build_parser()  # every subcommand's imports, before the first case's alarm

    class Alarm(BaseException):
        pass

    def alarm(signum, frame):
        raise Alarm()

    signal.signal(signal.SIGALRM, alarm)
    for argv in json.load(sys.stdin):
        out, err = io.StringIO(), io.StringIO()
        start = time.monotonic()
        signal.alarm(limit)
        try:
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                try:
                    code = main(argv)
                except SystemExit as exc:
                    code = exc.code
        except Alarm:
            code = f'no answer within {limit} s'
        finally:
            signal.alarm(0)
        sys.__stdout__.write(json.dumps({'argv': argv, 'code': code, 'out': out.getvalue(),
                                         'err': err.getvalue(),
                                         'seconds': time.monotonic() - start}) + '\\n')
''')


@dataclasses.dataclass
class Outcome:
    """What one command line did in the capped child."""

    argv: list[str]
    code: int | str
    out: str
    err: str
    seconds: float

    def one_line_refusal(self) -> str:
        """Assert exit 2 with exactly one stderr line, no traceback; return that line."""
        lines = self.err.strip().splitlines()
        assert self.code == 2, f'{self.argv}: exit {self.code}, stderr {self.err[-600:]!r}'
        assert len(lines) == 1, f'{self.argv}: {len(lines)} lines: {self.err[-800:]!r}'
        assert 'Traceback' not in self.err and 'internal error' not in self.err, self.err
        return lines[0]


def run_capped(cases: Sequence[Sequence[str]], memory: int = MEMORY_CAP,
               limit_s: int = CASE_LIMIT_S) -> list[Outcome]:
    """Run each command line (``ride-vibration`` arguments) in one capped child, in order."""
    total = limit_s * len(cases) + 120  # the child's imports on a loaded machine
    proc = subprocess.run([sys.executable, '-c', _CHILD, str(memory), str(limit_s)],
                          input=json.dumps([list(c) for c in cases]), capture_output=True,
                          text=True, timeout=total)
    results = [Outcome(**json.loads(line)) for line in proc.stdout.splitlines()]
    assert len(results) == len(cases), f'child ended early ({proc.returncode}): ' \
                                       f'{proc.stderr[-2000:]}'
    return results


def _cap(memory: int):
    return lambda: resource.setrlimit(resource.RLIMIT_AS, (memory, memory))


def run_process_capped(argv: Sequence[str], env: dict[str, str], timeout_s: float,
                       memory: int = MEMORY_CAP) -> subprocess.CompletedProcess:
    """Run a program under the memory cap; return its completed process (text output)."""
    return subprocess.run(list(argv), env=env, capture_output=True, text=True,
                          timeout=timeout_s, preexec_fn=_cap(memory))
