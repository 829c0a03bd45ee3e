"""ROS 2 shell of ride_vibration: the node, the telemetry simulator, conversions, bench."""

from __future__ import annotations

import sys
from typing import Callable, Sequence

from ride_vibration import strict_json


def run_node(make_node: Callable[[], object], name: str, args: Sequence[str] | None = None,
             on_exit: Callable[[object], None] | None = None,
             spin: Callable[[object], None] | None = None) -> int:
    """
    Spin ``make_node()`` until SIGINT or SIGTERM; return the process exit code.

    0 on a clean stop by either signal (no traceback: rclpy's handlers shut the context
    down, so a callback that was publishing at that instant may see an invalid context);
    2, with one line on stderr, when the node refuses its parameters. ``spin(node)``
    replaces ``rclpy.spin`` (a node that runs its own loop).
    """
    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException
    from rclpy.impl.implementation_singleton import rclpy_implementation

    from ride_vibration.errors import RideVibrationError

    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = make_node()
        (spin or rclpy.spin)(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except rclpy_implementation.RCLError:
        if rclpy.ok():
            raise
    except (RideVibrationError, ParameterException) as exc:
        sys.stderr.write(f'{name}: error: {exc}\n')
        code = 2
    finally:
        if node is not None:
            if on_exit is not None:
                on_exit(node)
            node.destroy_node()
        rclpy.try_shutdown()
    return code


def print_json_line(data: dict) -> None:
    """Print one JSON line on stdout (for benches and tests reading a process's output)."""
    sys.stdout.write(strict_json.dumps(data, indent=None) + '\n')
    sys.stdout.flush()
