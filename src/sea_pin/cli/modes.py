"""``sea-pin modes``: intrinsic eigenvalues, frequencies and mode shapes at q*."""

from __future__ import annotations

import argparse
import json

import numpy as np

from ..studies.modes import modes_report
from ._common import add_robot_arguments


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``sea-pin modes``."""
    add_robot_arguments(p, default_robot="paper-sim")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")


def run(args: argparse.Namespace) -> int:
    """``sea-pin modes``: intrinsic modes at q*."""
    rep = modes_report(args.robot or "paper-sim", args.stiffness)
    if args.json:
        print(json.dumps(rep, indent=2))
        return 0
    print(
        f"{rep['robot']}: intrinsic modes at q* = {rep['q_star']} (motors held), "
        f"K = {rep['stiffness']} Nm/rad"
    )
    print(f"{'mode':>4} {'lambda [1/s^2]':>16} {'f [Hz]':>10}  shape (M-normalised)")
    for i, (lam, f, shape) in enumerate(
        zip(rep["eigenvalues"], rep["frequencies_hz"], rep["mode_shapes"], strict=True)
    ):
        print(f"{i + 1:>4} {lam:>16.6g} {f:>10.4g}  {np.round(shape, 5).tolist()}")
    print(f"lambda0 = {rep['lambda0']:.6g} 1/s^2 (f0 = {rep['f0_hz']:.4g} Hz)")
    print(
        "link+motor modes, free motors [Hz]: "
        + ", ".join(f"{f:.4g}" for f in rep["free_motor_frequencies_hz"])
    )
    print(
        "link+motor modes, PD-held motors [Hz]: "
        + ", ".join(f"{f:.4g}" for f in rep["pd_held_frequencies_hz"])
    )
    print(
        "motor-loop margin sqrt(K_P/B)/sqrt(lambda_max): "
        + ", ".join(f"{m:.3g}" for m in rep["motor_loop_margin"])
    )
    return 0
