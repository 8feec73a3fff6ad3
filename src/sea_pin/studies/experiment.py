"""Experiments: configuration (TOML), the reference single-run simulation, and results.

An experiment file::

    robot = "paper-sim"          # bundled name or path to a .toml/.urdf
    duration = 10.0              # [s]
    substeps = 4                 # RK4 plant steps per controller sample (omit: automatic)

    [sea]                        # optional overrides of the robot's SEA parameters
    stiffness = [400.0, 400.0]

    [seed]
    epsilon = 1e-3               # [rad/s]
    direction = [1.0, 1.0]       # or "mode1", "mode2", ...

    [schedule]
    transition = "quarter-period"    # or seconds, or "step"
    [[schedule.phase]]
    name = "excite"
    xi = -0.297
    until_amplitude = 0.5
    ...
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from .._validation import FloatArray, as_vector
from ..dynamics.model import SeaRobot
from ..dynamics.plant import FlexibleJointPlant
from ..dynamics.robots import load_robot, read_toml
from ..dynamics.schedule import DampingSchedule
from ..dynamics.shaping import (
    Shaping,
    first_eigenvalue_batch,
    motor_loop_margin,
    shape_robot,
    two_mass_modes,
)
from ..engine.metrics import (
    Metrics,
    eigenvalue_variation,
    motion_embodiment,
    motor_energy,
    stiffness_embodiment,
    sustain_window,
    window_mask,
)
from ..errors import ConfigurationError
from ..laws.generator import DesiredTrajectory, Seed, TrajectoryGenerator
from ..laws.pd import motor_torque

#: SEA parameters an experiment may override.
OVERRIDABLE = (
    "stiffness",
    "damping",
    "motor_inertia",
    "kp",
    "kd",
    "rate_hz",
    "q_star",
    "deflection_limit",
    "torque_limit",
)

#: Keys every controlled run's ``summary.json`` carries (the CLI contract), besides
#: ``parameters``, ``limits``, ``phases`` and ``status``.
SUMMARY_KEYS = (
    "lambda0",
    "f0_hz",
    "alpha",
    "beta",
    "eigenvalue_variation",
    "max_link_tracking_error",
    "max_motor_tracking_error",
    "motor_energy",
    "motor_loop_margin",
)

#: Default excitation amplitude targets [rad] of the bundled robots.
DEFAULT_AMPLITUDE = {"paper-sim": 0.5, "paper-hw": 0.15, "ur5": 0.1, "panda": 0.1}

#: Robots whose default seed direction is (1, 1): the paper excites along it (SPEC §9).
LOCKSTEP_ROBOTS = ("paper-sim", "paper-hw")


@dataclass(frozen=True)
class Experiment:
    """Everything that defines one run; ``Experiment.from_toml(path)`` reproduces a run exactly.

    Attributes:
        robot: Bundled name or path to a parameter/URDF file.
        sea: Overrides of SEA parameters (keys of :data:`OVERRIDABLE`).
        schedule: Damping schedule (``None`` = the default excite-sustain-stop).
        seed: Initial velocity seed; ``None`` = along (1, ..., 1) for the paper's robots
            (the links then coincide, SPEC §9) and along the first intrinsic mode otherwise.
        duration: Run length [s].
        substeps: RK4 plant steps per controller sample; ``None`` = :func:`auto_substeps`.
        mode: Intrinsic mode that sets lambda0.
        lambda0: Explicit lambda0 [1/s^2] (overrides ``mode``).
        passive: Run the plant alone with tau_m = 0.
        initial_q: Passive runs: initial link positions (default q*).
        initial_theta: Passive runs: initial motor positions (default 0, or theta* with gravity).
        feedforward: How the controller applies its feed-forward: "continuous", "average" or
            "sample" (see :func:`stage_feedforward`).
    """

    robot: str = "paper-sim"
    sea: dict[str, Any] = field(default_factory=dict)
    schedule: DampingSchedule | None = None
    seed: Seed | None = None
    duration: float = 10.0
    substeps: int | None = None
    mode: int = 0
    lambda0: float | None = None
    passive: bool = False
    initial_q: tuple[float, ...] | None = None
    initial_theta: tuple[float, ...] | None = None
    feedforward: str = "continuous"

    def __post_init__(self) -> None:
        unknown = set(self.sea) - set(OVERRIDABLE)
        if unknown:
            raise ConfigurationError(
                f"[sea] overrides {sorted(unknown)} are not supported; choose from {list(OVERRIDABLE)}"
            )
        if not np.isfinite(self.duration) or self.duration <= 0:
            raise ConfigurationError(f"duration={self.duration!r} must be a positive number of seconds")
        if self.feedforward not in FEEDFORWARD_MODES:
            raise ConfigurationError(
                f"feedforward={self.feedforward!r}: expected one of {list(FEEDFORWARD_MODES)}"
            )
        if self.substeps is not None and (int(self.substeps) != self.substeps or self.substeps < 1):
            raise ConfigurationError(f"substeps={self.substeps!r} must be a positive integer")

    # ------------------------------------------------------------------ files
    @classmethod
    def from_toml(cls, path: str | Path) -> Experiment:
        """Read an experiment file."""
        return cls.from_mapping(read_toml(Path(path), "experiment file"))

    @classmethod
    def from_mapping(cls, data: dict[str, Any]) -> Experiment:
        """Build from a parsed experiment file."""
        data = dict(data)
        known = {
            "robot",
            "sea",
            "schedule",
            "seed",
            "duration",
            "substeps",
            "mode",
            "lambda0",
            "passive",
            "initial_q",
            "initial_theta",
            "feedforward",
        }
        extra = set(data) - known
        if extra:
            raise ConfigurationError(f"experiment file: unknown keys {sorted(extra)}; known: {sorted(known)}")
        if "schedule" in data:
            data["schedule"] = DampingSchedule.from_mapping(data["schedule"])
        if "seed" in data:
            s = dict(data["seed"])
            d = s.get("direction", "mode1")
            if isinstance(d, str):
                if not d.startswith("mode") or not d[4:].isdigit():
                    raise ConfigurationError(
                        f"seed direction {d!r}: use a list of numbers or 'mode1', 'mode2', ..."
                    )
                d = None if d == "mode1" else int(d[4:]) - 1
            data["seed"] = Seed(float(s.get("epsilon", 1e-3)), d)
        for key in ("initial_q", "initial_theta"):
            if data.get(key) is not None:
                data[key] = tuple(float(x) for x in data[key])
        return cls(**data)

    def to_dict(self) -> dict[str, Any]:
        """Plain representation (what ``summary.json`` records and ``to_toml`` writes)."""
        out: dict[str, Any] = {
            "robot": self.robot,
            "duration": self.duration,
            **({"substeps": self.substeps} if self.substeps is not None else {}),
            "mode": self.mode,
            "passive": self.passive,
            "feedforward": self.feedforward,
            "seed": self.resolved_seed().to_dict(),
            "sea": {
                k: (list(np.atleast_1d(v).astype(float)) if k != "rate_hz" else float(v))
                for k, v in self.sea.items()
            },
        }
        if isinstance(out["seed"]["direction"], int):
            out["seed"]["direction"] = f"mode{out['seed']['direction'] + 1}"
        if self.schedule is not None:
            out["schedule"] = self.schedule.to_dict()
        if self.lambda0 is not None:
            out["lambda0"] = self.lambda0
        for key in ("initial_q", "initial_theta"):
            if getattr(self, key) is not None:
                out[key] = list(getattr(self, key))
        return out

    def to_toml(self, path: str | Path) -> None:
        """Write an experiment file that reproduces this experiment."""
        import tomli_w

        Path(path).write_text(tomli_w.dumps(self.to_dict()))

    def replace(self, **changes: Any) -> Experiment:
        """Copy with fields changed; ``sea`` entries are merged into the existing overrides."""
        if "sea" in changes:
            changes["sea"] = {**self.sea, **changes["sea"]}
        return dataclasses.replace(self, **changes)

    # ------------------------------------------------------------- resolution
    def load_robot(self) -> SeaRobot:
        """The robot with this experiment's SEA overrides applied."""
        robot = load_robot(self.robot)
        if self.sea:
            changes: dict[str, Any] = {}
            for k, v in self.sea.items():
                if k == "rate_hz":
                    changes[k] = float(v)
                elif k == "kd" and (v is None or v == "critical"):
                    changes[k] = None
                else:
                    changes[k] = as_vector(v, robot.n, k)
            robot = robot.replace(**changes)
        return robot

    def resolved_seed(self) -> Seed:
        """The seed, or the default for this robot (see ``seed``)."""
        if self.seed is not None:
            return self.seed
        return Seed(direction=(1.0, 1.0)) if self.robot in LOCKSTEP_ROBOTS else Seed()

    def resolved_schedule(self) -> DampingSchedule:
        """The schedule, or the robot's default excite-sustain-stop schedule."""
        if self.schedule is not None:
            return self.schedule
        amp = DEFAULT_AMPLITUDE.get(self.robot, 0.2)
        return DampingSchedule.excite_sustain_stop(amplitude=amp)


@dataclass
class ExperimentResult:
    """Time series and summary of one run.

    Attributes:
        t: Sample times [s], (T,).
        q, dq, theta, dtheta: Plant state at the samples, (T, n) each.
        desired: The generator's trajectory (``None`` for passive runs).
        tau_m: Motor torque held over each sample period [Nm], (T, n) (zeros when passive).
        lambda1: First intrinsic eigenvalue along the run, lambda_1(K_eff, M(q(t))), (T,).
        summary: The numbers of ``summary.json``.
    """

    t: FloatArray
    q: FloatArray
    dq: FloatArray
    theta: FloatArray
    dtheta: FloatArray
    tau_m: FloatArray
    lambda1: FloatArray
    summary: dict[str, Any]
    desired: DesiredTrajectory | None = None

    @property
    def alpha(self) -> float:
        """Motion embodiment (eq. 24)."""
        return float(self.summary["alpha"])

    @property
    def beta(self) -> float:
        """Stiffness embodiment (eq. 23)."""
        return float(self.summary["beta"])

    def arrays(self) -> dict[str, FloatArray]:
        """The arrays written to ``trajectory.npz``."""
        out = {
            "t": self.t,
            "q": self.q,
            "dq": self.dq,
            "theta": self.theta,
            "dtheta": self.dtheta,
            "lambda1": self.lambda1,
        }
        if self.desired is not None:
            d = self.desired
            out.update(
                q_d=d.q_d,
                dq_d=d.dq_d,
                ddq_d=d.ddq_d,
                theta_d=d.theta_d,
                dtheta_d=d.dtheta_d,
                ddtheta_d=d.ddtheta_d,
                tau_d=d.tau_d,
                tau_m=self.tau_m,
                xi=d.xi,
                amplitude=d.amplitude,
                phase_index=d.phase_index.astype(float),
            )
        return out

    def save(self, out_dir: str | Path) -> Path:
        """Write ``trajectory.npz`` and ``summary.json`` into ``out_dir`` (atomically each)."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        arrays: dict[str, Any] = self.arrays()
        atomic_write(out / "trajectory.npz", lambda f: np.savez_compressed(f, **arrays))
        atomic_write(
            out / "summary.json",
            lambda f: f.write(json.dumps(self.summary, indent=2, default=_json).encode()),
        )
        return out

    @classmethod
    def load(cls, out_dir: str | Path) -> ExperimentResult:
        """Read a result directory written by :meth:`save` (desired signals partially)."""
        out = Path(out_dir)
        with np.load(out / "trajectory.npz") as z:
            a = {k: z[k] for k in z.files}
        summary = json.loads((out / "summary.json").read_text())
        desired = None
        if "q_d" in a:
            n = a["q"].shape[1]
            nan = np.full_like(a["q"], np.nan)
            desired = DesiredTrajectory(
                t=a["t"],
                q_d=a["q_d"],
                dq_d=a["dq_d"],
                ddq_d=a.get("ddq_d", nan),
                dddq_d=nan,
                tau_d=a.get("tau_d", nan),
                dtau_d=nan,
                theta_d=a["theta_d"],
                dtheta_d=a["dtheta_d"],
                ddtheta_d=a.get("ddtheta_d", nan),
                xi=a.get("xi", np.zeros((len(a["t"]), n))),
                dxi=nan,
                amplitude=a.get("amplitude", np.zeros(len(a["t"]))),
                phase_index=a.get("phase_index", np.zeros(len(a["t"]))).astype(np.int64),
                phase_spans=[(str(s[0]), float(s[1]), float(s[2])) for s in summary.get("phases", [])],
                lambda0=float(summary.get("lambda0", np.nan)),
            )
        return cls(
            t=a["t"],
            q=a["q"],
            dq=a["dq"],
            theta=a["theta"],
            dtheta=a["dtheta"],
            tau_m=a.get("tau_m", np.zeros_like(a["q"])),
            lambda1=a.get("lambda1", np.zeros(len(a["t"]))),
            summary=summary,
            desired=desired,
        )


def _json(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"not JSON serialisable: {type(obj)}")


def atomic_write(path: Path, write: Any) -> None:
    """Write a file through a temporary file in the same folder and an atomic rename."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


# ---------------------------------------------------------------------- running
#: Feed-forward modes of the sampled controller (see :func:`stage_feedforward`).
FEEDFORWARD_MODES = ("continuous", "average", "sample")


def stage_fractions(substeps: int) -> FloatArray:
    """Times of the RK4 stages within one sample period, as fractions u = j / (2 substeps)."""
    return np.arange(2 * substeps + 1) / (2.0 * substeps)


def feedforward_stages(
    robot: SeaRobot, desired: DesiredTrajectory, feedforward: str, substeps: int
) -> FloatArray:
    """Feed-forward B ddtheta_d + tau_v (eq. 19-20) at the RK4 stage times, shape (T, 2m+1, n).

    Row k, column j is the feed-forward applied at t_k + u_j dt (:func:`stage_fractions`);
    see :func:`stage_feedforward` for the ``feedforward`` modes.
    """
    ff = robot.params.motor_inertia * desired.ddtheta_d + desired.tau_d
    return stage_feedforward(ff, feedforward, substeps)


def stage_feedforward(ff: FloatArray, feedforward: str, substeps: int) -> FloatArray:
    """Sampled feed-forward ff (T, ...) at the RK4 stage times, shape (T, 2m+1, ...).

    Row 0 is the run's first sample and row T-1 its last. The PD part of eq. (19) is always
    sampled at t_k and held; the feed-forward is

    * ``"continuous"`` (default): a continuous signal, as from an inner current loop fed with
      the precomputed trajectory, here the quadratic through the samples k-1, k, k+1 (linear
      on the first interval). Its error is O(dt^3): the simulated links follow q_d to
      ~1e-6 rad on paper-hw at 1 kHz, so the two links coincide as in the paper's Fig. 6-7.
    * ``"average"``: held at its trapezoidal mean over [t_k, t_k+1] (a ZOH without the
      half-sample lag; ~1e-4 rad link error on paper-hw).
    * ``"sample"``: held at its value at t_k (a plain ZOH; ~4e-4 rad).

    The last row is held at ff[T-1] in every mode.
    """
    if feedforward not in FEEDFORWARD_MODES:
        raise ConfigurationError(f"feedforward={feedforward!r}: expected one of {list(FEEDFORWARD_MODES)}")
    T = ff.shape[0]
    J = 2 * substeps + 1
    if feedforward == "sample":
        return np.repeat(ff[:, None], J, axis=1)
    if feedforward == "average":
        held = np.array(ff)
        held[:-1] = 0.5 * (ff[:-1] + ff[1:])
        return np.repeat(held[:, None], J, axis=1)
    u = stage_fractions(substeps).reshape((1, J) + (1,) * (ff.ndim - 1))
    out = np.repeat(ff[:, None], J, axis=1)
    if T >= 2:
        out[0] = (1.0 - u[0]) * ff[0] + u[0] * ff[1]
    if T >= 3:
        prev, cur, nxt = ff[:-2, None], ff[1:-1, None], ff[2:, None]
        out[1:-1] = 0.5 * u * (u - 1.0) * prev + (1.0 - u * u) * cur + 0.5 * u * (u + 1.0) * nxt
    return out


def simulate_closed_loop(
    robot: SeaRobot, desired: DesiredTrajectory, substeps: int, feedforward: str = "continuous"
) -> tuple[FloatArray, FloatArray]:
    """Reference closed loop: PD sampled at the rate and held, feed-forward, RK4 plant.

    The plant starts in the generator's initial state (q_d, dq_d, theta_d, dtheta_d)(0).
    See :func:`stage_feedforward` for ``feedforward``.

    Returns:
        ``(x, tau_m)``: states (T, 4n) at the samples and the motor torque at each sample.
    """
    plant = FlexibleJointPlant(robot)
    n = robot.n
    T = len(desired.t)
    dt = float(desired.t[1] - desired.t[0])
    xs = np.empty((T, 4 * n))
    taus = np.empty((T, n))
    x = np.concatenate((desired.q_d[0], desired.dq_d[0], desired.theta_d[0], desired.dtheta_d[0]))
    p = robot.params
    ff = feedforward_stages(robot, desired, feedforward, substeps)
    zero = np.zeros(n)
    for k in range(T):
        xs[k] = x
        # eq. (19): PD on the state sampled at t_k, plus the feed-forward B ddtheta_d + tau_v
        pd = motor_torque(
            p, x[2 * n : 3 * n], x[3 * n :], desired.theta_d[k], desired.dtheta_d[k], zero, zero
        )
        taus[k] = pd + ff[k, 0]
        if k + 1 < T:
            x = plant.advance_stages(x, pd + ff[k], dt, substeps, k * dt)
    return xs, taus


#: Largest h * omega of the free-motor (passive) modes; keeps the energy drift of a 10 s
#: passive run below 1e-6 relative (RK4's error grows like (h omega)^5.6 here).
PASSIVE_H_OMEGA = 0.05
#: Largest h * omega of the PD-held modes (the motor loop is sampled at the rate anyway).
HELD_H_OMEGA = 0.1


def auto_substeps(robot: SeaRobot, shaping: Shaping) -> int:
    """Default RK4 substeps per controller sample from the fastest linearised modes at q*.

    ``max(ceil(dt w_free / 0.05), ceil(dt w_held / 0.1))`` with w_free, w_held the largest
    natural frequencies [rad/s] of the link+motor system with free and with PD-held motors
    (:func:`sea_pin.dynamics.shaping.two_mass_modes`). paper-sim: 4, paper-hw: 5.
    """
    p = robot.params
    free, _ = two_mass_modes(shaping.M_star, p.motor_inertia, p.stiffness, shaping.K_eff)
    held, _ = two_mass_modes(shaping.M_star, p.motor_inertia, p.stiffness, shaping.K_eff, p.kp)
    w_free, w_held = np.sqrt(max(free.max(), 0.0)), np.sqrt(max(held.max(), 0.0))
    return max(1, math.ceil(p.dt * w_free / PASSIVE_H_OMEGA), math.ceil(p.dt * w_held / HELD_H_OMEGA))


def limit_report(
    robot: SeaRobot, t: FloatArray, q: FloatArray, theta: FloatArray, tau_m: FloatArray
) -> dict[str, Any]:
    """Which of the paper's limits were exceeded: spring deflection, motor torque, joint range."""
    p = robot.params
    lo = np.asarray(robot.model.lowerPositionLimit, float)
    hi = np.asarray(robot.model.upperPositionLimit, float)
    checks = {
        "spring_deflection": (np.abs(theta - q), p.deflection_limit),
        "motor_torque": (np.abs(tau_m), p.torque_limit),
        "joint_range": (np.maximum(lo[None] - q, q - hi[None]), np.zeros(robot.n)),
    }
    report: dict[str, Any] = {}
    for name, (value, limit) in checks.items():
        over = value > limit[None]
        hit = np.flatnonzero(over.any(axis=1))
        report[name] = {
            "max": value.max(axis=0).tolist(),
            "limit": [float(x) if np.isfinite(x) else None for x in limit],
            "exceeded": bool(hit.size),
            "first_time": float(t[hit[0]]) if hit.size else None,
            "joints": np.flatnonzero(over.any(axis=0)).tolist(),
        }
    report["exceeded"] = [k for k in checks if report[k]["exceeded"]]
    return report


def evaluate(
    robot: SeaRobot,
    shaping: Shaping,
    t: FloatArray,
    q: FloatArray,
    dq: FloatArray,
    theta: FloatArray,
    dtheta: FloatArray,
    tau_m: FloatArray,
    desired: DesiredTrajectory,
) -> tuple[Metrics, FloatArray]:
    """Compute the SPEC §7 metrics and the lambda_1(q(t)) series of a controlled run."""
    M_q = mass_matrices(robot, q)
    lambda1 = first_eigenvalue_batch(shaping.K_eff, M_q)
    window = sustain_window(t, desired.phase_spans, shaping.period, desired.ramp)
    w = window_mask(t, window)
    M_d = mass_matrices(robot, desired.q_d[w])
    energy, energy_abs = motor_energy(t, tau_m, dtheta)
    metrics = Metrics(
        alpha=motion_embodiment(t[w], dq[w], dtheta[w]),
        beta=stiffness_embodiment(t[w], robot.params.stiffness, shaping.lambda0 * M_d),
        eigenvalue_variation=eigenvalue_variation(lambda1[w], shaping.lambda0),
        max_link_tracking_error=float(np.max(np.abs(q - desired.q_d))),
        max_motor_tracking_error=float(np.max(np.abs(theta - desired.theta_d))),
        motor_energy=energy,
        motor_energy_abs=energy_abs,
        window=window,
    )
    return metrics, lambda1


def mass_matrices(robot: SeaRobot, q: FloatArray) -> FloatArray:
    """M(q_k) for every row of q, shape (T, n, n) (CRBA, upper triangle mirrored)."""
    if not len(q):
        return np.zeros((0, robot.n, robot.n))
    model, data = robot.model, robot.data
    upper = np.triu(np.stack([pin.crba(model, data, qk) for qk in np.asarray(q, float)]))
    return upper + np.triu(upper, 1).swapaxes(1, 2)


def parameters_block(
    robot: SeaRobot,
    experiment: Experiment,
    schedule: DampingSchedule | None,
    integrator: dict[str, Any],
) -> dict[str, Any]:
    """Everything a run used, for ``summary.json``."""
    return {
        "robot": robot.name,
        "urdf": robot.urdf_path,
        **robot.params.to_dict(),
        "schedule": None if schedule is None else schedule.to_dict(),
        "seed": experiment.resolved_seed().to_dict(),
        "integrator": integrator,
        "experiment": experiment.to_dict(),
    }


def run_experiment(experiment: Experiment | None = None, robot: SeaRobot | None = None) -> ExperimentResult:
    """Run one experiment on the reference (single-run) path.

    Args:
        experiment: What to run (default: the paper's excite-sustain-stop on paper-sim).
        robot: Use this robot instead of loading ``experiment.robot`` (overrides still apply
            only when loading).

    Returns:
        The result; nothing is written to disk.

    Raises:
        DivergenceError: At the step where the simulation blows up.
    """
    experiment = experiment or Experiment()
    robot = robot or experiment.load_robot()
    dt = robot.params.dt
    shaping = shape_robot(robot, mode=experiment.mode, lambda0=experiment.lambda0)
    substeps = experiment.substeps if experiment.substeps is not None else auto_substeps(robot, shaping)
    experiment = experiment.replace(substeps=substeps)
    lam_max = float(shaping.eigenvalues[-1])
    margin = motor_loop_margin(robot.params.kp, robot.params.motor_inertia, lam_max)
    integrator = {
        "method": "rk4",
        "dt": dt,
        "substeps": substeps,
        "h": dt / substeps,
        "controller": "zero-order hold",
        "feedforward": experiment.feedforward,
    }
    common = {
        "robot": robot.name,
        "lambda0": shaping.lambda0,
        "f0_hz": shaping.f0_hz,
        "period": shaping.period,
        "eigenvalues": shaping.eigenvalues.tolist(),
        "motor_loop_margin": float(np.min(margin)),
        "motor_loop_margin_per_joint": margin.tolist(),
    }
    if experiment.passive:
        return _run_passive(robot, experiment, shaping, common, integrator, substeps)
    schedule = experiment.resolved_schedule()
    gen = TrajectoryGenerator(robot, shaping, schedule, experiment.resolved_seed())
    integrator["generator_substeps"] = gen.substeps(dt)
    desired = gen.run(experiment.duration, dt)
    xs, taus = simulate_closed_loop(robot, desired, substeps, experiment.feedforward)
    n = robot.n
    q, dq, th, dth = xs[:, :n], xs[:, n : 2 * n], xs[:, 2 * n : 3 * n], xs[:, 3 * n :]
    metrics, lambda1 = evaluate(robot, shaping, desired.t, q, dq, th, dth, taus, desired)
    limits = limit_report(robot, desired.t, q, th, taus)
    summary = {
        **common,
        **metrics.to_dict(),
        "status": "limit" if limits["exceeded"] else "ok",
        "limits": limits,
        "phases": [list(s) for s in desired.phase_spans],
        "max_amplitude": float(desired.amplitude.max()),
        # the amplitude the evaluation window runs at (the trigger's target, to ~1-3 %)
        "sustain_amplitude": float(desired.amplitude[window_mask(desired.t, metrics.window)].max()),
        "parameters": parameters_block(robot, experiment, schedule, integrator),
    }
    return ExperimentResult(
        t=desired.t,
        q=q,
        dq=dq,
        theta=th,
        dtheta=dth,
        tau_m=taus,
        lambda1=lambda1,
        summary=summary,
        desired=desired,
    )


def _run_passive(
    robot: SeaRobot,
    experiment: Experiment,
    shaping: Shaping,
    common: dict[str, Any],
    integrator: dict[str, Any],
    substeps: int,
) -> ExperimentResult:
    n = robot.n
    q0 = robot.q_star if experiment.initial_q is None else as_vector(experiment.initial_q, n, "initial_q")
    if experiment.initial_theta is not None:
        th0 = as_vector(experiment.initial_theta, n, "initial_theta")
    elif experiment.initial_q is None:
        th0 = robot.theta_star()
    else:
        th0 = np.zeros(n)
    plant = FlexibleJointPlant(robot)
    x0 = np.concatenate((q0, np.zeros(n), th0, np.zeros(n)))
    dt = robot.params.dt
    # At rest (no initial state) the motors get their static torque K (theta* - q*) = g(q*),
    # held constant: with tau_m = 0 the loaded springs would push the free motors back and the
    # arm would fall. Without gravity this is tau_m = 0, as before.
    at_rest = experiment.initial_q is None and experiment.initial_theta is None
    tau_hold = robot.gravity(robot.q_star) if at_rest else np.zeros(n)
    t, xs = plant.simulate_passive(x0, experiment.duration, dt, substeps, tau_hold)
    q, dq, th, dth = xs[:, :n], xs[:, n : 2 * n], xs[:, 2 * n : 3 * n], xs[:, 3 * n :]
    lambda1 = first_eigenvalue_batch(shaping.K_eff, mass_matrices(robot, q))
    taus = np.tile(tau_hold, (len(t), 1))
    # a constant torque is conservative with potential -tau_hold . theta
    e0 = plant.energy(xs[0]) - float(tau_hold @ th[0])
    e1 = plant.energy(xs[-1]) - float(tau_hold @ th[-1])
    limits = limit_report(robot, t, q, th, taus)
    try:
        alpha = motion_embodiment(t, dq, dth)
    except ConfigurationError:
        alpha = float("nan")
    summary = {
        **common,
        "alpha": alpha,
        "beta": None,
        "eigenvalue_variation": eigenvalue_variation(lambda1, shaping.lambda0),
        "max_link_tracking_error": None,
        "max_motor_tracking_error": None,
        "motor_energy": 0.0,
        "motor_energy_abs": 0.0,
        "energy_initial": e0,
        "energy_final": e1,
        "status": "limit" if limits["exceeded"] else "ok",
        "limits": limits,
        "parameters": parameters_block(robot, experiment, None, integrator),
    }
    return ExperimentResult(
        t=t, q=q, dq=dq, theta=th, dtheta=dth, tau_m=taus, lambda1=lambda1, summary=summary
    )
