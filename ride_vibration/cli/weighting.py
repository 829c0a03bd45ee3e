"""``ride-vibration weighting``: |W(f)| of a comfort weighting, analog and (with --fs) digital."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from ride_vibration.cli.common import (add_command, add_output_arguments, float_list,
                                       plot_path, print_csv, print_json, sample_rate_hz)
from ride_vibration.comfort.weighting import WEIGHTINGS, weighting_design, weighting_response
from ride_vibration.plotting import figure, save_figure

#: Nominal one-third-octave centres 0.5-80 Hz (IEC 61260), the rows of ISO 2631-1 Table 3.
NOMINAL_THIRD_OCTAVES_HZ = (0.5, 0.63, 0.8, 1.0, 1.25, 1.6, 2.0, 2.5, 3.15, 4.0, 5.0, 6.3,
                            8.0, 10.0, 12.5, 16.0, 20.0, 25.0, 31.5, 40.0, 50.0, 63.0, 80.0)


def add_parser(subparsers) -> None:
    """Register the subcommand."""
    parser = add_command(subparsers, 'weighting', run,
                         'magnitude of a comfort frequency weighting',
                         'Magnitude |W(f)| of a frequency weighting (ISO 2631-1, ISO 8041-1, '
                         'EN 12299). With --fs, also the causal digital filter at that sample '
                         'rate and its relative error against the analog definition.')
    parser.add_argument('--filter', required=True, choices=list(WEIGHTINGS),
                        help='weighting name')
    parser.add_argument('--freqs', type=float_list,
                        help='frequencies in Hz, e.g. 1,2.5,8 (default: nominal one-third-'
                             'octave centres 0.5-80 Hz)')
    parser.add_argument('--fs', type=sample_rate_hz, metavar='HZ',
                        help='also evaluate the digital filter at this sample rate')
    add_output_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Compute and print/plot the weighting."""
    plot = plot_path(args.plot)
    f = np.asarray(args.freqs or NOMINAL_THIRD_OCTAVES_HZ, dtype=float)
    magnitude = np.abs(weighting_response(args.filter, f))
    result: dict = {'filter': args.filter, 'frequencies_hz': f, 'magnitude': magnitude}
    design = None
    if args.fs is not None:
        design = weighting_design(args.filter, args.fs)
        digital = np.abs(design.response(f))
        above_nyquist = f >= args.fs / 2.0
        result['digital'] = {
            'fs_hz': args.fs, 'magnitude': _or_none(digital, above_nyquist),
            'relative_error': _or_none(digital / magnitude - 1.0, above_nyquist),
            'delay_samples': design.delay_samples,
            'max_relative_error': design.max_magnitude_error,
            'max_error_band_hz': list(design.eval_band_hz)}
    if args.json:
        print_json(result)
    elif args.csv:
        header, columns = ['frequency_hz', 'magnitude'], [f, magnitude]
        if design is not None:
            header += ['digital_magnitude', 'relative_error']
            columns += [[np.nan if v is None else v for v in result['digital'][key]]
                        for key in ('magnitude', 'relative_error')]
        print_csv(header, columns)
    else:
        _print_table(result)
    if plot:
        _plot(plot, args.filter, f, magnitude, design)
        print(f'plot: {plot}', file=sys.stderr)
    return 0


def _or_none(values: np.ndarray, mask: np.ndarray) -> list[float | None]:
    """Return ``values`` as a list with None where ``mask`` (no digital value above Nyquist)."""
    return [None if masked else float(value) for value, masked in zip(values, mask)]


def _print_table(result: dict) -> None:
    digital = result.get('digital')
    title = f'weighting {result["filter"]}'
    if digital:
        title += (f'; digital at {digital["fs_hz"]:g} Hz, max error '
                  f'{100 * digital["max_relative_error"]:.3g} % over '
                  f'{digital["max_error_band_hz"][0]:g}-{digital["max_error_band_hz"][1]:g} Hz')
    print(title)
    for k, f in enumerate(result['frequencies_hz']):
        line = f'  {f:9.4g} Hz  {result["magnitude"][k]:.5g}'
        if digital and digital['magnitude'][k] is None:
            line += '  digital: above Nyquist'
        elif digital:
            line += (f'  digital {digital["magnitude"][k]:.5g}'
                     f'  error {100 * digital["relative_error"][k]:+.3f} %')
        print(line)


def _plot(path: str, name: str, f: np.ndarray, magnitude: np.ndarray, design) -> None:
    top = 400.0 if design is None else 0.5 * design.fs
    dense = np.geomspace(min(0.1, f.min()), max(top, f.max()), 600)
    fig = figure(figsize=(8, 6 if design else 4.8), layout='constrained')
    ax = fig.add_subplot(2 if design else 1, 1, 1)
    ax.loglog(dense, np.abs(weighting_response(name, dense)), label='analog')
    ax.loglog(f, magnitude, 'o', label='requested frequencies')
    if design is not None:
        inside = dense < 0.5 * design.fs
        digital = np.abs(design.response(dense[inside]))
        ax.loglog(dense[inside], digital, '--', label=f'digital, fs = {design.fs:g} Hz')
        err = fig.add_subplot(2, 1, 2, sharex=ax)
        err.semilogx(dense[inside],
                     100 * (digital / np.abs(weighting_response(name, dense[inside])) - 1))
        err.set(xlabel='frequency (Hz)', ylabel='digital − analog (%)')
        err.grid(True, which='both', alpha=0.3)
    else:
        ax.set_xlabel('frequency (Hz)')
    ax.set(ylabel='|W|', title=f'Frequency weighting {name}')
    ax.grid(True, which='both', alpha=0.3)
    ax.legend()
    save_figure(fig, path, dpi=110)
