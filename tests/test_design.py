"""Stiffness design for n joints: K*, its diagonal approximations, the alpha optimiser, CLI."""

import argparse
import itertools
import json

import numpy as np
import pytest
import scipy.linalg

from sea_pin.cli import design as cli_design
from sea_pin.dynamics.robots import load_robot
from sea_pin.dynamics.schedule import DampingSchedule
from sea_pin.errors import ConfigurationError, DimensionError, ParameterError
from sea_pin.laws.generator import Seed
from sea_pin.studies import design
from sea_pin.studies.design import (
    ideal_stiffness,
    mode_excitation_schedule,
    nearest_diagonal_stiffness,
    one_mode_diagonal_stiffness,
    one_mode_residual,
    optimise_stiffness,
)
from sea_pin.studies.experiment import Experiment, run_experiment

EIG_RTOL = 1e-10

#: Short paper-sim runs for the design search: amplitude trigger 0.3 rad, 2 sustain periods.
SHORT = Experiment(
    robot="paper-sim", seed=Seed(epsilon=0.05, direction=(1.0, 1.0)), duration=3.4, substeps=2,
    schedule=DampingSchedule.excite_sustain_stop(amplitude=0.3, sustain_periods=2),
)


@pytest.fixture(scope="module")
def ur5():
    return load_robot("ur5")


@pytest.mark.parametrize("name", ["paper-sim", "ur5", "panda"])
def test_ideal_stiffness_makes_a_one_mode_robot(name):
    robot = load_robot(name)
    lam = 90.0
    K_star = ideal_stiffness(robot, lam)
    np.testing.assert_allclose(K_star, K_star.T, atol=0)
    K_eff = K_star + robot.gravity_jacobian(robot.q_star)
    w = scipy.linalg.eigh(K_eff, robot.mass_matrix(robot.q_star), eigvals_only=True)
    np.testing.assert_allclose(w, lam, rtol=EIG_RTOL)
    assert one_mode_residual(robot, np.diag(K_star), lam) > 0.05  # a diagonal K is not enough


def test_ideal_stiffness_without_gravity_is_lambda0_times_mass_matrix():
    robot = load_robot("paper-sim")
    lam = robot_lam = design.shape_robot(robot).lambda0
    np.testing.assert_allclose(ideal_stiffness(robot), robot_lam * robot.mass_matrix(robot.q_star),
                               rtol=1e-12)
    # paper-sim: the coupling term of K* is the one a bi-articular spring would provide
    assert design.coupling_share(ideal_stiffness(robot, lam)) > 0.2


def test_nearest_diagonal_is_frobenius_nearest(ur5):
    K_star = ideal_stiffness(ur5, 158.0)
    k = nearest_diagonal_stiffness(K_star)
    np.testing.assert_array_equal(k, np.diag(K_star))
    best = np.linalg.norm(K_star - np.diag(k))
    rng = np.random.default_rng(1)
    for _ in range(20):
        other = k * (1 + 0.05 * rng.standard_normal(k.size))
        assert np.linalg.norm(K_star - np.diag(other)) > best


def test_nearest_diagonal_rejects_non_positive_entries():
    with pytest.raises(ParameterError, match="non-positive"):
        nearest_diagonal_stiffness(np.array([[1.0, 0.0], [0.0, -2.0]]))


@pytest.mark.parametrize("name", ["paper-sim", "ur5"])
def test_one_mode_diagonal_minimises_the_eigenvalue_spread(name):
    robot = load_robot(name)
    lam = 158.0
    k = one_mode_diagonal_stiffness(robot, lam)
    best = one_mode_residual(robot, k, lam)
    assert best <= one_mode_residual(robot, np.diag(ideal_stiffness(robot, lam)), lam)
    rng = np.random.default_rng(2)
    for _ in range(20):
        other = k * np.exp(0.05 * rng.standard_normal(k.size))
        assert one_mode_residual(robot, other, lam) >= best - 1e-12
    # the residual is the sum of squared eigenvalue errors, as the docstring claims
    w = scipy.linalg.eigh(np.diag(k) + robot.gravity_jacobian(robot.q_star),
                          robot.mass_matrix(robot.q_star), eigvals_only=True)
    assert best == pytest.approx(np.sqrt(np.mean((w / lam - 1) ** 2)), rel=1e-12)


def test_mode_excitation_schedule_phases():
    sched = mode_excitation_schedule(4, 2, -0.2, 0.3, amplitude=0.1, sustain_periods=3,
                                     xi_stop=0.5)
    excite, sustain, stop = sched.phases
    assert excite.xi == (0.3, 0.3, -0.2, 0.3) and excite.until_amplitude == 0.1
    assert sustain.xi == (0.3, 0.3, 0.0, 0.3) and sustain.periods == 3
    assert stop.xi == 0.5
    assert sched.per_mode
    with pytest.raises(ParameterError, match="mode=4 is out of range"):
        mode_excitation_schedule(4, 4)
    with pytest.raises(ParameterError, match="xi_excite"):
        mode_excitation_schedule(4, 0, xi_excite=0.1)
    with pytest.raises(ConfigurationError, match="exactly one"):
        mode_excitation_schedule(4, 0, amplitude=None)


def test_optimiser_beats_coarse_grid_and_is_reproducible():
    """The optimiser starts from a 2x2 corner grid; it must reach at least the best alpha of
    an independent 3x3 grid over [100, 800]^2 (reference runs), and repeat itself exactly."""
    grid = []
    for k in itertools.product([100.0, 450.0, 800.0], repeat=2):
        r = run_experiment(SHORT.replace(sea={"stiffness": list(k)}))
        if r.summary["status"] == "ok":
            grid.append(r.summary["alpha"])
    assert len(grid) == 9
    first = optimise_stiffness(SHORT, (100.0, 800.0), grid_points=2, budget=10)
    assert first.n_evaluations == 10 == len(first.history)
    assert [e.stage for e in first.history[:4]] == ["grid"] * 4
    assert first.alpha >= max(grid)
    assert first.alpha > first.grid_best_alpha  # the local search did improve
    assert np.all(first.stiffness >= 100.0) and np.all(first.stiffness <= 800.0)
    # the reported optimum is a real run of the reference path
    check = run_experiment(SHORT.replace(sea={"stiffness": first.stiffness.tolist()}))
    assert check.summary["alpha"] == first.alpha
    # deterministic: a second call repeats the same sequence of runs (a shorter budget keeps
    # the test fast; the search path does not depend on the budget)
    second = optimise_stiffness(SHORT, (100.0, 800.0), grid_points=2, budget=7)
    assert second.history == first.history[:7]
    best7 = max((e for e in first.history[:7] if e.counts), key=lambda e: e.alpha)
    np.testing.assert_array_equal(second.stiffness, best7.stiffness)


def test_optimiser_input_errors():
    with pytest.raises(ParameterError, match="budget=3 runs cannot cover"):
        optimise_stiffness(SHORT, (100.0, 800.0), grid_points=2, budget=3)
    with pytest.raises(ParameterError, match="0 < low < high"):
        optimise_stiffness(SHORT, (800.0, 100.0))
    with pytest.raises(DimensionError, match=r"expected \(2, 2\): one \[lo, hi\] pair \[Nm/rad\] per joint"):
        optimise_stiffness(SHORT, [(1, 2, 3)])


def test_optimiser_can_start_at_the_robots_stiffness():
    """grid_points=1 (for many joints): one start run at the robot's k = (400, 400), clipped."""
    result = optimise_stiffness(SHORT, (100.0, 350.0), grid_points=1, budget=3)
    assert result.history[0].stiffness == (350.0, 350.0)
    assert [e.stage for e in result.history] == ["grid", "local", "local"]
    assert result.alpha == max(e.alpha for e in result.history if e.counts)


def test_run_too_short_for_its_sustain_phase_does_not_count():
    e = design.evaluate_stiffness(SHORT.replace(duration=1.0), [100.0, 100.0])
    assert e.status == "no-sustain" and not e.counts and np.isnan(e.alpha)


def test_stiffness_that_cannot_hold_the_rest_configuration_does_not_count(ur5):
    k = [360.0, 20.0, 125.0, 38.0, 40.0, 2.7]  # shoulder_lift: dg/dq(q*) = -32 Nm/rad
    e = design.evaluate_stiffness(Experiment(robot="ur5", seed=Seed(), duration=1.0), k, ur5)
    assert e.status == "unholdable" and not e.counts


def test_parse_bounds():
    robot = load_robot("paper-sim")
    np.testing.assert_array_equal(cli_design.parse_bounds(None, robot), [[100, 800], [100, 800]])
    np.testing.assert_array_equal(cli_design.parse_bounds("50:60,70:80", robot), [[50, 60], [70, 80]])
    with pytest.raises(ParameterError, match="expected LO:HI"):
        cli_design.parse_bounds("100-800", robot)


def test_cli_design_writes_design_json(tmp_path, capsys):
    exp_file = tmp_path / "short.toml"
    SHORT.to_toml(exp_file)
    parser = argparse.ArgumentParser()
    cli_design.add_arguments(parser)
    args = parser.parse_args([str(exp_file), "--bounds", "300:600", "--budget", "4",
                              "--grid-points", "2", "--out", str(tmp_path / "out")])
    assert cli_design.run(args) == 0
    text = capsys.readouterr().out
    assert "ideal coupled stiffness K*" in text and "nearest diagonal" in text
    assert "alpha-optimal stiffness over 4 runs" in text
    data = json.loads((tmp_path / "out" / "design.json").read_text())
    assert data["optimum"]["n_evaluations"] == 4
    assert len(data["ideal_stiffness"]) == 2 and len(data["nearest_diagonal"]) == 2
    alphas = [h["alpha"] for h in data["optimum"]["history"]]
    assert data["optimum"]["alpha"] == max(alphas)
