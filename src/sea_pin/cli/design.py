"""`sea-pin design`: command-line front end of :mod:`sea_pin.studies.design`."""

from __future__ import annotations

import argparse
import contextlib
import math
from pathlib import Path

import numpy as np

from .._validation import FloatArray
from ..dynamics.model import SeaRobot
from ..errors import ParameterError
from ..io import save_design
from ..studies.design import (
    coupling_share,
    design_experiment,
    ideal_stiffness,
    nearest_diagonal_stiffness,
    one_mode_diagonal_stiffness,
    one_mode_residual,
    optimise_stiffness,
    stiffness_bounds,
    target_lambda0,
)
from ..studies.experiment import Experiment
from ._common import add_robot_argument, output_folder, progress_bar


# ------------------------------------------------------------------ CLI: sea-pin design
def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``sea-pin design [EXPERIMENT.toml] [--robot NAME] [--bounds LO:HI] ...``."""
    parser.add_argument("experiment", nargs="?", default=None,
                        help="experiment file (default: the robot's excite-sustain-stop run)")
    add_robot_argument(parser, default_robot="the experiment file's robot, else paper-sim")
    parser.add_argument("--bounds", default=None,
                        help="stiffness bounds LO:HI for every joint, or LO:HI,LO:HI,... per "
                             "joint [Nm/rad] (default: the robot's stiffness_range, else "
                             "0.25x to 4x its stiffness)")
    parser.add_argument("--budget", type=int, default=30, help="closed-loop runs in total, at most")
    parser.add_argument("--grid-points", type=int, default=None,
                        help="grid values per joint (default 3 for up to 2 joints, else 1: "
                             "start the search at the robot's stiffness)")
    parser.add_argument("--lambda0", type=float, default=None,
                        help="target eigenvalue of K* [1/s^2] (default: the robot's lambda0)")
    parser.add_argument("--out", default=None,
                        help="folder for design.json, written when the runs are done (an earlier design "
                             "output there is replaced, any other non-empty folder refused) (default: print "
                             "only, write nothing)")


def parse_bounds(text: str | None, robot: SeaRobot) -> FloatArray:
    """Bounds from ``LO:HI`` or ``LO:HI,LO:HI,...``; default stiffness_range or 0.25-4x K."""
    if text is None:
        if robot.params.stiffness_range is not None:
            return stiffness_bounds(robot.params.stiffness_range, robot.n)
        k = robot.params.stiffness
        return stiffness_bounds(np.stack((0.25 * k, 4.0 * k), axis=1), robot.n)
    try:
        rows = [tuple(float(x) for x in part.split(":")) for part in text.split(",")]
    except ValueError:
        rows = [()]
    if any(len(r) != 2 for r in rows):
        raise ParameterError(f"--bounds {text!r}: expected LO:HI or LO:HI,LO:HI,... in Nm/rad")
    return stiffness_bounds(rows[0] if len(rows) == 1 else rows, robot.n)


def base_experiment(path: str | None, robot: str | None) -> Experiment:
    """The base experiment of ``sea-pin design``: a file, or the robot's default design run."""
    if path is not None:
        experiment = Experiment.from_toml(path)
        return experiment if robot is None else experiment.replace(robot=robot)
    return design_experiment(robot or "paper-sim")


def run(args: argparse.Namespace) -> int:
    """``sea-pin design``: print K*, its nearest diagonal and the alpha-optimal stiffness."""
    experiment = base_experiment(args.experiment, args.robot)
    robot = experiment.load_robot()
    bounds = parse_bounds(args.bounds, robot)
    lam = target_lambda0(robot, args.lambda0)
    K_star = ideal_stiffness(robot, lam)
    np.set_printoptions(precision=4, suppress=True, linewidth=120)
    print(f"robot {robot.name}: n = {robot.n}, lambda0 = {lam:.6g} 1/s^2 "
          f"(f0 = {math.sqrt(lam) / (2 * math.pi):.4g} Hz)")
    print(f"ideal coupled stiffness K* = lambda0 M(q*) - dg/dq(q*) [Nm/rad] "
          f"(coupling share {coupling_share(K_star):.3f}):")
    print(K_star)
    try:
        diag = nearest_diagonal_stiffness(K_star)
        print(f"nearest diagonal (diag K*) [Nm/rad]: {diag}  "
              f"(eigenvalue spread {one_mode_residual(robot, diag, lam):.4f})")
    except ParameterError as exc:
        diag = None
        print(f"nearest diagonal: none ({exc})")
    one_mode = one_mode_diagonal_stiffness(robot, lam)
    print(f"one-mode diagonal (least-squares eigenvalues) [Nm/rad]: {one_mode}  "
          f"(eigenvalue spread {one_mode_residual(robot, one_mode, lam):.4f})")
    grid_points = args.grid_points or (3 if robot.n <= 2 else 1)
    with contextlib.ExitStack() as stack:
        # the folder is checked before the runs, and written only when they all succeed
        tmp = None if args.out is None else stack.enter_context(
            output_folder(args.out, "design", "design.json", ("design.json",)))
        bar = progress_bar(args.budget, "run", "design (closed-loop runs, at most)")
        if bar is not None:
            stack.callback(bar.close)

        def advance(done: int, budget: int) -> None:
            bar.update(done - bar.n)

        result = optimise_stiffness(experiment, bounds, grid_points=grid_points, budget=args.budget,
                                    robot=robot, progress=None if bar is None else advance)
        if bar is not None:
            bar.close()
        print(f"alpha-optimal stiffness over {result.n_evaluations} runs [Nm/rad]: "
              f"{result.stiffness}  alpha = {result.alpha:.4f}, beta = {result.beta:.4f} "
              f"(best grid alpha {result.grid_best_alpha:.4f})")
        if tmp is None:
            return 0
        payload = {
            "robot": robot.name,
            "experiment": experiment.recorded(robot).to_dict(),
            "lambda0": lam,
            "ideal_stiffness": K_star.tolist(),
            "coupling_share": coupling_share(K_star),
            "nearest_diagonal": None if diag is None else diag.tolist(),
            "one_mode_diagonal": one_mode.tolist(),
        }
        save_design(result, tmp, payload)
    print(f"wrote {Path(args.out) / 'design.json'}")
    return 0

