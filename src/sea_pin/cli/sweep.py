"""`sea-pin sweep`: command-line front end of :mod:`sea_pin.studies.sweep`."""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import os
from pathlib import Path
from typing import Any

import numpy as np

from .._optional import import_optional
from ..errors import ParameterError
from ..io import save_sweep
from ..studies.experiment import Experiment
from ..studies.sweep import balanced_batch_size, die_with_parent, parse_grid, run_sweep
from ..views.plotting import save_sweep_maps
from ._common import add_robot_argument, default_amplitudes


# ------------------------------------------------------------------------ CLI hooks
def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``sea-pin sweep``."""
    parser.add_argument("experiment", nargs="?", default=None,
                        help="experiment TOML file (default: the robot's default experiment)")
    add_robot_argument(parser, default_robot="the experiment file's robot, else paper-sim")
    parser.add_argument("--joints", default="0,1",
                        help="the two swept joints, by index or name (default 0,1: the first two); the "
                             "others keep their parameter-file stiffness")
    parser.add_argument("--k1", required=True, help="stiffness grid of the first swept joint "
                                                    "START:STOP:COUNT [Nm/rad]")
    parser.add_argument("--k2", required=True, help="stiffness grid of the second swept joint "
                                                    "START:STOP:COUNT [Nm/rad]")
    parser.add_argument("--out", required=True,
                        help="output folder: points/ and checkpoints/ while it runs (resumable), then "
                             "sweep.npz, summary.json and the maps; a folder of other files is refused")
    parser.add_argument("--resume", action="store_true",
                        help="keep the finished points and checkpoints of --out and run only the rest")
    parser.add_argument("--checkpoint-every", type=float, default=30.0,
                        help="least wall-clock time between two checkpoints of a batch [s] (default 30)")
    parser.add_argument("--workers", type=int, default=None,
                        help="local worker processes (default: none, the sweep runs in this process)")
    parser.add_argument("--scheduler", default=None,
                        help="dask.distributed scheduler address (default: none; needs sea_pin[dask])")
    parser.add_argument("--amplitude", type=float, default=None,
                        help="amplitude trigger of the excite phase [rad] (default: the experiment's, else "
                             f"the robot's [defaults] amplitude: {default_amplitudes()})")
    parser.add_argument("--duration", type=float, default=None,
                        help="run length [s] (default: the experiment's, 10)")
    parser.add_argument("--batch-size", type=int, default=None,
                        help="points per batch (default: 256; with --workers N the grid split "
                             "into equal batches of at most 512 points, a multiple of N of them)")


def experiment_from_args(args: argparse.Namespace) -> Experiment:
    """The base experiment described by the CLI arguments."""
    base = Experiment.from_toml(args.experiment) if args.experiment else Experiment()
    if args.robot:
        base = base.replace(robot=args.robot)
    if args.duration is not None:
        base = base.replace(duration=float(args.duration))
    if args.amplitude is not None:
        base = base.replace(schedule=base.resolved_schedule().with_excite(amplitude=args.amplitude))
    return base


def run(args: argparse.Namespace) -> int:
    """Run ``sea-pin sweep``; prints the argmax and the Spearman correlation. Exit code 0."""
    k1 = parse_grid(args.k1, "k1")
    k2 = parse_grid(args.k2, "k2")
    base = experiment_from_args(args)
    if args.workers is not None and args.scheduler is not None:
        raise ParameterError("give either --workers N or --scheduler ADDRESS, not both")
    if not np.isfinite(args.checkpoint_every) or args.checkpoint_every <= 0:
        raise ParameterError(f"--checkpoint-every={args.checkpoint_every!r} must be a positive number of "
                             "seconds")
    executor: Any = None
    client: Any = None
    if args.workers is not None:
        if args.workers < 1:
            raise ParameterError(f"--workers={args.workers}: expected a positive integer")
        # the workers end with this process, even when it is killed outright
        executor = cf.ProcessPoolExecutor(args.workers, initializer=die_with_parent, initargs=(os.getpid(),))
    elif args.scheduler is not None:
        distributed = import_optional("dask.distributed", "dask", feature="sweep --scheduler")
        client = distributed.Client(args.scheduler)
        executor = client.get_executor()
    batch_size = args.batch_size
    if batch_size is None:
        batch_size = 256 if args.workers is None else balanced_batch_size(k1.size * k2.size,
                                                                          args.workers)
    try:
        result = run_sweep(base, k1, k2, joints=[j.strip() for j in args.joints.split(",")],
                           executor=executor, out_dir=args.out, resume=args.resume, batch_size=batch_size,
                           checkpoint_every=args.checkpoint_every)
    finally:
        if client is not None:
            client.close()
        elif executor is not None:
            executor.shutdown()
    save_sweep(result, args.out)
    save_sweep_maps(result, Path(args.out))
    summ = result.summary()
    best = summ["argmax"]
    if best is not None:
        print(f"argmax alpha = {best['alpha']:.4f} at k = ({best['k1']:.6g}, {best['k2']:.6g}) "
              f"Nm/rad, beta = {best['beta']:.4f}")
    rho = summ["spearman_alpha_beta"]
    print("Spearman correlation of alpha with beta: " + ("undefined (fewer than 3 points)" if rho is None
                                                          else f"{rho:.4f}"))
    print("status: " + ", ".join(f"{k} {v}" for k, v in summ["status_counts"].items()))
    print(f"wrote {Path(args.out) / 'sweep.npz'}, summary.json, alpha.png, beta.png")
    return 0

