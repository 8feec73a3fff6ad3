"""``sea-pin simulate``: one run, written to ``--out``."""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigurationError
from ..io import save_run
from ..studies.experiment import Experiment, run_experiment
from ._common import add_robot_arguments, default_amplitudes, floats, output_folder

#: What ``sea-pin simulate`` writes into ``--out`` (``*.html``: a page of ``--html`` placed there).
OUTPUTS = ("trajectory.npz", "summary.json", "experiment.toml", "*.html")


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``sea-pin simulate``."""
    p.add_argument("experiment", nargs="?",
                   help="experiment file (.toml); flags override it (default: the robot's default "
                        "experiment)")
    add_robot_arguments(p)
    p.add_argument("--xi", type=float,
                   help="damping ratio of the excite phase, negative (default -0.42/sqrt(2) = -0.297, "
                        "as Fig. 6)")
    p.add_argument("--amplitude", type=float,
                   help="excite until this desired amplitude [rad] (default: the robot's [defaults] "
                        f"amplitude: {default_amplitudes()})")
    p.add_argument("--duration", type=float, help="run length [s] (default 10)")
    p.add_argument("--substeps", type=int,
                   help="RK4 plant steps per controller sample (default: from the fastest linearised mode, "
                        "h omega <= 0.05 free / 0.1 held)")
    p.add_argument("--rate", type=float,
                   help="controller rate [Hz] (default: the parameter file's, usually 1000)")
    p.add_argument("--kp", type=floats("--kp"), metavar="KP1,KP2,...",
                   help="motor PD stiffness [Nm/rad] (default: the parameter file's)")
    p.add_argument("--law", default=None,
                   help="closed-loop law: paper (the paper's generator, filter and PD), passive, or "
                        "another of sea_pin's laws (default: the experiment file's, else paper)")
    p.add_argument("--passive", action="store_true",
                   help="plant alone, tau_m = 0, from rest (same as --law passive)")
    p.add_argument(
        "--initial-q",
        type=floats("--initial-q"),
        metavar="Q1,Q2,...",
        help="passive: initial link positions [rad] (default q*)",
    )
    p.add_argument(
        "--initial-theta",
        type=floats("--initial-theta"),
        metavar="T1,T2,...",
        help="passive: initial motor positions [rad] (default 0, or theta* without --initial-q)",
    )
    p.add_argument("--out", required=True,
                   help="output folder for trajectory.npz, summary.json and experiment.toml (written "
                        "atomically: an earlier simulate output there is replaced, any other non-empty "
                        "folder refused)")
    p.add_argument("--html", help="also export the meshcat animation to this standalone page (default: none)")


def build_experiment(args: argparse.Namespace) -> Experiment:
    """Experiment from an optional file plus command-line overrides."""
    exp = Experiment.from_toml(args.experiment) if args.experiment else Experiment()
    changes: dict[str, Any] = {}
    sea: dict[str, Any] = {}
    if getattr(args, "robot", None):
        changes["robot"] = args.robot
    if getattr(args, "law", None):
        changes["law"] = args.law
    if getattr(args, "stiffness", None) is not None:
        sea["stiffness"] = args.stiffness
    if getattr(args, "kp", None) is not None:
        sea["kp"] = args.kp
    if getattr(args, "rate", None) is not None:
        sea["rate_hz"] = args.rate
    if sea:
        changes["sea"] = sea
    for flag, key in (("duration", "duration"), ("substeps", "substeps")):
        if getattr(args, flag, None) is not None:
            changes[key] = getattr(args, flag)
    if getattr(args, "passive", False):
        changes["passive"] = True
    if getattr(args, "initial_q", None) is not None or getattr(args, "initial_theta", None) is not None:
        if not (getattr(args, "passive", False) or exp.passive):
            raise ConfigurationError(
                "--initial-q/--initial-theta only apply to --passive runs; add --passive"
            )
        if args.initial_q is not None:
            changes["initial_q"] = tuple(args.initial_q)
        if args.initial_theta is not None:
            changes["initial_theta"] = tuple(args.initial_theta)
    exp = exp.replace(**changes)
    if getattr(args, "xi", None) is not None or getattr(args, "amplitude", None) is not None:
        exp = exp.replace(schedule=exp.resolved_schedule().with_excite(xi=args.xi, amplitude=args.amplitude))
    return exp


def _num(x: float | None, spec: str) -> str:
    return "undefined" if x is None else format(x, spec)


def run(args: argparse.Namespace) -> int:
    """``sea-pin simulate``: one run, written to ``--out`` (atomically: all files or none)."""
    exp = build_experiment(args)
    out = Path(args.out).expanduser().resolve()
    page = None if args.html is None else Path(args.html).expanduser().resolve()
    with output_folder(args.out, "simulate", "summary.json", OUTPUTS) as tmp:
        result = run_experiment(exp)
        save_run(result, tmp)
        # the experiment as it ran (robot reference, SEA parameters, schedule, seed, substeps)
        Experiment.from_mapping(result.parameters["experiment"]).to_toml(tmp / "experiment.toml")
        _report(result.summary, exp.passive)
        if page is not None:
            from ..views.meshcat import export_result_html

            # inside the folder until it is complete, so a failed export leaves nothing
            export_result_html(result, exp.load_robot(), tmp / page.name)
    if page is not None:
        if page.parent != out:
            shutil.move(out / page.name, page)
        print(f"animation: {args.html}")
    given = Path(args.out)
    print(f"wrote {given / 'trajectory.npz'}, {given / 'summary.json'}, {given / 'experiment.toml'}")
    return 0


def _report(s: dict[str, Any], passive: bool) -> None:
    """Print the run's numbers, status and exceeded limits."""
    print(
        f"robot {s['robot']}: lambda0 = {_num(s['lambda0'], '.6g')} 1/s^2, "
        f"f0 = {_num(s['f0_hz'], '.4g')} Hz, motor-loop margin = {_num(s['motor_loop_margin'], '.3g')}"
    )
    if not passive:
        print(
            f"alpha = {_num(s['alpha'], '.4f')}, beta = {_num(s['beta'], '.4f')}, eigenvalue variation = "
            f"{_num(s['eigenvalue_variation'], '.2%')}, max |q - q_d| = "
            f"{_num(s['max_link_tracking_error'], '.3g')} rad, max |theta - theta_d| = "
            f"{_num(s['max_motor_tracking_error'], '.3g')} rad, "
            f"motor energy = {_num(s['motor_energy'], '.4g')} J"
        )
    else:
        print(f"passive run: energy {_num(s['energy_initial'], '.6g')} J -> "
              f"{_num(s['energy_final'], '.6g')} J")
    if s["status"] not in ("ok", "limit"):
        print(f"status {s['status']}: {s['reason']}")
    for name in s["limits"]["exceeded"]:
        lim = s["limits"][name]
        print(
            f"limit exceeded: {name} (max {np.round(lim['max'], 4).tolist()}, limit {lim['limit']}, "
            f"first at t = {lim['first_time']:.4g} s)"
        )
