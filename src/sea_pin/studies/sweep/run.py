"""Running a stiffness sweep: shards of grid points on the engine, checkpoints, point files, executors.

The grid is cut into shards (batches of points) that the engine advances together
(:func:`~sea_pin.engine.loop.simulate`); shards may go to any
:class:`concurrent.futures.Executor` (a process pool, or dask's ``Client.get_executor()``).
With ``out_dir`` every finished point is written to ``out_dir/points/`` and every shard
checkpoints its state to ``out_dir/checkpoints/`` at most every ``checkpoint_every`` seconds,
so a killed sweep resumes mid-run (``resume=True``) and gives the same bits as an
uninterrupted one.
"""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import json
import multiprocessing.managers
import os
import queue
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..._io import atomic_write, atomic_write_text
from ..._validation import FloatArray
from ...budget import check_work, samples
from ...dynamics.model import SeaRobot
from ...engine.checkpoint import Checkpoint
from ...engine.loop import simulate
from ...engine.results import RunResult
from ...errors import ConfigurationError, ParameterError, SeaPinError
from ...laws.motor_filter import filter_substeps
from ..experiment import Experiment
from .grid import check_sweep_experiment, grid_axis, grid_substeps, resolve_joints, stiffness_vectors
from .result import SweepResult

#: A progress argument: None (a bar on a terminal), a bool, or a callback(done, total) in
#: simulated system-seconds.
ProgressArg = bool | None | Callable[[float, float], None]


# ------------------------------------------------------------------ running points
def run_points(
    base: Experiment,
    stiffness_list: ArrayLike,
    *,
    keep_trajectories: bool = False,
    num_threads: int | None = None,
    checkpoint: Path | None = None,
    checkpoint_every: float = 30.0,
    progress: Callable[[float], None] | None = None,
) -> list[RunResult]:
    """Run ``base`` at every stiffness vector of ``stiffness_list`` (m, n), batched on the engine.

    Points are grouped by the filter's substeps (h K/D <= 0.5), which a batch shares; each
    group is one engine run. A point's numbers do not depend on its group or batch when the
    plant's substeps are given (``base.substeps``; see :func:`grid_substeps`).

    Args:
        base: The experiment (its law, schedule, seed, duration, controller).
        stiffness_list: One stiffness vector [Nm/rad] per row.
        keep_trajectories: Keep each point's time series.
        num_threads: Pinocchio threads.
        checkpoint: Checkpoint file stem, or ``None``. Each group saves its engine state to
            ``STEM_m<substeps>.pkl`` while it runs and its results to ``STEM_m<substeps>.done.pkl``
            when it ends, so a call with the same stem after a kill resumes where it stopped.
            The files are left for the caller to remove once the results are safe
            (:func:`remove_checkpoints`; :func:`run_sweep` does after writing the points).
        checkpoint_every: Least time between checkpoints [s].
        progress: Called with simulated system-seconds after every chunk.

    Returns:
        One result per row, in order.
    """
    robot = base.load_robot()
    ks = np.array(stiffness_list, dtype=float)
    if ks.ndim != 2 or ks.shape[1] != robot.n:
        raise ParameterError(
            f"stiffness_list has shape {ks.shape}, expected (m, {robot.n}): one stiffness "
            f"vector per point for the {robot.n}-joint robot '{robot.name}'"
        )
    results: list[RunResult | None] = [None] * len(ks)
    groups: dict[int, list[tuple[int, SeaRobot]]] = {}
    dt = robot.params.dt
    for b, k in enumerate(ks):
        try:
            rb = robot.with_stiffness(k)
        except SeaPinError as exc:
            results[b] = failed_result(robot, k, exc)
            continue
        groups.setdefault(filter_substeps(rb.params.stiffness, rb.params.damping, dt), []).append((b, rb))
    for m, members in sorted(groups.items()):
        robots = [rb for _, rb in members]
        ckpt = done = None
        if checkpoint is not None:
            key = hashlib.sha256(json.dumps([base.to_dict(), keep_trajectories,
                                             ks[[b for b, _ in members]].tolist()]).encode()).hexdigest()
            ckpt = Checkpoint(checkpoint.with_name(f"{checkpoint.name}_m{m}.pkl"), checkpoint_every, key)
            done = Checkpoint(checkpoint.with_name(f"{checkpoint.name}_m{m}.done.pkl"), key=key)
        finished = None if done is None else done.load()
        if finished is not None:
            out = finished["results"]
            if progress is not None:
                progress(samples(base.duration, dt) * dt * len(robots))
        else:
            out = simulate(robots, base.make_law(), base.duration, substeps=base.substeps, mode=base.mode,
                           lambda0=base.lambda0, keep=keep_trajectories, threads=num_threads,
                           checkpoint=ckpt, progress=progress)
            if done is not None and ckpt is not None:
                done.save({"results": out})  # before the engine state goes: a kill loses nothing
                ckpt.path.unlink(missing_ok=True)
        for (b, _), res in zip(members, out, strict=True):
            results[b] = res
    return results  # type: ignore[return-value]


def remove_checkpoints(checkpoint: Path) -> None:
    """Remove the checkpoint and result files of :func:`run_points` with the stem ``checkpoint``."""
    for path in checkpoint.parent.glob(f"{checkpoint.name}_m*.pkl"):
        path.unlink(missing_ok=True)


def die_with_parent(parent: int, interval: float = 0.2) -> None:
    """Executor initializer: end this worker process soon after the process ``parent`` ends.

    A worker of a process pool outlives a parent killed outright (SIGKILL, the OOM killer):
    it keeps its CPU and may keep writing checkpoints while a resumed sweep runs. A daemon
    thread polls the parent's id every ``interval`` seconds and exits the process once it
    has changed. Use as ``ProcessPoolExecutor(N, initializer=die_with_parent,
    initargs=(os.getpid(),))``; :func:`run_sweep` starts its progress queue's manager so.
    """
    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(interval)
        os._exit(1)

    threading.Thread(target=watch, name="sea-pin-parent-watch", daemon=True).start()


def failed_result(robot: SeaRobot, stiffness: FloatArray, exc: SeaPinError) -> RunResult:
    """The record of a point that could not even be set up."""
    return RunResult.of_error("failed", exc, robot=robot.name, law="paper",
                              stiffness=np.asarray(stiffness, float), lambda0=float("nan"),
                              motor_loop_margin=np.array([]))



# ------------------------------------------------------------------------ points on disk
def _manifest(base: Experiment, k1: FloatArray, k2: FloatArray, joints: tuple[int, ...]) -> dict[str, Any]:
    return {"experiment": base.to_dict(), "k1": k1.tolist(), "k2": k2.tolist(), "joints": list(joints)}


def _point_path(points: Path, i: int, j: int) -> Path:
    return points / f"point_{i:04d}_{j:04d}.json"


def _prepare_out_dir(out_dir: Path, manifest: dict[str, Any],
                     resume: bool) -> dict[tuple[int, int], RunResult]:
    points = out_dir / "points"
    mpath = out_dir / "sweep.json"
    done: dict[tuple[int, int], RunResult] = {}
    if not mpath.exists() and out_dir.is_dir() and any(out_dir.iterdir()):
        raise ConfigurationError(
            f"{out_dir} is a folder of other files (no sweep.json of an earlier sweep); choose a new or "
            "empty --out, or remove it")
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
                done[(int(rec.pop("i")), int(rec.pop("j")))] = RunResult.from_summary(rec)
        else:
            for p in points.glob("point_*.json"):
                p.unlink()
            for p in (out_dir / "checkpoints").glob("*.pkl"):
                p.unlink()
    points.mkdir(parents=True, exist_ok=True)
    (out_dir / "checkpoints").mkdir(exist_ok=True)
    text = json.dumps(manifest, indent=1)
    atomic_write(mpath, lambda f: f.write(text.encode()))
    return done


class _Progress:
    """Progress in simulated system-seconds: a tqdm bar on a terminal, or a user callback."""

    def __init__(self, progress: ProgressArg, total: float, initial: float) -> None:
        self.total, self.done = total, initial
        self.callback = progress if callable(progress) else None
        enabled = (
            progress
            if isinstance(progress, bool)
            else (progress is None and sys.stderr.isatty() and not os.environ.get("CI"))
        )
        self.bar = None
        if enabled and self.callback is None:
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=initial, unit="s", unit_scale=True,
                            desc="sweep (simulated time)", file=sys.stderr)

    def __call__(self, amount: float) -> None:
        self.done += amount
        if self.bar is not None:
            self.bar.update(amount)
        if self.callback is not None:
            self.callback(self.done, self.total)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _run_shard(
    base: Experiment,
    ks: FloatArray,
    keep: bool,
    num_threads: int | None,
    checkpoint: Path | None,
    checkpoint_every: float,
    report: Any,
) -> list[RunResult]:
    """Executor task: one shard of points (module-level so that it pickles)."""
    progress = None if report is None else report.put
    return run_points(
        base,
        ks,
        keep_trajectories=keep,
        num_threads=num_threads,
        checkpoint=checkpoint,
        checkpoint_every=checkpoint_every,
        progress=progress,
    )



def run_sweep(
    base: Experiment,
    k1: ArrayLike,
    k2: ArrayLike,
    *,
    joints: Sequence[int | str] = (0, 1),
    executor: cf.Executor | None = None,
    out_dir: str | Path | None = None,
    resume: bool = False,
    progress: ProgressArg = None,
    keep_trajectories: bool = False,
    batch_size: int = 256,
    num_threads: int | None = None,
    checkpoint_every: float = 30.0,
) -> SweepResult:
    """Run ``base`` at every stiffness (k1[i], k2[j]) of two joints (paper Fig. 4-5).

    Args:
        base: The experiment; its excite phase must be amplitude-triggered.
        k1: Stiffness values of the first swept joint [Nm/rad].
        k2: Stiffness values of the second swept joint [Nm/rad].
        joints: The two swept joints (indices or names); the others keep their file values.
        executor: Where shards run (any :class:`concurrent.futures.Executor`); ``None`` runs
            them in this process.
        out_dir: Write every finished point to ``out_dir/points/`` and checkpoints to
            ``out_dir/checkpoints/``.
        resume: Keep the finished points and checkpoints of ``out_dir`` and run only the rest.
        progress: ``None`` = a tqdm bar on a terminal (not under CI); ``True``/``False``
            force it on/off; a callable ``progress(done, total)`` (simulated system-seconds)
            is called instead.
        keep_trajectories: Keep every point's time series in memory.
        batch_size: Points per shard (the unit of work sent to the executor).
        num_threads: Pinocchio threads.
        checkpoint_every: Least time between two checkpoints of a shard [s] (with ``out_dir``).

    Returns:
        The :class:`SweepResult` (not saved: :func:`sea_pin.io.save_sweep` writes it).

    Raises:
        ConfigurationError: Timed excitation, a grid beyond the work limit, or an ``out_dir``
            holding another sweep.
        ParameterError: Bad grid, joints or batch size.
    """
    if int(batch_size) != batch_size or batch_size < 1:
        raise ParameterError(f"batch_size={batch_size!r} must be a positive integer")
    if resume and out_dir is None:
        raise ConfigurationError("resume=True needs out_dir (where the finished points are)")
    check_sweep_experiment(base)
    k1a, k2a = grid_axis(k1, "k1"), grid_axis(k2, "k2")
    robot = base.load_robot()
    js = resolve_joints(robot, joints)
    npts = k1a.size * k2a.size
    steps = samples(base.duration, robot.params.dt)
    check_work(f"a {k1a.size} x {k2a.size} sweep of {base.duration:g} s runs "
               f"({npts} points x {steps} samples)",
               float(npts) * steps, "coarsen the grid or shorten the runs")
    grid = [(i, j) for i in range(k1a.size) for j in range(k2a.size)]
    all_k = stiffness_vectors(robot, js, np.array([[k1a[i], k2a[j]] for i, j in grid]))
    substeps = grid_substeps(base, all_k) if base.substeps is None else int(base.substeps)
    base = base.replace(substeps=substeps)
    check_work(f"a {k1a.size} x {k2a.size} sweep at {substeps} plant substeps",
               float(npts) * steps * substeps, "coarsen the grid, shorten the runs or lower the stiffness")
    filter_work = sum(float(filter_substeps(k, robot.params.damping, robot.params.dt)) for k in all_k) * steps
    check_work(f"the motor filters of a {k1a.size} x {k2a.size} sweep (h K/D <= 0.5)", filter_work,
               "raise the spring damping, lower the stiffness range, coarsen the grid or shorten the runs")
    points_dir = ckpt_dir = None
    done: dict[tuple[int, int], RunResult] = {}
    if out_dir is not None:
        out = Path(out_dir)
        done = _prepare_out_dir(out, _manifest(base, k1a, k2a, js), resume)
        points_dir, ckpt_dir = out / "points", out / "checkpoints"
    shards = [list(range(s, min(s + batch_size, npts))) for s in range(0, npts, batch_size)]
    todo = [sh for sh in shards if not all(grid[p] in done for p in sh)]
    results: dict[int, RunResult] = {p: done[grid[p]] for sh in shards if sh not in todo for p in sh}
    bar = _Progress(progress, npts * steps * robot.params.dt, len(results) * steps * robot.params.dt)

    def checkpoint(sh: list[int]) -> Path | None:
        return None if ckpt_dir is None else ckpt_dir / f"shard_{sh[0]:07d}_{len(sh)}"

    def finish(sh: list[int], recs: list[RunResult]) -> None:
        for p, rec in zip(sh, recs, strict=True):
            if points_dir is not None:
                i, j = grid[p]
                text = json.dumps({"i": i, "j": j, **rec.record()}, allow_nan=False)
                atomic_write_text(_point_path(points_dir, i, j), text)
            results[p] = rec if keep_trajectories else rec.without_trajectory()
        stem = checkpoint(sh)
        if stem is not None:  # the points are on disk: the shard's state is no longer needed
            remove_checkpoints(stem)

    try:
        if executor is None:
            for sh in todo:
                finish(
                    sh,
                    run_points(
                        base,
                        all_k[sh],
                        keep_trajectories=keep_trajectories,
                        num_threads=num_threads,
                        checkpoint=checkpoint(sh),
                        checkpoint_every=checkpoint_every,
                        progress=bar,
                    ),
                )
        else:
            manager = None
            if isinstance(executor, cf.ProcessPoolExecutor):
                manager = multiprocessing.managers.SyncManager()
                manager.start(die_with_parent, (os.getpid(),))
            report = manager.Queue() if manager is not None else None
            futures = {executor.submit(_run_shard, base, all_k[sh], keep_trajectories, num_threads,
                                       checkpoint(sh), checkpoint_every, report): n
                       for n, sh in enumerate(todo)}
            pending = set(futures)
            try:
                while pending:
                    finished, pending = cf.wait(pending, timeout=0.5, return_when=cf.FIRST_COMPLETED)
                    _drain(report, bar)
                    for fut in finished:
                        sh = todo[futures[fut]]
                        finish(sh, fut.result())
                        if report is None:
                            bar(len(sh) * steps * robot.params.dt)
            except BaseException:
                for fut in futures:
                    fut.cancel()
                raise
            finally:
                if manager is not None:
                    manager.shutdown()
    finally:
        bar.close()
    return SweepResult(
        k1=k1a,
        k2=k2a,
        points=tuple(results[p] for p in range(npts)),
        joints=js,  # type: ignore[arg-type]
        experiment=base.to_dict(),
    )


def _drain(report: Any, bar: _Progress) -> None:
    if report is None:
        return
    while True:
        try:
            bar(report.get_nowait())
        except queue.Empty:
            return

