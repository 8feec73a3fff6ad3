"""Profile W1 (a single run) or W2 (a sweep batch) on the engine with pyinstrument.

Usage: ``python benchmarks/profile.py w1|w2 [--duration S] [--stride N]`` (needs
``pip install -e ".[bench]"``). Prints pyinstrument's call tree; W2 runs one engine batch
on every N-th grid value of each axis (default 3: 144 of the 1296 points) for S seconds
(default 10, the workload's length).
"""

from __future__ import annotations

import argparse

import numpy as np
from pyinstrument import Profiler

from sea_pin.studies.experiment import Experiment, run_experiment
from sea_pin.studies.sweep import grid_substeps, run_points


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("workload", choices=["w1", "w2"])
    ap.add_argument("--duration", type=float, default=None, help="run length [s]")
    ap.add_argument("--stride", type=int, default=3, help="W2 grid subsample stride")
    args = ap.parse_args()
    if args.workload == "w1":
        exp = Experiment(robot="paper-hw", duration=args.duration or 20.0, feedforward="average")

        def work() -> object:
            return run_experiment(exp)
    else:
        full = np.linspace(100.0, 800.0, 36)
        exp = Experiment(robot="paper-sim", duration=args.duration or 10.0, feedforward="average")
        exp = exp.replace(substeps=grid_substeps(exp, [(a, b) for a in full for b in full]))
        grid = np.array([[a, b] for a in full[:: args.stride] for b in full[:: args.stride]])

        def work() -> object:
            return run_points(exp, grid)
    profiler = Profiler()
    with profiler:
        work()
    print(profiler.output_text(unicode=True, color=False, show_all=False))


if __name__ == "__main__":
    main()
