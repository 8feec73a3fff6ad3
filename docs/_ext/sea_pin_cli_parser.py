"""The complete ``sea-pin`` parser, for the CLI reference page (sphinx-argparse).

``sea_pin.cli.build_parser(command)`` adds only the selected sub-command's arguments (so that
``sea-pin X`` imports only module X). The reference needs all of them: this module asks
``build_parser`` once per sub-command and keeps the sub-parser that it filled, so every
sub-command that ``sea_pin.cli`` registers shows up here, with the arguments, help texts and
defaults the real command line has. Nothing is restated by hand.
"""

from __future__ import annotations

import argparse

from sea_pin import cli


def _subcommands(parser: argparse.ArgumentParser) -> argparse._SubParsersAction:
    actions = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if len(actions) != 1:
        raise RuntimeError(f"sea_pin.cli.build_parser() has {len(actions)} sub-command groups, expected 1")
    return actions[0]


def build_parser() -> argparse.ArgumentParser:
    """``sea-pin`` with the arguments of every sub-command."""
    parser = cli.build_parser()
    sub = _subcommands(parser)
    for name in list(sub.choices):
        filled = _subcommands(cli.build_parser(name)).choices[name]
        sub.choices[name] = filled
    return parser
