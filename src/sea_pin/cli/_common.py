"""Helpers shared by the sub-commands: argument types and the robot options."""

from __future__ import annotations

import argparse
from typing import Any

from .._validation import parse_float_list
from ..errors import SeaPinError


def floats(name: str) -> Any:
    def parse(text: str) -> list[float]:
        try:
            return parse_float_list(text, name)
        except SeaPinError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    return parse


def add_robot_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot", help="bundled robot (paper-sim, paper-hw, ur5, panda) or a .toml/.urdf path")
    p.add_argument(
        "--stiffness",
        type=floats("--stiffness"),
        metavar="K1,K2,...",
        help="spring stiffness per joint [Nm/rad]",
    )
