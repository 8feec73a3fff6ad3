"""`sea-pin reproduce`: command-line front end of :mod:`sea_pin.views.report`."""

from __future__ import annotations

import argparse
import contextlib
from pathlib import Path

from ..engine.loop import observe_progress
from ..errors import ConfigurationError
from ..views.report import reproduce
from ._common import echo_with, output_folder, progress_bar

#: What ``sea-pin reproduce`` writes into ``--out``: report.md, reproduce.json, the figures,
#: the animation and the sweep's folder.
OUTPUTS = ("report.md", "*.json", "*.png", "*.html", "*.npz", "sweep")


# ----------------------------------------------------------------------- CLI
def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``sea-pin reproduce``."""
    parser.add_argument("--out", required=True, type=Path,
                        help="output folder (written atomically when every study has run: an earlier "
                             "reproduce output there is replaced, any other non-empty folder refused)")
    parser.add_argument("--grid", type=int, default=8,
                        help="points per stiffness axis of the Fig. 4-5 sweep (default 8: "
                             "100, 200, ..., 800 Nm/rad)")
    parser.add_argument("--quick", action="store_true",
                        help="shorter amplitude series (smoke test)")


def run(args: argparse.Namespace) -> int:
    """Run ``sea-pin reproduce``; exit code 1 if a part of the run failed (see report.md).

    The outputs appear in ``--out`` only when every study has run (a failure leaves nothing).
    On a terminal a progress bar counts the simulated time of all runs.
    """
    if args.grid < 2:
        raise ConfigurationError(f"--grid {args.grid}: need at least 2 points per axis")
    with output_folder(args.out, "reproduce", "report.md", OUTPUTS) as tmp:
        bar = progress_bar(None, "s", "reproduce (simulated time)")
        with contextlib.ExitStack() as stack:
            if bar is not None:
                stack.callback(bar.close)
                stack.enter_context(observe_progress(bar.update))
            numbers = reproduce(tmp, grid=args.grid, quick=args.quick,
                                echo=echo_with(bar, (str(tmp), str(args.out))))
    return 1 if numbers["problems"] else 0
