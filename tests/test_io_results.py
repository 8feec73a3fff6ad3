"""sea_pin.io: every result type saved and loaded back, in files that hold no pickled objects."""

from __future__ import annotations

import dataclasses
import json
import math
import zipfile

import numpy as np
import pytest

from sea_pin import Experiment, run_experiment
from sea_pin.engine.results import RunResult
from sea_pin.errors import ConfigurationError
from sea_pin.io import (
    load,
    load_comparison,
    load_design,
    load_run,
    load_sweep,
    save,
    save_comparison,
    save_design,
    save_run,
    save_sweep,
)
from sea_pin.studies.compare import compare_laws
from sea_pin.studies.design import DesignResult, Evaluation
from sea_pin.studies.sweep import SweepResult


@pytest.fixture(scope="module")
def run() -> RunResult:
    return run_experiment(Experiment(robot="paper-hw", duration=1.0))


def _no_pickles(path) -> None:
    """Every member of an .npz is a plain .npy array that loads without unpickling."""
    with zipfile.ZipFile(path) as zf:
        assert all(name.endswith(".npy") for name in zf.namelist())
    with np.load(path, allow_pickle=False) as z:
        for key in z.files:
            assert z[key].dtype != object, key


def test_a_run_comes_back_with_its_numbers_and_time_series(run, tmp_path):
    folder = save_run(run, tmp_path / "run", extra={"note": "hello"})
    assert sorted(p.name for p in folder.iterdir()) == ["summary.json", "trajectory.npz"]
    _no_pickles(folder / "trajectory.npz")
    back = load_run(folder)
    assert back.summary == json.loads(json.dumps({**run.summary, "note": "hello"}, allow_nan=False))
    assert back.info["note"] == "hello"  # an extra entry comes back as info
    for name in ("t", "q", "dq", "theta", "dtheta", "tau_m", "lambda1"):
        np.testing.assert_array_equal(getattr(back, name), getattr(run, name), err_msg=name)
    for name in ("q_d", "theta_d", "xi", "amplitude"):
        np.testing.assert_array_equal(getattr(back.desired, name), getattr(run.desired, name), err_msg=name)
    assert back.metrics == run.metrics and back.limits == run.limits and back.phases == run.phases
    assert isinstance(load(folder), RunResult)


def test_saving_twice_gives_the_same_bytes_and_no_temporary_files(run, tmp_path):
    a, b = save_run(run, tmp_path / "a"), save_run(run, tmp_path / "b")
    save_run(run, a)  # replaces its own files
    for name in ("summary.json", "trajectory.npz"):
        assert (a / name).read_bytes() == (b / name).read_bytes()
    assert sorted(p.name for p in a.iterdir()) == ["summary.json", "trajectory.npz"]


def test_a_run_without_time_series_writes_only_its_summary(run, tmp_path):
    folder = save_run(run.without_trajectory(), tmp_path / "point")
    assert [p.name for p in folder.iterdir()] == ["summary.json"]
    back = load_run(folder)
    assert back.trajectory is None and back.alpha == run.alpha


def _sweep(run: RunResult) -> SweepResult:
    """A 2 x 2 sweep result from one run and three variants: ok, limit, failed, incomplete."""
    failed = RunResult.of_error("failed", ConfigurationError("no"), robot=run.robot, law=run.law,
                                stiffness=run.stiffness * 2, lambda0=float("nan"),
                                motor_loop_margin=np.array([]))
    points = (run, dataclasses.replace(run, status="limit", stiffness=run.stiffness * 1.5), failed,
              dataclasses.replace(run, status="incomplete", metrics=None, stiffness=run.stiffness * 3))
    return SweepResult(k1=[6.0, 9.0], k2=[3.0, 4.5], points=tuple(p.without_trajectory() for p in points),
                       joints=(0, 1), experiment=Experiment(robot="paper-hw").to_dict())


def test_a_sweep_comes_back_point_for_point(run, tmp_path):
    sweep = _sweep(run)
    folder = save_sweep(sweep, tmp_path / "sweep")
    assert sorted(p.name for p in folder.iterdir()) == ["points.jsonl", "summary.json", "sweep.npz"]
    _no_pickles(folder / "sweep.npz")
    back = load_sweep(folder)
    assert back.joints == (0, 1) and back.experiment == sweep.experiment
    np.testing.assert_array_equal(back.k1, sweep.k1)
    for key in ("alpha", "beta", "lambda0", "max_amplitude"):
        np.testing.assert_array_equal(back.array(key), sweep.array(key), err_msg=key)
    np.testing.assert_array_equal(back.status, sweep.status)
    assert back.summary() == sweep.summary()
    for a, b in zip(back.points, sweep.points, strict=True):
        np.testing.assert_array_equal(a.final_state, b.final_state)
        assert a.reason == b.reason
    assert isinstance(load(folder), SweepResult)


def test_a_design_comes_back_with_undefined_numbers_as_nan(tmp_path):
    history = (Evaluation((400.0, 300.0), 0.9, 0.8, "ok", "grid"),
               Evaluation((800.0, 300.0), math.nan, math.nan, "diverged", "local"))
    design = DesignResult(stiffness=np.array([400.0, 300.0]), alpha=0.9, beta=0.8, n_evaluations=2,
                          history=history, grid_best_alpha=0.9, bounds=np.array([[100.0, 800.0]] * 2))
    path = save_design(design, tmp_path / "design", context={"robot": "paper-sim"})
    data = json.loads(path.read_text())
    assert data["robot"] == "paper-sim" and data["optimum"]["history"][1]["alpha"] is None
    back = load_design(tmp_path / "design")
    np.testing.assert_array_equal(back.stiffness, design.stiffness)
    np.testing.assert_array_equal(back.bounds, design.bounds)
    assert back.history[0] == history[0] and math.isnan(back.history[1].alpha)
    assert back.history[1].status == "diverged" and back.to_dict() == design.to_dict()
    assert isinstance(load(tmp_path / "design"), DesignResult)


def test_a_comparison_comes_back_without_its_time_series(tmp_path):
    c = compare_laws("paper-hw", ("paper", "threshold"), duration=3.0)
    files = save_comparison(c, tmp_path / "cmp")
    assert sorted(p.name for p in files) == ["compare.json", "runs.jsonl"]
    back = load_comparison(tmp_path / "cmp")
    assert back.to_dict() == json.loads(json.dumps(c.to_dict(), allow_nan=False))
    assert back.laws == ("paper", "threshold")
    np.testing.assert_array_equal(back.robot.params.stiffness, c.robot.params.stiffness)
    assert back.robot.name == "paper-hw"
    for name in back.laws:
        for a, b in zip(back.runs[name].results, c.runs[name].results, strict=True):
            assert a.trajectory is None and a.summary == json.loads(json.dumps(b.summary, allow_nan=False))
    assert save(back, tmp_path / "again") == tmp_path / "again"
    assert (tmp_path / "again" / "runs.jsonl").read_text() == (tmp_path / "cmp" / "runs.jsonl").read_text()


def test_a_folder_without_a_result_and_an_unknown_type_are_refused(tmp_path):
    with pytest.raises(ConfigurationError, match="holds no saved result"):
        load(tmp_path)
    with pytest.raises(ConfigurationError, match="cannot save a dict"):
        save({"alpha": 1.0}, tmp_path)  # type: ignore[arg-type]
