"""Bad input is refused before the work starts: quickly, in little memory, writing nothing (issue 10).

Each case runs ``sea-pin`` as a subprocess and measures its wall time and peak resident
memory (``ru_maxrss`` of the child from ``wait4``). Before the limits, ``--stiffness
1e30,1e30`` grew to 3 GB in 20 s, ``--duration 1e9`` ended in a numpy MemoryError and a
100000 x 100000 sweep grew to 5 GB in 20 s; a spring damping of 1e-9 Nms/rad (the motor
filter's h K/D <= 0.5 rule: 8e8 substeps per sample) grew to 8 GB in 30 s.
"""

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import sea_pin.laws.tracking as tracking
from sea_pin import Experiment, load_robot, run_experiment
from sea_pin.budget import MAX_MEMORY
from sea_pin.engine.loop import (
    CHUNK_BYTES,
    STAGE_BYTES,
    WORK_BYTES,
    Engine,
    make_systems,
    observe_progress,
)
from sea_pin.errors import ConfigurationError
from sea_pin.laws.paper import PaperLaw
from sea_pin.studies.design import optimise_stiffness

ROOT = Path(__file__).resolve().parents[1]
#: Most a refused command may take [s] and hold resident [bytes].
MAX_SECONDS = 10.0
MAX_RSS = 1024**3

DAMPING_1E9 = """robot = "paper-sim"
[sea]
damping = [1e-9, 1e-9]
"""

CASES = {
    "stiffness 1e30": (["simulate", "--stiffness", "1e30,1e30"], "needs 1.86e+14 RK4 substeps per sample"),
    "stiffness 1e12": (["simulate", "--stiffness", "1e12,1e12"],
                       "x 186057 RK4 substeps needs 1.86e+09 RK4 steps"),
    "duration 1e9": (["simulate", "--duration", "1e9"], "duration=1e+09 s is 1e+12 controller samples"),
    "sweep 1e5 x 1e5": (["sweep", "--k1", "100:800:100000", "--k2", "100:800:100000"],
                        "a 100000 x 100000 sweep of 10 s runs (10000000000 points x 10000 samples) "
                        "needs 1e+14"),
    "filter damping 1e-9": (["simulate", "EXP"], "x 800000000 RK4 substeps (h K/D <= 0.5"),
    "filter stiffness 1e10": (["simulate", "--stiffness", "1e10,1e10", "--duration", "1"],
                              "motor filter of 1 run(s) x 1001 samples x 6250000 RK4 substeps"),
    "plant memory": (["simulate", "--substeps", "100000000", "--duration", "0.001"],
                     "one sample of 1 run(s) at 100000000 RK4 substeps (the motor torques at its stage "
                     "times) would keep"),
    "design budget": (["design", "--robot", "paper-hw", "--budget", "1000000"],
                      "1000000 design runs of 10001 samples"),
    "reproduce grid": (["reproduce", "--grid", "100000"], "a 100000 x 100000 sweep"),
    "nnm points": (["nnm", "--points", "100000000"], "--points=100000000: at most 501 orbits"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_bad_input_ends_fast_in_little_memory_with_one_line_and_writes_nothing(case, tmp_path):
    argv, message = CASES[case]
    (tmp_path / "exp.toml").write_text(DAMPING_1E9)
    argv = [str(tmp_path / "exp.toml") if a == "EXP" else a for a in argv]
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src"), "CI": "1"}
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    t0 = time.monotonic()
    with (tmp_path / "err").open("wb") as err:
        proc = subprocess.Popen([sys.executable, "-m", "sea_pin.cli", *argv, "--out", "out"], cwd=cwd,
                                env=env, stdout=subprocess.DEVNULL, stderr=err)
    _, status, usage = os.wait4(proc.pid, 0)
    seconds = time.monotonic() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    stderr = (tmp_path / "err").read_text()
    assert proc.returncode == 2, stderr
    assert stderr.startswith("sea-pin: error: ") and stderr.count("\n") == 1, stderr
    assert message in stderr
    assert seconds < MAX_SECONDS
    assert usage.ru_maxrss * 1024 < MAX_RSS  # kilobytes on Linux
    assert list(cwd.iterdir()) == []  # no output folder, no temporary sibling


def test_the_generator_works_in_blocks_of_bounded_memory_with_the_same_bits(monkeypatch):
    # damping 3e-5 Nms/rad: the filter needs 467 substeps per sample, ~60 MB per 1000-sample chunk
    exp = Experiment(robot="paper-hw", duration=0.4, sea={"damping": [3e-5, 3e-5]})
    whole = run_experiment(exp)
    assert whole.info["generator_substeps"] == 467
    monkeypatch.setattr(tracking, "GENERATE_BLOCK", 7)  # one sample at a time
    blocks = run_experiment(exp)
    for key, value in whole.trajectory.arrays().items():
        np.testing.assert_array_equal(blocks.trajectory.arrays()[key], value, err_msg=key)
    assert blocks.summary == whole.summary


def test_a_chunk_of_fine_plant_steps_is_shortened_to_its_memory_bound():
    robot = load_robot("paper-hw")
    systems = make_systems(robot, 2.0, substeps=20_000)
    engine = Engine(systems, PaperLaw())
    assert engine.chunk == CHUNK_BYTES // (20_000 * 2 * STAGE_BYTES) == 209
    assert Engine(make_systems(robot, 2.0), PaperLaw()).chunk == 1000  # the default elsewhere
    # one sample of 1e8 substeps: its motor torques at the stage times, 2 x 1e8 x 2 joints x 16 B
    assert (2.0 * 100_000_000 * 2 * STAGE_BYTES + 2 * WORK_BYTES) / 1024**2 == pytest.approx(6104, abs=1)
    assert 6104 * 1024**2 > MAX_MEMORY
    with pytest.raises(ConfigurationError, match="one sample of 1 run.* would keep 6.1e\\+03 MiB"):
        make_systems(robot, 0.001, substeps=100_000_000)


def test_every_run_of_a_study_reports_to_an_observer():
    seen = []
    with observe_progress(seen.append):
        run_experiment(Experiment(robot="paper-hw", duration=0.5))
        run_experiment(Experiment(robot="paper-hw", duration=0.25, passive=True))
    run_experiment(Experiment(robot="paper-hw", duration=0.1))  # not observed any more
    assert sum(seen) == pytest.approx(0.75, abs=1e-12)


def test_the_design_progress_counts_runs():
    calls = []
    exp = Experiment(robot="paper-hw", duration=1.0)
    result = optimise_stiffness(exp, [[5.0, 8.0], [2.0, 3.0]], grid_points=1, budget=3,
                                progress=lambda done, total: calls.append((done, total)))
    assert calls == [(1, 3), (2, 3), (3, 3)] and result.n_evaluations == 3
