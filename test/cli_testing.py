"""Running the command line in the test process."""

from __future__ import annotations

import contextlib
import io

from ride_vibration.cli import main


def quiet_main(argv: list[str]) -> tuple[int, str]:
    """Run the command line in-process; return its exit code and stdout."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(argv)
    return code, out.getvalue()
