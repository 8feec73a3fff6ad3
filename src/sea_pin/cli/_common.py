"""Helpers shared by the sub-commands: argument types and the robot options."""

from __future__ import annotations

import argparse
from typing import Any

from .._validation import parse_float_list
from ..errors import SeaPinError


def floats(name: str) -> Any:
    """An argparse ``type`` reading ``"1,2.5,3"``, whose errors name the flag ``name``."""
    def parse(text: str) -> list[float]:
        try:
            return parse_float_list(text, name)
        except SeaPinError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    return parse


def add_robot_arguments(
    p: argparse.ArgumentParser, *, default_robot: str = "the experiment file's robot, else paper-sim"
) -> None:
    """The ``--robot`` and ``--stiffness`` options; ``default_robot`` words ``--robot``'s default."""
    p.add_argument(
        "--robot",
        help=f"bundled robot (paper-sim, paper-hw, ur5, panda) or a .toml/.urdf path "
        f"(default: {default_robot})",
    )
    p.add_argument(
        "--stiffness",
        type=floats("--stiffness"),
        metavar="K1,K2,...",
        help="spring stiffness per joint [Nm/rad] (default: the robot's parameter file)",
    )
