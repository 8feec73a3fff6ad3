"""Benchmarks W1 and W2 (not tests): print tables with medians, core count and date.

W1: one paper-hw run, 20 s at 1 kHz closed loop: ``run_experiment`` (the engine, a batch of
    one), the same on the code before the one-engine refactor, and the per-step loop of
    baseline.py.
W2: the 36 x 36 sweep over [100, 800]^2 on paper-sim, 10 s per point at 1 kHz, through
    ``run_sweep`` in one process and over two worker processes, now and before the refactor,
    against the baseline on a few random grid points, per system-step; and the peak memory.

"Before" is a checkout of ``--before`` (default: the last commit before the one-engine
refactor), extracted with ``git archive`` into a temporary folder and timed in a child process
interleaved with the current code, so every ratio divides two medians of the same run. W2's
sweeps of both codes run in fresh child processes (W1's current runs in this one).

Usage: ``python benchmarks/run.py [--repeats 3] [--stride 1] [--workers 2] [--only w1|w2]
[--before REV | --no-before]``. OMP_WAIT_POLICY=passive is set before Pinocchio loads.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "passive")

import argparse  # noqa: E402
import datetime  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import tracemalloc  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))

from baseline import run_baseline  # noqa: E402
from sea_pin.studies.experiment import Experiment, run_experiment  # noqa: E402
from sea_pin.studies.sweep import grid_substeps, run_sweep  # noqa: E402

#: The last commit before the one-engine refactor (issue 11).
BEFORE_ENGINE = "f414959"

#: Timing code run by the "before" checkout (its own API), printing JSON.
BEFORE_W1 = """
import json, sys, time
from sea_pin.experiment import Experiment, run_experiment
exp = Experiment(robot="paper-hw", duration=20.0, feedforward="average")
t0 = time.perf_counter(); run_experiment(exp); print(json.dumps(time.perf_counter() - t0))
"""
#: W2's sweep in a fresh child process, for the API of either code (its module names filled
#: in); prints its time, peak RSS and the points' statuses as JSON.
W2_CODE = """
import concurrent.futures as cf, json, resource, sys, time
import numpy as np
from sea_pin.{experiment} import Experiment
from sea_pin.{sweep} import grid_substeps, run_sweep
stride, workers = int(sys.argv[1]), int(sys.argv[2])
full = np.linspace(100.0, 800.0, 36)
k = full[::stride]
exp = Experiment(robot="paper-sim", duration=10.0, feedforward="average")
exp = exp.replace(substeps=grid_substeps(exp, [(a, b) for a in full for b in full]))
points = k.size ** 2
t0 = time.perf_counter()
if workers > 1:
    with cf.ProcessPoolExecutor(workers) as ex:
        res = run_sweep(exp, k, k, executor=ex, progress=False, batch_size=-(-points // workers))
else:
    res = run_sweep(exp, k, k, progress=False, batch_size=points)
t = time.perf_counter() - t0
rss = resource.getrusage(resource.RUSAGE_SELF if workers <= 1 else resource.RUSAGE_CHILDREN).ru_maxrss
status = np.asarray(getattr(res, "status", []))
statuses = {{s: int(np.sum(status == s)) for s in ("ok", "limit", "incomplete", "diverged", "failed")}}
print(json.dumps({{"t": t, "rss_mib": rss / 1024, "statuses": statuses}}))
"""
BEFORE_W2 = W2_CODE.format(experiment="experiment", sweep="sweep")
NOW_W2 = W2_CODE.format(experiment="studies.experiment", sweep="studies.sweep")

#: This checkout's sources (what NOW_W2 imports).
SRC = Path(__file__).resolve().parents[1] / "src"


def run_child(src: Path, code: str, *args: object):
    """Run ``code`` in a fresh interpreter that imports sea_pin from ``src``; its last line as JSON."""
    env = {**os.environ, "PYTHONPATH": str(src)}
    out = subprocess.run([sys.executable, "-c", code, *map(str, args)], env=env, check=True,
                         capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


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


class Before:
    """The code of an older commit, extracted beside this run, timed in child processes."""

    def __init__(self, rev: str) -> None:
        repo = Path(__file__).resolve().parents[1]
        self.rev = subprocess.run(["git", "-C", str(repo), "rev-parse", "--short", rev], check=True,
                                  capture_output=True, text=True).stdout.strip()
        self.tmp = tempfile.TemporaryDirectory(prefix="sea_pin-before-")
        archive = subprocess.run(["git", "-C", str(repo), "archive", self.rev, "src", "urdf"], check=True,
                                 capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", self.tmp.name], input=archive, check=True)

    def run(self, code: str, *args: object):
        """``code``'s JSON result in a child process that imports this checkout."""
        return run_child(Path(self.tmp.name) / "src", code, *args)


def w1(repeats, before):
    exp = Experiment(robot="paper-hw", duration=20.0, feedforward="average")
    steps = int(round(exp.duration * 1000))
    run_experiment(exp.replace(duration=1.0))  # imports and caches warm
    now, old = [], []
    for _ in range(repeats):  # interleaved, so that a change of load hits both alike
        t0 = time.perf_counter()
        run_experiment(exp)
        now.append(time.perf_counter() - t0)
        if before is not None:
            old.append(float(before.run(BEFORE_W1)))
    base_t, _ = timed(lambda: run_baseline(exp), max(1, repeats // 2))
    rows = [("baseline per-step loop (baseline.py)", base_t)]
    if before is not None:
        rows.append((f"`run_experiment` before the engine ({before.rev})", statistics.median(old)))
    rows.append(("`run_experiment` (the engine, a batch of one)", statistics.median(now)))
    print(f"\nW1: one paper-hw run, 20 s at 1 kHz ({steps} steps), median of {repeats}")
    table(["method", "time [s]", "µs/step", "speed-up"],
          [[name, f"{t:.2f}", f"{t / steps * 1e6:.1f}", f"{base_t / t:.2f}×"] for name, t in rows])
    if before is not None:
        print(f"now / before: {statistics.median(now) / statistics.median(old):.3f} "
              f"(runs: now {[round(x, 2) for x in now]}, before {[round(x, 2) for x in old]})")


def w2(repeats, stride, workers, baseline_points, before):
    full = np.linspace(100.0, 800.0, 36)
    k = full[::stride]
    exp = Experiment(robot="paper-sim", duration=10.0, feedforward="average")
    # as run_sweep does: one plant step for the whole 36 x 36 grid
    exp = exp.replace(substeps=grid_substeps(exp, [(a, b) for a in full for b in full]))
    steps = int(round(exp.duration * 1000))
    points = k.size**2
    print(f"\nW2: {k.size}x{k.size} sweep over [100, 800]^2 on paper-sim ({points} points), 10 s at "
          f"1 kHz per point, {exp.substeps} plant substeps (the finest of the grid); baseline on "
          f"{baseline_points} random grid points; sweeps: median of {repeats}")
    rng = np.random.default_rng(0)
    per_step = []
    for i, j in rng.integers(0, 36, size=(baseline_points, 2)):
        t0 = time.perf_counter()
        run_baseline(exp.replace(sea={"stiffness": [float(full[i]), float(full[j])]}))
        per_step.append((time.perf_counter() - t0) / steps)
    base = statistics.median(per_step)
    rows = [["baseline per-step loop", f"{base * steps:.2f} / point", f"{base * 1e6:.1f}", "1.0×"]]

    def row(name, t):
        return [name, f"{t:.1f}", f"{t / (points * steps) * 1e6:.2f}", f"{base * points * steps / t:.1f}×"]

    # both codes run in fresh child processes, one after the other, so that neither inherits this
    # process's heap or the state left by W1 and the baseline runs
    def now(workers_):
        runs = [run_child(SRC, NOW_W2, stride, workers_) for _ in range(repeats)]
        return statistics.median(r["t"] for r in runs), runs[-1]

    if before is not None:
        old1 = statistics.median(before.run(BEFORE_W2, stride, 1)["t"] for _ in range(repeats))
        rows.append(row(f"`run_sweep` before the engine ({before.rev}), 1 process", old1))
    t1, last = now(1)
    rss = last["rss_mib"]
    rows.append(row("`run_sweep` (the engine), 1 process", t1))
    ratios = [] if before is None else [("1 process", t1 / old1)]
    worker_rss = None
    if workers > 1:
        if before is not None:
            old2 = statistics.median(before.run(BEFORE_W2, stride, workers)["t"] for _ in range(repeats))
            name = f"`run_sweep` before the engine ({before.rev}), {workers} worker processes"
            rows.append(row(name, old2))
        t2, last = now(workers)
        worker_rss = last["rss_mib"]
        rows.append(row(f"`run_sweep` (the engine), {workers} worker processes", t2))
        if before is not None:
            ratios.append((f"{workers} workers", t2 / old2))
    table(["method", "wall [s]", "µs/system-step", "ratio"], rows)
    print(f"statuses {last['statuses']}")
    for name, r in ratios:
        print(f"now / before ({name}): {r:.3f}")
    # memory, apart from the timings (tracemalloc slows numpy's allocations): the same grid with
    # runs of a tenth of the length; only per-point summaries and one time chunk are kept, so the
    # peak does not grow with the run's length
    tracemalloc.start()
    run_sweep(exp.replace(duration=1.0), k, k, progress=False, batch_size=points)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    print(f"memory of the {points}-point sweep in one process: max RSS {rss:.0f} MiB (10 s runs), "
          f"{peak / 2**20:.1f} MiB traced by tracemalloc (1 s runs)"
          + ("" if worker_rss is None else f"; largest worker's max RSS {worker_rss:.0f} MiB"))


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--stride", type=int, default=1, help="W2 grid subsample stride (1 = full)")
    ap.add_argument("--workers", type=int, default=2, help="W2 worker processes (0/1 = none)")
    ap.add_argument("--baseline-points", type=int, default=3)
    ap.add_argument("--only", choices=["w1", "w2"], default=None)
    ap.add_argument("--before", default=BEFORE_ENGINE,
                    help="commit to compare with (default: the last one before the engine)")
    ap.add_argument("--no-before", action="store_true", help="do not time an older commit")
    args = ap.parse_args()
    print(f"date {datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC, "
          f"{os.cpu_count()} cores, {platform.processor() or platform.machine()}, "
          f"load average {os.getloadavg()[0]:.2f}, OMP_WAIT_POLICY={os.environ['OMP_WAIT_POLICY']}")
    before = None if args.no_before else Before(args.before)
    if args.only in (None, "w1"):
        w1(args.repeats, before)
    if args.only in (None, "w2"):
        w2(args.repeats if args.stride > 1 else 1, args.stride, args.workers, args.baseline_points, before)
    print(f"load average at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
