"""Figures of a law comparison (:mod:`sea_pin.studies.compare`).

Each function returns a :class:`matplotlib.figure.Figure` built without ``pyplot`` (no display,
no backend change); :func:`save_comparison_figures` writes them as PNG.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .plotting import save_figure

if TYPE_CHECKING:
    from ..studies.compare import Comparison

#: Files written by :func:`save_comparison_figures` (the spread only with draws).
FIGURES = ("amplitude.png", "energy.png", "spread.png")


def _figure(rows: int, cols: int, size: tuple[float, float], **kwargs: Any) -> tuple[Figure, Any]:
    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.subplots(rows, cols, squeeze=False, **kwargs)


def amplitude_envelopes(comparison: Comparison) -> Figure:
    """The amplitude of every period against time, one axes per law.

    The nominal plant in colour, the plant-error draws in grey, the target dashed and the
    nominal run's evaluation window shaded.

    Returns:
        Figure with one row of axes: period amplitude [rad] against time [s].
    """
    from ..dynamics.shaping import shape_robot
    from ..laws.threshold import mode_direction
    from ..studies.compare import period_amplitudes

    c = comparison
    w = mode_direction(shape_robot(c.robot))
    laws = c.laws
    fig, axes = _figure(1, len(laws), (4.2 * len(laws), 3.4), sharey=True)
    for k, (name, lr) in enumerate(c.runs.items()):
        ax = axes[0, k]
        period0 = 2.0 * np.pi / np.sqrt(lr.results[0].lambda0)
        for i, r in reversed(list(enumerate(lr.results))):
            tr = r.trajectory
            if tr is None:
                continue
            t, a = period_amplitudes(tr.t, tr.q, tr.dq, c.robot.q_star, w, 0.25 * period0)
            if i == 0:
                ax.plot(t, a, color=f"C{k}", lw=1.6, marker=".", ms=3, label=f"{name} (nominal)", zorder=3)
            else:
                ax.plot(t, a, color="0.6", lw=0.7, alpha=0.7, label="plant-error draws" if i == 1 else None)
        window = lr.nominal["window"]
        if window:
            ax.axvspan(window[0], window[1], color="0.92", zorder=0, label="evaluation window")
        ax.axhline(c.amplitude, color="k", ls="--", lw=0.8, label=f"target {c.amplitude:g} rad")
        ax.set_title(name)
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    axes[0, 0].set_ylabel("period amplitude max |q - q*| [rad]")
    fig.suptitle(f"{c.robot.name}: amplitude envelope per law")
    return fig


def energy_per_cycle(comparison: Comparison) -> Figure:
    """Motor energy per cycle of each law's nominal run, elastic robot against rigid robot.

    Returns:
        Figure with three axes of paired bars: positive mechanical work, copper loss and
        electrical energy per period [J].
    """
    c = comparison
    keys = (("positive_work_per_cycle", "positive work"), ("copper_loss_per_cycle", "copper loss"),
            ("electrical_energy_per_cycle", "electrical energy"))
    fig, axes = _figure(1, len(keys), (4.0 * len(keys), 3.4))
    x = np.arange(len(c.laws))
    for ax, (key, label) in zip(axes[0], keys, strict=True):
        for off, block, color in ((-0.2, "elastic", "C0"), (0.2, "rigid", "C3")):
            vals = [np.nan if (lr.nominal["energy"] or {}).get(block) is None
                    else lr.nominal["energy"][block][key] for lr in c.runs.values()]
            ax.bar(x + off, vals, width=0.4, color=color, label=f"{block} robot")
        ax.set_xticks(x, list(c.laws))
        ax.set_title(f"{label} per cycle [J]")
        ax.grid(alpha=0.3, axis="y")
    axes[0, -1].legend(fontsize=8, loc="lower right")
    fig.suptitle(f"{c.robot.name}: motor energy per cycle over the evaluation window")
    return fig


def monte_carlo_spread(comparison: Comparison) -> Figure:
    """Each law under model error: amplitude error against positive work per cycle, one dot per draw.

    Unbounded runs are crosses; the nominal run is a star.

    Returns:
        Figure with one axes: elastic positive work per cycle [J] against the sustain
        amplitude error [%].
    """
    c = comparison
    fig, axes = _figure(1, 1, (6.0, 4.2))
    ax = axes[0, 0]
    for k, (name, lr) in enumerate(c.runs.items()):
        err = 100.0 * lr.values("amplitude_error")
        work = lr.values("positive_work_per_cycle", "elastic")
        bounded = np.array([bool(m["bounded"]) for m in lr.draws])
        ax.scatter(err[bounded], work[bounded], color=f"C{k}", s=18, alpha=0.8,
                   label=f"{name} ({bounded.sum()}/{len(bounded)} bounded)")
        if (~bounded).any():
            ax.scatter(err[~bounded], work[~bounded], color=f"C{k}", marker="x", s=30)
        m = lr.nominal
        if m["amplitude_error"] is not None and m["energy"] is not None:
            ax.scatter([100.0 * m["amplitude_error"]], [m["energy"]["elastic"]["positive_work_per_cycle"]],
                       color=f"C{k}", marker="*", s=140, edgecolor="k", zorder=3)
    ax.axvline(0.0, color="k", lw=0.8, ls="--")
    ax.set_xlabel("sustain amplitude error [%]")
    ax.set_ylabel("positive work per cycle, elastic [J]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"{c.robot.name} under model error (star: nominal)\n{c.plant_error}", fontsize=10)
    return fig


def save_comparison_figures(comparison: Comparison, folder: str | Path) -> list[str]:
    """Write :data:`FIGURES` into ``folder`` (the spread only with plant-error draws); their names."""
    out = Path(folder)
    figures = [("amplitude.png", amplitude_envelopes), ("energy.png", energy_per_cycle)]
    if comparison.draw_errors:
        figures.append(("spread.png", monte_carlo_spread))
    for name, make in figures:
        save_figure(make(comparison), out / name)
    return [name for name, _ in figures]
