"""Command-line interface: ``sea-pin COMMAND``, one module per sub-command of ``COMMANDS``.

``simulate``, ``modes``, ``sweep``, ``reproduce``, ``view``, ``design``, ``init-params``,
``nnm`` and ``compare``: each module has ``add_arguments(parser)`` and ``run(args) -> exit code``.
Bad input ends with a one-line ``sea-pin: error: ...`` message and the error's exit code
(:attr:`sea_pin.errors.SeaPinError.exit_code`: 2, or 3 for a diverged simulation), never a
traceback. Every option's help states its default (:class:`HelpFormatter`), and values that
look negative ("-5,400", "-1e-3", "-inf") are read as values (:data:`NEGATIVE_VALUE`).

Work and memory are estimated and bounded before a run starts (:mod:`sea_pin.budget`,
``SEA_PIN_MAX_WORK`` and ``SEA_PIN_MAX_MEMORY``). An output folder (``--out``) is written
atomically: the command fills a hidden temporary sibling and renames it when everything is
written, so a failure leaves nothing behind; an existing folder is replaced only when it holds
an earlier output of the same command, never a folder of other files. A sweep's folder is
resumable instead (``--resume``).
"""

from __future__ import annotations

import argparse
import copy
import importlib
import re
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

from .._version import __version__
from ..errors import SeaPinError

#: Sub-commands: name -> (module, one-line help). A module is imported only when selected.
COMMANDS = {
    "simulate": ("simulate", "run one experiment (paper excite-sustain-stop by default)"),
    "modes": ("modes", "intrinsic eigenvalues, frequencies and mode shapes at q*"),
    "sweep": ("sweep", "stiffness sweep of alpha and beta over a (k1, k2) grid"),
    "reproduce": ("reproduce", "reproduce the paper's Fig. 4-7 studies and write a report"),
    "view": ("view", "meshcat view of a run, exported to a standalone HTML page"),
    "design": ("design", "stiffness design for n joints: K*, nearest diagonal, optimiser"),
    "init-params": ("init_params", "write a complete, commented parameter file for any robot"),
    "nnm": ("nnm", "nonlinear normal modes with the motors held: backbone, orbits, plots, view"),
    "compare": ("compare", "excitation laws side by side: amplitude, alpha, beta, energy, model error"),
}


#: A value that starts with "-" but is a number or a list of numbers, not an option: "-5",
#: "-5,400", "-1e-3", "-.5", "-5:800:8", "-inf", "-nan". argparse alone takes only "-5" and
#: "-0.5" as values, so "--stiffness -5,400" would fail with "expected one argument" instead
#: of the real validation message. No sea-pin option starts with "-" and a digit, "inf" or "nan".
NEGATIVE_VALUE = re.compile(r"^-(\d|\.\d|(inf|infinity|nan)([,:]|$))", re.IGNORECASE)


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Appends "(default: X)" to every option's help unless the help already states a default.

    Flags (``store_true``) and options without a default (``None``) get nothing: a flag's
    default is "off", and an option whose default is computed says so in its help text.
    An option without any help still gets its default.
    """

    @staticmethod
    def _states_default(action: argparse.Action) -> bool:
        return not (
            action.default is None
            or action.default is argparse.SUPPRESS
            or isinstance(action.default, bool)
            or action.required
            or re.search(r"\bdefault\b", action.help or "", re.IGNORECASE)
        )

    def _format_action(self, action: argparse.Action) -> str:
        if not action.help and self._states_default(action):
            action = copy.copy(action)
            action.help = "(default: %(default)s)"
        return super()._format_action(action)

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if not self._states_default(action):
            return action.help
        return (super()._get_help_string(action) or "").strip()


class _Parser(argparse.ArgumentParser):
    """The parser of ``sea-pin`` and of every sub-command (given as ``parser_class``)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)
        # argparse reads this private pattern to decide that an argument such as "-5" is a
        # value rather than an option; it is an attribute from Python 3.2 to 3.14.
        self._negative_number_matcher = NEGATIVE_VALUE

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"sea-pin: error: {message} (see '{self.prog} --help')\n")


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The argument parser; a sub-command's arguments are added only when it is selected."""
    parser = _Parser(prog="sea-pin", description=__doc__.splitlines()[0].replace("``", ""))
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name, (module_name, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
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
        except SystemExit as exc:  # argparse: --help, --version, or a usage error already printed
            return int(exc.code or 0) if not isinstance(exc.code, str) else 2
        return int(args.func(args))
    except SeaPinError as exc:  # the class knows its exit code: 3 for a divergence, else 2
        print(f"sea-pin: error: {_one_line(exc)}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("sea-pin: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:
        print(f"sea-pin: error: {_one_line(exc)}", file=sys.stderr)
        return 1


def _one_line(exc: BaseException) -> str:
    """The error's message on one line (a value echoed from a file may hold a line break)."""
    return " ".join(str(exc).splitlines())
