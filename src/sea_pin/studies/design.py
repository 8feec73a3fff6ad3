"""Stiffness design for n elastic joints (paper §3.1 and §4.3, generalised to any arm).

Three answers to "which springs should this robot have?":

* :func:`ideal_stiffness` -- the coupled stiffness K* that makes the linearised robot a
  *one-mode* system at q*: K* + dg/dq(q*) = lambda0 M(q*) (eq. 8 with gravity, SPEC §2).
  Its off-diagonal terms couple joints, like the bi-articular muscles the paper mentions; a
  robot with one SEA per joint cannot realise them.
* :func:`nearest_diagonal_stiffness` -- the Frobenius-nearest diagonal of K*, i.e. its
  diagonal; and :func:`one_mode_diagonal_stiffness` -- the diagonal K >= 0 whose intrinsic
  eigenvalues are closest to lambda0 in the least-squares sense, sum_i (lambda_i - lambda0)^2.
  Because ||M^-1/2 (K + dg/dq - lambda0 M) M^-1/2||_F^2 = sum_i (lambda_i - lambda0)^2 and the
  left-hand side is linear in the diagonal of K, this is a bounded linear least-squares problem
  with a unique, deterministic solution.
* :func:`optimise_stiffness` -- the stiffness vector that maximises the motion embodiment
  alpha (eq. 24) of a full closed-loop run: a coarse grid over the per-joint bounds followed
  by a bounded Nelder-Mead search from the best grid point. It generalises the paper's
  two-joint sweep (Fig. 4) to n joints. Every run uses the experiment's amplitude-triggered
  schedule, so all candidates are compared at the same oscillation amplitude.

:func:`mode_excitation_schedule` builds the per-mode damping schedule (eq. 12) that excites a
single intrinsic mode of an n-joint arm while damping the others.

The ``sea-pin design`` sub-command is ``sea_pin.cli.design``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.optimize
from numpy.typing import ArrayLike

from .._validation import FloatArray, as_ranges, as_vector, finite_or_none, frozen
from ..budget import check_work, samples
from ..dynamics.model import SeaRobot
from ..dynamics.robots import robot_defaults
from ..dynamics.schedule import DampingSchedule, Phase
from ..dynamics.shaping import intrinsic_modes, shape_robot
from ..engine.loop import auto_substeps
from ..errors import ConfigurationError, DivergenceError, ParameterError, RobotModelError
from .experiment import Experiment, run_experiment

#: Amplitude trigger [rad] of ``sea-pin design`` for robots without a default amplitude
#: (UR5, Panda): 0.2 rad takes the UR5's wrist_1 spring past its 0.3 rad deflection limit.
DESIGN_AMPLITUDE = 0.1


# ------------------------------------------------------------------ closed-form designs
def target_lambda0(robot: SeaRobot, lambda0: float | None) -> float:
    """The target eigenvalue [1/s^2]: ``lambda0`` if given (positive), else the robot's (eq. 22)."""
    if lambda0 is None:
        return shape_robot(robot).lambda0
    lam = float(lambda0)
    if not math.isfinite(lam) or lam <= 0:
        raise ParameterError(f"lambda0={lambda0!r} must be a positive number [1/s^2]")
    return lam


def ideal_stiffness(robot: SeaRobot, lambda0: float | None = None) -> FloatArray:
    """Coupled stiffness K* = lambda0 M(q*) - dg/dq(q*) [Nm/rad], shape (n, n).

    With K = K*, K_eff = K* + dg/dq(q*) = lambda0 M(q*): every intrinsic eigenvalue at q*
    equals lambda0 (the one-mode system of eq. 8). Without gravity K* = lambda0 M(q*).

    Args:
        robot: The robot (its q* and rigid-body model; its own stiffness only sets the default
            lambda0).
        lambda0: Target eigenvalue [1/s^2]; default: the robot's lambda0 with its current
            springs (eq. 22).
    """
    lam = target_lambda0(robot, lambda0)
    G = robot.gravity_jacobian(robot.q_star)
    K_star = lam * robot.mass_matrix(robot.q_star) - 0.5 * (G + G.T)
    return frozen(0.5 * (K_star + K_star.T))


def nearest_diagonal_stiffness(K_star: ArrayLike) -> FloatArray:
    """Frobenius-nearest diagonal stiffness to K*: its diagonal [Nm/rad], shape (n,).

    Raises:
        ParameterError: If a diagonal entry is not positive (no spring can realise it).
    """
    K = np.asarray(K_star, dtype=float)
    if K.ndim != 2 or K.shape[0] != K.shape[1]:
        raise ParameterError(f"K_star must be a square matrix, got shape {K.shape}")
    k = np.diag(K).copy()
    if np.any(k <= 0):
        raise ParameterError(
            f"the diagonal of K* {k.tolist()} has non-positive entries: gravity destabilises "
            "those joints more than lambda0 M(q*) stiffens them; raise lambda0"
        )
    return frozen(k)


def one_mode_diagonal_stiffness(
    robot: SeaRobot,
    lambda0: float | None = None,
    bounds: tuple[ArrayLike, ArrayLike] | None = None,
) -> FloatArray:
    """Diagonal K whose intrinsic eigenvalues at q* are closest to lambda0 [Nm/rad], shape (n,).

    Minimises sum_i (lambda_i(K + dg/dq(q*), M(q*)) - lambda0)^2, which equals
    ||L^-1 (diag(k) + dg/dq - lambda0 M) L^-T||_F^2 with M = L L^T: linear least squares in k,
    solved with bounds by :func:`scipy.optimize.lsq_linear`.

    Args:
        robot: The robot.
        lambda0: Target eigenvalue [1/s^2] (default: the robot's own lambda0).
        bounds: Per-joint (low, high) stiffness [Nm/rad]; default (1e-6 * max diag K*, inf).
    """
    lam = target_lambda0(robot, lambda0)
    n = robot.n
    M = robot.mass_matrix(robot.q_star)
    G = robot.gravity_jacobian(robot.q_star)
    L_inv = np.linalg.inv(np.linalg.cholesky(M))
    A = np.stack([np.outer(L_inv[:, i], L_inv[:, i]).ravel() for i in range(n)], axis=1)
    b = (lam * np.eye(n) - L_inv @ (0.5 * (G + G.T)) @ L_inv.T).ravel()
    if bounds is None:
        lo = np.full(n, 1e-6 * float(np.max(np.diag(lam * M))))
        hi = np.full(n, np.inf)
    else:
        lo = as_vector(bounds[0], n, "lower stiffness bound")
        hi = as_vector(bounds[1], n, "upper stiffness bound", allow_inf=True)
    return frozen(scipy.optimize.lsq_linear(A, b, bounds=(lo, hi), method="bvls").x)


def one_mode_residual(robot: SeaRobot, stiffness: ArrayLike, lambda0: float) -> float:
    """RMS relative eigenvalue spread sqrt(mean_i (lambda_i / lambda0 - 1)^2) at q* [-].

    Zero for a one-mode robot; the quantity :func:`one_mode_diagonal_stiffness` minimises.
    """
    k = as_vector(stiffness, robot.n, "stiffness")
    G = robot.gravity_jacobian(robot.q_star)
    w, _ = intrinsic_modes(np.diag(k) + G, robot.mass_matrix(robot.q_star))
    return float(np.sqrt(np.mean((w / lambda0 - 1.0) ** 2)))


def coupling_share(K_star: ArrayLike) -> float:
    """Share of K* in its off-diagonal (joint-coupling) terms, ||offdiag||_F / ||K*||_F [-]."""
    K = np.asarray(K_star, dtype=float)
    off = K - np.diag(np.diag(K))
    return float(np.linalg.norm(off) / np.linalg.norm(K))


# ------------------------------------------------------------------ per-mode excitation
def mode_excitation_schedule(
    n: int,
    mode: int,
    xi_excite: float = -0.42 / math.sqrt(2.0),
    xi_others: float = 0.3,
    *,
    amplitude: float | None = 0.1,
    excite_duration: float | None = None,
    sustain_periods: float = 4.0,
    xi_stop: float = 0.3,
    stop_duration: float | None = None,
    transition: float | None = None,
) -> DampingSchedule:
    """Excite-sustain-stop schedule that drives intrinsic mode ``mode`` alone (eq. 12).

    Phases: excite with xi = ``xi_excite`` < 0 on the chosen mode and ``xi_others`` > 0 on
    every other mode; sustain with xi = 0 on the chosen mode (others still damped); stop with
    ``xi_stop`` on all modes. Combine it with ``Seed(direction=mode)`` and
    ``Experiment(mode=mode)`` (lambda0 = that mode's eigenvalue), so that the desired motion
    starts on, and stays on, mode ``mode``'s shape.

    Args:
        n: Number of joints (= modes).
        mode: Mode to excite, 0-based (0 = the first, lowest mode).
        xi_excite: Damping ratio of that mode while exciting [-], negative.
        xi_others: Damping ratio of the other modes in the excite and sustain phases [-],
            non-negative.
        amplitude: Amplitude trigger [rad] ending the excitation; or
        excite_duration: a timed excitation [s] (then ``amplitude=None``).
        sustain_periods: Length of the sustain phase in periods of lambda0.
        xi_stop: Damping ratio of all modes while stopping [-], positive.
        stop_duration: Length of the stop phase [s]; ``None`` = until the run ends.
        transition: Ramp time [s] (``None`` = quarter period, ``0`` = step).

    Raises:
        ParameterError: Bad mode index or damping-ratio signs.
        ConfigurationError: Neither or both of ``amplitude`` and ``excite_duration``.
    """
    if int(n) != n or n < 1:
        raise ParameterError(f"n={n!r} must be a positive number of joints")
    if int(mode) != mode or not 0 <= mode < n:
        raise ParameterError(f"mode={mode!r} is out of range; the robot has modes 0..{n - 1}")
    if not xi_excite < 0:
        raise ParameterError(f"xi_excite={xi_excite!r} must be negative (it injects energy)")
    if not xi_others >= 0:
        raise ParameterError(f"xi_others={xi_others!r} must be >= 0 (the other modes are damped)")
    if not xi_stop > 0:
        raise ParameterError(f"xi_stop={xi_stop!r} must be positive (it removes energy)")
    if (amplitude is None) == (excite_duration is None):
        raise ConfigurationError("give exactly one of amplitude= or excite_duration=")

    def per_mode(value: float, others: float) -> tuple[float, ...]:
        return tuple(value if i == mode else others for i in range(int(n)))

    return DampingSchedule(
        (
            Phase("excite", per_mode(xi_excite, xi_others), duration=excite_duration,
                  until_amplitude=amplitude),
            Phase("sustain", per_mode(0.0, xi_others), periods=sustain_periods),
            Phase("stop", float(xi_stop), duration=stop_duration),
        ),
        transition,
    )


def design_experiment(robot: str | SeaRobot) -> Experiment:
    """The base experiment of a design study: the robot's default run, amplitude-triggered.

    Its ``[defaults]`` amplitude and seed direction; the trigger :data:`DESIGN_AMPLITUDE` where
    the parameter file gives no amplitude.
    """
    given = robot_defaults(robot).amplitude
    schedule = None if given is not None else DampingSchedule.excite_sustain_stop(amplitude=DESIGN_AMPLITUDE)
    return Experiment(robot=robot, schedule=schedule)


# ------------------------------------------------------------------ optimiser
@dataclass(frozen=True)
class Evaluation:
    """One closed-loop run of the design search.

    Attributes:
        stiffness: Spring stiffness of the run [Nm/rad].
        alpha: Motion embodiment (eq. 24), NaN when the run did not count.
        beta: Stiffness embodiment (eq. 23), NaN when the run did not count.
        status: "ok", "limit" (a limit of SPEC §6 was exceeded), "no-sustain" (the run ended
            before its sustain phase did), "diverged", "unholdable" (K + dg/dq(q*) is not
            positive definite) or "failed" (the generator or schedule gave up).
        stage: "grid" or "local".
    """

    stiffness: tuple[float, ...]
    alpha: float
    beta: float
    status: str
    stage: str

    @property
    def counts(self) -> bool:
        """Whether this run is admissible for the optimum."""
        return self.status == "ok"


@dataclass(frozen=True)
class DesignResult:
    """Result of :func:`optimise_stiffness`.

    Attributes:
        stiffness: Best stiffness found [Nm/rad], shape (n,).
        alpha: Its motion embodiment (eq. 24).
        beta: Its stiffness embodiment (eq. 23).
        n_evaluations: Closed-loop runs made (distinct stiffness vectors).
        history: Every run, in order.
        grid_best_alpha: Best alpha of the coarse grid (the local search starts there).
        bounds: Per-joint (low, high) bounds used [Nm/rad], shape (n, 2).
    """

    stiffness: FloatArray
    alpha: float
    beta: float
    n_evaluations: int
    history: tuple[Evaluation, ...]
    grid_best_alpha: float
    bounds: FloatArray

    def to_dict(self) -> dict[str, Any]:
        """Plain representation (``design.json``)."""
        return {
            "stiffness": self.stiffness.tolist(),
            "alpha": self.alpha,
            "beta": self.beta,
            "n_evaluations": self.n_evaluations,
            "grid_best_alpha": self.grid_best_alpha,
            "bounds": self.bounds.tolist(),
            "history": [
                {"stiffness": list(e.stiffness), "alpha": finite_or_none(e.alpha),
                 "beta": finite_or_none(e.beta), "status": e.status, "stage": e.stage}
                for e in self.history
            ],
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> DesignResult:
        """Rebuild from :meth:`to_dict` (an undefined alpha or beta, ``None``, comes back as NaN)."""
        def num(x: float | None) -> float:
            return math.nan if x is None else float(x)

        history = tuple(Evaluation(tuple(float(k) for k in e["stiffness"]), num(e["alpha"]), num(e["beta"]),
                                   str(e["status"]), str(e["stage"])) for e in data["history"])
        return cls(stiffness=frozen(np.array(data["stiffness"], float)), alpha=num(data["alpha"]),
                   beta=num(data["beta"]), n_evaluations=int(data["n_evaluations"]), history=history,
                   grid_best_alpha=num(data["grid_best_alpha"]),
                   bounds=frozen(np.array(data["bounds"], float)))


def stiffness_bounds(bounds: ArrayLike, n: int) -> FloatArray:
    """Per-joint stiffness bounds [Nm/rad] as a read-only (n, 2) array, 0 < low < high."""
    return as_ranges(bounds, n, "stiffness bounds", "Nm/rad", positive=True, fix="give --bounds LO:HI")


def evaluate_stiffness(
    experiment: Experiment, stiffness: ArrayLike, robot: SeaRobot | None = None, stage: str = ""
) -> Evaluation:
    """Run ``experiment`` with the springs replaced by ``stiffness`` [Nm/rad] and score it."""
    base = robot if robot is not None else experiment.load_robot()
    k = as_vector(stiffness, base.n, "stiffness")
    key = tuple(float(x) for x in k)
    try:
        result = run_experiment(experiment, base.with_stiffness(k))
    except DivergenceError:
        return Evaluation(key, math.nan, math.nan, "diverged", stage)
    except RobotModelError:  # K + dg/dq(q*) not positive definite: q* cannot be held
        return Evaluation(key, math.nan, math.nan, "unholdable", stage)
    except ConfigurationError:  # e.g. the generator diverged or an amplitude never reached
        return Evaluation(key, math.nan, math.nan, "failed", stage)
    summary = result.summary
    if result.metrics is None or result.alpha is None or result.beta is None:
        return Evaluation(key, math.nan, math.nan, "no-sustain", stage)
    sustain = next((p for p in summary["phases"] if p[0] == "sustain"), None)
    planned = _sustain_length(experiment, summary["period"])
    short = planned is not None and sustain is not None and (
        sustain[2] - sustain[1] < planned - base.params.dt)
    if sustain is None or short:
        return Evaluation(key, math.nan, math.nan, "no-sustain", stage)
    alpha, beta = float(summary["alpha"]), float(summary["beta"])
    return Evaluation(key, alpha, beta, summary["status"], stage)


def _sustain_length(experiment: Experiment, period: float) -> float | None:
    phase = experiment.resolved_schedule().phase("sustain")
    if phase is None:
        return None
    if phase.duration is not None:
        return phase.duration
    return None if phase.periods is None else phase.periods * period


class _BudgetExhausted(Exception):
    """Internal: the run budget is used up (ends the local search)."""


def optimise_stiffness(
    experiment: Experiment,
    bounds: ArrayLike,
    *,
    grid_points: int = 3,
    budget: int = 30,
    robot: SeaRobot | None = None,
    xatol: float = 1e-3,
    progress: Callable[[int, int], None] | None = None,
) -> DesignResult:
    """Stiffness vector maximising the motion embodiment alpha (eq. 24) of ``experiment``.

    Stage 1 runs a full grid of ``grid_points`` values per joint (the corners and evenly
    spaced values in between); ``grid_points=1`` instead runs the robot's own stiffness
    (clipped to the bounds) alone, for many joints where a grid is too expensive. Stage 2 is a
    bounded Nelder-Mead search (scipy) in coordinates scaled to [0, 1] per joint, started at
    the best grid point with a simplex of half a grid cell (a quarter of the range for
    ``grid_points=1``), until ``budget`` runs in total are used or the simplex is smaller
    than ``xatol``.
    Runs that exceed a limit, diverge or end before their sustain phase does score as
    inadmissible. Everything is deterministic: a second call returns the same result.

    Args:
        experiment: Base experiment; it should use an amplitude-triggered schedule
            (``until_amplitude``) so that all runs are compared at the same amplitude.
        bounds: (low, high) for all joints or one (low, high) row per joint [Nm/rad].
        grid_points: Grid values per joint; the grid has grid_points**n runs (1: start at the
            robot's stiffness).
        budget: Maximum number of runs in total (grid included).
        robot: Base robot (default ``experiment.load_robot()``).
        xatol: Nelder-Mead tolerance in scaled coordinates [-].
        progress: Called as ``progress(runs, budget)`` after every closed-loop run.

    Raises:
        ParameterError: Bad bounds, grid or budget.
        ConfigurationError: If no grid run is admissible, or ``budget`` runs of the
            experiment exceed the work limit (:func:`~sea_pin.budget.check_work`).
    """
    base = robot if robot is not None else experiment.load_robot()
    n = base.n
    b = stiffness_bounds(bounds, n)
    if int(grid_points) != grid_points or grid_points < 1:
        raise ParameterError(f"grid_points={grid_points!r} must be a positive integer")
    n_grid = int(grid_points) ** n
    if int(budget) != budget or budget < n_grid:
        raise ParameterError(
            f"budget={budget!r} runs cannot cover the {grid_points}^{n} = {n_grid} grid; "
            f"give budget >= {n_grid} or fewer grid_points"
        )
    steps = samples(experiment.duration, base.params.dt)
    # the stiffest corner of the bounds needs the most plant substeps
    substeps = experiment.substeps or auto_substeps(base.with_stiffness(b[:, 1]))
    check_work(f"{budget} design runs of {steps + 1} samples x {substeps:.3g} RK4 substeps",
               float(budget) * steps * substeps,
               "give a smaller --budget, shorter runs or lower stiffness bounds")
    lo, span = b[:, 0], b[:, 1] - b[:, 0]
    cache: dict[tuple[float, ...], Evaluation] = {}
    history: list[Evaluation] = []

    def evaluate(u: FloatArray, stage: str) -> Evaluation:
        k = lo + np.clip(u, 0.0, 1.0) * span
        key = tuple(float(x) for x in np.round(k, 9))
        if key not in cache:
            if len(history) >= budget:
                raise _BudgetExhausted
            cache[key] = evaluate_stiffness(experiment, key, base, stage)
            history.append(cache[key])
            if progress is not None:
                progress(len(history), int(budget))
        return cache[key]

    if grid_points == 1:
        grid = [np.clip((base.params.stiffness - lo) / span, 0.0, 1.0)]
    else:
        levels = np.linspace(0.0, 1.0, int(grid_points))
        grid = [np.array(u) for u in itertools.product(levels, repeat=n)]
    scored = [(evaluate(u, "grid"), u) for u in grid]
    admissible = [(e, u) for e, u in scored if e.counts]
    if not admissible:
        raise ConfigurationError(
            f"no grid run over the bounds {b.tolist()} is admissible (statuses "
            f"{sorted({e.status for e, _ in scored})}); lengthen the experiment, lower its "
            "amplitude or narrow the bounds"
        )
    best_grid, u0 = max(admissible, key=lambda pair: pair[0].alpha)

    remaining = int(budget) - len(history)
    if remaining > 0:
        step = 0.25 if grid_points == 1 else 0.5 / (int(grid_points) - 1)
        simplex = [u0]
        for i in range(n):
            v = u0.copy()
            v[i] = v[i] + step if v[i] + step <= 1.0 else v[i] - step
            simplex.append(v)

        def objective(u: FloatArray) -> float:
            e = evaluate(u, "local")
            return -e.alpha if e.counts else 0.0

        try:
            scipy.optimize.minimize(
                objective, u0, method="Nelder-Mead", bounds=[(0.0, 1.0)] * n,
                options={"initial_simplex": np.array(simplex), "maxfev": 4 * int(budget),
                         "xatol": xatol, "fatol": 1e-6},
            )
        except _BudgetExhausted:
            pass
    best = max((e for e in history if e.counts), key=lambda e: e.alpha)
    return DesignResult(
        stiffness=frozen(np.array(best.stiffness)),
        alpha=best.alpha,
        beta=best.beta,
        n_evaluations=len(history),
        history=tuple(history),
        grid_best_alpha=best_grid.alpha,
        bounds=b,
    )


__all__ = [
    "DesignResult",
    "Evaluation",
    "coupling_share",
    "design_experiment",
    "evaluate_stiffness",
    "ideal_stiffness",
    "mode_excitation_schedule",
    "nearest_diagonal_stiffness",
    "one_mode_diagonal_stiffness",
    "one_mode_residual",
    "optimise_stiffness",
]
