"""A run's record describes the run that happened, and replays it (issue 10)."""

import json
import os

import numpy as np
import pytest

from sea_pin import Experiment, load_robot, run_experiment, shape_robot
from sea_pin.io import load_run, save_run


def assert_same_run(a, b):
    arrays_a, arrays_b = a.trajectory.arrays(), b.trajectory.arrays()
    assert arrays_a.keys() == arrays_b.keys()
    for key, value in arrays_a.items():
        np.testing.assert_array_equal(arrays_b[key], value, err_msg=key)


@pytest.fixture(scope="module")
def given_robot():
    """paper-hw with springs other than its file's, run as a robot object."""
    robot = load_robot("paper-hw", stiffness=[6, 3])
    return robot, run_experiment(Experiment(duration=1.0), robot=robot)


def test_a_given_robot_is_recorded_with_its_actual_sea_parameters(given_robot):
    robot, result = given_robot
    recorded = result.parameters["experiment"]
    assert recorded["robot"] == "paper-hw" and result.parameters["robot"] == "paper-hw"
    sea = recorded["sea"]
    assert sea["stiffness"] == [6.0, 3.0] and sea["damping"] == [0.01, 0.01]
    assert sea["motor_inertia"] == [0.005, 0.005] and sea["kp"] == [1000.0, 1000.0]
    assert sea["kd"] == "critical"
    assert sea["rate_hz"] == 1000.0 and sea["q_star"] == [0.0, 0.0]
    assert sea["deflection_limit"] == [0.35, 0.35] and sea["torque_limit"] == [20.0, 20.0]
    assert recorded["substeps"] == 5 and recorded["seed"]["direction"] == [1.0, 1.0]
    assert recorded["schedule"]["phase"][0]["until_amplitude"] == 0.15
    assert result.parameters["stiffness"] == [6.0, 3.0]
    # the paper-hw robot with these springs, not the default paper-sim
    assert result.summary["lambda0"] == pytest.approx(shape_robot(robot).lambda0, rel=1e-12)


def test_the_record_replays_the_same_run(given_robot, tmp_path):
    _, result = given_robot
    replay = run_experiment(Experiment.from_mapping(result.parameters["experiment"]))
    assert_same_run(result, replay)
    # through summary.json (JSON-safe) and through an experiment file
    save_run(result, tmp_path / "run")
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert_same_run(result, run_experiment(Experiment.from_mapping(summary["parameters"]["experiment"])))
    Experiment.from_mapping(summary["parameters"]["experiment"]).to_toml(tmp_path / "exp.toml")
    assert_same_run(result, run_experiment(Experiment.from_toml(tmp_path / "exp.toml")))
    assert load_run(tmp_path / "run").parameters == summary["parameters"]


def test_an_experiment_on_a_robot_object_runs_and_writes_that_robot(given_robot, tmp_path):
    robot, result = given_robot
    exp = Experiment(robot=robot, duration=1.0)
    assert exp.to_dict()["robot"] == "paper-hw" and exp.to_dict()["sea"]["stiffness"] == [6.0, 3.0]
    assert_same_run(result, run_experiment(exp))
    exp.to_toml(tmp_path / "exp.toml")
    mode = (tmp_path / "exp.toml").stat().st_mode & 0o777
    mask = os.umask(0)
    os.umask(mask)
    assert mode == 0o666 & ~mask
    assert_same_run(result, run_experiment(Experiment.from_toml(tmp_path / "exp.toml")))


def test_a_given_robot_is_run_as_given_without_the_experiments_overrides():
    robot = load_robot("paper-hw", stiffness=[6, 3])
    exp = Experiment(robot="paper-hw", duration=0.3, sea={"stiffness": [7.0, 2.4]})
    assert run_experiment(exp, robot=robot).parameters["stiffness"] == [6.0, 3.0]
    assert run_experiment(exp).parameters["stiffness"] == [7.0, 2.4]


def test_a_relative_robot_file_is_recorded_absolute(tmp_path, monkeypatch):
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    monkeypatch.chdir(root)
    result = run_experiment(Experiment(robot="urdf/paper_hw.toml", duration=0.2))
    assert result.parameters["experiment"]["robot"] == str(root / "urdf" / "paper_hw.toml")
    monkeypatch.chdir(tmp_path)
    assert_same_run(result, run_experiment(Experiment.from_mapping(result.parameters["experiment"])))


def test_an_unlimited_deflection_is_recorded_and_replays_through_json(tmp_path):
    exp = Experiment(robot="paper-hw", duration=0.3, sea={"deflection_limit": [np.inf, 0.2]})
    result = run_experiment(exp)
    assert result.parameters["experiment"]["sea"]["deflection_limit"] == [np.inf, 0.2]
    save_run(result, tmp_path)
    recorded = json.loads((tmp_path / "summary.json").read_text())["parameters"]["experiment"]
    assert recorded["sea"]["deflection_limit"] == [None, 0.2]
    replay = run_experiment(Experiment.from_mapping(recorded))
    assert replay.summary["limits"] == result.summary["limits"]
    assert_same_run(result, replay)
    Experiment.from_mapping(recorded).to_toml(tmp_path / "exp.toml")
    assert "deflection_limit = [\n    inf,\n    0.2,\n]" in (tmp_path / "exp.toml").read_text()
