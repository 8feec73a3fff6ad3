"""Views of a nonlinear-normal-mode family (SPEC §10): backbone, generator curve, orbits, meshcat.

The figures are :class:`matplotlib.figure.Figure` objects built without ``pyplot`` (no
backend is touched; save them with :func:`sea_pin.views.plotting.save_figure`, which goes
through the Agg canvas). :func:`export_family_html` draws the robot swinging along orbits
of increasing energy, with the motors as a ghost held at theta* and the turning-point curve
as a line of end-effector positions, on one standalone page. ``import sea_pin`` loads none
of this, and the meshcat part is imported only when a page is written.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.figure import Figure

from .._validation import FloatArray
from ..dynamics.nnm import NnmFamily
from ..errors import ConfigurationError, DimensionError, ParameterError
from .plotting import _figure, save_figure

if TYPE_CHECKING:
    import meshcat

    from ..dynamics.model import SeaRobot

__all__ = [
    "TURNING_COLOR",
    "backbone_figure",
    "export_family_html",
    "family_motion",
    "generator_figure",
    "law_comparison_figure",
    "orbit_shapes_figure",
    "pick_orbits",
    "save_family_figures",
]

#: RGB of the turning-point curve in the meshcat view (magenta: apart from links and ghost).
TURNING_COLOR = (0.8, 0.1, 0.7)


def _need_orbits(family: NnmFamily) -> None:
    if not family.orbits:
        raise ConfigurationError(
            f"the family of mode {family.mode} holds no orbit (stop reason: {family.stop_reason}); "
            "nothing to draw")


def pick_orbits(family: NnmFamily, count: int) -> list[int]:
    """Indices of up to ``count`` orbits spread evenly over the family, first and last included."""
    _need_orbits(family)
    if int(count) != count or count < 1:
        raise ParameterError(f"count={count!r} must be a positive integer")
    return sorted({int(round(x)) for x in np.linspace(0, len(family.orbits) - 1, int(count))})


def _energy_colors(family: NnmFamily, indices: Sequence[int]) -> list[Any]:
    from matplotlib import colormaps

    E = family.energy
    span = max(float(E[-1] - E[0]), 1e-300)
    return [colormaps["viridis"](0.9 * (E[i] - E[0]) / span) for i in indices]


def backbone_figure(family: NnmFamily) -> Figure:
    """The backbone: frequency [Hz] against energy [J], the linear frequency as a line.

    Stable orbits are filled markers, unstable ones open; branch points are shaded over the
    energy bracket in which they were detected.
    """
    _need_orbits(family)
    fig, axes = _figure(1, 1, (6.0, 4.2))
    ax = axes[0, 0]
    E, f, stable = family.energy, family.frequency, family.stable
    ax.plot(E, f, "-", color="C0", lw=1.2)
    ax.plot(E[stable], f[stable], "o", color="C0", ms=5, label="stable orbit")
    if not np.all(stable):
        ax.plot(E[~stable], f[~stable], "o", mfc="white", color="C3", ms=5, label="unstable orbit")
    ax.axhline(family.linear_frequency, color="k", lw=0.8, ls="--",
               label=f"linear mode {family.mode}: {family.linear_frequency:.4g} Hz")
    for k, (lo, hi) in enumerate(family.branch_points):
        ax.axvspan(lo, hi, color="C1", alpha=0.3, label="branch point" if k == 0 else None)
    ax.set_xlabel("energy above the rest configuration [J]")
    ax.set_ylabel("frequency [Hz]")
    ax.set_title(f"{family.system.name}: NNM of mode {family.mode} (stop: {family.stop_reason})", fontsize=10)
    ax.ticklabel_format(axis="y", useOffset=False)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def _main_joints(family: NnmFamily) -> tuple[int, int]:
    """The two joints with the largest turning-point excursions (joints 0 and 1 for n = 2)."""
    dev = np.max(np.abs(np.concatenate([family.q_turning, family.q_opposite]) - family.system.q_star), axis=0)
    i, j = sorted(int(k) for k in np.argsort(dev)[::-1][:2])
    return i, j


def generator_figure(family: NnmFamily, orbits: int = 6) -> Figure:
    """The generator curve: the turning points of the family in joint space.

    Left (two or more joints): the plane of the two joints that move most (q1, q2 for a
    two-joint robot), with the turning points q(T/2) .. q* .. q(0) of every orbit joined into
    one curve and the paths of up to ``orbits`` orbits. Right: every joint's turning points
    against energy (the only panel for one joint).
    """
    _need_orbits(family)
    system = family.system
    fig, axes = _figure(1, 2 if system.n >= 2 else 1, (10.5 if system.n >= 2 else 5.5, 4.4))
    if system.n >= 2:
        i, j = _main_joints(family)
        ax = axes[0, 0]
        picked = pick_orbits(family, orbits)
        for k, color in zip(picked, _energy_colors(family, picked), strict=True):
            o = family.orbits[k]
            ax.plot(o.q[:, i], o.q[:, j], color=color, lw=0.8, label=f"{o.energy:.3g} J")
        curve = np.concatenate([family.q_opposite[::-1], system.q_star[None], family.q_turning])
        ax.plot(curve[:, i], curve[:, j], "k.-", lw=1.4, ms=4, label="turning points")
        ax.plot(*system.q_star[[i, j]], "k+", ms=12, mew=2, label="q*")
        ax.set_xlabel(f"$q_{{{i + 1}}}$ ({system.joint_names[i]}) [rad]")
        ax.set_ylabel(f"$q_{{{j + 1}}}$ ({system.joint_names[j]}) [rad]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    ax_e = axes[0, -1]
    E = family.energy
    for k in range(system.n):
        ax_e.plot(E, family.q_turning[:, k], "-", color=f"C{k}", label=f"$q_{{{k + 1}}}(0)$")
        ax_e.plot(E, family.q_opposite[:, k], "--", color=f"C{k}", label=f"$q_{{{k + 1}}}(T/2)$")
    ax_e.set_xlabel("energy [J]")
    ax_e.set_ylabel("turning points [rad]")
    ax_e.grid(alpha=0.3)
    ax_e.legend(fontsize=7, ncols=2)
    fig.suptitle(f"{system.name}: generator curve of mode {family.mode}", fontsize=10)
    return fig


def orbit_shapes_figure(family: NnmFamily, orbits: int = 6) -> Figure:
    """q_i(t) - q*_i over one period (t / T) of up to ``orbits`` orbits, one axes per joint."""
    _need_orbits(family)
    n = family.system.n
    cols = min(n, 3)
    rows = -(-n // cols)
    fig, axes = _figure(rows, cols, (3.6 * cols, 2.8 * rows), sharex=True)
    picked = pick_orbits(family, orbits)
    colors = _energy_colors(family, picked)
    for k in range(n):
        ax = axes[k // cols, k % cols]
        for idx, color in zip(picked, colors, strict=True):
            o = family.orbits[idx]
            ax.plot(o.t / o.period, o.q[:, k] - family.system.q_star[k], color=color, lw=1.0,
                    label=f"{o.energy:.3g} J, {o.frequency:.4g} Hz")
        ax.set_title(family.system.joint_names[k], fontsize=9)
        ax.set_ylabel(rf"$q_{{{k + 1}}} - q^*_{{{k + 1}}}$ [rad]")
        ax.grid(alpha=0.3)
    for k in range(n, rows * cols):
        axes[k // cols, k % cols].set_visible(False)
    for c in range(cols):
        axes[rows - 1, c].set_xlabel("t / T [-]")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"{family.system.name}: orbits of mode {family.mode}", fontsize=10)
    return fig


def law_comparison_figure(studies: dict[str, dict[str, Any]]) -> Figure:
    """The paper's linear generator against the NNM law, per robot, against the amplitude.

    Rows: motion embodiment alpha (alpha = 1 dashed; the NNM run where the linear method
    crosses 1 starred), stiffness embodiment beta, positive motor work per cycle (the rigid
    robot on the same link motion dotted) and peak motor torque in the evaluation window (the
    torque limit dashed); the spring-deflection limit is a vertical line. One column per robot.

    Args:
        studies: Robot name -> the numbers of :func:`sea_pin.studies.reproduce.nnm_study`.

    Raises:
        ConfigurationError: No study, or a study without runs.
    """
    if not studies or any(not st.get("runs") for st in studies.values()):
        raise ConfigurationError("law_comparison_figure needs at least one study with runs (nnm_study)")
    fig, axes = _figure(4, len(studies), (5.2 * len(studies), 11.0), sharex="col")
    laws = (("paper", "C0", "o", "paper (linear one-mode)"), ("nnm", "C3", "s", "NNM law"))
    for col, (name, st) in enumerate(studies.items()):
        runs = sorted(st["runs"], key=lambda r: r["amplitude"])
        amp = np.array([r["amplitude"] for r in runs])

        def series(law: str, key: str, rows: list[dict[str, Any]] = runs) -> FloatArray:
            return np.array([np.nan if r[law][key] is None else r[law][key] for r in rows], float)

        for law, color, marker, label in laws:
            axes[0, col].plot(amp, series(law, "alpha"), marker + "-", color=color, label=label)
            axes[1, col].plot(amp, series(law, "beta"), marker + "-", color=color, label=label)
            axes[2, col].plot(amp, series(law, "positive_work_per_cycle"), marker + "-", color=color,
                              label=f"{label}, SEA")
            axes[2, col].plot(amp, series(law, "rigid_positive_work_per_cycle"), ":", color=color,
                              label=f"{label}, rigid robot")
            axes[3, col].plot(amp, series(law, "peak_torque"), marker + "-", color=color, label=label)
        cross = st.get("crossing")
        if cross is not None and cross["nnm"]["alpha"] is not None:
            axes[0, col].plot([cross["amplitude"]], [cross["nnm"]["alpha"]], "*", color="C3", ms=12,
                              label=f"NNM where linear alpha = 1 ({cross['amplitude']:.3g} rad)")
        axes[0, col].axhline(1.0, color="k", lw=0.8, ls="--")
        axes[3, col].axhline(max(st["torque_limit"]), color="0.4", lw=0.8, ls="--", label="torque limit")
        for ax in axes[:, col]:
            ax.axvline(min(st["deflection_limit"]), color="0.6", lw=0.8, ls=":")
            ax.grid(alpha=0.3)
        axes[0, col].set_title(f"{name}, k = {tuple(st['stiffness'])} Nm/rad, "
                               f"d = {tuple(st['damping'])} Nms/rad", fontsize=9)
        axes[2, col].set_yscale("log")
        axes[3, col].set_xlabel("amplitude (largest joint excursion) [rad]")
        for ax in axes[:, col]:
            ax.legend(fontsize=7)
    axes[0, 0].set_ylabel(r"motion embodiment $\alpha$ [-]")
    axes[1, 0].set_ylabel(r"stiffness embodiment $\beta$ [-]")
    axes[2, 0].set_ylabel("positive motor work per cycle [J]")
    axes[3, 0].set_ylabel("peak motor torque [Nm]")
    fig.suptitle("linear one-mode generator vs motion on the nonlinear normal mode "
                 "(dotted vertical: spring-deflection limit)", fontsize=10)
    return fig


def save_family_figures(family: NnmFamily, folder: str | Path) -> tuple[Path, Path, Path]:
    """Write ``backbone.png``, ``generator.png`` and ``orbits.png`` into an existing folder.

    Returns:
        The three paths, in that order.
    """
    out = Path(folder)
    return (save_figure(backbone_figure(family), out / "backbone.png"),
            save_figure(generator_figure(family), out / "generator.png"),
            save_figure(orbit_shapes_figure(family), out / "orbits.png"))


def family_motion(family: NnmFamily, orbits: int = 8, periods: int = 1,
                  samples_per_period: int = 90) -> tuple[FloatArray, FloatArray]:
    """The robot swinging along orbits of increasing energy, one after the other.

    Each of up to ``orbits`` orbits (spread over the family) is played for ``periods``
    periods from its turning point, evaluated from its cosine series; the next one starts at
    its own turning point (at rest, like the end of the previous one).

    Returns:
        ``(t, q)``: times [s], shape (T,), increasing, and link positions [rad], (T, n).
    """
    if int(periods) != periods or periods < 1 or samples_per_period < 4:
        raise ParameterError(
            f"periods={periods!r} must be a positive integer and samples_per_period="
            f"{samples_per_period!r} at least 4")
    ts, qs, start = [], [], 0.0
    for idx, k in enumerate(pick_orbits(family, orbits)):
        o = family.orbits[k]
        local = np.linspace(0.0, periods * o.period, int(periods) * int(samples_per_period) + 1)
        # each orbit after the first starts one sample after the previous one ended
        offset = start if idx == 0 else start + o.period / samples_per_period
        ts.append(offset + local)
        qs.append(o.derivatives(local, order=0)[0])
        start = float(ts[-1][-1])
    return np.concatenate(ts), np.concatenate(qs)


def export_family_html(
    family: NnmFamily,
    robot: SeaRobot,
    path: str | Path,
    *,
    orbits: int = 8,
    periods: int = 1,
    seconds_per_period: float = 1.5,
    fps: float = 30.0,
    viewer: meshcat.Visualizer | None = None,
) -> Path:
    """One standalone page: the robot swinging along the family, motors held, turning points drawn.

    The links follow :func:`family_motion`; the motor ghost stands at theta* (the motors are
    held: that is the system the NNMs belong to); the turning points q(T/2) .. q* .. q(0) of
    every orbit are a line of end-effector positions (:data:`TURNING_COLOR`). The motion is
    slowed so that the linear period lasts ``seconds_per_period`` on the page, so frequency
    changes along the family stay visible.

    Args:
        family: The family.
        robot: The robot it was computed for (its geometry is drawn).
        path: Page to write (its folder must exist).
        orbits: How many orbits to play, spread over the family.
        periods: Periods of each orbit.
        seconds_per_period: Page time of one linear period [s].
        fps: Frames per second of the page.
        viewer: A connected ``meshcat.Visualizer``; ``None`` starts one on 127.0.0.1 (and stops it).

    Returns:
        The path written.

    Raises:
        DimensionError: The robot's joint count differs from the family's.
    """
    # meshcat and the viewer load only here: the figures above do not need them
    from .meshcat import SeaViewer

    if robot.n != family.system.n:
        raise DimensionError(
            f"robot '{robot.name}' has {robot.n} joints but the family has {family.system.n}; "
            "draw it on the robot it was computed for")
    if not np.isfinite(seconds_per_period) or seconds_per_period <= 0:
        raise ParameterError(f"seconds_per_period={seconds_per_period!r} must be a positive number [s]")
    t, q = family_motion(family, orbits=orbits, periods=periods,
                         samples_per_period=max(4, int(np.ceil(2 * fps * seconds_per_period))))
    theta = np.broadcast_to(family.system.theta_star, q.shape)
    curve = np.concatenate([family.q_opposite[::-1], family.system.q_star[None], family.q_turning])
    # flat meshes: the UR5's .dae files would make the page 12 MB instead of 4 MB
    with SeaViewer(robot, viewer, show_desired=False, flat_meshes=True) as view:
        view.draw_path("turning_points", curve, TURNING_COLOR)
        return view.export_motion_html(t, q, theta, path, fps=fps,
                                       speed=family.linear_period / seconds_per_period)
