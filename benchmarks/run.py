"""Benchmarks W1 and W2 (not tests): print tables with medians, core count and date.

W1: one paper-hw run, 20 s at 1 kHz closed loop: the reference path (run_experiment), the
    batched engine with a batch of one, and the per-step loop of baseline.py.
W2: the 36 x 36 sweep over [100, 800]^2 on paper-sim, 10 s per point at 1 kHz, through
    ``run_sweep`` (the batched engine) in one process and over two worker processes,
    against the baseline (and the reference path) on a few random grid points, per
    system-step; and the peak memory of the sweep.

Every ratio divides two medians measured in the same run of this script.

Usage: ``python benchmarks/run.py [--repeats 3] [--stride 1] [--workers 2] [--only w1|w2]``.
OMP_WAIT_POLICY=passive is set before Pinocchio loads (see sea_pin.engine.batch.DEFAULT_THREADS).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "passive")

import argparse  # noqa: E402
import concurrent.futures as cf  # noqa: E402
import datetime  # noqa: E402
import platform  # noqa: E402
import resource  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import tracemalloc  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))

from sea_pin.engine.batch import run_batch  # noqa: E402

from baseline import run_baseline  # noqa: E402
from sea_pin.studies.experiment import Experiment, run_experiment  # noqa: E402
from sea_pin.studies.sweep import grid_substeps, run_sweep  # noqa: E402


def timed(fn, repeats):
    """Median wall time of ``repeats`` calls, and the last call's result."""
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def table(header, rows):
    print("| " + " | ".join(header) + " |")
    print("|" + "|".join("---" if i == 0 else "---:" for i in range(len(header))) + "|")
    for row in rows:
        print("| " + " | ".join(row) + " |")


def w1(repeats):
    exp = Experiment(robot="paper-hw", duration=20.0, feedforward="average")
    k = np.array([list(exp.load_robot().params.stiffness)])
    steps = int(round(exp.duration * 1000))
    results = [("baseline per-step loop (baseline.py)", timed(lambda: run_baseline(exp), repeats)[0]),
               ("reference `run_experiment`", timed(lambda: run_experiment(exp), repeats)[0]),
               ("batched engine, batch of one", timed(lambda: run_batch(exp, k), repeats)[0])]
    base = results[0][1]
    print(f"\nW1: one paper-hw run, 20 s at 1 kHz ({steps} steps), median of {repeats}")
    table(["method", "time [s]", "µs/step", "speed-up"],
          [[name, f"{t:.2f}", f"{t / steps * 1e6:.1f}", f"{base / t:.2f}×"] for name, t in results])


def w2(repeats, stride, workers, baseline_points):
    k = np.linspace(100.0, 800.0, 36)[::stride]
    exp = Experiment(robot="paper-sim", duration=10.0, feedforward="average")
    # as run_sweep does: one plant step for the whole 36 x 36 grid
    full = np.linspace(100.0, 800.0, 36)
    exp = exp.replace(substeps=grid_substeps(exp, [(a, b) for a in full for b in full]))
    steps = int(round(exp.duration * 1000))
    points = k.size**2
    print(f"\nW2: {k.size}x{k.size} sweep over [100, 800]^2 on paper-sim ({points} points), 10 s at "
          f"1 kHz per point, {exp.substeps} plant substeps (the finest of the grid); baseline on "
          f"{baseline_points} random grid points; sweeps: median of {repeats}")
    rng = np.random.default_rng(0)
    per_step: dict[str, list[float]] = {"baseline": [], "reference": []}
    for i, j in rng.integers(0, 36, size=(baseline_points, 2)):
        e = exp.replace(sea={"stiffness": [float(full[i]), float(full[j])]})
        for key, fn in (("baseline", run_baseline), ("reference", run_experiment)):
            t0 = time.perf_counter()
            fn(e)
            per_step[key].append((time.perf_counter() - t0) / steps)
    base = statistics.median(per_step["baseline"])
    ref = statistics.median(per_step["reference"])
    rows = [["baseline per-step loop", f"{base * steps:.2f} / point", f"{base * 1e6:.1f}", "1.0×"],
            ["reference `run_experiment`, point by point", f"{ref * steps:.2f} / point",
             f"{ref * 1e6:.1f}", f"{base / ref:.1f}×"]]
    statuses = None

    def sweep(executor=None):
        batch = points if executor is None else -(-points // workers)
        return run_sweep(exp, k, k, executor=executor, progress=False, batch_size=batch)

    # one process, with tracemalloc on (numpy reports its buffers; <1 % overhead here)
    tracemalloc.start()
    t1, res = timed(sweep, 1)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    rows.append(["batched `run_sweep`, 1 process (1 run)", f"{t1:.1f}",
                 f"{t1 / (points * steps) * 1e6:.2f}", f"{base * points * steps / t1:.1f}×"])
    if workers > 1:
        with cf.ProcessPoolExecutor(workers) as ex:
            t2, res = timed(lambda: sweep(ex), repeats)
        rows.append([f"batched `run_sweep`, {workers} worker processes", f"{t2:.1f}",
                     f"{t2 / (points * steps) * 1e6:.2f}", f"{base * points * steps / t2:.1f}×"])
    statuses = {s: int(np.sum(res.status == s)) for s in ("ok", "limit", "diverged", "failed")}
    table(["method", "wall [s]", "µs/system-step", "ratio"], rows)
    print(f"statuses {statuses}")
    child = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    print(f"peak memory of the {points}-point sweep in one process: {peak / 2**20:.1f} MiB traced "
          f"(tracemalloc), process max RSS {rss:.0f} MiB; worker max RSS {child:.0f} MiB")


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--stride", type=int, default=1, help="W2 grid subsample stride (1 = full)")
    ap.add_argument("--workers", type=int, default=2, help="W2 worker processes (0/1 = none)")
    ap.add_argument("--baseline-points", type=int, default=3)
    ap.add_argument("--only", choices=["w1", "w2"], default=None)
    args = ap.parse_args()
    print(f"date {datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC, "
          f"{os.cpu_count()} cores, {platform.processor() or platform.machine()}, "
          f"load average {os.getloadavg()[0]:.2f}, OMP_WAIT_POLICY={os.environ['OMP_WAIT_POLICY']}")
    if args.only in (None, "w1"):
        w1(args.repeats)
    if args.only in (None, "w2"):
        w2(args.repeats, args.stride, args.workers, args.baseline_points)
    print(f"load average at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
