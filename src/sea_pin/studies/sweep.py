"""Stiffness sweeps: alpha and beta over a grid of spring stiffnesses (paper Fig. 4-5).

For every grid point (k1[i], k2[j]) the robot gets that stiffness, lambda0 is
recomputed by eigenmode shaping (eq. 22) and the base experiment's schedule is run.
Sweeps need the amplitude-triggered excitation (SPEC §3) so that every point is
compared at the same oscillation amplitude.

Points are run in batches, by the batched engine (:mod:`sea_pin.engine.batch`) or by the
reference single-run path (:func:`sea_pin.studies.experiment.run_experiment`); batches may
go to any :class:`concurrent.futures.Executor` (a process pool, or dask's
``Client.get_executor()``). With ``out_dir`` every finished point is written to
``out_dir/points/`` atomically, so an interrupted sweep resumes where it stopped.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validation import FloatArray, as_vector
from ..dynamics.schedule import DampingSchedule
from ..dynamics.shaping import shape_robot
from ..errors import ConfigurationError, DivergenceError, ParameterError, SeaPinError
from .experiment import Experiment, atomic_write, auto_substeps, run_experiment

#: Engines accepted by :func:`run_sweep`.
ENGINES = ("batch", "reference")

#: Per-point summary keys kept as float arrays in a :class:`SweepResult`.
FLOAT_KEYS = ("alpha", "beta", "eigenvalue_variation", "lambda0", "max_link_tracking_error",
              "max_motor_tracking_error", "motor_energy", "max_amplitude")

ProgressArg = bool | None | Callable[[int, int], None]


# --------------------------------------------------------------------- validation
def check_sweep_experiment(base: Experiment) -> DampingSchedule:
    """Check that ``base`` can be swept and return its schedule.

    Raises:
        ConfigurationError: Passive runs, an explicit lambda0, or a timed excitation.
    """
    if base.passive:
        raise ConfigurationError("a sweep needs a controlled run; set passive = false")
    if base.lambda0 is not None:
        raise ConfigurationError(
            f"lambda0={base.lambda0} is fixed in the experiment, but a sweep recomputes lambda0 "
            "for every stiffness (eq. 22); remove lambda0"
        )
    schedule = base.resolved_schedule()
    excite = next((p for p in schedule.phases if p.name == "excite"), None)
    if excite is None:
        excite = next((p for p in schedule.phases if float(np.max(p.xi)) < 0), None)
    if excite is None or excite.until_amplitude is None:
        what = "no excite phase" if excite is None else (
            f"excite phase '{excite.name}' is timed (duration={excite.duration}, "
            f"periods={excite.periods})")
        raise ConfigurationError(
            f"a sweep must use the amplitude-triggered schedule, but the schedule has {what}; "
            "give the excite phase until_amplitude = A [rad] (CLI: --amplitude A)"
        )
    return schedule


def parse_grid(text: str, name: str = "k") -> FloatArray:
    """Parse ``START:STOP:COUNT`` into ``numpy.linspace(START, STOP, COUNT)`` [Nm/rad].

    Raises:
        ParameterError: Naming the value and the expected form.
    """
    parts = str(text).split(":")
    hint = (f"--{name}={text!r}: expected START:STOP:COUNT with positive stiffness values "
            "[Nm/rad] and a positive integer COUNT, e.g. 100:800:36")
    if len(parts) != 3:
        raise ParameterError(hint)
    try:
        start, stop = float(parts[0]), float(parts[1])
        count = int(parts[2])
    except ValueError as exc:
        raise ParameterError(hint) from exc
    if not (np.isfinite(start) and np.isfinite(stop)) or start <= 0 or stop <= 0 or count < 1:
        raise ParameterError(hint)
    if count == 1 and start != stop:
        raise ParameterError(f"{hint} (COUNT=1 needs START == STOP)")
    return np.linspace(start, stop, count)


def _grid_axis(values: ArrayLike, name: str) -> FloatArray:
    arr = np.array(values, dtype=float).ravel()
    if arr.size == 0 or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ParameterError(f"{name}={arr.tolist()} must be a non-empty list of positive "
                             "stiffness values [Nm/rad]")
    return arr


# ------------------------------------------------------------------ single points
def point_summary(summary: dict[str, Any], final_state: FloatArray) -> dict[str, Any]:
    """The per-point record of a sweep, from a run's ``summary`` (JSON-safe)."""
    out: dict[str, Any] = {k: float(summary[k]) for k in FLOAT_KEYS}
    out.update(
        status=summary["status"],
        reason="" if summary["status"] == "ok" else
        "limits exceeded: " + ", ".join(summary["limits"]["exceeded"]),
        window=list(summary["window"]),
        phases=[list(p) for p in summary["phases"]],
        motor_loop_margin=float(summary["motor_loop_margin"]),
        final_state=[float(x) for x in final_state],
    )
    return out


def failed_point(stiffness: FloatArray, exc: SeaPinError, lambda0: float = float("nan")) -> dict[str, Any]:
    """The record of a point whose run raised ``exc``."""
    out: dict[str, Any] = {k: float("nan") for k in FLOAT_KEYS}
    out.update(lambda0=float(lambda0),
               status="diverged" if isinstance(exc, DivergenceError) else "failed",
               reason=f"{type(exc).__name__}: {exc}", window=[], phases=[],
               motor_loop_margin=float("nan"), final_state=[])
    return out


def run_point_reference(base: Experiment, stiffness: ArrayLike, robot: Any = None,
                        keep_trajectory: bool = False) -> tuple[dict[str, Any], Any]:
    """Run one point on the reference path; returns ``(record, ExperimentResult or None)``."""
    robot = robot or base.load_robot()
    k = as_vector(stiffness, robot.n, "stiffness")
    exp = base.replace(sea={"stiffness": [float(x) for x in k]})
    try:
        rk = robot.with_stiffness(k)
        # a diverging state may overflow inside one RK4 step before the check reports it
        with np.errstate(over="ignore", invalid="ignore"):
            res = run_experiment(exp, robot=rk)
    except SeaPinError as exc:
        try:
            lam = shape_robot(rk, mode=base.mode, lambda0=base.lambda0).lambda0
        except (SeaPinError, UnboundLocalError):
            lam = float("nan")
        return failed_point(k, exc, lam), None
    final = np.concatenate((res.q[-1], res.dq[-1], res.theta[-1], res.dtheta[-1]))
    return point_summary(res.summary, final), (res if keep_trajectory else None)


def grid_substeps(base: Experiment, stiffness_list: ArrayLike) -> int:
    """One plant step for a whole sweep, the finest auto_substeps over its stiffness vectors.

    See :func:`sea_pin.studies.experiment.auto_substeps`. Every grid point is then integrated with the
    same step (comparable numerics), and the batched engine advances the whole grid as one
    group instead of one group per step size. Points whose rest configuration cannot be held
    are skipped here (they fail in the run).
    """
    robot = base.load_robot()
    best = 1
    for k in np.atleast_2d(np.asarray(stiffness_list, dtype=float)):
        candidate = robot.with_stiffness(k)
        try:
            shaping = shape_robot(candidate, mode=base.mode)
        except SeaPinError:
            continue
        best = max(best, auto_substeps(candidate, shaping))
    return best


def run_stiffness_batch(base: Experiment, stiffness_list: ArrayLike, *, engine: str = "batch",
                        keep_trajectories: bool = False, num_threads: int | None = None
                        ) -> list[dict[str, Any]]:
    """Run ``base`` at every stiffness vector of ``stiffness_list`` (m, n).

    Args:
        base: The experiment (its schedule, seed, duration, controller).
        stiffness_list: One stiffness vector [Nm/rad] per row.
        engine: "batch" (all rows advanced together) or "reference" (one by one).
        keep_trajectories: Also return the time series (key "trajectory" of each record).
        num_threads: Pinocchio threads of the batched engine (default: see
            :func:`sea_pin.engine.batch.run_batch`).

    Returns:
        One record per row: alpha, beta, eigenvalue_variation, lambda0, tracking errors,
        status ("ok", "limit", "diverged", "failed") and reason, final_state.
    """
    if engine not in ENGINES:
        raise ParameterError(f"engine={engine!r}: expected one of {list(ENGINES)}")
    check_sweep_experiment(base)
    robot = base.load_robot()
    ks = np.array(stiffness_list, dtype=float)
    if ks.ndim != 2 or ks.shape[1] != robot.n:
        raise ParameterError(
            f"stiffness_list has shape {ks.shape}, expected (m, {robot.n}): one stiffness "
            f"vector per point for the {robot.n}-joint robot '{robot.name}'"
        )
    if engine == "batch":
        from ..engine.batch import batch_supported, run_batch

        if batch_supported(base, robot) is None:
            return run_batch(base, ks, robot=robot, keep_trajectories=keep_trajectories,
                             num_threads=num_threads)
    records = []
    for k in ks:
        rec, res = run_point_reference(base, k, robot, keep_trajectories)
        if res is not None:
            rec["trajectory"] = {key: res.arrays()[key] for key in
                                 ("t", "q", "dq", "theta", "dtheta", "tau_m")}
        records.append(rec)
    return records


def _run_shard(base: Experiment, ks: FloatArray, engine: str, keep: bool,
               num_threads: int | None) -> list[dict[str, Any]]:
    """Executor task: one batch of points (module-level so that it pickles)."""
    return run_stiffness_batch(base, ks, engine=engine, keep_trajectories=keep,
                               num_threads=num_threads)


# ------------------------------------------------------------------------ result
@dataclass(frozen=True)
class SweepResult:
    """alpha, beta and the other per-point numbers over a k1 x k2 grid.

    Arrays are indexed ``[i, j]`` for the point (k1[i], k2[j]).

    Attributes:
        k1, k2: Grid axes [Nm/rad].
        alpha: Motion embodiment (eq. 24), NaN where the run failed.
        beta: Stiffness embodiment (eq. 23).
        eigenvalue_variation: max |lambda_1 - lambda0| / lambda0 in the window.
        lambda0: One-mode eigenvalue of each point [1/s^2].
        status: "ok", "limit", "diverged" or "failed".
        reasons: Why a point is not "ok" ("" otherwise).
        extra: Further per-point float arrays (tracking errors, motor energy, ...).
        experiment: The base experiment (``Experiment.to_dict()``).
        engine: The engine used.
        trajectories: With ``keep_trajectories=True``: time series per (i, j).
    """

    k1: FloatArray
    k2: FloatArray
    alpha: FloatArray
    beta: FloatArray
    eigenvalue_variation: FloatArray
    lambda0: FloatArray
    status: np.ndarray
    reasons: np.ndarray
    extra: dict[str, FloatArray] = field(default_factory=dict)
    experiment: dict[str, Any] = field(default_factory=dict)
    engine: str = "batch"
    trajectories: dict[tuple[int, int], dict[str, FloatArray]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("k1", "k2", "alpha", "beta", "eigenvalue_variation", "lambda0"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        shape = (self.k1.size, self.k2.size)
        for name in ("alpha", "beta", "eigenvalue_variation", "lambda0", "status", "reasons"):
            if np.shape(getattr(self, name)) != shape:
                raise ParameterError(f"SweepResult.{name} has shape {np.shape(getattr(self, name))}, "
                                     f"expected {shape}")

    @property
    def valid(self) -> np.ndarray:
        """Mask of points that ran to the end ("ok" or "limit")."""
        return np.isin(self.status, ("ok", "limit")) & np.isfinite(self.alpha)

    def argmax(self) -> dict[str, Any]:
        """The grid point of largest alpha among "ok"/"limit" points.

        Raises:
            ConfigurationError: If no point ran to the end.
        """
        if not self.valid.any():
            raise ConfigurationError("no grid point ran to the end; see SweepResult.reasons")
        a = np.where(self.valid, self.alpha, -np.inf)
        i, j = np.unravel_index(int(np.argmax(a)), a.shape)
        return {"k1": float(self.k1[i]), "k2": float(self.k2[j]), "alpha": float(self.alpha[i, j]),
                "beta": float(self.beta[i, j]), "i": int(i), "j": int(j)}

    def spearman(self) -> float:
        """Spearman rank correlation of alpha with beta over the valid points (NaN if < 3)."""
        m = self.valid & np.isfinite(self.beta)
        if m.sum() < 3:
            return float("nan")
        from scipy.stats import spearmanr

        return float(spearmanr(self.alpha[m], self.beta[m]).statistic)

    def summary(self) -> dict[str, Any]:
        """What ``summary.json`` holds."""
        counts = {s: int(np.sum(self.status == s)) for s in ("ok", "limit", "diverged", "failed")}
        try:
            best: dict[str, Any] | None = self.argmax()
        except ConfigurationError:
            best = None
        return {
            "grid": {"k1": self.k1.tolist(), "k2": self.k2.tolist(),
                     "shape": [self.k1.size, self.k2.size]},
            "argmax": best,
            "spearman_alpha_beta": self.spearman(),
            "status_counts": counts,
            "engine": self.engine,
            "experiment": self.experiment,
        }

    def save(self, out_dir: str | Path) -> Path:
        """Write ``sweep.npz``, ``summary.json``, ``alpha.png`` and ``beta.png`` into ``out_dir``."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        arrays = {"k1": self.k1, "k2": self.k2, "alpha": self.alpha, "beta": self.beta,
                  "eigenvalue_variation": self.eigenvalue_variation, "lambda0": self.lambda0,
                  "status": self.status.astype(str), "reasons": self.reasons.astype(str),
                  **{f"extra_{k}": v for k, v in self.extra.items()}}
        atomic_write(out / "sweep.npz",
                     lambda f: np.savez_compressed(f, **arrays))  # type: ignore[arg-type]
        text = json.dumps(self.summary(), indent=2, allow_nan=True)
        atomic_write(out / "summary.json", lambda f: f.write(text.encode()))
        self.plot(out)
        return out

    def plot(self, out_dir: str | Path) -> list[Path]:
        """Heat maps ``alpha.png`` and ``beta.png`` with the argmax of alpha marked."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        out = Path(out_dir)
        try:
            best: dict[str, Any] | None = self.argmax()
        except ConfigurationError:
            best = None
        paths = []
        for name, label in (("alpha", "motion embodiment alpha (eq. 24)"),
                            ("beta", "stiffness embodiment beta (eq. 23)")):
            values = np.where(self.valid, getattr(self, name), np.nan)
            fig, ax = plt.subplots(figsize=(5.5, 4.5))
            k1e, k2e = _edges(self.k1), _edges(self.k2)
            mesh = ax.pcolormesh(k1e, k2e, values.T, shading="flat", cmap="viridis")
            fig.colorbar(mesh, ax=ax, label=name)
            if best is not None:
                ax.plot(best["k1"], best["k2"], marker="*", color="red", markersize=14,
                        markeredgecolor="white", label=f"argmax alpha = {best['alpha']:.3f}")
                ax.legend(loc="upper right", fontsize=8)
            ax.set_xlabel("k1 [Nm/rad]")
            ax.set_ylabel("k2 [Nm/rad]")
            ax.set_title(label)
            path = out / f"{name}.png"
            fig.savefig(path, dpi=110, bbox_inches="tight")
            plt.close(fig)
            paths.append(path)
        return paths

    @classmethod
    def load(cls, out_dir: str | Path) -> SweepResult:
        """Read a sweep saved by :meth:`save`."""
        out = Path(out_dir)
        with np.load(out / "sweep.npz") as z:
            a = {k: z[k] for k in z.files}
        summary = json.loads((out / "summary.json").read_text())
        return cls(k1=a["k1"], k2=a["k2"], alpha=a["alpha"], beta=a["beta"],
                   eigenvalue_variation=a["eigenvalue_variation"], lambda0=a["lambda0"],
                   status=a["status"].astype(object), reasons=a["reasons"].astype(object),
                   extra={k[6:]: v for k, v in a.items() if k.startswith("extra_")},
                   experiment=summary.get("experiment", {}), engine=summary.get("engine", ""))


def _edges(x: FloatArray) -> FloatArray:
    if x.size == 1:
        return np.array([x[0] - 0.5, x[0] + 0.5])
    mid = 0.5 * (x[1:] + x[:-1])
    return np.concatenate(([2 * x[0] - mid[0]], mid, [2 * x[-1] - mid[-1]]))


# ------------------------------------------------------------------------ points on disk
def _manifest(base: Experiment, k1: FloatArray, k2: FloatArray) -> dict[str, Any]:
    return {"experiment": base.to_dict(), "k1": k1.tolist(), "k2": k2.tolist()}


def _point_path(points: Path, i: int, j: int) -> Path:
    return points / f"point_{i:04d}_{j:04d}.json"


def _write_point(points: Path, i: int, j: int, record: dict[str, Any]) -> None:
    rec = {k: v for k, v in record.items() if k != "trajectory"}
    text = json.dumps({"i": i, "j": j, **rec}, allow_nan=True)
    atomic_write(_point_path(points, i, j), lambda f: f.write(text.encode()))


def _prepare_out_dir(out_dir: Path, manifest: dict[str, Any], resume: bool
                     ) -> dict[tuple[int, int], dict[str, Any]]:
    points = out_dir / "points"
    points.mkdir(parents=True, exist_ok=True)
    mpath = out_dir / "sweep.json"
    done: dict[tuple[int, int], dict[str, Any]] = {}
    if mpath.exists():
        old = json.loads(mpath.read_text())
        if old != json.loads(json.dumps(manifest)):
            raise ConfigurationError(
                f"{out_dir} holds a different sweep (experiment or grid differ from "
                f"{mpath}); choose another --out or delete it"
            )
        if resume:
            for p in sorted(points.glob("point_*.json")):
                rec = json.loads(p.read_text())
                done[(int(rec.pop("i")), int(rec.pop("j")))] = rec
        else:
            for p in points.glob("point_*.json"):
                p.unlink()
    text = json.dumps(manifest, indent=1)
    atomic_write(mpath, lambda f: f.write(text.encode()))
    return done


def _make_progress(progress: ProgressArg, total: int, initial: int) -> Callable[[int], None]:
    """A callable(n_done) updating a tqdm bar (terminal only) or a user callback."""
    if callable(progress):
        return lambda done: progress(done, total)
    enabled = progress if progress is not None else (
        sys.stderr.isatty() and not os.environ.get("CI"))
    if not enabled:
        return lambda done: None
    from tqdm import tqdm

    bar = tqdm(total=total, initial=initial, unit="point", desc="sweep", file=sys.stderr)

    def update(done: int) -> None:
        bar.update(done - bar.n)
        if done >= total:
            bar.close()

    return update


# ------------------------------------------------------------------------ the sweep
def run_sweep(
    base: Experiment,
    k1: ArrayLike,
    k2: ArrayLike,
    *,
    engine: str = "batch",
    executor: cf.Executor | None = None,
    out_dir: str | Path | None = None,
    resume: bool = False,
    progress: ProgressArg = None,
    keep_trajectories: bool = False,
    batch_size: int = 256,
    num_threads: int | None = None,
) -> SweepResult:
    """Run ``base`` at every stiffness (k1[i], k2[j]) of a grid (paper Fig. 4-5).

    Args:
        base: The experiment (a 2-joint robot); its excite phase must be amplitude-triggered.
        k1: Stiffness values of joint 1 [Nm/rad].
        k2: Stiffness values of joint 2 [Nm/rad].
        engine: "batch" (:mod:`sea_pin.engine.batch`; falls back to "reference" for per-mode xi or
            joints with D = 0) or "reference" (:func:`run_experiment` point by point).
        executor: Where batches run (any :class:`concurrent.futures.Executor`); ``None`` runs
            them in this process.
        out_dir: Write every finished point to ``out_dir/points/`` (atomically).
        resume: Load finished points from ``out_dir`` and run only the rest.
        progress: ``None`` = a tqdm bar on a terminal (not under CI); ``True``/``False``
            force it on/off; a callable ``progress(done, total)`` is called instead.
        keep_trajectories: Keep every point's time series in memory (``trajectories``).
        batch_size: Points per batch (the unit of work sent to the executor).
        num_threads: Pinocchio threads of the batched engine.

    Returns:
        The :class:`SweepResult` (not saved; call :meth:`SweepResult.save`).

    Raises:
        ConfigurationError: Timed excitation, a robot without 2 joints, or an ``out_dir``
            holding another sweep.
        ParameterError: Bad grid or engine.
    """
    if engine not in ENGINES:
        raise ParameterError(f"engine={engine!r}: expected one of {list(ENGINES)}")
    if int(batch_size) != batch_size or batch_size < 1:
        raise ParameterError(f"batch_size={batch_size!r} must be a positive integer")
    if resume and out_dir is None:
        raise ConfigurationError("resume=True needs out_dir (where the finished points are)")
    check_sweep_experiment(base)
    k1a, k2a = _grid_axis(k1, "k1"), _grid_axis(k2, "k2")
    n = base.load_robot().n
    if n != 2:
        raise ConfigurationError(
            f"a k1 x k2 sweep needs a 2-joint robot, '{base.robot}' has {n} joints; use "
            "run_stiffness_batch(base, stiffness_list) for general stiffness vectors"
        )
    if base.substeps is None:
        base = base.replace(substeps=grid_substeps(base, [(a, b) for a in k1a for b in k2a]))
    grid = [(i, j) for i in range(k1a.size) for j in range(k2a.size)]
    points_dir = None
    records: dict[tuple[int, int], dict[str, Any]] = {}
    if out_dir is not None:
        points_dir = Path(out_dir) / "points"
        records = _prepare_out_dir(Path(out_dir), _manifest(base, k1a, k2a), resume)
    todo = [ij for ij in grid if ij not in records]
    update = _make_progress(progress, len(grid), len(records))
    shards = [todo[s : s + batch_size] for s in range(0, len(todo), batch_size)]

    def finish(shard: list[tuple[int, int]], recs: list[dict[str, Any]]) -> None:
        for (i, j), rec in zip(shard, recs, strict=True):
            if points_dir is not None:
                _write_point(points_dir, i, j, rec)
            records[(i, j)] = rec
        update(len(records))

    def stiffness(shard: list[tuple[int, int]]) -> FloatArray:
        return np.array([[k1a[i], k2a[j]] for i, j in shard])

    if executor is None:
        for shard in shards:
            finish(shard, _run_shard(base, stiffness(shard), engine, keep_trajectories, num_threads))
    else:
        futures = {executor.submit(_run_shard, base, stiffness(s), engine, keep_trajectories,
                                   num_threads): k for k, s in enumerate(shards)}
        try:
            for fut in cf.as_completed(futures):
                finish(shards[futures[fut]], fut.result())
        except BaseException:
            for fut in futures:
                fut.cancel()
            raise
    return _assemble(base, k1a, k2a, records, engine)


def _assemble(base: Experiment, k1: FloatArray, k2: FloatArray,
              records: dict[tuple[int, int], dict[str, Any]], engine: str) -> SweepResult:
    shape = (k1.size, k2.size)
    floats = {k: np.full(shape, np.nan) for k in FLOAT_KEYS}
    status = np.empty(shape, dtype=object)
    reasons = np.empty(shape, dtype=object)
    trajectories = {}
    for (i, j), rec in records.items():
        for k in FLOAT_KEYS:
            floats[k][i, j] = rec[k]
        status[i, j] = rec["status"]
        reasons[i, j] = rec["reason"]
        if "trajectory" in rec:
            trajectories[(i, j)] = rec["trajectory"]
    final = np.full(shape + (8,), np.nan)
    for (i, j), rec in records.items():
        if rec["final_state"]:
            final[i, j] = rec["final_state"]
    extra = {k: floats[k] for k in FLOAT_KEYS
             if k not in ("alpha", "beta", "eigenvalue_variation", "lambda0")}
    extra["final_state"] = final
    return SweepResult(k1=k1, k2=k2, alpha=floats["alpha"], beta=floats["beta"],
                       eigenvalue_variation=floats["eigenvalue_variation"],
                       lambda0=floats["lambda0"], status=status, reasons=reasons, extra=extra,
                       experiment=base.to_dict(), engine=engine, trajectories=trajectories)


def balanced_batch_size(points: int, workers: int, largest: int = 512) -> int:
    """Batch size that splits ``points`` into a multiple of ``workers`` equal batches.

    Every worker then gets the same share, and no batch exceeds ``largest`` points (a
    finished batch is what an interrupted sweep keeps).
    """
    rounds = -(-points // (workers * largest))
    return max(1, -(-points // (workers * rounds)))


__all__ = [
    "SweepResult",
    "balanced_batch_size",
    "check_sweep_experiment",
    "parse_grid",
    "run_stiffness_batch",
    "run_sweep",
]

