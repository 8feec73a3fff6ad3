"""Reproduce the paper's three studies (Fig. 4-7) and write ``report.md``.

``sea-pin reproduce --out DIR`` runs, on the bundled robots:

1. **Fig. 4-5** (:func:`sweep_study`): alpha and beta over k in [100, 800]^2 on
   ``paper-sim`` with the amplitude-triggered excite-sustain-stop schedule, their
   argmax and the Spearman correlation of alpha with beta.
2. **Fig. 6** (:func:`simulation_study`): ``paper-sim`` at that argmax with
   xi = -0.42/sqrt(2) while exciting (positions, velocities, xi(t), lambda_1(q(t))),
   and an amplitude series giving alpha against the eigenvalue variation and the
   variation at which alpha falls below 1.
3. **Fig. 7** (:func:`hardware_study`): ``paper-hw`` with its bundled k = (7.0, 2.4),
   K_P = diag(1000, 1000), critically damped K_D: desired vs simulated trajectories,
   tracking errors, motor/link amplitude ratios and phase shifts, and a meshcat animation.

Every number goes to ``DIR/reproduce.json`` and beside the paper's in ``DIR/report.md``.
All runs are deterministic; only the wall-clock runtime line of the report varies.
"""

from __future__ import annotations

import importlib.util
import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from .._io import atomic_write
from .._validation import FloatArray
from ..dynamics.schedule import DampingSchedule
from ..dynamics.shaping import motor_loop_margin, shape_robot
from ..engine.metrics import window_mask
from ..errors import ConfigurationError, ParameterError, SeaPinError
from ..laws.generator import DesiredTrajectory
from .experiment import (
    DEFAULT_AMPLITUDE,
    Experiment,
    ExperimentResult,
    run_experiment,
)

#: Table 1's stiffness range of the simulation model [Nm/rad].
STIFFNESS_RANGE = (100.0, 800.0)

#: The numbers the paper reports (§5.2-5.3, Fig. 4-7).
PAPER: dict[str, Any] = {
    "alpha": 1.50,
    "beta": 0.47,
    "eigenvalue_variation": 0.583,
    "hardware_optimum": (7.0, 2.4),
    "simulation_stiffness_range": STIFFNESS_RANGE,
}

#: Excitation damping ratio of Fig. 6 (paper §5.2).
XI_EXCITE = -0.42 / math.sqrt(2.0)

#: Amplitude targets [rad] of the Fig. 6 amplitude series (full and --quick runs). The sustain
#: amplitude equals the target (the trigger predicts the post-ramp amplitude), so the series
#: has to reach about 2 rad for alpha to fall below 1 at the argmax of the sweep.
AMPLITUDES = (0.25, 0.5, 0.75, 1.0, 1.1, 1.2, 1.3, 1.4, 1.5, 1.6, 1.7, 1.8, 1.9, 2.0)
QUICK_AMPLITUDES = (0.5, 1.0, 1.5, 2.0)

#: Amplitude target [rad] of the sweep and the Fig. 6 operating point (Experiment default).
SIM_AMPLITUDE = DEFAULT_AMPLITUDE["paper-sim"]

#: Amplitude target [rad] of the Fig. 7 run (Experiment default of paper-hw).
HW_AMPLITUDE = DEFAULT_AMPLITUDE["paper-hw"]

#: Feed-forward holds the Fig. 6 operating point is rerun with (side note to the default
#: continuous feed-forward, see :class:`sea_pin.studies.experiment.Experiment`).
HOLDS = ("average", "sample")

#: Tolerance [rad] on max |q1 - q2| of the Fig. 6 operating point (1 kHz, continuous feed-forward).
COINCIDENCE_TOL = 1e-6

Echo = Callable[[str], None]


@dataclass(frozen=True)
class OscillationFit:
    """Least-squares fit x(t) = c + A cos(omega t + phi) over a window.

    Attributes:
        amplitude: A per column [rad], shape (n,).
        phase: phi per column [rad], shape (n,).
        offset: c per column [rad], shape (n,).
        omega: The fitted angular frequency [rad/s].
    """

    amplitude: FloatArray
    phase: FloatArray
    offset: FloatArray
    omega: float


def fit_oscillation(t: ArrayLike, x: ArrayLike, omega: float) -> OscillationFit:
    """Fit a sinusoid of known angular frequency to every column of ``x``.

    Over whole periods of a linear oscillation this recovers amplitude and phase of
    the fundamental exactly (the projection onto cos/sin is the Fourier coefficient,
    i.e. the cross-spectrum at f0).

    Args:
        t: Sample times [s], shape (T,).
        x: Signals, shape (T,) or (T, n).
        omega: Angular frequency [rad/s] (here sqrt(lambda0)).

    Raises:
        ParameterError: Fewer than four samples, or a non-positive omega.
    """
    t = np.asarray(t, float)
    X = np.asarray(x, float).reshape(len(t), -1)
    if len(t) < 4 or not omega > 0:
        raise ParameterError(
            f"fit_oscillation needs >= 4 samples and omega > 0, got {len(t)} samples and "
            f"omega={omega!r}; widen the window"
        )
    A = np.column_stack((np.ones_like(t), np.cos(omega * t), np.sin(omega * t)))
    coef, *_ = np.linalg.lstsq(A, X, rcond=None)
    c, a, b = coef
    # a cos + b sin = R cos(omega t + phi) with R = hypot(a, b), phi = atan2(-b, a)
    return OscillationFit(amplitude=np.hypot(a, b), phase=np.arctan2(-b, a), offset=c,
                          omega=float(omega))


def wrap_angle(phi: ArrayLike) -> FloatArray:
    """Wrap angles [rad] to (-pi, pi]."""
    return -((-np.asarray(phi, float) + np.pi) % (2.0 * np.pi) - np.pi)


def alpha_crossing(variation: ArrayLike, alpha: ArrayLike, level: float = 1.0) -> float | None:
    """Eigenvalue variation at which alpha first falls below ``level`` (linear interpolation).

    Args:
        variation: Eigenvalue variation of each run [-].
        alpha: Motion embodiment of each run [-].
        level: The alpha level (1: motors as fast as links).

    Returns:
        The interpolated variation [-], or ``None`` if the series does not cross ``level``
        from above (NaN entries are ignored).
    """
    return interpolate_crossing(variation, alpha, level)


def _finite_sorted(x: ArrayLike, y: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """The finite (x, y) pairs, sorted by x (stable)."""
    xa = np.asarray(x, float)
    ya = np.asarray(y, float)
    ok = np.isfinite(xa) & np.isfinite(ya)
    order = np.argsort(xa[ok], kind="stable")
    return xa[ok][order], ya[ok][order]


def interpolate_crossing(x: ArrayLike, y: ArrayLike, level: float) -> float | None:
    """Return x where y (sorted by x) first passes from >= level to < level, linearly."""
    xa, ya = _finite_sorted(x, y)
    for k in range(len(xa) - 1):
        if ya[k] >= level > ya[k + 1]:
            s = (ya[k] - level) / (ya[k] - ya[k + 1])
            return float(xa[k] + s * (xa[k + 1] - xa[k]))
    return None


def interpolate_at(x: ArrayLike, y: ArrayLike, x0: float) -> float | None:
    """Return y at x0 by linear interpolation over the finite points sorted by x (None outside)."""
    xa, ya = _finite_sorted(x, y)
    if len(xa) < 2 or not xa[0] <= x0 <= xa[-1]:
        return None
    return float(np.interp(x0, xa, ya))


def run_length(lambda0: float, amplitude: float, *, xi_excite: float = XI_EXCITE,
               epsilon: float = 1e-3, sustain_periods: float = 4.0,
               tail_periods: float = 3.0) -> float:
    """Run length [s] covering excitation, sustain and the start of the stop phase.

    The desired amplitude grows as exp(-xi sqrt(lambda0) t) (eq. 21) from the seed's
    epsilon / sqrt(lambda0), so the excitation takes ln(A sqrt(lambda0) / epsilon) /
    (|xi| sqrt(lambda0)); add the sustain periods, one period for the ramps and
    ``tail_periods`` of the stop phase.
    """
    w = math.sqrt(lambda0)
    period = 2.0 * math.pi / w
    t_excite = math.log(max(amplitude * w / epsilon, math.e)) / (abs(xi_excite) * w)
    return round(t_excite + (sustain_periods + 1.0 + tail_periods) * period, 3)


def _lambda0(robot_name: str, stiffness: Sequence[float] | None = None) -> float:
    sea = {} if stiffness is None else {"stiffness": [float(k) for k in stiffness]}
    return shape_robot(Experiment(robot=robot_name, sea=sea).load_robot()).lambda0


def _float(x: Any) -> float | None:
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _desired(result: ExperimentResult) -> DesiredTrajectory:
    if result.desired is None:
        raise ConfigurationError("the study needs a controlled run with a desired trajectory")
    return result.desired


def sustain_amplitude(result: ExperimentResult) -> float:
    """Desired oscillation amplitude [rad] over the evaluation window (the sustain phase).

    The maximum of the desired envelope over the whole run (``summary["max_amplitude"]``)
    is taken during the quarter-period ramp to xi = 0, where the envelope at the
    instantaneous xi is not an amplitude of the motion; in the sustain phase (xi = 0) the
    envelope is the invariant of the oscillation.
    """
    desired = _desired(result)
    w = window_mask(result.t, (float(result.summary["window"][0]),
                               float(result.summary["window"][1])))
    return float(np.max(desired.amplitude[w]))


def step_growth(lambda0: float, dt: float, xi: float = XI_EXCITE) -> float:
    """Growth factor exp(-xi sqrt(lambda0) dt) of the excitation over one sample (eq. 21)."""
    return math.exp(-xi * math.sqrt(lambda0) * dt)


def _status(result: ExperimentResult) -> dict[str, Any]:
    s = result.summary
    return {"status": s["status"], "limits_exceeded": list(s["limits"]["exceeded"])}


# ---------------------------------------------------------------------- Fig. 4-5
def stiffness_grid(points: int) -> FloatArray:
    """The sweep axis: ``points`` stiffnesses spanning Table 1's [100, 800] Nm/rad."""
    if int(points) != points or points < 2:
        raise ParameterError(f"grid={points!r} must be an integer >= 2 (points per axis)")
    return np.linspace(STIFFNESS_RANGE[0], STIFFNESS_RANGE[1], int(points))


def sweep_engine() -> str:
    """The sweep engine used: "batch" when :mod:`sea_pin.engine.batch` is installed, else "reference"."""
    return "batch" if importlib.util.find_spec("sea_pin.engine.batch") is not None else "reference"


def sweep_study(grid: int = 8, *, engine: str | None = None) -> tuple[Any, dict[str, Any]]:
    """Fig. 4-5: alpha and beta of paper-sim over a grid x grid stiffness sweep.

    Every point uses the Experiment defaults: xi = -0.42/sqrt(2) until the desired
    amplitude reaches 0.5 rad, 4 sustain periods, xi = 0.3, seed direction (1, 1). The
    run length is set by the softest corner (the slowest excitation).

    Returns:
        ``(SweepResult, numbers)``.
    """
    from .sweep import run_sweep

    k = stiffness_grid(grid)
    lam_min = _lambda0("paper-sim", (k[0], k[0]))
    # the stop phase does not enter alpha or beta: one period of it is enough
    base = Experiment(robot="paper-sim", duration=run_length(lam_min, SIM_AMPLITUDE,
                                                             tail_periods=1.0))
    engine = engine or sweep_engine()
    sweep = run_sweep(base, k, k, engine=engine, progress=False)
    best = sweep.argmax()
    n1, n2 = sweep.alpha.shape
    i, j = best["i"], best["j"]
    numbers = {
        "grid": int(grid),
        "k1": sweep.k1.tolist(),
        "k2": sweep.k2.tolist(),
        "engine": engine,
        "duration": base.duration,
        "argmax": best,
        "argmax_on_corner": bool(i in (0, n1 - 1) and j in (0, n2 - 1)),
        "argmax_on_edge": bool(i in (0, n1 - 1) or j in (0, n2 - 1)),
        "spearman_alpha_beta": _float(sweep.spearman()),
        "alpha_range": [_float(np.nanmin(sweep.alpha)), _float(np.nanmax(sweep.alpha))],
        "beta_range": [_float(np.nanmin(sweep.beta)), _float(np.nanmax(sweep.beta))],
        "status_counts": {s: int(np.sum(sweep.status == s))
                          for s in ("ok", "limit", "diverged", "failed")},
        "alpha": np.round(sweep.alpha, 12).tolist(),
        "beta": np.round(sweep.beta, 12).tolist(),
        "max_amplitude_range": [_float(np.nanmin(sweep.extra["max_amplitude"])),
                                _float(np.nanmax(sweep.extra["max_amplitude"]))],
        "min_motor_loop_margin": _float(np.nanmin(_margins(sweep))),
    }
    numbers["edge_note"] = _edge_note(sweep, best)
    return sweep, numbers


def _margins(sweep: Any) -> FloatArray:
    """Motor-loop margin sqrt(K_P / B) / sqrt(lambda_max) of every grid point (SPEC §5)."""
    robot = Experiment(robot="paper-sim").load_robot()
    p = robot.params
    M = robot.mass_matrix(robot.q_star)
    out = np.empty(sweep.alpha.shape)
    for i, k1 in enumerate(sweep.k1):
        for j, k2 in enumerate(sweep.k2):
            lam_max = float(scipy.linalg.eigh(np.diag([k1, k2]), M, eigvals_only=True)[-1])
            out[i, j] = float(np.min(motor_loop_margin(p.kp, p.motor_inertia, lam_max)))
    return out


def _edge_note(sweep: Any, best: dict[str, Any]) -> str:
    """Why the argmax sits where it does, read off the map itself."""
    n1, n2 = sweep.alpha.shape
    i, j = best["i"], best["j"]
    sides = []
    if i in (0, n1 - 1):
        sides.append(f"k1 = {sweep.k1[i]:.0f}")
    if j in (0, n2 - 1):
        sides.append(f"k2 = {sweep.k2[j]:.0f}")
    row_best = np.nanmax(sweep.alpha, axis=1)
    col_best = np.nanmax(sweep.alpha, axis=0)
    if not sides:
        return (f"The argmax is an interior grid point, at k1/k2 = "
                f"{sweep.k1[i] / sweep.k2[j]:.2f}. The best alpha at fixed k1 is "
                f"{_fmt(row_best.tolist(), '.3f')} for k1 = {_fmt(sweep.k1.tolist(), '.0f')}: "
                "a ridge of high alpha runs at a roughly constant ratio k1/k2 (diagonal springs "
                "approximating K_d = lambda0 M(q*), whose off-diagonal they cannot supply), and "
                "along it alpha peaks inside the range.")
    trend = []
    if i == n1 - 1 and np.all(np.diff(row_best) > 0):
        trend.append("the best alpha at fixed k1 rises monotonically with k1 "
                     f"({_fmt(row_best.tolist(), '.3f')})")
    if i == 0 and np.all(np.diff(row_best) < 0):
        trend.append("the best alpha at fixed k1 falls monotonically with k1 "
                     f"({_fmt(row_best.tolist(), '.3f')})")
    if j == 0 and np.all(np.diff(col_best) < 0):
        trend.append("the best alpha at fixed k2 falls monotonically with k2 "
                     f"({_fmt(col_best.tolist(), '.3f')})")
    if j == n2 - 1 and np.all(np.diff(col_best) > 0):
        trend.append("the best alpha at fixed k2 rises monotonically with k2 "
                     f"({_fmt(col_best.tolist(), '.3f')})")
    note = (f"The argmax lies on the grid boundary ({' and '.join(sides)} Nm/rad, an end of "
            "Table 1's range [100, 800]), at k1/k2 = "
            f"{sweep.k1[i] / sweep.k2[j]:.2f}. ")
    if trend:
        note += ("Along the map " + "; ".join(trend) + ", so the unconstrained optimum of "
                 "this model lies outside the range and the range bound picks the argmax. ")
    return note + (
        "A ridge of high alpha runs at a roughly constant ratio k1/k2 (diagonal springs "
        "approximating K_d = lambda0 M(q*), whose off-diagonal they cannot supply). Along "
        "the ridge a stiffer pair is better: scaling K scales lambda0 and K_d alike, but the "
        "fixed joint damping d = (8.0, 3.2) Nms/rad then dissipates relatively less "
        "(d omega0 / k falls like 1/sqrt(k)), so the motors have less to make up."
    )


# ------------------------------------------------------------------------ Fig. 6
def simulation_study(
    stiffness: Sequence[float],
    *,
    amplitudes: Sequence[float] = AMPLITUDES,
    holds: Sequence[str] = HOLDS,
    echo: Echo | None = None,
) -> tuple[ExperimentResult, dict[str, Any]]:
    """Fig. 6: paper-sim at ``stiffness`` and an amplitude series at the same stiffness.

    The operating point is the Experiment default (xi = -0.42/sqrt(2) until the amplitude
    reaches 0.5 rad, seed e = (1, 1), PD sampled and held at 1 kHz, continuous
    feed-forward B ddtheta_d + tau_v). Its link motions coincide to ``COINCIDENCE_TOL``.
    As a side note the point is rerun with each feed-forward hold in ``holds``
    ("average", "sample"), which shows what a held feed-forward does to that coincidence.

    Returns:
        ``(result, numbers)``.
    """
    k = [float(x) for x in stiffness]
    lam = _lambda0("paper-sim", k)
    base = Experiment(robot="paper-sim", sea={"stiffness": k},
                      duration=run_length(lam, SIM_AMPLITUDE))
    res = run_experiment(base)
    desired = _desired(res)
    s = res.summary
    robot = base.load_robot()
    hold_numbers = {}
    for hold in holds:
        r = run_experiment(base.replace(feedforward=hold), robot=robot)
        hold_numbers[hold] = {
            "alpha": r.summary["alpha"],
            "max_link_difference": _link_difference(r),
            "max_link_tracking_error": r.summary["max_link_tracking_error"],
            "max_motor_tracking_error": r.summary["max_motor_tracking_error"],
        }
    numbers: dict[str, Any] = {
        "stiffness": k,
        "lambda0": s["lambda0"],
        "f0_hz": s["f0_hz"],
        "amplitude": SIM_AMPLITUDE,
        "sustain_amplitude": sustain_amplitude(res),
        "max_amplitude": s["max_amplitude"],
        "step_growth": step_growth(s["lambda0"], robot.params.dt),
        "xi_excite": XI_EXCITE,
        "duration": base.duration,
        **_run_numbers(res),
        "max_desired_link_difference": float(np.max(np.abs(desired.q_d[:, 0]
                                                           - desired.q_d[:, 1]))),
        "feedforward": base.feedforward,
        "rate_hz": robot.params.rate_hz,
        "holds": hold_numbers,
        "deflection_limit": np.asarray(robot.params.deflection_limit, float).tolist(),
        "torque_limit": np.asarray(robot.params.torque_limit, float).tolist(),
        "max_velocity_ratio": float(np.max(np.abs(res.dq)) / np.max(np.abs(res.dtheta))),
        "window": list(s["window"]),
        "motor_loop_margin": s["motor_loop_margin"],
        **_status(res),
    }
    numbers["links_coincide"] = numbers["max_link_difference"] <= COINCIDENCE_TOL
    numbers["amplitude_series"] = amplitude_series(k, amplitudes, lam, echo=echo,
                                                   known={SIM_AMPLITUDE: res})
    return res, numbers


def _run_numbers(result: ExperimentResult) -> dict[str, float]:
    """The embodiment and tracking numbers every reproduced run reports."""
    s = result.summary
    return {
        "alpha": s["alpha"],
        "beta": _float(s["beta"]),
        "eigenvalue_variation": s["eigenvalue_variation"],
        "max_link_tracking_error": s["max_link_tracking_error"],
        "max_motor_tracking_error": s["max_motor_tracking_error"],
        "max_link_difference": _link_difference(result),
    }


def _link_difference(result: ExperimentResult) -> float:
    """max_t |q1 - q2| [rad] of a two-joint run."""
    return float(np.max(np.abs(result.q[:, 0] - result.q[:, 1])))


def amplitude_series(stiffness: Sequence[float], amplitudes: Sequence[float], lambda0: float,
                     *, echo: Echo | None = None,
                     known: dict[float, ExperimentResult] | None = None) -> dict[str, Any]:
    """Alpha, beta and eigenvalue variation of paper-sim for several amplitude targets.

    A run that fails (divergence, an amplitude never reached) is recorded with its
    reason and left out of the interpolation; exceeded limits are recorded per run.

    Args:
        stiffness: Spring stiffness [Nm/rad].
        amplitudes: Amplitude targets [rad] of the excitation.
        lambda0: The one-mode eigenvalue at this stiffness [1/s^2] (sets the run length).
        echo: Progress printer.
        known: Results already computed for some targets (same experiment), reused.
    """
    rows: list[dict[str, Any]] = []
    known = known or {}
    for a in amplitudes:
        exp = Experiment(robot="paper-sim", sea={"stiffness": list(stiffness)},
                         schedule=DampingSchedule.excite_sustain_stop(amplitude=float(a)),
                         duration=run_length(lambda0, float(a)))
        try:
            r = known[a] if a in known else run_experiment(exp)
        except SeaPinError as exc:
            rows.append({"amplitude": float(a), "alpha": None, "beta": None,
                         "eigenvalue_variation": None, "status": "failed",
                         "limits_exceeded": [], "reason": f"{type(exc).__name__}: {exc}"})
            continue
        s = r.summary
        rows.append({"amplitude": float(a), "alpha": s["alpha"], "beta": _float(s["beta"]),
                     "sustain_amplitude": sustain_amplitude(r),
                     "max_amplitude": s["max_amplitude"],
                     "eigenvalue_variation": s["eigenvalue_variation"],
                     "max_link_tracking_error": s["max_link_tracking_error"],
                     "max_deflection": max(s["limits"]["spring_deflection"]["max"]),
                     "max_motor_torque": max(s["limits"]["motor_torque"]["max"]),
                     **_status(r), "reason": ""})
        if echo:
            echo(f"  amplitude {a:g} rad: alpha = {s['alpha']:.3f}, variation = "
                 f"{100 * s['eigenvalue_variation']:.1f} %, {s['status']}")
    var = [np.nan if r["eigenvalue_variation"] is None else r["eigenvalue_variation"] for r in rows]
    alp = [np.nan if r["alpha"] is None else r["alpha"] for r in rows]
    amp = [r["amplitude"] for r in rows]
    crossing = alpha_crossing(var, alp)
    limit = PAPER["eigenvalue_variation"]
    excess = [r["sustain_amplitude"] / r["amplitude"] - 1.0 for r in rows
              if r.get("sustain_amplitude") is not None]
    return {
        "runs": rows,
        "max_sustain_excess": max(excess) if excess else None,
        "crossing_variation": crossing,
        "crossing_amplitude": interpolate_crossing(amp, alp, 1.0),
        "alpha_at_paper_variation": interpolate_at(var, alp, limit),
        "amplitude_at_paper_variation": interpolate_at(var, amp, limit),
        "first_limit_amplitude": next((r["amplitude"] for r in rows if r["limits_exceeded"]),
                                      None),
    }


# ------------------------------------------------------------------------ Fig. 7
def hardware_study(*, echo: Echo | None = None) -> tuple[ExperimentResult, Any, dict[str, Any]]:
    """Fig. 7: paper-hw with its bundled parameters, excite -> sustain -> stop.

    Returns:
        ``(result, robot, numbers)`` with the tracking errors and, over the sustain
        window, the motor/link amplitude ratio and the phase of theta_i relative to q_i
        (positive = the motor leads) per joint, from a sine fit at f0.
    """
    lam = _lambda0("paper-hw")
    exp = Experiment(robot="paper-hw", duration=run_length(lam, HW_AMPLITUDE))
    robot = exp.load_robot()
    res = run_experiment(exp, robot=robot)
    s = res.summary
    desired = _desired(res)
    w = window_mask(res.t, (float(s["window"][0]), float(s["window"][1])))
    omega = math.sqrt(s["lambda0"])
    fq = fit_oscillation(res.t[w], res.q[w], omega)
    fth = fit_oscillation(res.t[w], res.theta[w], omega)
    fqd = fit_oscillation(res.t[w], desired.q_d[w], omega)
    fthd = fit_oscillation(res.t[w], desired.theta_d[w], omega)
    p = robot.params
    numbers = {
        "stiffness": p.stiffness.tolist(),
        "kp": p.kp.tolist(),
        "kd": np.asarray(p.kd, float).tolist(),
        "kd_is_critical": p.kd_is_critical,
        "motor_inertia": p.motor_inertia.tolist(),
        "lambda0": s["lambda0"],
        "f0_hz": s["f0_hz"],
        "amplitude": HW_AMPLITUDE,
        "sustain_amplitude": sustain_amplitude(res),
        "max_amplitude": s["max_amplitude"],
        "step_growth": step_growth(s["lambda0"], p.dt),
        "duration": exp.duration,
        "phases": s["phases"],
        "window": list(s["window"]),
        **_run_numbers(res),
        "link_amplitude": fq.amplitude.tolist(),
        "motor_amplitude": fth.amplitude.tolist(),
        "amplitude_ratio": (fth.amplitude / fq.amplitude).tolist(),
        "phase_motor_vs_link_deg": np.degrees(wrap_angle(fth.phase - fq.phase)).tolist(),
        "desired_amplitude_ratio": (fthd.amplitude / fqd.amplitude).tolist(),
        "desired_phase_motor_vs_link_deg": np.degrees(wrap_angle(fthd.phase - fqd.phase)).tolist(),
        "motor_loop_margin": s["motor_loop_margin"],
        "limits": {name: {"max": s["limits"][name]["max"], "limit": s["limits"][name]["limit"],
                          "first_time": s["limits"][name]["first_time"]}
                   for name in s["limits"]["exceeded"]},
        **_status(res),
    }
    if echo:
        echo(f"  max |q - q_d| = {s['max_link_tracking_error']:.3g} rad, amplitude ratios "
             f"{np.round(numbers['amplitude_ratio'], 3).tolist()}, phases "
             f"{np.round(numbers['phase_motor_vs_link_deg'], 2).tolist()} deg")
    return res, robot, numbers


# ------------------------------------------------------------------------ report
def _fmt(x: Any, spec: str = ".4g") -> str:
    if x is None:
        return "n/a"
    if isinstance(x, (list, tuple)):
        return "(" + ", ".join(_fmt(v, spec) for v in x) + ")"
    return format(float(x), spec)


def _pct(x: Any) -> str:
    return "n/a" if x is None else f"{100 * float(x):.1f} %"


def _pct_fine(x: Any) -> str:
    return "n/a" if x is None else f"{100 * float(x):.2f} %"


def report_rows(numbers: dict[str, Any]) -> list[tuple[str, str, str, str]]:
    """(quantity, paper, sea_pin, why they differ) rows of the report's table."""
    sw, f6, f7 = numbers["sweep"], numbers["fig6"], numbers["fig7"]
    ser = f6["amplitude_series"]
    best = sw["argmax"]
    return [
        ("optimal stiffness, simulation model (argmax alpha) [Nm/rad]",
         "figure only (Fig. 4)", _fmt((best["k1"], best["k2"]), ".1f"),
         "grid resolution; link-1 length and motor inertia assumed (SPEC §8); see the note "
         "on the argmax below"),
        ("optimal stiffness, hardware setup [Nm/rad]", _fmt(PAPER["hardware_optimum"], ".1f"),
         _fmt(f7["stiffness"], ".1f"), "taken from the paper (not swept here)"),
        ("alpha at the Fig. 6 operating point", _fmt(PAPER["alpha"], ".2f"),
         _fmt(f6["alpha"], ".4f"),
         f"the paper's amplitude is not given; ours is {f6['amplitude']} rad, which gives a "
         "much smaller eigenvalue variation (next rows)"),
        ("beta at the Fig. 6 operating point", _fmt(PAPER["beta"], ".2f"),
         _fmt(f6["beta"], ".4f"), "same operating point as alpha; beta uses K_d = lambda0 "
         "M(q_d(t)) over our window"),
        ("eigenvalue variation at the Fig. 6 operating point", _pct(PAPER["eigenvalue_variation"]),
         _pct(f6["eigenvalue_variation"]), "amplitude target (0.5 rad) and link-1 length "
         "assumed"),
        ("alpha at 58.3 % eigenvalue variation (amplitude series, interpolated)",
         _fmt(PAPER["alpha"], ".2f"), _fmt(ser["alpha_at_paper_variation"], ".4f"),
         "compares at the paper's nonlinearity instead of at an unknown amplitude"),
        ("eigenvalue variation where alpha crosses 1", "just above 58.3 % (\"limit\")",
         _pct(ser["crossing_variation"]), "link-1 length, stiffness optimum and window "
         "definition assumed"),
        ("Spearman correlation of alpha with beta over the sweep", "reciprocal (negative)",
         _fmt(sw["spearman_alpha_beta"], ".4f"), "the paper shows maps only"),
        ("max |q1 - q2|, Fig. 6 run [rad]", "exactly coincident",
         _fmt(f6["max_link_difference"], ".3e"),
         f"the desired motions coincide exactly; the PD is sampled and held at "
         f"{f6['rate_hz'] / 1000:g} kHz (assumed), the feed-forward is continuous"
         + _hold_note(f6, "max_link_difference")),
        ("max link tracking error, Fig. 6 [rad]", "no number",
         _fmt(f6["max_link_tracking_error"], ".3e"),
         "same run; sampled PD, continuous feed-forward" + _hold_note(f6,
                                                                  "max_link_tracking_error")),
        ("max link tracking error, Fig. 7 [rad]", "\"tracks precisely\" (no number)",
         _fmt(f7["max_link_tracking_error"], ".3e"), "1 kHz sampled PD (assumed) with a "
         "continuous feed-forward"),
        ("motor/link amplitude ratio, Fig. 7 (joint 1, joint 2)", "\"different in amplitude\"",
         _fmt(f7["amplitude_ratio"], ".4f"), "motor inertia B and link-1 length assumed"),
        ("phase of theta_i relative to q_i, Fig. 7 [deg] (joint 1, joint 2)",
         "\"slightly phase shifted\"", _fmt(f7["phase_motor_vs_link_deg"], ".4f"),
         "spring damping d = 0.01 Nms/rad and the Coriolis terms of theta_d"),
    ]


def _hold_note(f6: dict[str, Any], key: str) -> str:
    """'; with a held feed-forward: x (average) / y (sample)' for a Fig. 6 quantity."""
    holds = f6.get("holds") or {}
    if not holds:
        return ""
    return "; with a held feed-forward: " + " / ".join(
        f"{_fmt(v[key], '.2e')} ({name})" for name, v in holds.items())


def write_report(out: Path, numbers: dict[str, Any], runtime_s: float | None = None) -> Path:
    """Write ``report.md`` from the numbers of :func:`reproduce`."""
    sw, f6, f7 = numbers["sweep"], numbers["fig6"], numbers["fig7"]
    ser = f6["amplitude_series"]
    growth = math.exp(2.0 * math.pi * abs(XI_EXCITE))
    excess6 = f6["sustain_amplitude"] / f6["amplitude"] - 1.0
    excess7 = f7["sustain_amplitude"] / f7["amplitude"] - 1.0
    gap = _gap(ser["runs"], PAPER["eigenvalue_variation"])
    exceeded = ", ".join(f"{k} max {_fmt(v['max'], '.3g')} > {_fmt(v['limit'], 'g')}"
                         for k, v in f7["limits"].items())
    lines = [
        "# sea_pin reproduction of Petit et al., SYROCO 2012",
        "",
        "Generated by `sea-pin reproduce`" + (" --quick" if numbers["quick"] else "")
        + f" with a {sw['grid']} x {sw['grid']} stiffness grid (engine: {sw['engine']}).",
    ]
    if runtime_s is not None:
        lines += ["", f"Runtime: {runtime_s:.0f} s wall clock (varies from run to run)."]
    lines += [
        "",
        "## Paper vs sea_pin",
        "",
        "| quantity | paper | sea_pin | why they differ |",
        "|---|---|---|---|",
    ]
    lines += [f"| {q} | {p} | {o} | {w} |" for q, p, o, w in report_rows(numbers)]
    lines += [
        "",
        "## Fig. 4-5: stiffness sweep (paper-sim)",
        "",
        f"k1, k2 in {_fmt(sw['k1'], '.0f')} Nm/rad; excite xi = -0.42/sqrt(2) until the desired "
        "amplitude reaches 0.5 rad, 4 sustain periods, stop xi = 0.3, seed direction (1, 1); "
        f"run length {sw['duration']} s. Points: {sw['status_counts']}.",
        "",
        f"* argmax of alpha: k = ({best_k(sw)}) Nm/rad, alpha = {sw['argmax']['alpha']:.4f}, "
        f"beta = {sw['argmax']['beta']:.4f}.",
        f"* alpha spans {_fmt(sw['alpha_range'], '.3f')}, beta spans "
        f"{_fmt(sw['beta_range'], '.3f')}.",
        f"* Spearman correlation of alpha with beta: {_fmt(sw['spearman_alpha_beta'], '.4f')} "
        "(negative: alpha and beta behave reciprocally, as the paper states).",
        f"* {sw['edge_note']}",
        "* Every point is compared at the same amplitude: the trigger compares the target with "
        "the amplitude the oscillation will have after the quarter-period ramp to xi = 0 "
        "(exact for the linear equal-xi generator), so the sustain phase runs at 0.5 rad plus "
        "the small excess of checking the trigger once per 1 kHz sample (at xi = -0.42/sqrt(2) "
        f"the amplitude grows {growth:.2f}x per period). At the argmax it is "
        f"{f6['sustain_amplitude']:.4f} rad ({100 * excess6:+.2f} %; over the amplitude series "
        f"the excess is at most {_pct_fine(ser['max_sustain_excess'])}). The run maximum of the "
        f"desired envelope, {_fmt(sw['max_amplitude_range'], '.3f')} rad over the grid, is "
        "taken during the ramp, where the envelope at the instantaneous xi is not an amplitude "
        "of the motion.",
        f"* The motor-loop margin sqrt(K_P/B)/sqrt(lambda_max) (SPEC §5) falls to "
        f"{sw['min_motor_loop_margin']:.3g} on the grid: with the assumed B = 0.1 kg m^2 the "
        "motor loop is not faster than the second intrinsic mode at the stiff end.",
        "",
        "![alpha and beta](fig4_5_sweep.png)",
        "",
        "## Fig. 6: simulation model at the argmax",
        "",
        f"k = {_fmt(f6['stiffness'], '.1f')} Nm/rad, lambda0 = {f6['lambda0']:.4g} 1/s^2 "
        f"(f0 = {f6['f0_hz']:.4g} Hz), amplitude target {f6['amplitude']} rad, "
        f"xi = -0.42/sqrt(2) while exciting.",
        "",
        f"* alpha = {f6['alpha']:.4f}, beta = {_fmt(f6['beta'], '.4f')}, eigenvalue variation "
        f"{_pct(f6['eigenvalue_variation'])}, status {f6['status']}"
        + (f" (exceeded: {', '.join(f6['limits_exceeded'])})" if f6["limits_exceeded"] else "")
        + ".",
        f"* max |dq| / max |dtheta| = {f6['max_velocity_ratio']:.4f} (paper: link velocities "
        "slightly larger than motor velocities).",
        f"* Links: the desired motions differ by {f6['max_desired_link_difference']:.1e} rad "
        f"(e = (1, 1)); the simulated ones by {f6['max_link_difference']:.3e} rad "
        f"(tolerance {COINCIDENCE_TOL:g} rad: {'met' if f6['links_coincide'] else 'NOT met'}). "
        f"The PD is sampled and held at {f6['rate_hz'] / 1000:g} kHz; the feed-forward "
        f"B ddtheta_d + tau_v is applied as a continuous signal ({f6['feedforward']!r}). Max "
        f"|q - q_d| = {f6['max_link_tracking_error']:.3e} rad, max |theta - theta_d| = "
        f"{f6['max_motor_tracking_error']:.3e} rad.",
        *([("* Side note, held feed-forward at the same rate: "
            + "; ".join(f"{name!r}: max |q1 - q2| = {v['max_link_difference']:.2e} rad, max "
                        f"|q - q_d| = {v['max_link_tracking_error']:.2e} rad, alpha = "
                        f"{v['alpha']:.4f}" for name, v in f6["holds"].items())
            + ". Holding the feed-forward over a sample makes the links differ by far more "
            "than the tolerance; alpha hardly changes.")] if f6.get("holds") else []),
        f"* Sustain amplitude {f6['sustain_amplitude']:.4f} rad for a target of "
        f"{f6['amplitude']} rad ({100 * excess6:+.2f} %; the envelope grows "
        f"{100 * (f6['step_growth'] - 1):.2f} % per sample while exciting). Motor-loop margin "
        f"{f6['motor_loop_margin']:.3g}"
        + (" (< 1: the singular-perturbation assumption of §4.2 does not hold with the "
           "assumed B; the PD still tracks theta_d to the error above)"
           if f6["motor_loop_margin"] < 1 else "") + ".",
        "",
        "![Fig. 6 analogue](fig6_simulation.png)",
        "",
        "### Amplitude series",
        "",
        "| target amplitude [rad] | sustain amplitude [rad] | alpha | beta | eigenvalue "
        "variation | status | limits exceeded |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in ser["runs"]:
        lines.append(
            f"| {r['amplitude']:g} | {_fmt(r.get('sustain_amplitude'), '.4f')} | "
            f"{_fmt(r['alpha'], '.4f')} | {_fmt(r['beta'], '.4f')} | "
            f"{_pct(r['eigenvalue_variation'])} | {r['status']} | "
            f"{', '.join(r['limits_exceeded']) or r['reason'] or '-'} |")
    lines += [
        "",
        f"* alpha crosses 1 at an eigenvalue variation of {_pct(ser['crossing_variation'])} "
        f"(target amplitude {_fmt(ser['crossing_amplitude'], '.3f')} rad); the paper calls 58.3 % the "
        "practical limit beyond which alpha < 1.",
        f"* At 58.3 % variation (target amplitude "
        f"{_fmt(ser['amplitude_at_paper_variation'], '.3f')} rad) alpha = "
        f"{_fmt(ser['alpha_at_paper_variation'], '.4f')} (paper: 1.50)"
        + (f"; interpolated across the gap {_pct(gap[0])} ... {_pct(gap[1])} of the series"
           if gap else "") + ".",
        "* The sustain amplitude equals the target: the largest excess over the series is "
        f"{_pct_fine(ser['max_sustain_excess'])} (the trigger is checked once per sample), so "
        "the eigenvalue variation and alpha are smooth functions of the target.",
        f"* First amplitude with an exceeded limit: {_fmt(ser['first_limit_amplitude'], 'g')} rad "
        f"(paper-sim limits are generous assumptions: deflection "
        f"{_fmt(max(f6['deflection_limit']), 'g')} rad, motor torque "
        f"{_fmt(max(f6['torque_limit']), 'g')} Nm; the simulation keeps running and reports "
        "them).",
        "",
        "![alpha vs eigenvalue variation](fig6_amplitude_series.png)",
        "",
        "## Fig. 7: hardware setup",
        "",
        f"k = {_fmt(f7['stiffness'], '.1f')} Nm/rad, K_P = diag{_fmt(f7['kp'], '.0f')}, "
        f"K_D = diag{_fmt(f7['kd'], '.4g')} (critically damped), B = "
        f"{_fmt(f7['motor_inertia'], 'g')} kg m^2, lambda0 = {f7['lambda0']:.4g} 1/s^2 "
        f"(f0 = {f7['f0_hz']:.4g} Hz), amplitude target {f7['amplitude']} rad.",
        "",
        f"* max |q - q_d| = {f7['max_link_tracking_error']:.3e} rad, max |theta - theta_d| = "
        f"{f7['max_motor_tracking_error']:.3e} rad, max |q1 - q2| = "
        f"{f7['max_link_difference']:.3e} rad.",
        f"* Over the sustain window {_fmt(f7['window'], '.4f')} s (sine fit at f0): link "
        f"amplitudes {_fmt(f7['link_amplitude'], '.4f')} rad, motor amplitudes "
        f"{_fmt(f7['motor_amplitude'], '.4f')} rad, ratio {_fmt(f7['amplitude_ratio'], '.4f')}; "
        f"phase of theta_i relative to q_i {_fmt(f7['phase_motor_vs_link_deg'], '.4f')} deg "
        f"(desired: ratio {_fmt(f7['desired_amplitude_ratio'], '.4f')}, phase "
        f"{_fmt(f7['desired_phase_motor_vs_link_deg'], '.4f')} deg).",
        f"* Sustain amplitude {f7['sustain_amplitude']:.4f} rad for a target of "
        f"{f7['amplitude']} rad ({100 * excess7:+.2f} %): at f0 = {f7['f0_hz']:.3g} Hz the "
        f"envelope grows {100 * (f7['step_growth'] - 1):.2f} % per 1 kHz sample while exciting, "
        "the trigger is checked once per sample, and the predicted post-ramp amplitude it "
        "checks is a linear function of the state that grows unevenly within a period, so the "
        "excess can exceed one sample's envelope growth.",
        "* Why the motors differ from the links: theta_d = q_d + K^-1 tau_d with tau_d = "
        "-lambda0 M(q_d) (q_d - q*) + c in the sustain phase, so theta_i / q_i = 1 - lambda0 "
        "(M e)_i / (k_i (1 + j omega0 d_i / k_i)). Joint 1's spring nearly embodies the mode "
        "(lambda0 (M e)_1 / k_1 close to 1), so its motor moves little and the small residual "
        "takes its phase from the spring damping term j omega0 d_1 / k_1; joint 2's motor moves "
        "about half as far as its link, slightly ahead of it.",
        f"* alpha = {f7['alpha']:.4f}, beta = {_fmt(f7['beta'], '.4f')}, status {f7['status']}"
        + (f" (exceeded: {exceeded})" if exceeded else "") + ".",
        f"* Animation: {f7['animation'] or 'not written'}"
        + (f" ({f7['animation_error']})" if f7.get("animation_error") else "") + ".",
        "",
        "![Fig. 7 analogue](fig7_hardware.png)",
        "",
        "## Why our numbers differ from the paper's (SPEC §8 assumptions)",
        "",
        "* **Link-1 length** (2 CoM_1 = 0.332 m / 0.084 m, assumed): it sets the coupling term "
        "m2 l1 c2 cos q2 of M(q), hence how fast lambda_1(q) varies with the amplitude and where "
        "alpha crosses 1, and the off-diagonal of K_d that diagonal springs cannot embody.",
        "* **Motor inertia B** (0.1 / 0.005 kg m^2, assumed): theta_d = q_d + K^-1 tau_d does "
        "not depend on B, so alpha and beta hardly do; B sets the motor-loop margin "
        f"(Fig. 6: {f6['motor_loop_margin']:.3g}, Fig. 7: {f7['motor_loop_margin']:.3g}) and with "
        "it the tracking errors and the motor torque.",
        "* **Control rate** (1 kHz, assumed): the PD is sampled and held at this rate and the "
        "feed-forward is interpolated from samples at this rate; the simulated links coincide "
        f"to {f6['max_link_difference']:.1e} rad (Fig. 6) and {f7['max_link_difference']:.1e} "
        "rad (Fig. 7), not exactly.",
        "* **Amplitude target** (0.5 rad sim, 0.15 rad hardware, assumed): the paper gives no "
        "amplitude for Fig. 6 and 7. alpha falls with amplitude, so we also compare at the "
        "paper's eigenvalue variation via the amplitude series.",
        "* **Window definition**: the paper integrates over 'an oscillation period' at an "
        "arbitrary t1; we use the whole periods of the sustain phase after its quarter-period "
        "xi ramp, where the desired motion is a pure oscillation.",
        "* **Feed-forward** (assumed): B theta_dd + tau_v is known in advance from the "
        "generator, so we apply it as a continuous signal (quadratic interpolation of the "
        "samples at the integrator's stage times) while the PD stays sampled. Holding it per "
        "sample instead ('average': trapezoid mean; 'sample': plain zero-order hold) raises the "
        "tracking errors and the link difference by orders of magnitude (Fig. 6 side note), "
        "not alpha or beta.",
        "* The paper's hardware optimum k1 = 7.0 Nm/rad lies outside Table 1's stated range "
        "(2.4 ... 6.5); we use it as published.",
    ]
    problems = numbers.get("problems") or []
    if problems:
        lines += ["", "## Problems", ""] + [f"* {p}" for p in problems]
    text = "\n".join(lines) + "\n"
    path = out / "report.md"
    atomic_write(path, lambda f: f.write(text.encode()))
    return path


def _gap(runs: list[dict[str, Any]], x0: float) -> tuple[float, float] | None:
    """The variations of the two runs bracketing x0 if they are more than 20 points apart."""
    var = sorted(r["eigenvalue_variation"] for r in runs if r["eigenvalue_variation"] is not None)
    for a, b in zip(var, var[1:], strict=False):
        if a <= x0 <= b and b - a > 0.2:
            return a, b
    return None


def best_k(sw: dict[str, Any]) -> str:
    """'k1, k2' of the sweep argmax, formatted."""
    return f"{sw['argmax']['k1']:.1f}, {sw['argmax']['k2']:.1f}"


# -------------------------------------------------------------------- driver
def reproduce(out_dir: str | Path, *, grid: int = 8, quick: bool = False,
              engine: str | None = None, echo: Echo | None = None) -> dict[str, Any]:
    """Run the three studies, write figures, ``reproduce.json`` and ``report.md``.

    Args:
        out_dir: Output folder (created).
        grid: Points per stiffness axis of the sweep.
        quick: Shorter amplitude series (for tests and smoke runs).
        engine: Sweep engine, "batch" or "reference" (default: :func:`sweep_engine`).
        echo: Progress printer (e.g. ``print``); ``None`` is silent.

    Returns:
        The numbers written to ``reproduce.json`` (``problems`` lists failures of optional
        parts such as the animation).
    """
    from ..views import plotting

    start = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    say = echo or (lambda _msg: None)
    problems: list[str] = []

    def lap(study: str, t0: float) -> float:
        now = time.perf_counter()
        say(f"  ({study}: {now - t0:.1f} s)")
        return now

    t0 = start
    say(f"Fig. 4-5: {grid} x {grid} stiffness sweep on paper-sim")
    sweep, sw = sweep_study(grid, engine=engine)
    sweep.save(out / "sweep")
    plotting.save_figure(plotting.sweep_maps(sweep), out / "fig4_5_sweep.png")
    say(f"  argmax k = ({best_k(sw)}), alpha = {sw['argmax']['alpha']:.3f}, "
        f"Spearman = {sw['spearman_alpha_beta']:.3f}")

    t0 = lap("sweep", t0)
    say("Fig. 6: paper-sim at the argmax and the amplitude series")
    k_best = (sw["argmax"]["k1"], sw["argmax"]["k2"])
    res6, f6 = simulation_study(k_best, amplitudes=QUICK_AMPLITUDES if quick else AMPLITUDES,
                                echo=say)
    plotting.save_figure(plotting.simulation_panels(res6), out / "fig6_simulation.png")
    ser = f6["amplitude_series"]
    rows = [r for r in ser["runs"] if r["alpha"] is not None]
    plotting.save_figure(plotting.alpha_vs_variation(
        [r["eigenvalue_variation"] for r in rows], [r["alpha"] for r in rows],
        amplitudes=[r["sustain_amplitude"] for r in rows], crossing=ser["crossing_variation"]),
        out / "fig6_amplitude_series.png")
    if ser["crossing_variation"] is None:
        problems.append("the amplitude series does not cross alpha = 1; extend AMPLITUDES")
    if not f6["links_coincide"]:
        problems.append(f"Fig. 6 links differ by {f6['max_link_difference']:.3g} rad "
                        f"(tolerance {COINCIDENCE_TOL:g} rad)")
    say(f"  alpha = {f6['alpha']:.3f}, crossing at {_pct(ser['crossing_variation'])}")

    t0 = lap("Fig. 6", t0)
    say("Fig. 7: paper-hw excite -> sustain -> stop")
    res7, robot7, f7 = hardware_study(echo=say)
    plotting.save_figure(plotting.hardware_panels(res7), out / "fig7_hardware.png")
    f7["animation"] = None
    f7["animation_error"] = None
    try:
        from ..views.meshcat import export_result_html

        page = export_result_html(res7, robot7, out / "fig7_animation.html", fps=30)
        f7["animation"] = Path(page).name
    except Exception as exc:  # any failure of the viewer is reported, not fatal to the studies
        f7["animation_error"] = f"{type(exc).__name__}: {exc}"
        problems.append(f"Fig. 7 animation failed: {f7['animation_error']}")

    lap("Fig. 7", t0)
    numbers = {"quick": bool(quick), "paper": {k: list(v) if isinstance(v, tuple) else v
                                              for k, v in PAPER.items()},
               "sweep": sw, "fig6": f6, "fig7": f7, "problems": problems}
    text = json.dumps(numbers, indent=2, allow_nan=False, default=_plain)
    atomic_write(out / "reproduce.json", lambda f: f.write(text.encode()))
    runtime = time.perf_counter() - start
    write_report(out, numbers, runtime)
    say(f"wrote {out / 'report.md'} and {out / 'reproduce.json'} in {runtime:.0f} s")
    for p in problems:
        say(f"problem: {p}")
    return numbers


def _plain(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"not JSON serialisable: {type(obj)}")


