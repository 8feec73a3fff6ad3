"""Every sub-command runs from a clean environment, as a new user runs it (issue 10).

Each command of the README's CLI table (and ``nnm``) runs as a subprocess on a bundled robot
at a small size, in a fresh working directory with a fresh ``HOME`` and only ``PYTHONPATH``
pointing at this checkout: it must exit 0 and print no traceback. Results must replay from
anywhere: a run on a robot given as a *relative* parameter-file path is viewed and replayed
from another working directory, and after its folder has moved.
"""

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sea_pin.cli import COMMANDS

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def home(tmp_path_factory):
    """One fresh HOME for the module (matplotlib builds its font cache once)."""
    return tmp_path_factory.mktemp("home")


def sea_pin(*argv, cwd, home, code=0):
    """Run ``sea-pin ARGV`` in ``cwd`` with a clean environment; the completed process."""
    env = {"PATH": os.environ["PATH"], "HOME": str(home), "PYTHONPATH": str(ROOT / "src"), "CI": "1",
           "LANG": "C.UTF-8"}
    proc = subprocess.run([sys.executable, "-m", "sea_pin.cli", *map(str, argv)], cwd=cwd, env=env,
                          capture_output=True, text=True, check=False, timeout=600)
    assert "Traceback" not in proc.stderr + proc.stdout, proc.stderr
    assert proc.returncode == code, proc.stderr
    if code:
        assert proc.stderr.startswith("sea-pin: error: ") and proc.stderr.count("\n") == 1, proc.stderr
    return proc


@pytest.fixture(scope="module")
def project(tmp_path_factory, home):
    """A user's project: ``robots/myarm.toml`` (paper-hw's file under another name) and a run
    of it made from the project folder with the robot as a relative path."""
    proj = tmp_path_factory.mktemp("project")
    (proj / "robots").mkdir()
    shutil.copy(ROOT / "urdf" / "paper_hw.urdf", proj / "robots")
    text = (ROOT / "urdf" / "paper_hw.toml").read_text().replace('name = "paper-hw"', 'name = "myarm"')
    (proj / "robots" / "myarm.toml").write_text(text)
    proc = sea_pin("simulate", "--robot", "robots/myarm.toml", "--duration", "1", "--out", "run",
                   "--html", "run.html", cwd=proj, home=home)
    return proj, proc


def readme_commands():
    """The sub-commands of the README's command-line table."""
    text = (ROOT / "README.md").read_text()
    return set(re.findall(r"^\| `sea-pin ([a-z-]+)", text, flags=re.MULTILINE))


def test_the_readme_table_lists_real_commands_and_this_file_runs_each():
    covered = {"simulate", "modes", "sweep", "reproduce", "view", "design", "init-params", "nnm", "compare"}
    assert readme_commands() <= set(COMMANDS)
    assert readme_commands() <= covered
    assert set(COMMANDS) <= covered


def test_modes(tmp_path, home):
    text = sea_pin("modes", "--robot", "paper-hw", cwd=tmp_path, home=home).stdout
    assert "lambda0 = 4744.24 1/s^2" in text
    rep = json.loads(sea_pin("modes", "--robot", "paper-sim", "--json", cwd=tmp_path, home=home).stdout)
    assert len(rep["eigenvalues"]) == 2


def test_simulate_records_a_relative_robot_so_that_the_run_replays_anywhere(project, tmp_path, home):
    proj, proc = project
    run = proj / "run"
    assert "wrote run/trajectory.npz" in proc.stdout
    assert (proj / "run.html").stat().st_size > 100_000
    assert sorted(p.name for p in run.iterdir()) == ["experiment.toml", "summary.json", "trajectory.npz"]
    # experiment.toml: the robot relative to the file; summary.json: absolute
    assert 'robot = "../robots/myarm.toml"' in (run / "experiment.toml").read_text()
    summary = json.loads((run / "summary.json").read_text())
    recorded = summary["parameters"]["experiment"]
    assert recorded["robot"] == str((proj / "robots" / "myarm.toml").resolve())
    assert recorded["sea"]["stiffness"] == [7.0, 2.4] and recorded["sea"]["kd"] == "critical"
    assert summary["status"] == "ok" and summary["alpha"] > 2.0

    # from another working directory: view the folder, replay its experiment file
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    sea_pin("view", run, "--html", "page.html", cwd=elsewhere, home=home)
    assert (elsewhere / "page.html").stat().st_size > 100_000
    sea_pin("simulate", run / "experiment.toml", "--out", "replay", cwd=elsewhere, home=home)
    with np.load(run / "trajectory.npz") as a, np.load(elsewhere / "replay" / "trajectory.npz") as b:
        assert a.files == b.files
        for key in a.files:
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)

    # the project moved: the experiment file still finds its robot
    moved = tmp_path / "moved"
    shutil.copytree(proj, moved)
    sea_pin("simulate", moved / "run" / "experiment.toml", "--duration", "0.3", "--out", "short",
            cwd=elsewhere, home=home)
    short = json.loads((elsewhere / "short" / "summary.json").read_text())
    assert short["parameters"]["experiment"]["robot"] == str((moved / "robots" / "myarm.toml").resolve())


def test_a_rerun_replaces_its_own_output_but_no_other_folder(project, tmp_path, home):
    proj, _ = project
    out = tmp_path / "again"
    for _ in range(2):  # the second run replaces the first
        sea_pin("simulate", "--robot", "paper-hw", "--duration", "0.2", "--out", out, cwd=tmp_path, home=home)
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "mine.txt").write_text("keep me")
    proc = sea_pin("simulate", "--robot", "paper-hw", "--duration", "0.2", "--out", "notes", cwd=tmp_path,
                   home=home, code=2)
    assert "holds 'mine.txt', not an earlier 'sea-pin simulate' output" in proc.stderr
    assert sorted(p.name for p in (tmp_path / "notes").iterdir()) == ["mine.txt"]


def test_a_run_ending_before_its_window_is_incomplete_with_null_metrics(tmp_path, home):
    proc = sea_pin("simulate", "--robot", "paper-hw", "--amplitude", "0.1", "--duration", "0.2",
                   "--out", "run", cwd=tmp_path, home=home)
    assert "status incomplete: the run ended at t=0.2 s in phase 'excite'" in proc.stdout
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert s["status"] == "incomplete"
    assert "desired amplitude 0.000643 rad of the 0.1 rad target" in s["reason"]
    for key in ("alpha", "beta", "eigenvalue_variation", "max_link_tracking_error", "motor_energy", "energy"):
        assert s[key] is None, key


def test_generator_divergence_exits_3_and_writes_nothing(tmp_path, home):
    proc = sea_pin("simulate", "--robot", "paper-hw", "--xi", "-50", "--duration", "1", "--out", "run",
                   cwd=tmp_path, home=home, code=3)
    assert "the trajectory generator diverged at t=0.004 s" in proc.stderr
    assert list(tmp_path.iterdir()) == []


def test_a_negative_looking_value_reaches_the_real_validation(tmp_path, home):
    proc = sea_pin("simulate", "--stiffness", "-5,400", "--out", "run", cwd=tmp_path, home=home, code=2)
    assert "stiffness=[-5.0, 400.0] [Nm/rad]: entries [0] must be positive" in proc.stderr
    assert list(tmp_path.iterdir()) == []


def test_sweep(tmp_path, home):
    proc = sea_pin("sweep", "--robot", "paper-hw", "--k1", "5:8:2", "--k2", "2:3:2", "--amplitude", "0.1",
                   "--duration", "1", "--out", "sweep", cwd=tmp_path, home=home)
    assert "status: ok 4, limit 0, incomplete 0, diverged 0, failed 0" in proc.stdout
    names = {p.name for p in (tmp_path / "sweep").iterdir()}
    assert {"sweep.npz", "summary.json", "points.jsonl", "alpha.png", "beta.png", "points"} <= names
    assert list((tmp_path / "sweep" / "checkpoints").iterdir()) == []


def test_design(project, tmp_path, home):
    proj, _ = project
    proc = sea_pin("design", proj / "run" / "experiment.toml", "--bounds", "5:8,2:3", "--grid-points", "1",
                   "--budget", "3", "--out", "design", cwd=tmp_path, home=home)
    assert "alpha-optimal stiffness over 3 runs" in proc.stdout
    design = json.loads((tmp_path / "design" / "design.json").read_text())
    assert design["optimum"]["n_evaluations"] == 3
    # the candidates really run: the file's [sea] stiffness does not override them (it did: one alpha)
    history = design["optimum"]["history"]
    assert len({tuple(e["stiffness"]) for e in history}) == 3 and len({e["alpha"] for e in history}) == 3


def test_nnm(tmp_path, home):
    proc = sea_pin("nnm", "--robot", "paper-hw", "--points", "3", "--max-energy", "0.05", "--out", "nnm",
                   "--html", "nnm/family.html", cwd=tmp_path, home=home)
    assert "stop: energy reached" in proc.stdout
    assert {p.name for p in (tmp_path / "nnm").iterdir()} == {"backbone.npz", "orbits.npz", "summary.json",
                                                              "backbone.png", "generator.png", "orbits.png",
                                                              "family.html"}


def test_compare(tmp_path, home):
    proc = sea_pin("compare", "--robot", "paper-hw", "--laws", "paper,nnm", "--duration", "3",
                   "--out", "cmp", cwd=tmp_path, home=home)
    assert "| paper | ok |" in proc.stdout and "| nnm | ok |" in proc.stdout
    assert [p.name for p in tmp_path.iterdir()] == ["cmp"]  # no temporary folder left
    data = json.loads((tmp_path / "cmp" / "compare.json").read_text())
    assert set(data["laws"]) == {"paper", "nnm"}
    for name in ("paper", "nnm"):
        assert abs(data["laws"][name]["nominal"]["amplitude_error"]) < 2e-4
    sea_pin("compare", "--robot", "paper-hw", "--laws", "paper,bogus", "--out", "cmp2", cwd=tmp_path,
            home=home, code=2)
    assert not (tmp_path / "cmp2").exists()


def test_init_params_then_modes(tmp_path, home):
    sea_pin("init-params", "double_pendulum", "--out", "dp.toml", cwd=tmp_path, home=home)
    assert oct((tmp_path / "dp.toml").stat().st_mode & 0o777) == oct(0o666 & ~_umask())
    assert "lambda0 = " in sea_pin("modes", "--robot", "dp.toml", cwd=tmp_path, home=home).stdout
    proc = sea_pin("init-params", "double_pendulum", "--out", "dp.toml", cwd=tmp_path, home=home, code=2)
    assert "exists already" in proc.stderr


@pytest.mark.slow
def test_reproduce_quick(tmp_path, home):
    proc = sea_pin("reproduce", "--quick", "--out", "rep", cwd=tmp_path, home=home)
    assert "wrote rep/report.md and rep/reproduce.json" in proc.stdout
    rep = tmp_path / "rep"
    assert (rep / "report.md").stat().st_size > 1000 and (rep / "sweep" / "sweep.npz").is_file()
    assert [p.name for p in tmp_path.iterdir()] == ["rep"]  # no temporary folder left
    for path in rep.rglob("*"):
        mode = path.stat().st_mode & 0o777
        assert mode == (0o777 if path.is_dir() else 0o666) & ~_umask(), path


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask
