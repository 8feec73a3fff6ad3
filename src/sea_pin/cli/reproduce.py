"""`sea-pin reproduce`: command-line front end of :mod:`sea_pin.studies.report`."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import ConfigurationError
from ..studies.report import reproduce


# ----------------------------------------------------------------------- CLI
def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``sea-pin reproduce``."""
    parser.add_argument("--out", required=True, type=Path, help="output folder")
    parser.add_argument("--grid", type=int, default=8,
                        help="points per stiffness axis of the Fig. 4-5 sweep (default 8: "
                             "100, 200, ..., 800 Nm/rad)")
    parser.add_argument("--quick", action="store_true",
                        help="shorter amplitude series (smoke test)")


def run(args: argparse.Namespace) -> int:
    """Run ``sea-pin reproduce``; exit code 1 if a part of the run failed (see report.md)."""
    if args.grid < 2:
        raise ConfigurationError(f"--grid {args.grid}: need at least 2 points per axis")
    numbers = reproduce(args.out, grid=args.grid, quick=args.quick, echo=print)
    return 1 if numbers["problems"] else 0

