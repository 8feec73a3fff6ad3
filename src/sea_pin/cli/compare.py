"""``sea-pin compare``: excitation laws side by side, their energy and their robustness to model error.

Every law of ``--laws`` is driven to the same target amplitude on the same robot, on the
nominal plant and on ``--draws`` plants perturbed by ``--plant-error`` (one engine batch per
law), with the nominal model in the law (:func:`sea_pin.studies.compare.compare_laws`).
``--out DIR`` gets ``compare.json``, ``report.md`` and the plots ``amplitude.png``,
``energy.png`` and (with draws) ``spread.png``, written as a whole or not at all.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .._io import atomic_output_dir
from ..errors import ConfigurationError
from ..studies.compare import DEFAULT_PERIODS, SUSTAIN_PERIODS, compare_laws
from ..studies.plant_error import PARAMETERS, PlantError
from ..views.compare import comparison_report, write_comparison
from ._common import add_robot_argument, default_amplitudes


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``sea-pin compare``."""
    add_robot_argument(p, default="paper-hw")
    p.add_argument("--laws", default="paper,threshold",
                   help="comma-separated laws to compare, e.g. paper,threshold,nnm "
                        "(default: paper,threshold)")
    p.add_argument("--amplitude", type=float,
                   help="target amplitude [rad], the largest joint excursion from q* (default: the robot's "
                        f"[defaults] amplitude: {default_amplitudes()})")
    p.add_argument("--plant-error", metavar="NAME=ERR,...",
                   help=f"relative errors of the plant against the law's model, NAME in "
                        f"{', '.join(PARAMETERS)}; ERR a fraction or percentage (+10%%) or a distribution "
                        "uniform(LO,HI) / normal(MEAN,STD) drawn per joint and draw, e.g. "
                        "stiffness=uniform(-10%%,10%%),mass=-5%% (default: none)")
    p.add_argument("--draws", type=int, default=1,
                   help="plants drawn from --plant-error's distributions (default: 1)")
    p.add_argument("--seed", type=int, default=0, help="seed of the draws (default: 0)")
    p.add_argument("--duration", type=float,
                   help=f"run length [s] (default: {DEFAULT_PERIODS:g} periods 2 pi / sqrt(lambda0))")
    p.add_argument("--sustain-periods", type=float, default=SUSTAIN_PERIODS,
                   help=f"length of the sustain phase [periods] (default: {SUSTAIN_PERIODS:g})")
    p.add_argument("--substeps", type=int,
                   help="RK4 plant steps per controller sample (default: the finest the plants need)")
    p.add_argument("--nnm", action="store_true",
                   help="also measure each nominal run's distance from the NNM of the same energy")
    p.add_argument("--replace", action="store_true", help="replace an existing, non-empty --out folder")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="output folder for compare.json, report.md and the plots (required)")


def run(args: argparse.Namespace) -> int:
    """``sea-pin compare``: run the laws, write DIR, print the report's table."""
    laws = [s.strip() for s in args.laws.split(",") if s.strip()]
    plant_error = None
    if args.plant_error is not None:
        plant_error = PlantError.parse(args.plant_error, args.draws, args.seed)
    elif args.draws != 1:
        raise ConfigurationError(f"--draws={args.draws} needs --plant-error with a distribution, e.g. "
                                 "--plant-error stiffness=uniform(-10%,10%)")
    with atomic_output_dir(args.out, replace=args.replace) as tmp:  # refuses an existing folder first
        comparison = compare_laws(args.robot, laws, amplitude=args.amplitude, plant_error=plant_error,
                                  duration=args.duration, sustain_periods=args.sustain_periods,
                                  substeps=args.substeps, nnm=args.nnm,
                                  progress=lambda name: print(f"running {name} ...", file=sys.stderr))
        names = [p.name for p in write_comparison(comparison, tmp)]
    print(comparison_report(comparison).rstrip())
    print(f"wrote {', '.join(str(Path(args.out) / n) for n in names)}")
    return 0
