"""A sweep killed with SIGKILL and resumed loses no work and gives the same bits (issue 10).

``sea-pin sweep --workers 2 --checkpoint-every 0.5`` runs as a subprocess three times: once
uninterrupted; once killed with SIGKILL when it has used 70 % of the uninterrupted run's
time; once resumed with ``--resume``. The resumed ``sweep.npz`` must equal the uninterrupted
one byte for byte, and the resumed run must take less than half the uninterrupted time.

Time is CPU time of the whole process tree (the sweep, its two workers and the progress
queue's manager): this machine's two cores are shared, so wall-clock time measures the other
jobs as much as the sweep. Wall-clock times are reported alongside.
"""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

#: 64 points in 4 shards of 16 (two per worker), 20 s runs: ~33 CPU-s, ~18 s on two idle cores.
#: Long enough that the processes' start (imports, ~4 CPU-s for the sweep, its workers and the
#: manager, paid again on resuming) stays small beside the work. A shard's chunk (1000
#: samples) takes ~0.5 s: checkpoints every 0.5 s save after about every chunk.
SWEEP = ["sweep", "--robot", "paper-sim", "--k1", "100:800:8", "--k2", "100:800:8", "--duration", "20",
         "--workers", "2", "--batch-size", "16", "--checkpoint-every", "0.5"]
#: When the run is killed, as a share of the uninterrupted run's time.
KILL_AT = 0.7
#: The resumed run must take less than this share of the uninterrupted run's time.
RESUMED_SHARE = 0.5


def _env():
    src = str(Path(__file__).resolve().parents[1] / "src")
    return {**os.environ, "PYTHONPATH": src, "CI": "1"}


def _wait(proc):
    """Wait for ``proc``; its CPU time [s] with every descendant it reaped (workers, manager)."""
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    return usage.ru_utime + usage.ru_stime


def _tree_cpu(root):
    """CPU time [s] used so far by ``root`` and its live and reaped descendants."""
    total = 0.0
    for p in [root, *root.children(recursive=True)]:
        try:
            t = p.cpu_times()
        except psutil.Error:
            continue
        total += t.user + t.system + t.children_user + t.children_system
    return total


def _sweep(out, *extra):
    """Start the sweep into ``out``; its stderr goes to ``out``'s sibling ``<name>.err``."""
    cmd = [sys.executable, "-m", "sea_pin.cli", *SWEEP, "--out", str(out), *extra]
    with out.with_suffix(".err").open("ab") as err:
        return subprocess.Popen(cmd, env=_env(), stdout=subprocess.DEVNULL, stderr=err)


def _stderr(out):
    return out.with_suffix(".err").read_text()


@pytest.mark.slow
def test_a_sweep_killed_at_70_percent_resumes_to_the_same_bits_in_less_than_half_the_time(tmp_path):
    t0 = time.monotonic()
    proc = _sweep(tmp_path / "whole")
    cpu_whole = _wait(proc)
    wall_whole = time.monotonic() - t0
    assert proc.returncode == 0, _stderr(tmp_path / "whole")

    killed = tmp_path / "killed"
    t0 = time.monotonic()
    proc = _sweep(killed)
    root = psutil.Process(proc.pid)
    family = []
    while _tree_cpu(root) < KILL_AT * cpu_whole:
        assert proc.poll() is None, "the sweep ended before it could be killed"
        family = root.children(recursive=True) or family
        time.sleep(0.05)
    family = root.children(recursive=True) or family
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    wall_killed = time.monotonic() - t0
    # the workers and the manager end with their parent (die_with_parent)
    _, alive = psutil.wait_procs(family, timeout=5)
    for p in alive:
        p.kill()
    assert not alive, f"{len(alive)} processes outlived the killed sweep"
    assert len(family) >= 3  # two workers and the manager were running
    assert not (killed / "sweep.npz").exists()
    assert list((killed / "checkpoints").iterdir()), "no checkpoint was written before the kill"

    t0 = time.monotonic()
    proc = _sweep(killed, "--resume")
    cpu_resumed = _wait(proc)
    wall_resumed = time.monotonic() - t0
    assert proc.returncode == 0, _stderr(killed)

    assert (killed / "sweep.npz").read_bytes() == (tmp_path / "whole" / "sweep.npz").read_bytes()
    assert sorted((killed / "checkpoints").iterdir()) == []  # finished shards leave no state behind
    print(f"uninterrupted {cpu_whole:.1f} CPU-s ({wall_whole:.1f} s), killed after {wall_killed:.1f} s, "
          f"resumed {cpu_resumed:.1f} CPU-s ({wall_resumed:.1f} s): {cpu_resumed / cpu_whole:.2f} of the "
          "time")
    assert cpu_resumed < RESUMED_SHARE * cpu_whole
