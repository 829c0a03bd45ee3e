"""Options of ``simulate --measured``: the true vehicle behind the IMUs and the sensors."""

from __future__ import annotations

import argparse

from ride_vibration.analysis.measured import MeasuredImu, measure
from ride_vibration.analysis.session import Session
from ride_vibration.cli.common import bounded_float, non_negative_float, rate_hz
from ride_vibration.errors import RideVibrationError
from ride_vibration.live.imu_sensor import IMU_BIAS, IMU_NOISE, IMU_RATE, ImuOptions
from ride_vibration.params import VehicleParams, load_params

#: An argparse type: an IMU noise or bias r.m.s., m/s² (100 m/s², 10 g, is past any
#: carbody accelerometer's range).
imu_error = bounded_float(0.0, 100.0, 'm/s²')


def per_bogie(text: str) -> tuple[float, float]:
    """Parse ``Z`` (both bogies) or ``FRONT,REAR`` damping ratios."""
    parts = text.split(',')
    if len(parts) not in (1, 2):
        raise argparse.ArgumentTypeError(f'expected Z or FRONT,REAR, got {text!r}')
    values = [non_negative_float(part.strip()) for part in parts]
    return (values[0], values[-1])


def add_measured_arguments(parser: argparse.ArgumentParser) -> None:
    """``--measured`` and the true vehicle and sensor options."""
    group = parser.add_argument_group(
        'measured accelerations', 'with --measured, carbody/imu/{center,front,rear} '
        '(sensor_msgs/Imu, linear_acceleration.z up, gravity included) of a true vehicle that '
        'may differ from the nominal one')
    group.add_argument('--measured', action='store_true',
                       help='also write the three IMU topics of the true vehicle')
    group.add_argument('--true-config', metavar='FILE',
                       help='true vehicle parameter file (default: the nominal vehicle)')
    group.add_argument('--true-zeta-c', type=per_bogie, metavar='Z|FRONT,REAR',
                       help='true secondary damping ratio, both bogies or front,rear')
    group.add_argument('--true-zeta-b', type=per_bogie, metavar='Z|FRONT,REAR',
                       help='true primary damping ratio, both bogies or front,rear')
    group.add_argument('--imu-rate', type=rate_hz, default=IMU_RATE, metavar='HZ',
                       help=f'IMU sample rate, must divide the model rate (default {IMU_RATE})')
    group.add_argument('--imu-noise', type=imu_error, default=IMU_NOISE,
                       metavar='M/S2', help=f'white noise r.m.s. (default {IMU_NOISE})')
    group.add_argument('--imu-bias', type=imu_error, default=IMU_BIAS, metavar='M/S2',
                       help='r.m.s. of each sensor\'s constant bias, drawn from the seed '
                            f'(default {IMU_BIAS})')


def true_vehicle(args: argparse.Namespace, nominal: VehicleParams) -> VehicleParams:
    """Return the true vehicle: ``--true-config`` or the nominal one, true damping applied."""
    params = load_params(args.true_config) if args.true_config else nominal
    for bogie in (1, 2):
        params = params.with_bogie_damping(
            bogie, zeta_b=args.true_zeta_b[bogie - 1] if args.true_zeta_b else None,
            zeta_c=args.true_zeta_c[bogie - 1] if args.true_zeta_c else None)
    return params


def measurement(args: argparse.Namespace, session: Session,
                nominal: VehicleParams) -> MeasuredImu | None:
    """Return the IMU samples ``--measured`` asks for, or None without it."""
    given = [name for name in ('true_config', 'true_zeta_c', 'true_zeta_b')
             if getattr(args, name) is not None]
    if not args.measured:
        if given:
            raise RideVibrationError(f'--{given[0].replace("_", "-")} needs --measured')
        return None
    options = ImuOptions(rate_hz=args.imu_rate, noise_rms=args.imu_noise,
                         bias_rms=args.imu_bias, seed=args.seed)
    return measure(session, true_vehicle(args, nominal), options)
