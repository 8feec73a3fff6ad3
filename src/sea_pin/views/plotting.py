"""Matplotlib figures of the paper's studies (Fig. 4-7 analogues).

Every function returns a :class:`matplotlib.figure.Figure` built without ``pyplot``,
so nothing here needs a display or touches global backend state; :func:`save_figure`
writes PNG through the Agg canvas. ``import sea_pin`` does not import this module.
In a notebook with ``%matplotlib inline`` a returned figure shows when it is the
value of a cell (or through ``display(fig)``).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import ArrayLike

from .._io import atomic_write
from .._validation import finite_or_none
from ..errors import ConfigurationError, DimensionError

if TYPE_CHECKING:
    from ..engine.results import RunResult
    from ..studies.sweep import SweepResult

#: Resolution of saved figures [dots per inch]: modest, the PNGs go into reports.
DPI = 110

#: A limit is marked on a time-series plot when the motion reaches this share of it [-].
NEAR_LIMIT = 0.25

#: The paper's practical limit of the eigenvalue variation (§5.2).
PAPER_VARIATION_LIMIT = 0.583


def _figure(rows: int, cols: int, size: tuple[float, float], **kwargs: Any) -> tuple[Figure, Any]:
    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, squeeze=False, **kwargs)
    return fig, axes


def _shade_phases(ax: Any, result: RunResult) -> None:
    """Shade the sustain phase and the evaluation window on a time axis."""
    spans = result.summary.get("phases") or []
    for name, start, end in spans:
        if name == "sustain":
            ax.axvspan(start, end, color="0.92", zorder=0)
    window = result.summary.get("window")
    if window:
        for x in window:
            ax.axvline(x, color="0.6", lw=0.6, ls=":")


def _need_desired(result: RunResult, what: str) -> Any:
    if result.desired is None:
        raise ConfigurationError(
            f"{what} needs a controlled run with a desired trajectory; this result is passive "
            "(run it with passive=False)"
        )
    return result.desired


def save_figure(fig: Figure, path: str | Path, dpi: int = DPI) -> Path:
    """Write ``fig`` as PNG (or any format matplotlib infers from the suffix).

    Args:
        fig: The figure.
        path: Output file; its folder must exist.
        dpi: Resolution [dots per inch].

    Returns:
        The path written (atomically: a failure leaves no half-written file).
    """
    path = Path(path)
    fmt = path.suffix.lstrip(".").lower() or "png"
    return atomic_write(path, lambda f: fig.savefig(f, dpi=dpi, format=fmt))


def _finish_time_axes(axes: Any, result: RunResult, ylabels: Sequence[str]) -> None:
    """Label the stacked time-series axes (time on the last), shade the phases, add legends and grids."""
    for ax, label in zip(axes, ylabels, strict=True):
        ax.set_ylabel(label)
        _shade_phases(ax, result)
        ax.legend(loc="upper left", fontsize=7, ncols=4)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time [s]")


def simulation_panels(result: RunResult, *, title: str | None = None) -> Figure:
    """Fig. 6 analogue: link vs motor positions and velocities, xi(t) and lambda_1(q(t)).

    Args:
        result: A controlled run (e.g. paper-sim at the sweep's argmax).
        title: Figure title; default quotes alpha, beta and the eigenvalue variation.

    Returns:
        Figure with four stacked axes (positions [rad], velocities [rad/s], xi [-],
        lambda_1 [1/s^2]) sharing the time axis [s].
    """
    desired = _need_desired(result, "simulation_panels")
    fig, axes = _figure(4, 1, (8.0, 9.0), sharex=True)
    ax_q, ax_v, ax_xi, ax_lam = axes[:, 0]
    t = result.t
    n = result.q.shape[1]
    for i in range(n):
        color = f"C{i}"
        ax_q.plot(t, result.q[:, i], color=color, lw=1.2, label=f"$q_{i + 1}$")
        ax_q.plot(t, result.theta[:, i], color=color, lw=1.0, ls="--", label=rf"$\theta_{i + 1}$")
        ax_v.plot(t, result.dq[:, i], color=color, lw=1.2, label=rf"$\dot q_{i + 1}$")
        ax_v.plot(t, result.dtheta[:, i], color=color, lw=1.0, ls="--",
                  label=rf"$\dot\theta_{i + 1}$")
        ax_xi.plot(t, desired.xi[:, i], color=color, lw=1.2, label=rf"$\xi_{i + 1}$")
    lam0 = float(result.summary["lambda0"])
    ax_lam.plot(t, result.lambda1, color="C2", lw=1.2, label=r"$\lambda_1(K, M(q(t)))$")
    ax_lam.axhline(lam0, color="k", lw=0.8, ls="--", label=r"$\lambda_0$")
    _finish_time_axes(axes[:, 0], result,
                      ("position [rad]", "velocity [rad/s]", r"$\xi$ [-]", r"$\lambda_1$ [1/s$^2$]"))
    s = result.summary
    fig.suptitle(title or (
        rf"$\alpha$ = {s['alpha']:.3f}, $\beta$ = {float(s['beta']):.3f}, "
        f"eigenvalue variation = {100 * s['eigenvalue_variation']:.1f} %"
    ))
    return fig


def hardware_panels(result: RunResult, *, title: str | None = None) -> Figure:
    """Fig. 7 analogue: desired vs simulated link and motor trajectories and tracking errors.

    Args:
        result: A controlled run (e.g. paper-hw with its bundled parameters).
        title: Figure title; default quotes the maximum tracking errors.

    Returns:
        Figure with four stacked axes: link positions q_d, q [rad]; motor positions
        theta_d, theta [rad]; link errors q - q_d [rad]; motor errors theta - theta_d [rad].
    """
    desired = _need_desired(result, "hardware_panels")
    fig, axes = _figure(4, 1, (8.0, 9.0), sharex=True)
    ax_q, ax_th, ax_eq, ax_eth = axes[:, 0]
    t = result.t
    for i in range(result.q.shape[1]):
        color = f"C{i}"
        ax_q.plot(t, desired.q_d[:, i], color=color, lw=2.5, alpha=0.35,
                  label=f"$q_{{d,{i + 1}}}$")
        ax_q.plot(t, result.q[:, i], color=color, lw=1.0, ls="--", label=f"$q_{i + 1}$")
        ax_th.plot(t, desired.theta_d[:, i], color=color, lw=2.5, alpha=0.35,
                   label=rf"$\theta_{{d,{i + 1}}}$")
        ax_th.plot(t, result.theta[:, i], color=color, lw=1.0, ls="--",
                   label=rf"$\theta_{i + 1}$")
        ax_eq.plot(t, result.q[:, i] - desired.q_d[:, i], color=color, lw=1.0,
                   label=f"$q_{i + 1} - q_{{d,{i + 1}}}$")
        ax_eth.plot(t, result.theta[:, i] - desired.theta_d[:, i], color=color, lw=1.0,
                    label=rf"$\theta_{i + 1} - \theta_{{d,{i + 1}}}$")
    _finish_time_axes(axes[:, 0], result,
                      ("link [rad]", "motor [rad]", "link error [rad]", "motor error [rad]"))
    s = result.summary
    fig.suptitle(title or (
        f"max |q - q_d| = {s['max_link_tracking_error']:.2e} rad, "
        rf"max |$\theta - \theta_d$| = {s['max_motor_tracking_error']:.2e} rad"
    ))
    return fig


def _limit(result: RunResult, name: str) -> list[float | None]:
    """The per-joint limit ``name`` of a run (``None`` where a joint has none)."""
    check = next((c for c in result.limits if c.name == name), None)
    if check is None:
        return [None] * result.q.shape[1]
    return [finite_or_none(x) for x in check.limit]


def run_panels(result: RunResult, *, title: str | None = None) -> Figure:
    """Overview of any run: positions, velocities, spring deflection and motor torque.

    Works for every law (the desired link positions q_d are drawn when the law has them) and
    marks the spring-deflection and motor-torque limits of SPEC §6 that the motion comes near
    (reaches :data:`NEAR_LIMIT` of them; dotted lines).

    Args:
        result: A run that kept its time series.
        title: Figure title; default names the robot, the law, the status, alpha and beta.

    Returns:
        Figure with four stacked axes sharing the time axis [s]: link q (solid), motor theta
        (dashed) and desired q_d (faint) positions [rad]; velocities [rad/s]; spring deflection
        theta - q [rad]; motor torque tau_m [Nm].
    """
    fig, axes = _figure(4, 1, (8.0, 9.0), sharex=True)
    ax_q, ax_v, ax_d, ax_tau = axes[:, 0]
    t = result.t
    desired = result.desired
    deflection_limit = _limit(result, "spring_deflection")
    torque_limit = _limit(result, "motor_torque")
    for i in range(result.q.shape[1]):
        color = f"C{i}"
        if desired is not None:
            ax_q.plot(t, desired.q_d[:, i], color=color, lw=2.5, alpha=0.3, label=f"$q_{{d,{i + 1}}}$")
        ax_q.plot(t, result.q[:, i], color=color, lw=1.2, label=f"$q_{i + 1}$")
        ax_q.plot(t, result.theta[:, i], color=color, lw=1.0, ls="--", label=rf"$\theta_{i + 1}$")
        ax_v.plot(t, result.dq[:, i], color=color, lw=1.2, label=rf"$\dot q_{i + 1}$")
        ax_v.plot(t, result.dtheta[:, i], color=color, lw=1.0, ls="--", label=rf"$\dot\theta_{i + 1}$")
        ax_d.plot(t, result.theta[:, i] - result.q[:, i], color=color, lw=1.0,
                  label=rf"$\theta_{i + 1} - q_{i + 1}$")
        ax_tau.plot(t, result.tau_m[:, i], color=color, lw=1.0, label=rf"$\tau_{{m,{i + 1}}}$")
        for ax, limit, x in ((ax_d, deflection_limit[i], result.theta[:, i] - result.q[:, i]),
                             (ax_tau, torque_limit[i], result.tau_m[:, i])):
            # a limit far beyond the motion would squash it: mark the limits it comes near
            if limit is not None and np.max(np.abs(x)) >= NEAR_LIMIT * limit:
                ax.axhline(limit, color=color, lw=0.8, ls=":")
                ax.axhline(-limit, color=color, lw=0.8, ls=":")
    _finish_time_axes(axes[:, 0], result,
                      ("position [rad]", "velocity [rad/s]", "deflection [rad]", "motor torque [Nm]"))

    def num(x: float | None) -> str:
        return "n/a" if x is None else f"{x:.3f}"

    fig.suptitle(title or (f"{result.robot}, {result.law} law: {result.status}, "
                           rf"$\alpha$ = {num(result.alpha)}, $\beta$ = {num(result.beta)}"))
    return fig


def heat_map(
    k1: ArrayLike,
    k2: ArrayLike,
    values: ArrayLike,
    *,
    label: str,
    mark: tuple[float, float] | None = None,
    ax: Any = None,
) -> Figure:
    """A stiffness map value(k1, k2) (Fig. 4-5 analogue).

    Args:
        k1: Stiffness grid of joint 1 [Nm/rad], shape (n1,) (rows of ``values``).
        k2: Stiffness grid of joint 2 [Nm/rad], shape (n2,) (columns of ``values``).
        values: The map, shape (n1, n2); NaN cells (failed runs) are left blank.
        label: Colour-bar label.
        mark: (k1, k2) to mark with a cross (e.g. the argmax of alpha).
        ax: Draw into this axes instead of a new figure.

    Returns:
        The figure holding the map (k1 on the vertical axis, k2 on the horizontal one).

    Raises:
        DimensionError: If ``values`` is not (len(k1), len(k2)).
    """
    k1 = np.asarray(k1, float)
    k2 = np.asarray(k2, float)
    z = np.asarray(values, float)
    if z.shape != (k1.size, k2.size):
        raise DimensionError(
            f"map has shape {z.shape}, expected (len(k1), len(k2)) = ({k1.size}, {k2.size})"
        )
    if ax is None:
        fig, axes = _figure(1, 1, (5.0, 4.2))
        ax = axes[0, 0]
    else:
        fig = ax.figure
    mesh = ax.pcolormesh(k2, k1, np.ma.masked_invalid(z), shading="nearest", cmap="viridis")
    fig.colorbar(mesh, ax=ax, label=label)
    if mark is not None:
        ax.plot(mark[1], mark[0], marker="x", color="r", ms=12, mew=2.5, ls="none",
                label=f"argmax ({mark[0]:.0f}, {mark[1]:.0f})")
        ax.legend(loc="lower right", fontsize=8)
    ax.set_xlabel(r"$k_2$ [Nm/rad]")
    ax.set_ylabel(r"$k_1$ [Nm/rad]")
    ax.set_title(label)
    return fig


def sweep_maps(sweep: Any) -> Figure:
    """Maps of alpha and beta from a stiffness sweep side by side, argmax of alpha marked.

    Args:
        sweep: A sweep result with ``k1``, ``k2``, ``alpha``, ``beta`` and ``argmax()``
            (e.g. :class:`sea_pin.studies.sweep.SweepResult`).

    Returns:
        Figure with two axes: motion embodiment alpha (Fig. 4) and stiffness embodiment
        beta (Fig. 5); no mark when no point reached its evaluation window.
    """
    try:
        best = sweep.argmax()
    except ConfigurationError:
        best = None
    fig, axes = _figure(1, 2, (10.0, 4.2))
    mark = None if best is None else (float(best["k1"]), float(best["k2"]))
    heat_map(sweep.k1, sweep.k2, sweep.alpha, label=r"motion embodiment $\alpha$", mark=mark,
             ax=axes[0, 0])
    heat_map(sweep.k1, sweep.k2, sweep.beta, label=r"stiffness embodiment $\beta$", mark=mark,
             ax=axes[0, 1])
    return fig


def save_sweep_maps(sweep: SweepResult, folder: str | Path) -> list[Path]:
    """Write ``alpha.png`` and ``beta.png``: one map each, invalid points blank, argmax of alpha marked.

    Args:
        sweep: The sweep.
        folder: An existing folder (``sea-pin sweep --out``).

    Returns:
        The two files.
    """
    try:
        best = sweep.argmax()
        mark: tuple[float, float] | None = (best["k1"], best["k2"])
    except ConfigurationError:
        mark = None
    out = []
    labels = {"alpha": "motion embodiment alpha (eq. 24)", "beta": "stiffness embodiment beta (eq. 23)"}
    for key, label in labels.items():
        values = np.where(sweep.valid, sweep.array(key), np.nan)
        fig = heat_map(sweep.k1, sweep.k2, values, label=label, mark=mark)
        out.append(save_figure(fig, Path(folder) / f"{key}.png"))
    return out


def alpha_vs_variation(
    eigenvalue_variation: Sequence[float] | ArrayLike,
    alpha: Sequence[float] | ArrayLike,
    *,
    amplitudes: Sequence[float] | ArrayLike | None = None,
    crossing: float | None = None,
    paper_limit: float | None = PAPER_VARIATION_LIMIT,
) -> Figure:
    """Motion embodiment against eigenvalue variation over an amplitude series (§5.2).

    Args:
        eigenvalue_variation: max_t |lambda_1 - lambda0| / lambda0 of each run [-].
        alpha: Motion embodiment of each run [-].
        amplitudes: Amplitudes [rad] to annotate the points with (e.g. the reached ones).
        crossing: Eigenvalue variation at which alpha crosses 1 (marked).
        paper_limit: The paper's 58.3 % limit (marked; ``None`` to omit).

    Returns:
        Figure with one axes: alpha [-] against eigenvalue variation [%].

    Raises:
        DimensionError: If the two series differ in length.
    """
    x = 100.0 * np.asarray(eigenvalue_variation, float)
    y = np.asarray(alpha, float)
    if x.shape != y.shape or x.ndim != 1:
        raise DimensionError(
            f"eigenvalue_variation {x.shape} and alpha {y.shape} must be equal-length 1-D series"
        )
    fig, axes = _figure(1, 1, (6.0, 4.2))
    ax = axes[0, 0]
    order = np.argsort(x)
    ax.plot(x[order], y[order], "o-", color="C0", label=r"$\alpha$ (amplitude series)")
    if amplitudes is not None:
        for xi, yi, a in zip(x, y, np.asarray(amplitudes, float), strict=True):
            ax.annotate(f"{a:.3g} rad", (xi, yi), textcoords="offset points", xytext=(4, 4),
                        fontsize=7)
    ax.axhline(1.0, color="k", lw=0.8, ls="--", label=r"$\alpha = 1$")
    if crossing is not None:
        ax.axvline(100.0 * crossing, color="C3", lw=1.2,
                   label=f"crossing {100 * crossing:.1f} %")
    if paper_limit is not None:
        ax.axvline(100.0 * paper_limit, color="0.5", lw=1.2, ls=":",
                   label=f"paper limit {100 * paper_limit:.1f} %")
    ax.set_xlabel("eigenvalue variation [%]")
    ax.set_ylabel(r"motion embodiment $\alpha$ [-]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig
