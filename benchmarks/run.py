"""Benchmarks W1 and W2 (not tests): print tables with medians, core count and date.

W1: one paper-hw run, 20 s at 1 kHz closed loop: the batched engine with a batch of one,
    the reference path (run_experiment) and the per-step loop of baseline.py.
W2: a 36 x 36 sweep over [100, 800]^2 on paper-sim, 10 s per run at 1 kHz: the batched
    engine on a subsample of the grid (``--stride``; 1 = the full grid) against the
    baseline on a few grid points, per system-step; the peak memory of the batched run.

Usage: ``python benchmarks/run.py [--repeats 3] [--stride 3] [--threads 1 2]``.
OMP_WAIT_POLICY=passive is set before Pinocchio loads (see sea_pin.batch.DEFAULT_THREADS).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "passive")

import argparse  # noqa: E402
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

from baseline import run_baseline  # noqa: E402
from sea_pin.batch import run_batch  # noqa: E402
from sea_pin.experiment import Experiment, run_experiment  # noqa: E402
from sea_pin.sweep import grid_substeps  # noqa: E402


def timed(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times


def w1(repeats, threads):
    exp = Experiment(robot="paper-hw", duration=20.0, feedforward="average")
    k = np.array([list(exp.load_robot().params.stiffness)])
    steps = int(round(exp.duration * 1000))
    rows = []
    t_base, _ = timed(lambda: run_baseline(exp), repeats)
    rows.append(("baseline per-step loop (baseline.py)", t_base))
    t_ref, _ = timed(lambda: run_experiment(exp), repeats)
    rows.append(("reference run_experiment", t_ref))
    for nt in threads:
        t_b, _ = timed(lambda nt=nt: run_batch(exp, k, num_threads=nt), repeats)
        rows.append((f"batched engine, batch of 1, {nt} thread(s)", t_b))
    print(f"\nW1: one paper-hw run, 20 s at 1 kHz ({steps} steps), median of {repeats}")
    print(f"| {'method':<46} | {'time [s]':>9} | {'us/step':>8} | {'speed-up vs baseline':>20} |")
    print(f"|{'-' * 48}|{'-' * 11}|{'-' * 10}|{'-' * 22}|")
    for name, t in rows:
        print(f"| {name:<46} | {t:9.2f} | {t / steps * 1e6:8.1f} | {t_base / t:19.2f}x |")


def w2(repeats, stride, threads, baseline_points, dtau, memory=True):
    k = np.linspace(100.0, 800.0, 36)
    sub = k[::stride]
    grid = np.array([[a, b] for a in sub for b in sub])
    exp = Experiment(robot="paper-sim", duration=10.0, feedforward="average")
    # as sea_pin.sweep.run_sweep does: one plant step for the whole 36 x 36 grid
    full = np.array([[a, b] for a in k for b in k])
    exp = exp.replace(substeps=grid_substeps(exp, full))
    print(f"W2 plant substeps (finest of the grid): {exp.substeps}")
    steps = int(round(exp.duration * 1000))
    rng = np.random.default_rng(0)
    pick = rng.choice(len(grid), size=baseline_points, replace=False)
    per_step = []
    for idx in pick:
        e = exp.replace(sea={"stiffness": list(grid[idx])})
        t0 = time.perf_counter()
        run_baseline(e)
        per_step.append((time.perf_counter() - t0) / steps)
    base = statistics.median(per_step)
    print(f"\nW2: 36x36 sweep over [100, 800]^2 on paper-sim, 10 s at 1 kHz per point; "
          f"batched engine on every {stride}. grid value ({len(grid)} of 1296 points), median "
          f"of {repeats}; baseline on {baseline_points} random grid points")
    print(f"| {'method':<40} | {'wall [s]':>9} | {'us/system-step':>14} | {'ratio':>8} |")
    print(f"|{'-' * 42}|{'-' * 11}|{'-' * 16}|{'-' * 10}|")
    print(f"| {'baseline per-step loop':<40} | {base * steps:9.2f} | {base * 1e6:14.2f} | "
          f"{1.0:7.1f}x |")
    statuses = None
    for nt in threads:
        t, _ = timed(lambda nt=nt: run_batch(exp, grid, num_threads=nt, dtau=dtau), repeats)
        ps = t / (len(grid) * steps)
        print(f"| {f'batched, {nt} thread(s), dtau={dtau}':<40} | {t:9.2f} | {ps * 1e6:14.2f} | "
              f"{base / ps:7.1f}x |")
    if not memory:
        return
    tracemalloc.start()
    recs = run_batch(exp, grid, num_threads=threads[0], dtau=dtau)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    statuses = {s: sum(r["status"] == s for r in recs) for s in ("ok", "limit", "diverged", "failed")}
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak traced memory of the batched run: {peak / 2**20:.1f} MiB "
          f"(process max RSS {rss:.0f} MiB); statuses {statuses}")


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--stride", type=int, default=3, help="W2 grid subsample stride (1 = full)")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--baseline-points", type=int, default=3)
    ap.add_argument("--only", choices=["w1", "w2"], default=None)
    ap.add_argument("--no-memory", action="store_true", help="skip the tracemalloc run of W2")
    ap.add_argument("--dtau", choices=["exact", "fd"], default="fd",
                    help="d tau_d/dt in the batched engine (sea_pin.batch.DTAU_METHODS)")
    args = ap.parse_args()
    print(f"date {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC, "
          f"{os.cpu_count()} cores, {platform.processor() or platform.machine()}, "
          f"load average {os.getloadavg()[0]:.2f}, OMP_WAIT_POLICY={os.environ['OMP_WAIT_POLICY']}")
    if args.only in (None, "w1"):
        w1(args.repeats, args.threads)
    if args.only in (None, "w2"):
        w2(args.repeats, args.stride, args.threads, args.baseline_points, args.dtau,
           not args.no_memory)


if __name__ == "__main__":
    main()
