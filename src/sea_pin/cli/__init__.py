"""Command-line interface: ``sea-pin simulate | modes | sweep | reproduce | view | design``.

One module per sub-command, each with ``add_arguments(parser)`` and ``run(args) -> exit code``.
Bad input ends with a one-line ``sea-pin: error: ...`` message and exit code 2 (3 for a
diverged simulation), never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from typing import NoReturn

from ..errors import DivergenceError, SeaPinError

#: Sub-commands: name -> (module, one-line help). A module is imported only when selected.
COMMANDS = {
    "simulate": ("simulate", "run one experiment (paper excite-sustain-stop by default)"),
    "modes": ("modes", "intrinsic eigenvalues, frequencies and mode shapes at q*"),
    "sweep": ("sweep", "stiffness sweep of alpha and beta over a (k1, k2) grid"),
    "reproduce": ("reproduce", "reproduce the paper's Fig. 4-7 studies and write a report"),
    "view": ("view", "meshcat view of a run, exported to a standalone HTML page"),
    "design": ("design", "stiffness design for n joints: K*, nearest diagonal, optimiser"),
    "nnm": ("nnm", "nonlinear normal modes with the motors held: backbone, orbits, plots, view"),
}


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        self.exit(2, f"sea-pin: error: {message} (see '{self.prog} --help')\n")


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The argument parser; a sub-command's arguments are added only when it is selected."""
    parser = _Parser(prog="sea-pin", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name, (module_name, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text)
        if name == command:
            module = importlib.import_module(f"{__name__}.{module_name}")
            module.add_arguments(p)
            p.set_defaults(func=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``sea-pin`` console script."""
    argv = list(sys.argv[1:] if argv is None else argv)
    command = next((a for a in argv if not a.startswith("-")), None)
    try:
        try:
            args = build_parser(command).parse_args(argv)
        except SystemExit as exc:  # argparse: --help, or a usage error already printed
            return int(exc.code or 0) if not isinstance(exc.code, str) else 2
        return int(args.func(args))
    except DivergenceError as exc:
        print(f"sea-pin: error: {exc}", file=sys.stderr)
        return 3
    except SeaPinError as exc:
        print(f"sea-pin: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("sea-pin: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:
        print(f"sea-pin: error: {exc}", file=sys.stderr)
        return 1


