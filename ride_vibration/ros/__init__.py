"""ROS 2 shell of ride_vibration: the node, the telemetry simulator, conversions."""

from __future__ import annotations

import os
import re
import sys
import tempfile
from typing import Callable, Sequence

from ride_vibration.executable import prepare_executable
from ride_vibration.stopping import STOP

# First of all, before the seconds of imports that follow (numpy included).
prepare_executable()

#: Longest wait of the executor for work, s: a stop request is seen within it.
SPIN_PERIOD_S = 0.1


def spin_until_stopped(node) -> None:
    """Run ``node``'s callbacks until a stop request (or an external shutdown)."""
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        while not STOP and node.context.ok():
            executor.spin_once(timeout_sec=SPIN_PERIOD_S)
    finally:
        executor.remove_node(node)
        executor.shutdown(timeout_sec=0.0)


def _rcl_call(call: Callable[[], object], prefix: str):
    """
    Return ``call()``; an RCLError from it is a RideVibrationError with rcl's reason.

    rcl logs its own ``[ERROR] ... Failed to parse global arguments`` on file descriptor 2
    before rclpy raises: what the call writes there is held, dropped where the error becomes
    one line, and written out unchanged otherwise.
    """
    from rclpy.impl.implementation_singleton import rclpy_implementation

    from ride_vibration.errors import RideVibrationError

    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as held:
        os.dup2(held.fileno(), 2)
        try:
            result = call()
        except rclpy_implementation.RCLError as exc:
            reason = re.sub(r', at \S+:\d+', '', ' '.join(str(exc).split())).strip()
            raise RideVibrationError(reason.removeprefix(prefix)) from None
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
        held.seek(0)
        sys.stderr.write(held.read(1 << 16).decode(errors='replace'))
    return result


def init_rclpy(args: Sequence[str] | None) -> None:
    """
    ``rclpy.init`` with no signal handlers of its own; a bad ROS argument is one line.

    rcl refuses an unreadable or malformed ``--params-file`` or an empty ``-p name:=`` with an
    RCLError naming the argument: raised as a RideVibrationError with that reason.
    """
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    _rcl_call(lambda: rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO),
              'failed to initialize rcl: ')


def without_ros_args(argv: Sequence[str]) -> list[str]:
    """``rclpy.utilities.remove_ros_args``; a malformed ROS argument is a RideVibrationError."""
    from rclpy.utilities import remove_ros_args

    return _rcl_call(lambda: remove_ros_args(argv), 'Failed to parse ROS arguments: ')


def run_node(make_node: Callable[[], object], name: str, args: Sequence[str] | None = None,
             on_exit: Callable[[object], None] | None = None,
             spin: Callable[[object], None] | None = None) -> int:
    """
    Spin ``make_node()`` until SIGINT or SIGTERM; return the process exit code.

    0 on a clean stop by any signals (:mod:`ride_vibration.stopping`: the first is a stop
    request that ends the spin, later ones change nothing, so that ``on_exit``, the node's
    destruction and the context's shutdown always run to their end); 2, with one line on
    stderr, when the node refuses its parameters or rcl its ROS arguments. rclpy installs no
    signal handler of its own. ``spin(node)`` replaces :func:`spin_until_stopped` (a node that
    runs its own loop until ``STOP``).
    """
    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException

    from ride_vibration.errors import RideVibrationError

    STOP.running()
    try:
        init_rclpy(args)
    except RideVibrationError as exc:
        sys.stderr.write(f'{name}: error: {exc}\n')
        return 2
    node = None
    code = 0
    try:
        if not STOP:
            node = make_node()
        if not STOP:
            (spin or spin_until_stopped)(node)
    except ExternalShutdownException:
        pass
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
    from ride_vibration import strict_json
    sys.stdout.write(strict_json.dumps(data, indent=None) + '\n')
    sys.stdout.flush()
