"""``ride-vibration comfort``: EN 12299 / Sperling comfort of a vertical acceleration CSV."""

from __future__ import annotations

import argparse
import csv
import sys
import warnings

import numpy as np

from ride_vibration.cli.common import (add_command, add_output_arguments, bounded_float,
                                       plot_path, print_csv, print_json, sample_rate_hz)
from ride_vibration.bounded_file import open_bounded_text
from ride_vibration.limits import INPUT_BYTES, INPUT_LINE_BYTES, too_large, too_long
from ride_vibration.comfort.classes import EN12299_SCALE
from ride_vibration.comfort.monitor import VERTICAL_WEIGHTINGS
from ride_vibration.comfort.report import ComfortReport, comfort_report
from ride_vibration.comfort.sperling import SPERLING_METHODS
from ride_vibration.errors import RideVibrationError
from ride_vibration.plotting import figure, save_figure

#: Largest spread of the sample steps accepted, relative to the mean step.
MAX_JITTER = 0.01
#: An argparse type: a Cc_z window or step, s (up to a day: beyond, the sample counts
#: of the comfort monitor's window arithmetic overflow int64 at high rates).
comfort_seconds = bounded_float(1e-6, 86400.0, 's')


def add_parser(subparsers) -> None:
    """Register the subcommand."""
    parser = add_command(subparsers, 'comfort', run,
                         'ride comfort (Cc_z, N_MV,z, Sperling Wz) of an acceleration record',
                         'EN 12299 continuous comfort Cc_z, N_MV,z = 6·a_ZP95^Wb per complete '
                         '5-minute block (vertical part of N_MV only), Sperling Wz and the '
                         'comfort classes of a vertical carbody acceleration record. Input: a '
                         'CSV with a header row and columns t (s) and a (m/s²), or a alone '
                         'with --fs.')
    parser.add_argument('--input', required=True, metavar='FILE.csv', help='the record')
    parser.add_argument('--fs', type=sample_rate_hz, metavar='HZ',
                        help='sample rate (required without a t column; checked with one)')
    parser.add_argument('--weighting', choices=VERTICAL_WEIGHTINGS, default='wb-en12299',
                        help='Wb variant (default wb-en12299)')
    parser.add_argument('--window-s', type=comfort_seconds, default=5.0,
                        help='Cc_z window τ in s (default 5, EN 12299)')
    parser.add_argument('--step-s', type=comfort_seconds, default=1.0,
                        help='time between Cc_z values in s (default 1)')
    parser.add_argument('--sperling-method', choices=SPERLING_METHODS,
                        default=SPERLING_METHODS[0],
                        help=f'Sperling Wz form (default {SPERLING_METHODS[0]})')
    add_output_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Read the record, compute the comfort indices and print/plot them."""
    plot = plot_path(args.plot)
    t0, fs, a = read_acceleration_csv(args.input, args.fs)
    report = comfort_report(a, fs, args.weighting, args.window_s, args.step_s,
                            sperling_method=args.sperling_method)
    if args.json:
        print_json(report.to_dict(t0))
    elif args.csv:
        print_csv(['t_s', 'cc_z_mps2', 'warmup'],
                  [t0 + report.cc_z_t, report.cc_z, report.cc_z_warmup.astype(float)])
    else:
        _print_summary(report)
    if plot:
        _plot(plot, report, t0)
        print(f'plot: {plot}', file=sys.stderr)
    return 0


def read_acceleration_csv(path: str, fs: float | None) -> tuple[float, float, np.ndarray]:
    """Return (t0, fs, a) from a CSV with a header and columns t, a (or a with ``fs``)."""
    try:  # a regular file (a FIFO would block, a device never end) within the byte limit
        with open_bounded_text(path, int(INPUT_BYTES.maximum), too_large(INPUT_BYTES, path),
                               newline='', max_line=int(INPUT_LINE_BYTES.maximum),
                               too_long=too_long(INPUT_LINE_BYTES, path)) as stream:
            header = [name.strip() for name in next(csv.reader(stream), [])]
            if 'a' not in header:
                raise RideVibrationError(f'{path}: no column "a" in the header row {header}')
            columns = [header.index('a')] + ([header.index('t')] if 't' in header else [])
            with warnings.catch_warnings():  # no rows: said below as too few samples
                warnings.filterwarnings('ignore', 'loadtxt: input contained no data')
                data = np.loadtxt(stream, delimiter=',', usecols=columns, ndmin=2)
    except OSError as exc:
        raise RideVibrationError(f'cannot read {path}: {exc.strerror or exc}') from None
    except RideVibrationError:
        raise  # the bounded reader's one line (LimitError is a ValueError too)
    except UnicodeDecodeError:
        raise RideVibrationError(f'{path}: not a UTF-8 text file') from None
    except ValueError as exc:
        raise RideVibrationError(f'{path}: {exc} (row 0: the line after the header)') from None
    bad = np.flatnonzero(~np.all(np.isfinite(data), axis=1))
    if len(bad):
        raise RideVibrationError(f'{path}: line {bad[0] + 2} holds a NaN or infinite value')
    a = data[:, 0]
    if len(columns) == 1:
        if fs is None:
            raise RideVibrationError(f'{path}: no column "t"; give the sample rate with --fs')
        return 0.0, fs, a
    return (*_sample_rate(path, data[:, 1], fs), a)


def _sample_rate(path: str, t: np.ndarray, fs: float | None) -> tuple[float, float]:
    """Return (t0, fs) of a uniformly sampled, increasing time column."""
    if len(t) < 2:
        raise RideVibrationError(f'{path}: fewer than two samples')
    steps = np.diff(t)
    if np.any(steps <= 0):
        line = int(np.flatnonzero(steps <= 0)[0]) + 3
        raise RideVibrationError(f'{path}: t is not increasing at line {line}')
    mean_step = (t[-1] - t[0]) / (len(t) - 1)
    jitter = float(np.max(np.abs(steps - mean_step))) / mean_step
    if jitter > MAX_JITTER:
        raise RideVibrationError(f'{path}: t is not uniformly sampled (steps vary by '
                                 f'{100 * jitter:.3g} % of the mean); resample the record')
    if fs is not None and abs(fs * mean_step - 1.0) > MAX_JITTER:
        raise RideVibrationError(f'{path}: --fs {fs:g} Hz disagrees with the t column '
                                 f'({1 / mean_step:.6g} Hz)')
    return float(t[0]), 1.0 / mean_step


def _print_summary(report: ComfortReport) -> None:
    settled = report.cc_z[~report.cc_z_warmup]
    print(f'{report.duration_s:g} s at {report.fs_hz:g} Hz, weighting {report.weighting}, '
          f'filter warm-up {report.warmup_s:.2f} s (flagged)')
    print(f'  weighted r.m.s.      {report.weighted_rms:.4g} m/s²')
    if len(settled):
        print(f'  Cc_z                 {len(report.cc_z)} values, after warm-up '
              f'{settled.min():.4g}-{settled.max():.4g} m/s²')
    else:
        print(f'  Cc_z                 {len(report.cc_z)} values, all within warm-up')
    blocks = ', '.join(f'{n:.3g}' for n in report.n_mv_z) or 'none (no complete 5-min block)'
    print(f'  N_MV,z per block     {blocks}')
    if report.n_mv_z_partial is not None:
        print(f'  N_MV,z partial       {report.n_mv_z_partial:.3g} '
              f'(over {report.n_mv_z_partial_windows} of 60 windows of 5 s)')
    print(f'  EN 12299 class       {report.en12299_class} (from {report.class_source})')
    print(f'  Sperling Wz          {report.sperling_wz:.3g} ({report.sperling_method}), '
          f'{report.sperling_class}')


def _plot(path: str, report: ComfortReport, t0: float) -> None:
    fig = figure(figsize=(9, 6), layout='constrained')
    top = fig.add_subplot(2, 1, 1)
    t = t0 + report.cc_z_t
    top.plot(t, report.cc_z, label=f'Cc_z ({report.weighting}, τ = {report.window_s:g} s)')
    if report.cc_z_warmup.any():
        top.axvspan(t0, t[report.cc_z_warmup][-1], color='0.85',
                    label='window holds the filter warm-up')
    top.set(ylabel='Cc_z (m/s²)', title=f'Ride comfort, {report.duration_s:g} s record')
    top.grid(True, alpha=0.3)
    top.legend(loc='upper right')
    bottom = fig.add_subplot(2, 1, 2, sharex=top)
    block = report.n_mv_z_block_s
    for i, value in enumerate(report.n_mv_z):
        bottom.hlines(value, t0 + i * block, t0 + (i + 1) * block, colors='C1',
                      label='N_MV,z (complete 5-min block)' if i == 0 else None)
    if report.n_mv_z_partial is not None:
        start = t0 + len(report.n_mv_z) * block
        bottom.hlines(report.n_mv_z_partial, start, t0 + report.duration_s, colors='C2',
                      linestyles='dashed',
                      label=f'N_MV,z partial ({report.n_mv_z_partial_windows}/60 windows)')
    for bound, label in EN12299_SCALE[:-1]:
        bottom.axhline(bound, color='0.6', lw=0.8)
        bottom.text(t0, bound, f' < {bound:g}: {label}', va='bottom', fontsize=7, color='0.4')
    bottom.set(xlabel='t (s)', ylabel='N_MV,z', ylim=(0, None))
    bottom.grid(True, alpha=0.3)
    bottom.legend(loc='upper right')
    save_figure(fig, path, dpi=110)
