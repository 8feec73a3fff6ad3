"""Closed loop on the full nonlinear plant: tracking, convergence, metrics, results on disk."""

import json

import numpy as np
import pytest

from sea_pin import DampingSchedule, Experiment, FlexibleJointPlant, run_experiment
from sea_pin.engine.metrics import motion_embodiment, stiffness_embodiment
from sea_pin.errors import ConfigurationError
from sea_pin.io import load_run, save_run
from sea_pin.laws.pd import lagrange_weights, quartic_feedforward, stage_feedforward, stage_fractions
from sea_pin.studies.experiment import SUMMARY_KEYS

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


def test_without_a_sustain_phase_the_window_is_whole_periods_of_the_run():
    run = run_experiment(
        Experiment(robot="paper-sim", duration=2.0, schedule=DampingSchedule.constant(-0.05))
    )
    t1, t2 = run.summary["window"]
    assert t1 == 0.0
    assert t2 == pytest.approx(np.floor(2.0 / run.summary["period"]) * run.summary["period"], rel=1e-12)


def test_result_round_trip(sim_run, tmp_path):
    save_run(sim_run, tmp_path)
    back = load_run(tmp_path)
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
    with pytest.raises(ConfigurationError, match="unknown key"):
        Experiment(sea={"mass": 3})
    with pytest.raises(ConfigurationError, match="feedforward"):
        Experiment(feedforward="magic")
    with pytest.raises(ConfigurationError, match="'durations' \\(did you mean 'duration'\\?\\)"):
        Experiment.from_mapping({"robot": "paper-sim", "durations": 3})


def _reference_loop(robot, desired, substeps, feedforward):
    """The closed loop written plainly: PD sampled and held, stage feed-forward, plain RK4 steps."""
    plant = FlexibleJointPlant(robot)
    p = robot.params
    n, T = robot.n, len(desired.t)
    dt = float(desired.t[1] - desired.t[0])
    h = dt / substeps
    samples = p.motor_inertia * desired.ddtheta_d + desired.tau_d
    if feedforward == "quartic":
        ff = quartic_feedforward(samples, 0, 0, T, T - 1, substeps)
    else:
        ff = stage_feedforward(samples, feedforward, substeps)
    x = np.concatenate((desired.q_d[0], desired.dq_d[0], desired.theta_d[0], desired.dtheta_d[0]))
    xs, taus = np.empty((T, 4 * n)), np.empty((T, n))
    for k in range(T):
        xs[k] = x
        pd = -p.kp * (x[2 * n : 3 * n] - desired.theta_d[k]) - p.kd * (x[3 * n :] - desired.dtheta_d[k])
        taus[k] = pd + ff[k, 0]
        for s in range(substeps if k + 1 < T else 0):
            u = pd + ff[k, 2 * s : 2 * s + 3]
            k1 = plant.derivative(x, u[0])
            k2 = plant.derivative(x + 0.5 * h * k1, u[1])
            k3 = plant.derivative(x + 0.5 * h * k2, u[1])
            k4 = plant.derivative(x + h * k3, u[2])
            x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return xs, taus


@pytest.mark.parametrize("feedforward", ["continuous", "average", "sample", "quartic"])
def test_engine_equals_the_plain_reference_loop(feedforward):
    exp = Experiment(robot="paper-hw", duration=2.0, feedforward=feedforward)
    run = run_experiment(exp)
    robot = exp.load_robot()
    substeps = run.summary["parameters"]["integrator"]["substeps"]
    xs, taus = _reference_loop(robot, run.desired, substeps, feedforward)
    n = robot.n
    for i, key in enumerate(("q", "dq", "theta", "dtheta")):
        ref = xs[:, i * n : (i + 1) * n]
        assert np.max(np.abs(getattr(run, key) - ref)) <= SAME_STEPS * np.max(np.abs(ref)), key
    assert np.max(np.abs(run.tau_m - taus)) <= SAME_STEPS * np.max(np.abs(taus))


def test_quartic_feedforward_is_exact_for_quartics_everywhere_and_chunks_alike():
    dt, end, substeps = 1e-3, 20, 3
    t = np.arange(end + 1) * dt

    def f(t):
        return 1.0 + 2.0 * t - 3e3 * t**2 + 5e5 * t**3 - 7e7 * t**4

    ff = np.stack([f(t), -2.0 * f(t)], axis=-1)[:, None, :]  # (samples, B = 1, n = 2)
    out = quartic_feedforward(ff, 0, 0, end + 1, end, substeps)
    assert out.shape == (end + 1, 2 * substeps + 1, 1, 2)
    exact = f(t[:, None] + stage_fractions(substeps)[None] * dt)
    # exact at the stage times of every sample, the run's first two and last two included
    np.testing.assert_allclose(out[:-1, :, 0, 0], exact[:-1], rtol=0, atol=1e-13)
    np.testing.assert_allclose(out[:-1, :, 0, 1], -2.0 * exact[:-1], rtol=0, atol=1e-13)
    assert np.all(out[-1] == ff[-1])  # the run's last sample is held
    with pytest.raises(ConfigurationError, match="use quartic_feedforward"):
        stage_feedforward(ff, "quartic", substeps)
    with pytest.raises(ValueError, match="needs samples 16..20, given 17..20"):
        quartic_feedforward(ff[17:], 17, 19, 21, end, substeps)
    # the continuous (quadratic) mode is not exact on a quartic
    quad = stage_feedforward(ff, "continuous", substeps)
    assert np.max(np.abs(quad[:-1, :, 0, 0] - exact[:-1])) > 1e-3
    # chunks that see two samples on each side give the same bits
    parts = [quartic_feedforward(ff[max(k0 - 4, 0) :], max(k0 - 4, 0), k0, min(k0 + 7, end + 1), end,
                                 substeps) for k0 in range(0, end + 1, 7)]
    assert np.array_equal(np.concatenate(parts), out)
    # a run of three samples falls back to the quadratic through all of them (which "continuous"
    # uses at its middle sample)
    short = quartic_feedforward(ff[:3], 0, 0, 3, 2, substeps)
    np.testing.assert_allclose(short[1], stage_feedforward(ff[:3], "continuous", substeps)[1], atol=1e-12)


def test_lagrange_weights_reproduce_the_nodes_and_constants():
    nodes = np.arange(5.0)
    np.testing.assert_allclose(lagrange_weights(nodes, nodes), np.eye(5), atol=1e-15)
    np.testing.assert_allclose(lagrange_weights(nodes, np.linspace(-1, 6, 9)).sum(axis=1), 1.0, rtol=1e-12)
