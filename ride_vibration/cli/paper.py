"""``ride-vibration paper``: the paper's Figs 2-5 and its findings, measured on this model."""

from __future__ import annotations

import argparse

from ride_vibration.analysis.paper import write_paper
from ride_vibration.cli.common import add_command, print_json
from ride_vibration.cli.model_options import add_vehicle_arguments, vehicle


def add_parser(subparsers) -> None:
    """Register the subcommand."""
    parser = add_command(subparsers, 'paper', run,
                         "regenerate the paper's Figs 2-5 and its findings page",
                         "Write analogues of the paper's Figs 2-5 (PNG) and findings.md, which "
                         'lists each finding of the paper with the number that shows whether '
                         'this implementation reproduces it.')
    parser.add_argument('--out', required=True, metavar='DIR', help='output folder')
    add_vehicle_arguments(parser, speed=False)
    parser.add_argument('--json', action='store_true', help='print the findings as JSON')


def run(args: argparse.Namespace) -> int:
    """Write the figures and the page; print a summary."""
    summary = write_paper(vehicle(args), args.out)
    if args.json:
        print_json(summary)
        return 0
    for row in summary['findings']:
        print(f'[{"yes" if row["reproduced"] else "NO "}] {row["claim"]}\n      {row["value"]}')
    print(f'page: {summary["page"]}')
    return 0
