"""Closed loop on the full nonlinear plant: tracking, convergence, metrics, results on disk."""

import json

import numpy as np
import pytest

from sea_pin import DampingSchedule, Experiment, ExperimentResult, TrajectoryGenerator, run_experiment
from sea_pin.dynamics.shaping import shape_robot
from sea_pin.engine.metrics import motion_embodiment, stiffness_embodiment, sustain_window
from sea_pin.errors import ConfigurationError
from sea_pin.studies.experiment import SUMMARY_KEYS, simulate_closed_loop

STEP_HALVING_TOL = 1e-8  # rad: max |q_h(t) - q_{h/2}(t)| over a 10 s run
#: Reference run vs the same run on the general generator path, relative to each signal.
SAME_STEPS = 1e-10


@pytest.fixture(scope="module")
def sim_run():
    return run_experiment(Experiment(robot="paper-sim"))


def test_paper_sim_excite_sustain_stop(sim_run):
    s = sim_run.summary
    assert [p[0] for p in s["phases"]] == ["excite", "sustain", "stop"]
    assert s["lambda0"] == pytest.approx(265.785, rel=1e-5)
    assert 1.0 < s["alpha"] < 3.0
    assert 0.0 < s["beta"] < 1.0
    assert s["max_amplitude"] > 0.5
    # the amplitude trigger (target 0.5 rad) lets the window run at the target
    assert 0.5 <= s["sustain_amplitude"] <= 0.5 * 1.01
    # stop phase brings the oscillation down
    assert np.abs(sim_run.q[-1]).max() < 0.01 * np.abs(sim_run.q).max()


@pytest.mark.parametrize("name", ["paper-sim", "paper-hw"])
def test_link_tracking_error_below_derived_bound(name):
    # The PD part is sampled at h = 1 ms and held; the plant starts on the desired trajectory,
    # so the loop only reacts to the feed-forward's error. The default continuous feed-forward
    # is the quadratic through three samples: its torque error is at most
    # h^3 max|d^3 ff/dt^3| / (9 sqrt 3) (Lagrange remainder, max |u (u^2 - 1)| / 6 on [0, 1]).
    # The PD loop meets it with K_P, so motor and link errors stay below that over K_P.
    run = run_experiment(Experiment(robot=name, duration=4.0))
    d = run.desired
    p = Experiment(robot=name).load_robot().params
    ff = p.motor_inertia * d.ddtheta_d + d.tau_d
    bound = float(np.min(np.abs(np.diff(ff, n=3, axis=0)).max(axis=0) / (9 * np.sqrt(3)) / p.kp))
    assert 1e-7 < bound < 1e-4
    assert run.summary["max_link_tracking_error"] < bound
    assert run.summary["max_motor_tracking_error"] < bound
    # and the two links, whose desired motions coincide (e = (1, 1)), coincide to 1e-6 rad
    assert np.max(np.abs(run.q[:, 0] - run.q[:, 1])) < 1e-6


def test_held_feedforward_bounds():
    # A zero-order hold of the feed-forward is off by at most (h/2) max|d ff_i/dt| on joint i;
    # the coupled links spread it over both joints, so the largest joint's value bounds it.
    run = run_experiment(Experiment(robot="paper-sim", duration=4.0, feedforward="sample"))
    d = run.desired
    p = Experiment().load_robot().params
    ff = p.motor_inertia * d.ddtheta_d + d.tau_d
    bound = float(np.max(np.abs(np.diff(ff, axis=0)).max(axis=0) / 2 / p.kp))
    assert run.summary["max_motor_tracking_error"] < bound
    average = run_experiment(Experiment(robot="paper-sim", duration=4.0, feedforward="average"))
    cont = run_experiment(Experiment(robot="paper-sim", duration=4.0))
    errs = [r.summary["max_link_tracking_error"] for r in (run, average, cont)]
    assert errs[0] > 5 * errs[1] > 5 * 5 * errs[2], errs


def test_halving_the_step_changes_little(sim_run):
    substeps = sim_run.summary["parameters"]["integrator"]["substeps"]
    fine = run_experiment(Experiment(robot="paper-sim", substeps=2 * substeps))
    assert np.max(np.abs(fine.q - sim_run.q)) < STEP_HALVING_TOL
    assert np.max(np.abs(fine.theta - sim_run.theta)) < STEP_HALVING_TOL
    assert fine.alpha == pytest.approx(sim_run.alpha, rel=1e-8)


def test_metrics_recomputed_from_the_time_series(sim_run):
    s = sim_run.summary
    t = sim_run.t
    w = (t >= s["window"][0] - 5e-4) & (t <= s["window"][1] + 5e-4)
    assert motion_embodiment(t[w], sim_run.dq[w], sim_run.dtheta[w]) == pytest.approx(s["alpha"], rel=1e-12)
    robot = Experiment().load_robot()
    Kd = s["lambda0"] * np.stack([robot.mass_matrix(q) for q in sim_run.desired.q_d[w]])
    assert stiffness_embodiment(t[w], robot.params.stiffness, Kd) == pytest.approx(s["beta"], rel=1e-12)
    # window: whole periods of the sustain phase, after its ramp
    t1, t2 = s["window"]
    assert (t2 - t1) / s["period"] == pytest.approx(round((t2 - t1) / s["period"]), abs=1e-9)
    assert t1 == pytest.approx(s["phases"][1][1] + s["period"] / 4)
    # eigenvalue variation is the max deviation of lambda_1(q(t)) in the window
    lam = sim_run.lambda1[w]
    assert s["eigenvalue_variation"] == pytest.approx(np.abs(lam - s["lambda0"]).max() / s["lambda0"])


def test_stiffness_embodiment_zero_when_springs_are_the_desired_stiffness():
    t = np.linspace(0, 1, 11)
    K = np.array([[2.0, 0.5], [0.5, 1.0]])
    assert stiffness_embodiment(t, K, np.broadcast_to(K, (11, 2, 2))) == 0.0
    assert stiffness_embodiment(t, np.diag(K), np.broadcast_to(K, (11, 2, 2))) == pytest.approx(
        np.sqrt(0.5) / np.linalg.norm(np.diag(np.diag(K)))
    )


def test_sustain_window_without_sustain_phase_uses_whole_periods():
    t = np.linspace(0, 10, 10001)
    assert sustain_window(t, [("x", 0.0, 10.0)], 3.0, 0.0) == (0.0, 9.0)


def test_result_round_trip(sim_run, tmp_path):
    sim_run.save(tmp_path)
    back = ExperimentResult.load(tmp_path)
    np.testing.assert_array_equal(back.q, sim_run.q)
    np.testing.assert_array_equal(back.desired.theta_d, sim_run.desired.theta_d)
    summary = json.loads((tmp_path / "summary.json").read_text())
    for key in SUMMARY_KEYS:
        assert summary[key] == pytest.approx(sim_run.summary[key], rel=1e-15)
    params = summary["parameters"]
    for key in (
        "urdf",
        "stiffness",
        "damping",
        "motor_inertia",
        "kp",
        "kd",
        "rate_hz",
        "schedule",
        "integrator",
    ):
        assert params[key] is not None
    assert params["integrator"]["method"] == "rk4"


def test_limits_are_reported():
    r = run_experiment(Experiment(robot="paper-hw", duration=1.0, sea={"deflection_limit": [0.01, 0.01]}))
    lim = r.summary["limits"]
    assert r.summary["status"] == "limit"
    assert "spring_deflection" in lim["exceeded"]
    assert lim["spring_deflection"]["first_time"] > 0
    assert max(lim["spring_deflection"]["max"]) > 0.01


def test_experiment_file_round_trip(tmp_path):
    exp = Experiment(
        robot="paper-hw",
        duration=1.5,
        sea={"stiffness": [6.0, 3.0]},
        schedule=DampingSchedule.excite_sustain_stop(amplitude=0.1),
    )
    exp.to_toml(tmp_path / "e.toml")
    back = Experiment.from_toml(tmp_path / "e.toml")
    a, b = run_experiment(exp), run_experiment(back)
    np.testing.assert_array_equal(a.q, b.q)
    assert a.summary["alpha"] == b.summary["alpha"]


def test_bad_experiment_values():
    with pytest.raises(ConfigurationError, match="duration"):
        Experiment(duration=-1.0)
    with pytest.raises(ConfigurationError, match="not supported"):
        Experiment(sea={"mass": 3})
    with pytest.raises(ConfigurationError, match="feedforward"):
        Experiment(feedforward="magic")
    with pytest.raises(ConfigurationError, match="unknown keys"):
        Experiment.from_mapping({"robot": "paper-sim", "durations": 3})


@pytest.mark.parametrize("feedforward", ["continuous", "average", "sample"])
def test_run_agrees_with_the_general_generator_path(feedforward):
    exp = Experiment(robot="paper-hw", duration=2.0, feedforward=feedforward)
    run = run_experiment(exp)
    robot = exp.load_robot()
    gen = TrajectoryGenerator(robot, shape_robot(robot), exp.resolved_schedule(), exp.resolved_seed())
    desired = gen.run(exp.duration, robot.params.dt, general=True)
    assert [list(p) for p in desired.phase_spans] == run.summary["phases"]
    substeps = run.summary["parameters"]["integrator"]["substeps"]
    xs, taus = simulate_closed_loop(robot, desired, substeps, feedforward)
    n = robot.n
    for i, key in enumerate(("q", "dq", "theta", "dtheta")):
        ref = xs[:, i * n : (i + 1) * n]
        assert np.max(np.abs(getattr(run, key) - ref)) <= SAME_STEPS * np.max(np.abs(ref)), key
    assert np.max(np.abs(run.tau_m - taus)) <= SAME_STEPS * np.max(np.abs(taus))
