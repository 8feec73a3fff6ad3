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
4. **Beyond the paper** (:func:`nnm_study`, SPEC §10): the paper's linear one-mode generator
   against motion on the robot's nonlinear normal mode (:class:`~sea_pin.laws.nnm.NnmLaw`) at
   the same amplitudes, on ``paper-sim`` at the sweep's argmax and on ``paper-hw``: alpha,
   beta, motor energy and peak motor torque, and the NNM law where the linear method's alpha
   has fallen to 1.

Every number goes to ``DIR/reproduce.json`` and beside the paper's in ``DIR/report.md``.
All runs are deterministic; only the wall-clock runtime line of the report varies.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validation import FloatArray, finite_or_none
from ..dynamics.nnm import HeldMotorSystem, nnm_family
from ..dynamics.oscillator import linear_period
from ..dynamics.robots import robot_defaults
from ..dynamics.schedule import DampingSchedule
from ..dynamics.shaping import shape_robot
from ..engine.loop import simulate
from ..engine.metrics import window_mask
from ..engine.results import STATUSES, RunResult
from ..errors import ConfigurationError, ParameterError, SeaPinError, describe
from ..laws.base import DesiredTrajectory
from ..laws.nnm import (
    DEFAULT_EXCITE_PERIODS,
    DEFAULT_SUSTAIN_PERIODS,
    LAW_SETTINGS,
    NnmLaw,
    linear_energy,
    with_energy,
)
from .experiment import Experiment, run_experiment
from .sweep import SweepResult, run_sweep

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
SIM_AMPLITUDE = robot_defaults("paper-sim").amplitude_or()

#: Amplitude target [rad] of the Fig. 7 run (Experiment default of paper-hw).
HW_AMPLITUDE = robot_defaults("paper-hw").amplitude_or()

#: Feed-forward holds the Fig. 6 operating point is rerun with (side note to the default
#: continuous feed-forward, see :class:`sea_pin.studies.experiment.Experiment`).
HOLDS = ("average", "sample")

#: Tolerance [rad] on max |q1 - q2| of the Fig. 6 operating point (1 kHz, continuous feed-forward).
COINCIDENCE_TOL = 1e-6

#: Orbits of the NNM family at which the linear and the NNM law are compared (full, --quick).
NNM_ORBITS = 6
QUICK_NNM_ORBITS = 2

#: The --quick comparison on paper-sim goes this factor past the linear method's crossing
#: amplitude instead of to :data:`NNM_MAX_AMPLITUDE` (the large orbits cost the most).
QUICK_CROSSING_MARGIN = 1.1

#: Amplitude [rad] up to which the comparison goes (by the linear estimate of its energy, so
#: the family's last orbit comes out near it): paper-sim past the linear method's alpha = 1
#: crossing (~1.7 rad), paper-hw past its 0.35 rad deflection limit.
NNM_MAX_AMPLITUDE = {"paper-sim": 2.1, "paper-hw": 0.6}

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
    period = linear_period(lambda0)
    t_excite = math.log(max(amplitude * w / epsilon, math.e)) / (abs(xi_excite) * w)
    return round(t_excite + (sustain_periods + 1.0 + tail_periods) * period, 3)


def _lambda0(robot_name: str, stiffness: Sequence[float] | None = None) -> float:
    sea = {} if stiffness is None else {"stiffness": [float(k) for k in stiffness]}
    return shape_robot(Experiment(robot=robot_name, sea=sea).load_robot()).lambda0


def fmt(x: Any, spec: str = ".4g") -> str:
    """A number or a tuple of numbers formatted with ``spec``; "n/a" for None."""
    if x is None:
        return "n/a"
    if isinstance(x, list | tuple):
        return "(" + ", ".join(fmt(v, spec) for v in x) + ")"
    return format(float(x), spec)


def _desired(result: RunResult) -> DesiredTrajectory:
    if result.desired is None:
        raise ConfigurationError("the study needs a controlled run with a desired trajectory")
    return result.desired


def sustain_amplitude(result: RunResult) -> float:
    """Desired oscillation amplitude [rad] over the evaluation window (the sustain phase).

    The maximum of the desired envelope over the whole run (``summary["max_amplitude"]``)
    is taken during the quarter-period ramp to xi = 0, where the envelope at the
    instantaneous xi is not an amplitude of the motion; in the sustain phase (xi = 0) the
    envelope is the invariant of the oscillation.
    """
    if result.sustain_amplitude is None:
        raise ConfigurationError(f"the run never reached its evaluation window: {result.reason}")
    return float(result.sustain_amplitude)


def step_growth(lambda0: float, dt: float, xi: float = XI_EXCITE) -> float:
    """Growth factor exp(-xi sqrt(lambda0) dt) of the excitation over one sample (eq. 21)."""
    return math.exp(-xi * math.sqrt(lambda0) * dt)


def _status(result: RunResult) -> dict[str, Any]:
    s = result.summary
    return {"status": s["status"], "limits_exceeded": list(s["limits"]["exceeded"])}


# ---------------------------------------------------------------------- Fig. 4-5
def stiffness_grid(points: int) -> FloatArray:
    """The sweep axis: ``points`` stiffnesses spanning Table 1's [100, 800] Nm/rad."""
    if int(points) != points or points < 2:
        raise ParameterError(f"grid={points!r} must be an integer >= 2 (points per axis)")
    return np.linspace(STIFFNESS_RANGE[0], STIFFNESS_RANGE[1], int(points))


def sweep_study(grid: int = 8) -> tuple[SweepResult, dict[str, Any]]:
    """Fig. 4-5: alpha and beta of paper-sim over a grid x grid stiffness sweep.

    Every point uses the Experiment defaults: xi = -0.42/sqrt(2) until the desired
    amplitude reaches 0.5 rad, 4 sustain periods, xi = 0.3, seed direction (1, 1). The
    run length is set by the softest corner (the slowest excitation).

    Returns:
        ``(SweepResult, numbers)``.
    """
    k = stiffness_grid(grid)
    lam_min = _lambda0("paper-sim", (k[0], k[0]))
    # the stop phase does not enter alpha or beta: one period of it is enough
    base = Experiment(robot="paper-sim", duration=run_length(lam_min, SIM_AMPLITUDE,
                                                             tail_periods=1.0))
    sweep = run_sweep(base, k, k, progress=False)
    best = sweep.argmax()
    n1, n2 = sweep.alpha.shape
    i, j = best["i"], best["j"]
    numbers = {
        "grid": int(grid),
        "k1": sweep.k1.tolist(),
        "k2": sweep.k2.tolist(),
        "duration": base.duration,
        "argmax": best,
        "argmax_on_corner": bool(i in (0, n1 - 1) and j in (0, n2 - 1)),
        "argmax_on_edge": bool(i in (0, n1 - 1) or j in (0, n2 - 1)),
        "spearman_alpha_beta": finite_or_none(sweep.spearman()),
        "alpha_range": [finite_or_none(np.nanmin(sweep.alpha)), finite_or_none(np.nanmax(sweep.alpha))],
        "beta_range": [finite_or_none(np.nanmin(sweep.beta)), finite_or_none(np.nanmax(sweep.beta))],
        "status_counts": {s: int(np.sum(sweep.status == s)) for s in STATUSES},
        "alpha": np.round(sweep.alpha, 12).tolist(),
        "beta": np.round(sweep.beta, 12).tolist(),
        "max_amplitude_range": [finite_or_none(np.nanmin(sweep.array("max_amplitude"))),
                                finite_or_none(np.nanmax(sweep.array("max_amplitude")))],
        "min_motor_loop_margin": finite_or_none(np.nanmin(sweep.array("motor_loop_margin"))),
    }
    numbers["edge_note"] = _edge_note(sweep, best)
    return sweep, numbers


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
                f"{fmt(row_best.tolist(), '.3f')} for k1 = {fmt(sweep.k1.tolist(), '.0f')}: "
                "a ridge of high alpha runs at a roughly constant ratio k1/k2 (diagonal springs "
                "approximating K_d = lambda0 M(q*), whose off-diagonal they cannot supply), and "
                "along it alpha peaks inside the range.")
    trend = []
    if i == n1 - 1 and np.all(np.diff(row_best) > 0):
        trend.append("the best alpha at fixed k1 rises monotonically with k1 "
                     f"({fmt(row_best.tolist(), '.3f')})")
    if i == 0 and np.all(np.diff(row_best) < 0):
        trend.append("the best alpha at fixed k1 falls monotonically with k1 "
                     f"({fmt(row_best.tolist(), '.3f')})")
    if j == 0 and np.all(np.diff(col_best) < 0):
        trend.append("the best alpha at fixed k2 falls monotonically with k2 "
                     f"({fmt(col_best.tolist(), '.3f')})")
    if j == n2 - 1 and np.all(np.diff(col_best) > 0):
        trend.append("the best alpha at fixed k2 rises monotonically with k2 "
                     f"({fmt(col_best.tolist(), '.3f')})")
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
) -> tuple[RunResult, dict[str, Any]]:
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


def _run_numbers(result: RunResult) -> dict[str, float]:
    """The embodiment and tracking numbers every reproduced run reports."""
    s = result.summary
    return {
        "alpha": s["alpha"],
        "beta": finite_or_none(s["beta"]),
        "eigenvalue_variation": s["eigenvalue_variation"],
        "max_link_tracking_error": s["max_link_tracking_error"],
        "max_motor_tracking_error": s["max_motor_tracking_error"],
        "max_link_difference": _link_difference(result),
    }


def _link_difference(result: RunResult) -> float:
    """max_t |q1 - q2| [rad] of a two-joint run."""
    return float(np.max(np.abs(result.q[:, 0] - result.q[:, 1])))


def amplitude_series(stiffness: Sequence[float], amplitudes: Sequence[float], lambda0: float,
                     *, echo: Echo | None = None,
                     known: dict[float, RunResult] | None = None) -> dict[str, Any]:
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
            if r.alpha is None:
                raise ConfigurationError(r.reason or "the motors did not move in the window")
        except SeaPinError as exc:
            rows.append({"amplitude": float(a), "alpha": None, "beta": None,
                         "eigenvalue_variation": None, "status": "failed",
                         "limits_exceeded": [], "reason": describe(exc)})
            continue
        s = r.summary
        rows.append({"amplitude": float(a), "alpha": s["alpha"], "beta": finite_or_none(s["beta"]),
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
def hardware_study(*, echo: Echo | None = None) -> tuple[RunResult, Any, dict[str, Any]]:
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




# ------------------------------------------------------------- beyond the paper: NNM
def run_energy(result: RunResult, period: float) -> dict[str, float | None]:
    """Motor energy over a run's evaluation window per cycle of ``period`` [s], elastic and rigid.

    The engine's :class:`~sea_pin.dynamics.energy.EnergyReport` counts cycles of the law's own
    period (:meth:`~sea_pin.laws.base.Controller.cycle_period`: the target orbit's for the NNM
    law, the linear period 2 pi / sqrt(lambda0) for the paper's); this rescales its per-cycle
    numbers to cycles of ``period`` (a factor 1 when that is the law's).

    Returns:
        Work, copper loss and electrical energy per cycle [J], peak torque [Nm] and power [W]
        of the elastic robot, the rigid baseline's positive work, copper loss and peak torque,
        and the cycles in the window; ``None`` entries for a run without a window.
    """
    keys = ("cycles", "positive_work_per_cycle", "net_work_per_cycle", "copper_loss_per_cycle",
            "electrical_energy_per_cycle", "peak_torque", "peak_power", "rigid_positive_work_per_cycle",
            "rigid_copper_loss_per_cycle", "rigid_peak_torque")
    e, m = result.energy, result.metrics
    if e is None or m is None:
        return dict.fromkeys(keys)
    cycles = (m.window[1] - m.window[0]) / period
    scale = e.cycles / cycles
    el, rg = e.elastic, e.rigid
    return {"cycles": cycles, "positive_work_per_cycle": el.positive_work_per_cycle * scale,
            "net_work_per_cycle": el.net_work_per_cycle * scale,
            "copper_loss_per_cycle": el.copper_loss_per_cycle * scale,
            "electrical_energy_per_cycle": el.electrical_energy_per_cycle * scale,
            "peak_torque": el.peak_torque, "peak_power": el.peak_power,
            "rigid_positive_work_per_cycle": rg.positive_work_per_cycle * scale,
            "rigid_copper_loss_per_cycle": rg.copper_loss_per_cycle * scale,
            "rigid_peak_torque": rg.peak_torque}


def _law_numbers(result: RunResult, period: float) -> dict[str, Any]:
    """The comparison's numbers of one run (either law)."""
    s = result.summary
    return {"alpha": s["alpha"], "beta": finite_or_none(s["beta"]),
            "eigenvalue_variation": s["eigenvalue_variation"],
            "sustain_amplitude": s["sustain_amplitude"],
            "max_link_tracking_error": s["max_link_tracking_error"],
            "max_motor_tracking_error": s["max_motor_tracking_error"],
            "max_deflection": max(s["limits"]["spring_deflection"]["max"]),
            "max_motor_torque": max(s["limits"]["motor_torque"]["max"]),
            "period": period, **run_energy(result, period), **_status(result), "reason": s["reason"]}


def _harmonic(fourier: FloatArray, k: int) -> dict[str, Any]:
    """Cosine coefficient k of an orbit: its largest size over the joints [rad] and that joint."""
    c = np.abs(np.asarray(fourier))
    if not 0 <= k < len(c):
        return {"k": int(k), "joint": None, "amplitude": 0.0}
    return {"k": int(k), "joint": int(np.argmax(c[k])), "amplitude": float(np.max(c[k]))}


def nnm_study(robot_name: str, stiffness: Sequence[float] | None = None, *, orbits: int = NNM_ORBITS,
              max_amplitude: float | None = None, crossing_amplitude: float | None = None,
              echo: Echo | None = None) -> dict[str, Any]:
    """The paper's linear generator against motion on the NNM, at the same amplitudes (SPEC §10).

    The NNM family of the first mode (motors held at theta*) is continued to ``orbits`` energies
    equally spaced in sqrt(E), up to the linear estimate of the energy at ``max_amplitude``, or
    until it ends (a fold at an internal resonance, a limit). At each orbit's amplitude the
    paper's law (the Experiment default schedule with that amplitude target) and the NNM law
    (:class:`~sea_pin.laws.nnm.NnmLaw` on that orbit: 5 periods of excitation, 4 sustained) run
    on the same robot; with ``crossing_amplitude`` (where the linear method's alpha crosses 1)
    the family gets one more orbit at the linear estimate of its energy, and both laws also run
    at the orbit of that amplitude (:func:`~sea_pin.laws.nnm.orbit_with_amplitude`), if the
    family reaches it. Both laws are evaluated over whole periods of their sustain phase.

    Args:
        robot_name: Bundled robot.
        stiffness: Spring stiffness [Nm/rad] (default: the robot's).
        orbits: Orbits compared.
        max_amplitude: Amplitude [rad] the last orbit is sized by (default
            :data:`NNM_MAX_AMPLITUDE`).
        crossing_amplitude: Amplitude [rad] of the extra NNM run, or ``None``.
        echo: Progress printer.

    Returns:
        JSON-ready numbers: the family (energies, amplitudes, periods, stability, branch points),
        ``runs`` (one row per orbit: ``paper`` and ``nnm`` numbers of :func:`run_energy` and the
        embodiment, tracking and limit numbers), ``crossing`` (a row, or ``None``) and
        ``crossing_note`` (why there is no crossing row, when the family ends before it).
    """
    sea = {} if stiffness is None else {"stiffness": [float(k) for k in stiffness]}
    base = Experiment(robot=robot_name, sea=sea)
    robot = base.load_robot()
    lam = shape_robot(robot).lambda0
    t_lin = linear_period(lam)
    top = NNM_MAX_AMPLITUDE[robot_name] if max_amplitude is None else float(max_amplitude)
    system = HeldMotorSystem(robot.model, robot.params.stiffness, robot.q_star, np.full(robot.n, np.inf),
                             name=robot.name)
    # the continuation may end early (a fold at an internal resonance): compare where it got to
    nodes = linear_energy(system, top) * (np.arange(1, orbits + 1) / orbits) ** 2
    energies = (nodes if crossing_amplitude is None
                else with_energy(nodes, linear_energy(system, crossing_amplitude)))
    family = nnm_family(system, energies=energies, settings=LAW_SETTINGS)
    periods = DEFAULT_EXCITE_PERIODS + DEFAULT_SUSTAIN_PERIODS + 1.0
    lam_modes = system.linear_modes()[0]
    omega2 = float(np.sqrt(lam_modes[1])) if len(lam_modes) > 1 else None
    longest = float(np.max(family.period))

    def compare(amplitude: float, energy: float | None, period: float | None) -> dict[str, Any]:
        law = (NnmLaw(energy=energy, family=family) if energy is not None
               else NnmLaw(amplitude, family=family))
        nnm = simulate(robot, law, round(periods * (period or longest), 3))
        if nnm.error is not None:
            raise nnm.error
        orbit = law.target(0)
        schedule = DampingSchedule.excite_sustain_stop(amplitude=orbit.amplitude)
        # the stop phase is not evaluated: one period of it (as in the sweep)
        length = run_length(lam, orbit.amplitude, tail_periods=1.0)
        paper = run_experiment(base.replace(schedule=schedule, duration=length), robot=robot)
        row: dict[str, Any] = {
            "amplitude": orbit.amplitude, "energy": orbit.energy, "period": orbit.period,
            "period_ratio": orbit.period / t_lin, "stable": orbit.stable,
            # the harmonic nearest to the second linear mode (internal resonance k omega ~ omega_2)
            "resonant_harmonic": (None if omega2 is None else
                                  _harmonic(orbit.fourier, max(2, round(omega2 / orbit.omega)))),
            # the NNM law's alpha per joint for a sinusoidal orbit, K_i / (D_i omega) (None: D_i = 0)
            "alpha_estimate": [None if d == 0 else float(k / (d * orbit.omega))
                               for k, d in zip(robot.params.stiffness, robot.params.damping, strict=True)],
            "paper": _law_numbers(paper, t_lin), "nnm": _law_numbers(nnm, orbit.period)}
        if echo:
            echo(f"  {robot_name} {row['amplitude']:.3f} rad: alpha paper "
                 f"{fmt(row['paper']['alpha'], '.3f')}, NNM {fmt(row['nnm']['alpha'], '.3f')}")
        return row

    # the comparison's orbits; the one at the linear estimate of the crossing only brackets it
    rows = [compare(o.amplitude, o.energy, o.period) for o in family.orbits[1:]
            if np.any(np.abs(nodes - o.energy) <= 1e-9 * o.energy)]
    crossing, beyond = None, None
    if crossing_amplitude is not None:
        if float(crossing_amplitude) <= float(family.amplitude[-1]):
            crossing = compare(float(crossing_amplitude), None, None)
        else:
            beyond = (f"the linear method's alpha = 1 amplitude {float(crossing_amplitude):.4g} rad is "
                      f"beyond the family, which ends at {float(family.amplitude[-1]):.4g} rad "
                      f"({family.stop_message})")
    return {
        "robot": robot_name,
        "stiffness": robot.params.stiffness.tolist(),
        "damping": robot.params.damping.tolist(),
        "lambda0": lam,
        "linear_period": t_lin,
        "mode_frequency_ratio": None if omega2 is None else omega2 / float(np.sqrt(lam_modes[0])),
        "deflection_limit": np.asarray(robot.params.deflection_limit, float).tolist(),
        "torque_limit": np.asarray(robot.params.torque_limit, float).tolist(),
        "family": {"energy": family.energy.tolist(), "amplitude": family.amplitude.tolist(),
                   "period": family.period.tolist(), "stable": family.stable.tolist(),
                   "branch_points": [list(b) for b in family.branch_points],
                   "stop_reason": family.stop_reason, "stop_message": family.stop_message,
                   "harmonics": [len(o.fourier) for o in family.orbits]},
        "runs": rows,
        "crossing": crossing,
        "crossing_amplitude": None if crossing_amplitude is None else float(crossing_amplitude),
        "crossing_note": beyond,
        "nnm_alpha_above_paper": all(r["nnm"]["alpha"] is not None and r["paper"]["alpha"] is not None
                                     and r["nnm"]["alpha"] > r["paper"]["alpha"] for r in rows),
    }
