"""The batched engine against the reference single-run path (same numerics)."""

import re

import numpy as np
import pytest

from sea_pin.dynamics.schedule import DampingSchedule, Phase
from sea_pin.engine.batch import batch_supported, run_batch
from sea_pin.errors import ConfigurationError, ParameterError
from sea_pin.studies.experiment import Experiment
from sea_pin.studies.sweep import run_point_reference

#: Batched vs reference: alpha, beta, final states (relative).
RTOL = 1e-10


def _schedule(max_duration=None):
    return DampingSchedule((
        Phase("excite", -0.42 / np.sqrt(2.0), until_amplitude=0.3, max_duration=max_duration),
        Phase("sustain", 0.0, periods=3.0),
        Phase("stop", 0.3),
    ))


def _compare(rec, ref, scale=None):
    """Records agree; final states relative to ``scale`` (default: their own size)."""
    assert rec["status"] == ref["status"], (rec["reason"], ref["reason"])
    if ref["status"] in ("ok", "limit"):
        for key in ("alpha", "beta", "eigenvalue_variation", "lambda0", "max_amplitude",
                    "motor_energy"):
            np.testing.assert_allclose(rec[key], ref[key], rtol=RTOL, atol=0, err_msg=key)
        scale = np.max(np.abs(ref["final_state"])) if scale is None else scale
        np.testing.assert_allclose(rec["final_state"], ref["final_state"], rtol=RTOL,
                                   atol=RTOL * scale)
        assert rec["window"] == pytest.approx(ref["window"], abs=1e-12)
        assert rec["reason"] == ref["reason"]
    else:
        assert rec["reason"].split(":")[0] == ref["reason"].split(":")[0]


@pytest.mark.parametrize("dtau", ["exact", "fd"])
def test_batch_equals_reference_mixed_outcomes(dtau):
    # (800, 100) exceeds the 0.4 rad spring deflection ("limit"); (100, 100) excites too
    # slowly for max_duration = 2.2 s ("failed" mid-run, masked out); (300, 300) is still in
    # its sustain phase when the run ends; the points fall into different substep groups
    base = Experiment(robot="paper-sim", duration=3.0, schedule=_schedule(max_duration=2.2),
                      sea={"deflection_limit": 0.4})
    ks = np.array([[400.0, 400.0], [800.0, 100.0], [100.0, 100.0], [300.0, 300.0],
                   [600.0, 600.0]])
    recs = run_batch(base, ks, dtau=dtau, num_threads=1)
    refs = [run_point_reference(base, k)[0] for k in ks]
    assert [r["status"] for r in refs] == ["ok", "limit", "failed", "ok", "ok"]
    assert "waited" in recs[2]["reason"]
    for rec, ref in zip(recs, refs, strict=True):
        _compare(rec, ref)


def test_batch_divergence_reports_time():
    base = Experiment(robot="paper-sim", duration=0.2, sea={"motor_inertia": 1e-3, "kd": 10.0},
                      schedule=_schedule())
    ks = np.array([[100.0, 100.0], [800.0, 800.0]])
    recs = run_batch(base, ks, num_threads=2)
    for rec, k in zip(recs, ks, strict=True):
        ref = run_point_reference(base, k)[0]
        assert rec["status"] == ref["status"] == "diverged"
        # the same step: "DivergenceError: simulation diverged at t=... s"
        when = re.search(r"diverged at t=([0-9.]+) s", ref["reason"])
        assert when is not None and 0.0 < float(when.group(1)) < 0.2
        assert rec["reason"].split(": state")[0] == ref["reason"].split(": state")[0]


def test_keep_trajectories_matches_reference():
    base = Experiment(robot="paper-hw", duration=2.0,
                      schedule=DampingSchedule.excite_sustain_stop(amplitude=0.1))
    k = np.array([[7.0, 2.4]])
    rec = run_batch(base, k, keep_trajectories=True, num_threads=1)[0]
    ref, res = run_point_reference(base, k[0], keep_trajectory=True)
    # the stop phase damps the state ~1e7-fold by t = 2 s: compare it on the motion's scale
    _compare(rec, ref, scale=np.max(np.abs(res.q)))
    traj = rec["trajectory"]
    np.testing.assert_allclose(traj["t"], res.t, rtol=0, atol=0)
    for key in ("q", "theta", "tau_m"):
        scale = np.max(np.abs(getattr(res, key)))
        np.testing.assert_allclose(traj[key], getattr(res, key), rtol=0, atol=RTOL * scale)


def test_unsupported_experiments_are_named():
    base = Experiment(robot="paper-sim",
                      schedule=DampingSchedule.excite_sustain_stop((-0.3, -0.2), amplitude=0.3))
    robot = base.load_robot()
    assert "per-mode" in batch_supported(base, robot)
    with pytest.raises(ConfigurationError, match="engine='reference'"):
        run_batch(base, [[400.0, 400.0]])
    damped0 = Experiment(robot="paper-sim", sea={"damping": [8.0, 0.0]})
    assert "D = 0" in batch_supported(damped0, damped0.load_robot())
    with pytest.raises(ParameterError, match=r"expected \(m, 2\)"):
        run_batch(Experiment(), [400.0, 400.0])


def test_six_joint_robot_with_gravity():
    # UR5: six elastic joints, gravity, q* away from zero; general stiffness vectors
    base = Experiment(robot="ur5", duration=3.5)
    k0 = base.load_robot().params.stiffness
    ks = np.array([k0, 1.3 * k0])
    recs = run_batch(base, ks)
    for rec, k in zip(recs, ks, strict=True):
        ref = run_point_reference(base, k)[0]
        assert ref["status"] == "ok"
        _compare(rec, ref)


@pytest.mark.parametrize("feedforward", ["average", "sample"])
def test_batch_equals_reference_held_feedforward_and_step_transition(feedforward):
    # the held feed-forward variants, and a schedule with step transitions (transition=0:
    # the trigger then compares the envelope at the current xi, no ramp prediction)
    schedule = DampingSchedule(_schedule().phases, transition=0.0)
    base = Experiment(robot="paper-sim", duration=2.5, schedule=schedule, feedforward=feedforward)
    ks = np.array([[400.0, 400.0], [250.0, 650.0]])
    recs = run_batch(base, ks, num_threads=1)
    for rec, k in zip(recs, ks, strict=True):
        ref = run_point_reference(base, k)[0]
        assert ref["status"] == "ok"
        _compare(rec, ref)


def test_results_do_not_depend_on_the_time_chunks(monkeypatch):
    # the engine works in time chunks; chunks of 8 samples (boundaries inside the ramps and
    # the window) give the same records, to the bit, as the default chunking
    import sea_pin.engine.batch as batch

    base = Experiment(robot="paper-hw", duration=1.5,
                      schedule=DampingSchedule.excite_sustain_stop(amplitude=0.1))
    ks = np.array([[7.0, 2.4], [5.0, 3.0], [9.0, 1.5]])
    ref = run_batch(base, ks, num_threads=1)
    monkeypatch.setattr(batch, "CHUNK_SYSTEM_SAMPLES", 1)
    small = run_batch(base, ks, num_threads=1)
    for a, b in zip(small, ref, strict=True):
        assert a["status"] == b["status"] == "ok"
        assert a["phases"] == b["phases"]
        for key in ("alpha", "beta", "eigenvalue_variation", "motor_energy", "max_amplitude",
                    "max_link_tracking_error"):
            assert a[key] == b[key], key
        np.testing.assert_array_equal(a["final_state"], b["final_state"])
    # and a point's record does not depend on the batch it runs in
    alone = run_batch(base, ks[1:2], num_threads=1)[0]
    assert {k: alone[k] for k in ("alpha", "beta", "final_state")} == \
        {k: ref[1][k] for k in ("alpha", "beta", "final_state")}


def test_generator_failure_wins_over_an_earlier_plant_divergence(monkeypatch):
    # the reference runs the whole generator before the plant, so a generator failure (here
    # the excite phase giving up at 0.3 s) is reported even though the plant diverges at
    # ~0.03 s; the batch must not depend on which time chunk each event falls in
    import sea_pin.engine.batch as batch

    base = Experiment(robot="paper-sim", duration=0.4, sea={"motor_inertia": 1e-3, "kd": 10.0},
                      schedule=DampingSchedule((Phase("excite", -0.05, until_amplitude=0.5,
                                                      max_duration=0.3),
                                                Phase("sustain", 0.0, periods=2.0),
                                                Phase("stop", 0.3))))
    ref = run_point_reference(base, [400.0, 400.0])[0]
    assert ref["status"] == "failed" and "waited" in ref["reason"]
    monkeypatch.setattr(batch, "CHUNK_SYSTEM_SAMPLES", 1)  # chunks of 8 samples
    for ks in ([[400.0, 400.0]], [[400.0, 400.0], [300.0, 300.0]]):
        rec = run_batch(base, ks, num_threads=1)[0]
        assert rec["status"] == "failed" and rec["reason"] == ref["reason"]


def test_points_failing_in_set_up_do_not_stop_the_batch():
    # a 0.15 s sustain phase is shorter than the quarter-period ramp of the soft point only
    schedule = DampingSchedule((Phase("excite", -0.3, until_amplitude=0.1),
                                Phase("sustain", 0.0, duration=0.15), Phase("stop", 0.3)))
    base = Experiment(robot="paper-sim", duration=1.5, schedule=schedule)
    ks = np.array([[400.0, 400.0], [60.0, 60.0]])
    recs = run_batch(base, ks, num_threads=1)
    refs = [run_point_reference(base, k)[0] for k in ks]
    assert [r["status"] for r in refs] == ["ok", "failed"]
    _compare(recs[0], refs[0])
    assert recs[1]["status"] == "failed" and recs[1]["reason"] == refs[1]["reason"]
    assert recs[1]["lambda0"] == pytest.approx(refs[1]["lambda0"], rel=1e-12)
    # ur5 with a stiffness that cannot hold q* against gravity (fails in shaping)
    ur5 = Experiment(robot="ur5", duration=0.3, substeps=4)
    k0 = ur5.load_robot().params.stiffness
    recs = run_batch(ur5, [k0, 0.01 * k0])
    refs = [run_point_reference(ur5, k)[0] for k in (k0, 0.01 * k0)]
    assert [r["status"] for r in recs] == [r["status"] for r in refs] == ["ok", "failed"]
    assert recs[1]["reason"] == refs[1]["reason"]


def test_explicit_lambda0_is_used():
    base = Experiment(robot="paper-sim", duration=2.0, lambda0=300.0,
                      schedule=DampingSchedule.excite_sustain_stop(amplitude=0.2, sustain_periods=2))
    ks = np.array([[400.0, 400.0], [250.0, 650.0]])
    for rec, k in zip(run_batch(base, ks, num_threads=1), ks, strict=True):
        ref = run_point_reference(base, k)[0]
        assert ref["lambda0"] == 300.0
        _compare(rec, ref)


def test_generator_divergence_is_reported_at_the_same_step_by_every_path():
    # xi = -30 without a trigger: dq_d passes the 1e6 bound after ~20 ms
    base = Experiment(robot="paper-sim", duration=1.0, schedule=DampingSchedule.constant(-30.0))
    ref = run_point_reference(base, [400.0, 400.0])[0]
    when = re.search(r"generator diverged at t=([0-9.]+) s", ref["reason"])
    assert when is not None and 0.0 < float(when.group(1)) < 1.0
    rec = run_batch(base, [[400.0, 400.0]], num_threads=1)[0]
    assert rec["status"] == "failed"
    assert rec["reason"].split("q_d=")[0] == ref["reason"].split("q_d=")[0]  # time and bound
    from sea_pin import TrajectoryGenerator, shape_robot

    robot = base.load_robot()
    gen = TrajectoryGenerator(robot, shape_robot(robot), base.resolved_schedule(),
                              base.resolved_seed())
    with pytest.raises(ConfigurationError, match=f"diverged at t={when.group(1)} s"):
        gen.run(1.0, robot.params.dt, general=True)


def test_kept_trajectory_of_a_point_that_never_sustains_has_times():
    base = Experiment(robot="paper-sim", duration=0.5,
                      schedule=DampingSchedule.excite_sustain_stop(amplitude=0.3))
    rec = run_batch(base, [[400.0, 400.0]], keep_trajectories=True)[0]
    assert rec["status"] == "ok"
    traj = rec["trajectory"]
    assert set(traj) == {"t", "q", "dq", "theta", "dtheta", "tau_m"}
    np.testing.assert_allclose(traj["t"], np.arange(501) * 1e-3, rtol=0, atol=1e-15)
