"""``sea-pin nnm``: a nonlinear normal mode of a robot with its motors held (SPEC §10).

Writes ``backbone.npz``, ``orbits.npz`` and ``summary.json`` (see
:meth:`sea_pin.dynamics.nnm.NnmFamily.save`) and the plots ``backbone.png``,
``generator.png`` and ``orbits.png`` into ``--out``; ``--html`` adds a meshcat page.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from ..dynamics.nnm import HeldMotorSystem, NnmSettings, linear_limit_energy, nnm_family
from ..dynamics.robots import load_robot
from ..errors import ParameterError
from ._common import add_robot_argument, add_stiffness_argument, output_folder

#: What ``sea-pin nnm`` writes into ``--out``.
OUTPUTS = ("backbone.npz", "orbits.npz", "summary.json", "*.png", "*.html")


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``sea-pin nnm``."""
    add_robot_argument(p, default="paper-sim")
    add_stiffness_argument(p, note=", 0 for a joint without spring")
    p.add_argument("--mode", type=int, default=0,
                   help="intrinsic mode to continue, 0 = the first (default: 0)")
    p.add_argument("--max-energy", type=float, metavar="E",
                   help="last energy above the rest configuration [J] (default: the energy at which "
                        "the linear mode reaches a spring's deflection limit or the joint range)")
    p.add_argument("--points", type=int, default=20,
                   help="orbits in the family, the nearly linear start orbit included (default: 20)")
    p.add_argument("--json", action="store_true",
                   help="print the summary as JSON instead of a table (default: table)")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="folder for backbone.npz, orbits.npz, summary.json and the PNG plots, written "
                        "atomically (an earlier nnm output there is replaced, any other non-empty folder "
                        "refused) (required)")
    p.add_argument("--html", metavar="PAGE",
                   help="also write the family as a standalone meshcat page (default: no page)")


def run(args: argparse.Namespace) -> int:
    """``sea-pin nnm``: continue mode ``--mode`` and write the family's data, plots and page."""
    steps = NnmSettings().max_steps
    if args.points > steps + 1:  # every orbit after the first takes at least one continuation step
        raise ParameterError(f"--points={args.points}: at most {steps + 1} orbits (one per continuation "
                             f"step, NnmSettings.max_steps = {steps}); ask for fewer")
    robot = load_robot(args.robot)
    system = HeldMotorSystem.from_robot(robot, args.stiffness)
    max_energy = args.max_energy
    if max_energy is None:
        max_energy = linear_limit_energy(system, args.mode)
        if not np.isfinite(max_energy):
            raise ParameterError(
                f"robot '{robot.name}' has no finite deflection limit or joint range to size the "
                "family by; give --max-energy E [J]")
    with output_folder(args.out, "nnm", "backbone.npz", OUTPUTS) as tmp:  # all files or none
        family = nnm_family(system, mode=args.mode, max_energy=max_energy, points=args.points)
        family.save(tmp)
        # matplotlib loads only once there is something to draw
        from ..views.nnm import export_family_html, save_family_figures

        out = Path(args.out)
        written = [out / "backbone.npz", out / "orbits.npz", out / "summary.json",
                   *(out / p.name for p in save_family_figures(family, tmp))]
        if args.html:
            page = Path(args.html)
            inside = page.expanduser().resolve().parent == out.expanduser().resolve()
            export_family_html(family, robot, tmp / page.name if inside else page)
            written.append(page)
    if args.json:
        print(json.dumps(family.to_summary(), indent=2))
        return 0
    print(f"{robot.name}: NNM of mode {family.mode} with the motors held at theta* = "
          f"{np.round(system.theta_star, 5).tolist()} rad, K = {system.stiffness.tolist()} Nm/rad")
    print(f"linear frequency {family.linear_frequency:.6g} Hz (period {family.linear_period:.6g} s)")
    print(f"{'energy [J]':>12} {'f [Hz]':>10} {'f/f_lin':>10} {'amplitude [rad]':>16} {'stable':>7}")
    for o in family.orbits:
        print(f"{o.energy:>12.5g} {o.frequency:>10.6g} {o.frequency / family.linear_frequency:>10.6f} "
              f"{o.amplitude:>16.5g} {str(o.stable):>7}")
    for lo, hi in family.branch_points:
        print(f"branch point between {lo:.6g} J and {hi:.6g} J")
    print(f"stop: {family.stop_reason}: {family.stop_message} ({family.steps} steps, "
          f"{family.runtime:.1f} s)")
    print("wrote " + ", ".join(str(p) for p in written))
    return 0
