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

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validation import FloatArray
from ..dynamics.schedule import DampingSchedule
from ..dynamics.shaping import shape_robot
from ..engine.metrics import window_mask
from ..engine.results import STATUSES, RunResult
from ..errors import ConfigurationError, ParameterError, SeaPinError
from ..laws.tracking import DesiredTrajectory
from .experiment import DEFAULT_AMPLITUDE, Experiment, run_experiment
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


def fmt(x: Any, spec: str = ".4g") -> str:
    """A number or a tuple of numbers formatted with ``spec``; "n/a" for None."""
    if x is None:
        return "n/a"
    if isinstance(x, list | tuple):
        return "(" + ", ".join(fmt(v, spec) for v in x) + ")"
    return format(float(x), spec)


def _float(x: Any) -> float | None:
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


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
        "spearman_alpha_beta": _float(sweep.spearman()),
        "alpha_range": [_float(np.nanmin(sweep.alpha)), _float(np.nanmax(sweep.alpha))],
        "beta_range": [_float(np.nanmin(sweep.beta)), _float(np.nanmax(sweep.beta))],
        "status_counts": {s: int(np.sum(sweep.status == s)) for s in STATUSES},
        "alpha": np.round(sweep.alpha, 12).tolist(),
        "beta": np.round(sweep.beta, 12).tolist(),
        "max_amplitude_range": [_float(np.nanmin(sweep.array("max_amplitude"))),
                                _float(np.nanmax(sweep.array("max_amplitude")))],
        "min_motor_loop_margin": _float(np.nanmin(sweep.array("motor_loop_margin"))),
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
        "beta": _float(s["beta"]),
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


