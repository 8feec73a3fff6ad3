"""Figures and the report of a law comparison (:mod:`sea_pin.studies.compare`).

Each figure function returns a :class:`matplotlib.figure.Figure` built without ``pyplot`` (no
display, no backend change); :func:`save_comparison_figures` writes them as PNG,
:func:`comparison_report` is the Markdown report and :func:`write_comparison` writes the whole
``sea-pin compare`` output (the data through :func:`sea_pin.io.save_comparison`, the report
and the figures).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .._io import atomic_write_text
from ..dynamics.oscillator import linear_period
from ..dynamics.shaping import shape_robot
from ..io import save_comparison
from ..laws.threshold import mode_direction
from ..studies.compare import Comparison, period_amplitudes
from .plotting import save_figure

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
    c = comparison
    w = mode_direction(shape_robot(c.robot))
    laws = c.laws
    fig, axes = _figure(1, len(laws), (4.2 * len(laws), 3.4), sharey=True)
    for k, (name, lr) in enumerate(c.runs.items()):
        ax = axes[0, k]
        period0 = linear_period(lr.results[0].lambda0)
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


# --------------------------------------------------------------------------- the report
def comparison_report(comparison: Comparison, figures: Sequence[str] = ()) -> str:
    """``report.md``: the nominal table, the model-error table (draws), NNM distances, the figures."""
    c = comparison
    rate = c.robot.params.rate_hz
    lines = [
        f"# Excitation laws on {c.robot.name}", "",
        f"Target amplitude {c.amplitude:g} rad (the largest joint excursion from q* at the turning "
        f"points), {c.duration:g} s runs, {c.substeps} RK4 substeps per 1/{rate:g} s sample, "
        f"sustain {c.sustain_periods:g} periods. Energy per period 2π/√λ0 over the evaluation "
        "window; rigid: the same link motion on the rigid robot (RNEA + B q̈); β along the measured "
        "link motion.", "",
        "| law | status | time to target [s] | amplitude error | cycle-to-cycle change | α | β "
        "| positive work / cycle, elastic [J] | rigid [J] | copper loss / cycle, elastic [J] "
        "| rigid [J] | peak torque, elastic [Nm] | rigid [Nm] |",
        "|" + "---|" * 13]
    for name, lr in c.runs.items():
        m = lr.nominal
        e = m["energy"] or {"elastic": {}, "rigid": {}}
        el, ri = e["elastic"], e["rigid"]
        cells = [name, m["status"], _fmt(m["time_to_target"], ".3g"), _fmt(m["amplitude_error"], "+.3%"),
                 _fmt(m["amplitude_change"], ".1e"), _fmt(m["alpha"], ".3f"),
                 _fmt(m["beta_measured"], ".3f"),
                 _fmt(el.get("positive_work_per_cycle")), _fmt(ri.get("positive_work_per_cycle")),
                 _fmt(el.get("copper_loss_per_cycle")), _fmt(ri.get("copper_loss_per_cycle")),
                 _fmt(el.get("peak_torque"), ".3g"), _fmt(ri.get("peak_torque"), ".3g")]
        lines.append("| " + " | ".join(cells) + " |")
    for name, lr in c.runs.items():
        if lr.nominal["status"] not in ("ok", "limit"):
            lines += ["", f"{name}: {lr.nominal['reason']}"]
    if c.plant_error is not None:
        n = len(c.draw_errors)
        lines += ["", f"## Model error: {c.plant_error}", "",
                  "The law uses the nominal model; mean ± std [min, max] over the draws.", "",
                  "| law | bounded | reached the window | amplitude error | α "
                  "| positive work / cycle, elastic [J] |", "|---|---|---|---|---|---|"]
        for name, lr in c.runs.items():
            s = lr.spread()
            work = s["energy"]["elastic.positive_work_per_cycle"]
            cells = [name, f"{s['bounded']}/{n}", f"{s['ok']}/{n}", _spread(s["amplitude_error"], "+.3%"),
                     _spread(s["alpha"], ".3f"), _spread(work, ".4g")]
            lines.append("| " + " | ".join(cells) + " |")
    if c.nnm:
        lines += ["", "## Distance from the nonlinear normal mode of the same energy", "",
                  "| law | energy [J] | period error | distance / amplitude |", "|---|---|---|---|"]
        for name, d in c.nnm.items():
            if "error" in d:
                lines.append(f"| {name} | {d['error']} | – | – |")
            else:
                lines.append(f"| {name} | {d['energy']:.4g} | {d['period_error']:+.2e} "
                             f"| {d['distance']:.2e} |")
    for fig in figures:
        lines += ["", f"![{fig}]({fig})"]
    return "\n".join(lines) + "\n"

def _fmt(x: Any, spec: str = ".4g") -> str:
    return "–" if x is None or (isinstance(x, float) and not np.isfinite(x)) else format(x, spec)


def _spread(st: dict[str, float] | None, spec: str) -> str:
    if st is None:
        return "–"
    return f"{st['mean']:{spec}} ± {st['std']:{spec.lstrip('+')}} [{st['min']:{spec}}, {st['max']:{spec}}]"


def write_comparison(comparison: Comparison, folder: str | Path) -> list[Path]:
    """Write a comparison's data (:func:`sea_pin.io.save_comparison`), ``report.md`` and figures.

    Args:
        comparison: The result of :func:`~sea_pin.studies.compare.compare_laws`.
        folder: An existing folder (the CLI gives the temporary one of its atomic output).

    Returns:
        The files written.
    """
    out = Path(folder)
    data = save_comparison(comparison, out)
    names = save_comparison_figures(comparison, out)
    report = atomic_write_text(out / "report.md", comparison_report(comparison, names))
    return [*data, report, *(out / n for n in names)]
