"""Command-line interface: ``sea-pin simulate | modes | sweep | reproduce | view | design``.

Bad input ends with a one-line ``sea-pin: error: ...`` message and exit code 2, never
a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

import numpy as np

from ._validation import parse_float_list
from .errors import ConfigurationError, DivergenceError, SeaPinError
from .experiment import Experiment, run_experiment
from .schedule import DampingSchedule, Phase
from .shaping import motor_loop_margin, shape_robot, two_mass_modes

#: Sub-commands implemented in their own modules: name -> (module, one-line help).
EXTERNAL_COMMANDS = {
    "sweep": ("sea_pin.sweep", "stiffness sweep of alpha and beta over a (k1, k2) grid"),
    "reproduce": ("sea_pin.reproduce", "reproduce the paper's Fig. 4-7 studies and write a report"),
    "view": ("sea_pin.visualization", "meshcat view of a run, exported to a standalone HTML page"),
    "design": ("sea_pin.design", "stiffness design for n joints: K*, nearest diagonal, optimiser"),
}


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        self.exit(2, f"sea-pin: error: {message} (see '{self.prog} --help')\n")


def _floats(name: str) -> Any:
    def parse(text: str) -> list[float]:
        try:
            return parse_float_list(text, name)
        except SeaPinError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    return parse


def _add_robot_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot", help="bundled robot (paper-sim, paper-hw, ur5, panda) or a .toml/.urdf path")
    p.add_argument(
        "--stiffness",
        type=_floats("--stiffness"),
        metavar="K1,K2,...",
        help="spring stiffness per joint [Nm/rad]",
    )


def _add_simulate_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("experiment", nargs="?", help="experiment file (.toml); flags override it")
    _add_robot_arguments(p)
    p.add_argument("--xi", type=float, help="damping ratio of the excite phase (negative)")
    p.add_argument("--amplitude", type=float, help="excite until this desired amplitude [rad]")
    p.add_argument("--duration", type=float, help="run length [s]")
    p.add_argument("--substeps", type=int, help="RK4 plant steps per controller sample")
    p.add_argument("--rate", type=float, help="controller rate [Hz]")
    p.add_argument("--kp", type=_floats("--kp"), metavar="KP1,KP2,...", help="motor PD stiffness [Nm/rad]")
    p.add_argument("--passive", action="store_true", help="plant alone, tau_m = 0, from rest")
    p.add_argument(
        "--initial-q",
        type=_floats("--initial-q"),
        metavar="Q1,Q2,...",
        help="passive: initial link positions [rad] (default q*)",
    )
    p.add_argument(
        "--initial-theta",
        type=_floats("--initial-theta"),
        metavar="T1,T2,...",
        help="passive: initial motor positions [rad] (default 0, or theta* without --initial-q)",
    )
    p.add_argument("--out", required=True, help="output folder for trajectory.npz and summary.json")
    p.add_argument("--html", help="also export the meshcat animation to this standalone page")


def build_experiment(args: argparse.Namespace) -> Experiment:
    """Experiment from an optional file plus command-line overrides."""
    exp = Experiment.from_toml(args.experiment) if args.experiment else Experiment()
    changes: dict[str, Any] = {}
    sea: dict[str, Any] = {}
    if getattr(args, "robot", None):
        changes["robot"] = args.robot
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
        exp = exp.replace(schedule=_override_excite(exp.resolved_schedule(), args.xi, args.amplitude))
    return exp


def _override_excite(schedule: DampingSchedule, xi: float | None, amplitude: float | None) -> DampingSchedule:
    phases = list(schedule.phases)
    idx = next((i for i, p in enumerate(phases) if p.name == "excite"), 0)
    p = phases[idx]
    if xi is not None and xi >= 0:
        raise ConfigurationError(f"--xi={xi} must be negative to excite (xi < 0 injects energy)")
    phases[idx] = Phase(
        p.name,
        p.xi if xi is None else xi,
        duration=None if amplitude is not None else p.duration,
        periods=None if amplitude is not None else p.periods,
        until_amplitude=amplitude if amplitude is not None else p.until_amplitude,
        max_duration=p.max_duration,
    )
    return DampingSchedule(tuple(phases), schedule.transition)


def cmd_simulate(args: argparse.Namespace) -> int:
    """``sea-pin simulate``: one run, written to ``--out``."""
    exp = build_experiment(args)
    robot = exp.load_robot()
    # Record everything the run uses, so the written experiment file alone reproduces it.
    pin_params = {
        k: getattr(robot.params, k).tolist()
        for k in ("stiffness", "damping", "motor_inertia", "kp", "kd", "q_star")
    }
    exp = exp.replace(sea={**pin_params, "rate_hz": robot.params.rate_hz})
    if not exp.passive:
        exp = exp.replace(schedule=exp.resolved_schedule())
    result = run_experiment(exp, robot=robot)
    out = result.save(args.out)
    exp.to_toml(out / "experiment.toml")
    s = result.summary
    print(
        f"robot {s['robot']}: lambda0 = {s['lambda0']:.6g} 1/s^2, f0 = {s['f0_hz']:.4g} Hz, "
        f"motor-loop margin = {s['motor_loop_margin']:.3g}"
    )
    if not exp.passive:
        print(
            f"alpha = {s['alpha']:.4f}, beta = {s['beta']:.4f}, eigenvalue variation = "
            f"{100 * s['eigenvalue_variation']:.2f} %, max |q - q_d| = "
            f"{s['max_link_tracking_error']:.3g} rad, max |theta - theta_d| = "
            f"{s['max_motor_tracking_error']:.3g} rad, motor energy = {s['motor_energy']:.4g} J"
        )
    else:
        print(f"passive run: energy {s['energy_initial']:.6g} J -> {s['energy_final']:.6g} J")
    for name in s["limits"]["exceeded"]:
        lim = s["limits"][name]
        print(
            f"limit exceeded: {name} (max {np.round(lim['max'], 4).tolist()}, limit {lim['limit']}, "
            f"first at t = {lim['first_time']:.4g} s)"
        )
    if args.html:
        from .visualization import export_result_html

        page = export_result_html(result, robot, args.html)
        print(f"animation: {page}")
    print(f"wrote {out / 'trajectory.npz'}, {out / 'summary.json'}, {out / 'experiment.toml'}")
    return 0


def _add_modes_arguments(p: argparse.ArgumentParser) -> None:
    _add_robot_arguments(p)
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")


def modes_report(robot_name: str, stiffness: Sequence[float] | None = None) -> dict[str, Any]:
    """Every intrinsic eigenvalue, frequency and mode shape at q*, and lambda0 (``sea-pin modes``).

    Also the linearised link+motor modes with free motors (tau_m = 0) and with motors held
    by the PD loop, and the motor-loop margin.
    """
    exp = Experiment(robot=robot_name, sea={} if stiffness is None else {"stiffness": list(stiffness)})
    robot = exp.load_robot()
    sh = shape_robot(robot)
    p = robot.params
    free, _ = two_mass_modes(sh.M_star, p.motor_inertia, p.stiffness, sh.K_eff)
    held, _ = two_mass_modes(sh.M_star, p.motor_inertia, p.stiffness, sh.K_eff, p.kp)

    def hz(lam: np.ndarray) -> list[float]:
        return (np.sqrt(np.clip(lam, 0, None)) / (2 * np.pi)).tolist()

    return {
        "robot": robot.name,
        "joints": robot.joint_names,
        "q_star": robot.q_star.tolist(),
        "stiffness": p.stiffness.tolist(),
        "lambda0": sh.lambda0,
        "f0_hz": sh.f0_hz,
        "eigenvalues": sh.eigenvalues.tolist(),
        "frequencies_hz": sh.frequencies_hz.tolist(),
        "mode_shapes": sh.mode_shapes.T.tolist(),
        "free_motor_eigenvalues": free.tolist(),
        "free_motor_frequencies_hz": hz(free),
        "pd_held_eigenvalues": held.tolist(),
        "pd_held_frequencies_hz": hz(held),
        "motor_loop_margin": motor_loop_margin(p.kp, p.motor_inertia, float(sh.eigenvalues[-1])).tolist(),
    }


def cmd_modes(args: argparse.Namespace) -> int:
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


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The argument parser; external sub-commands get their arguments only when selected."""
    parser = _Parser(prog="sea-pin", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p = sub.add_parser("simulate", help="run one experiment (paper excite-sustain-stop by default)")
    _add_simulate_arguments(p)
    p.set_defaults(func=cmd_simulate)
    p = sub.add_parser("modes", help="intrinsic eigenvalues, frequencies and mode shapes at q*")
    _add_modes_arguments(p)
    p.set_defaults(func=cmd_modes)
    for name, (module_name, help_text) in EXTERNAL_COMMANDS.items():
        p = sub.add_parser(name, help=help_text)
        if name == command:
            module = importlib.import_module(module_name)
            module.add_arguments(p)
            p.set_defaults(func=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``sea-pin`` console script."""
    argv = list(sys.argv[1:] if argv is None else argv)
    command = next((a for a in argv if not a.startswith("-")), None)
    try:
        try:
            args = build_parser(command).parse_args(argv)
        except SystemExit as exc:  # argparse: --help, or a usage error already printed
            return int(exc.code or 0) if not isinstance(exc.code, str) else 2
        return int(args.func(args))
    except DivergenceError as exc:
        print(f"sea-pin: error: {exc}", file=sys.stderr)
        return 3
    except SeaPinError as exc:
        print(f"sea-pin: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("sea-pin: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:
        print(f"sea-pin: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
