"""The one closed loop: same numbers as before the refactor, batch-independent bits, events."""

import json
import re
from pathlib import Path

import numpy as np
import pytest

from sea_pin import (
    Checkpoint,
    Controller,
    DampingSchedule,
    Experiment,
    PaperLaw,
    Passive,
    Phase,
    Seed,
    SetpointPD,
    load_robot,
    run_experiment,
    simulate,
)
from sea_pin.engine.loop import Engine, make_systems
from sea_pin.errors import ConfigurationError, DivergenceError

BEFORE = json.loads((Path(__file__).parent / "data" / "before_engine.json").read_text())

#: Engine vs the code before the refactor (f414959): relative, and for the ~1e-7 rad
#: tracking errors (which move with the rounding of the feed-forward) relative 1e-6.
SAME_NUMBERS = 1e-12
SAME_TRACKING = 1e-6
TRACKING_KEYS = ("max_link_tracking_error", "max_motor_tracking_error")


@pytest.mark.parametrize("case", sorted(BEFORE["simulate"]))
def test_simulate_numbers_unchanged(case):
    old = BEFORE["simulate"][case]
    s = run_experiment(Experiment(robot=old["robot"], sea={"stiffness": old["stiffness"]})).summary
    for key in (
        "lambda0",
        "f0_hz",
        "alpha",
        "beta",
        "eigenvalue_variation",
        "motor_energy",
        "motor_energy_abs",
        "motor_loop_margin",
        "sustain_amplitude",
        "max_amplitude",
    ):
        assert s[key] == pytest.approx(old[key], rel=SAME_NUMBERS, abs=0), key
    for key in TRACKING_KEYS:
        assert s[key] == pytest.approx(old[key], rel=SAME_TRACKING, abs=0), key
    assert s["window"] == pytest.approx(old["window"], rel=SAME_NUMBERS)
    assert [p[0] for p in s["phases"]] == [p[0] for p in old["phases"]]
    assert np.array(s["phases"])[:, 1:].astype(float) == pytest.approx(
        np.array(old["phases"])[:, 1:].astype(float), rel=SAME_NUMBERS
    )
    assert s["status"] == old["status"]


def _sweep_schedule(max_duration=None):
    return DampingSchedule(
        (
            Phase("excite", -0.42 / np.sqrt(2.0), until_amplitude=0.3, max_duration=max_duration),
            Phase("sustain", 0.0, periods=3.0),
            Phase("stop", 0.3),
        )
    )


def _law(schedule=None, feedforward="continuous"):
    return PaperLaw(schedule or _sweep_schedule(), Seed(direction=(1.0, 1.0)), feedforward)


def _same(a, b):
    """Two records are the same to the bit (their summaries and final states)."""
    assert a.summary == b.summary
    np.testing.assert_array_equal(a.final_state, b.final_state)


@pytest.fixture(scope="module")
def grid64():
    base = load_robot("paper-sim")
    k = np.linspace(150.0, 800.0, 8)
    robots = [base.with_stiffness([a, b]) for a in k for b in k]
    return robots, simulate(robots, _law(), 2.5, substeps=6)


def test_a_batch_of_64_and_a_batch_of_one_give_the_same_bits(grid64):
    robots, batch = grid64
    assert len(batch) == 64
    assert {r.status for r in batch} >= {"ok"}
    for b in (0, 27, 63):
        alone = simulate(robots[b], _law(), 2.5, substeps=6, keep=False)
        _same(alone, batch[b])


def test_quartic_feedforward_gives_the_same_bits_in_a_batch_alone_and_chunked():
    base = load_robot("paper-sim")
    robots = [base.with_stiffness([a, b]) for a in (200.0, 500.0) for b in (300.0, 700.0)]
    batch = simulate(robots, _law(feedforward="quartic"), 2.5, substeps=6)
    assert "ok" in {r.status for r in batch}
    for b in (0, 3):
        _same(simulate(robots[b], _law(feedforward="quartic"), 2.5, substeps=6, keep=False), batch[b])
    for chunk in (3, 8):  # the last chunk starts 1 and 4 samples before the run's last (2500)
        for a, b in zip(simulate(robots, _law(feedforward="quartic"), 2.5, substeps=6, chunk=chunk), batch,
                        strict=True):
            _same(a, b)
    short = [simulate(robots[0], _law(feedforward="quartic"), 0.05, substeps=6, chunk=c) for c in (1, 1000)]
    _same(*short)  # one sample per chunk: the stencils reach past several chunks at both ends
    continuous = simulate(robots[0], _law(), 2.5, substeps=6, keep=False)
    assert not np.array_equal(continuous.final_state, batch[0].final_state)  # the mode is really used


def test_chunking_and_a_resumed_run_give_the_same_bits(grid64, tmp_path):
    robots, batch = grid64
    sub = robots[::9]
    ref = [batch[i] for i in range(0, 64, 9)]
    for a, b in zip(simulate(sub, _law(), 2.5, substeps=6, chunk=7), ref, strict=True):
        _same(a, b)
    # kill the run after a few chunks (the progress callback raises), then resume it
    ckpt = Checkpoint(tmp_path / "state.pkl", every=0.0, key="test")
    calls = []

    def stop_after_three(seconds):
        calls.append(seconds)
        if len(calls) == 3:
            raise KeyboardInterrupt

    systems = make_systems(sub, 2.5, substeps=6)
    with pytest.raises(KeyboardInterrupt):
        Engine(systems, _law(), chunk=200).run(checkpoint=ckpt, progress=stop_after_three)
    saved = ckpt.load()
    assert saved is not None and saved["k"] == 400  # two chunks were saved before the kill
    resumed = Engine(make_systems(sub, 2.5, substeps=6), _law(), chunk=200).run(checkpoint=ckpt)
    for a, b in zip(resumed, ref, strict=True):
        _same(a, b)
    # a checkpoint of another run is ignored
    assert Checkpoint(tmp_path / "state.pkl", key="other").load() is None


def test_mixed_outcomes_in_one_batch():
    # (800, 100) exceeds the 0.4 rad spring deflection ("limit"); (100, 100) excites too slowly
    # for max_duration = 2.2 s ("failed"); (300, 300) is still short of its window at 3 s
    # ("ok" here, with whole periods); a 1.2 s run of (100, 100) never reaches its window
    base = load_robot("paper-sim").replace(deflection_limit=[0.4, 0.4])
    ks = [[400.0, 400.0], [800.0, 100.0], [100.0, 100.0], [600.0, 600.0]]
    out = simulate([base.with_stiffness(k) for k in ks], _law(_sweep_schedule(2.2)), 3.0, substeps=6)
    assert [r.status for r in out] == ["ok", "limit", "failed", "ok"]
    assert "waited 2.2 s" in out[2].reason and out[2].metrics is None
    assert out[1].reason == "limits exceeded: spring_deflection"
    deflection = next(c for c in out[1].limits if c.name == "spring_deflection")
    assert max(deflection.high) > 0.4 and 0 < deflection.first_time < 3.0
    short = simulate(base.with_stiffness([100.0, 100.0]), _law(), 1.2, substeps=6)
    assert short.status == "incomplete" and short.metrics is None and short.summary["alpha"] is None
    assert "before the sustain phase" in short.reason and "--duration" in short.reason


def test_plant_divergence_is_reported_at_its_step():
    # a motor loop far too stiff for the 1 kHz hold is unstable: K_D h / B >> 2
    with pytest.raises(DivergenceError) as info:
        run_experiment(Experiment(robot="paper-hw", duration=2.0, sea={"kp": [1e7, 1e7]}))
    err = info.value
    assert 0 < err.time < 2.0 and f"t={err.time:.6g} s" in str(err)
    assert err.state.shape == (8,)
    # the same step in a batch, next to a healthy system
    hw = load_robot("paper-hw")
    bad, good = hw.replace(kp=[1e7, 1e7]), hw
    out = simulate([good, bad], _law(DampingSchedule.excite_sustain_stop(amplitude=0.1)), 2.0, substeps=5)
    assert out[0].status == "ok" and out[1].status == "diverged"
    assert f"t={err.time:.6g} s" in out[1].reason


def test_a_generator_failure_wins_over_an_earlier_plant_divergence():
    # the excite phase gives up at 0.3 s although the plant diverges at ~0.03 s
    robot = load_robot("paper-sim").replace(motor_inertia=[1e-3, 1e-3], kd=[10.0, 10.0])
    schedule = DampingSchedule(
        (
            Phase("excite", -0.05, until_amplitude=0.5, max_duration=0.3),
            Phase("sustain", 0.0, periods=2.0),
            Phase("stop", 0.3),
        )
    )
    for chunk in (8, None):
        out = simulate(
            [robot, robot.with_stiffness([300.0, 300.0])], _law(schedule), 0.4, substeps=4, chunk=chunk
        )
        assert out[0].status == "failed" and "waited" in out[0].reason


def test_generator_divergence_is_a_divergence_with_its_time():
    # xi = -30 without a trigger: dq_d passes the 1e6 bound after ~20 ms
    with pytest.raises(DivergenceError, match=r"generator diverged at t=0\.0\d+ s") as info:
        run_experiment(Experiment(robot="paper-sim", duration=1.0, schedule=DampingSchedule.constant(-30.0)))
    when = float(re.search(r"t=([0-9.]+) s", str(info.value)).group(1))
    out = simulate([load_robot("paper-sim")] * 2, _law(DampingSchedule.constant(-30.0)), 1.0, substeps=4)
    assert all(r.status == "diverged" and f"t={when:.4g} s" in r.reason for r in out)


def test_points_failing_in_set_up_do_not_stop_the_batch():
    # a 0.15 s sustain phase is shorter than the quarter-period ramp of the soft point only
    schedule = DampingSchedule(
        (Phase("excite", -0.3, until_amplitude=0.1), Phase("sustain", 0.0, duration=0.15), Phase("stop", 0.3))
    )
    sim = load_robot("paper-sim")
    out = simulate([sim, sim.with_stiffness([60.0, 60.0])], _law(schedule), 3.0, substeps=4)
    assert [r.status for r in out] == ["ok", "failed"]
    assert "shorter than the" in out[1].reason
    alone = simulate(sim, _law(schedule), 3.0, substeps=4, keep=False)
    _same(alone, out[0])
    # ur5 with a stiffness that cannot hold q* against gravity fails in shaping
    ur5 = load_robot("ur5")
    k0 = ur5.params.stiffness
    ur = simulate(
        [ur5, ur5.with_stiffness(0.01 * k0)],
        PaperLaw(DampingSchedule.excite_sustain_stop(amplitude=0.1)),
        0.3,
        substeps=4,
    )
    assert [r.status for r in ur] == ["incomplete", "failed"]
    assert "cannot be held" in ur[1].reason


def test_explicit_lambda0_is_used():
    sched = DampingSchedule.excite_sustain_stop(amplitude=0.2, sustain_periods=2)
    out = run_experiment(Experiment(robot="paper-sim", duration=2.0, lambda0=300.0, schedule=sched))
    assert out.lambda0 == 300.0 and out.status == "ok"
    assert out.phases[1][0] == "sustain"


@pytest.mark.parametrize("damping", [[8.0, 0.0], [8.0, 3.2]])
def test_per_mode_and_algebraic_filters_are_batch_independent(damping):
    sim = load_robot("paper-sim").replace(damping=damping)
    per_mode = DampingSchedule(
        (
            Phase("excite", (-0.3, 0.1), until_amplitude=0.1),
            Phase("sustain", (0.0, 0.1), periods=2),
            Phase("stop", 0.3),
        )
    )
    schedule = per_mode if damping[1] > 0 else _sweep_schedule()
    robots = [sim, sim.with_stiffness([300.0, 500.0])]
    batch = simulate(robots, PaperLaw(schedule), 3.0, substeps=4)
    assert all(r.status == "ok" for r in batch)
    for b, robot in enumerate(robots):
        _same(simulate(robot, PaperLaw(schedule), 3.0, substeps=4, keep=False), batch[b])


def test_per_mode_xi_with_an_algebraic_filter_is_refused():
    sim = load_robot("paper-sim").replace(damping=[8.0, 0.0])
    sched = DampingSchedule.excite_sustain_stop((-0.3, -0.1), amplitude=0.1)
    with pytest.raises(ConfigurationError, match="per-mode xi with joints whose damping D = 0"):
        simulate(sim, PaperLaw(sched), 1.0)


class _BangBang(Controller):
    """Motor set-point theta* +- a, switched with the sign of the summed link velocity."""

    name = "bang-bang"

    def __init__(self, push):
        self.push = push

    def start(self, systems):
        x0 = super().start(systems)
        n = systems.n
        x0[:, n : 2 * n] = 0.01  # a small initial link velocity
        self.hold = systems.holding_torque
        return x0

    def control(self, k, t, state):
        target = self.systems.theta_star + self.push * np.sign(np.sum(state.dq, axis=1, keepdims=True))
        return self.systems.kp * (target - state.theta) - self.systems.kd * state.dtheta + self.hold


def test_a_custom_controller_runs_single_and_batched():
    hw = load_robot("paper-hw")
    single = simulate(hw, _BangBang(0.005), 2.0)
    assert single.status == "ok" and single.law == "bang-bang"
    assert single.beta is None and single.metrics.max_link_tracking_error is None
    assert np.ptp(single.q) > 0.02  # it does oscillate
    batch = simulate([hw, hw.with_stiffness([5.0, 3.0])], _BangBang(0.005), 2.0, substeps=5)
    _same(simulate(hw, _BangBang(0.005), 2.0, substeps=5, keep=False), batch[0])
    assert batch[1].final_state.tolist() != batch[0].final_state.tolist()


def test_setpoint_pd_tracks_a_step():
    hw = load_robot("paper-hw")
    res = simulate(hw, SetpointPD([0.1, -0.05]), 3.0)
    np.testing.assert_allclose(res.theta[-1], [0.1, -0.05], atol=1e-3)


def test_passive_at_rest_stays_at_rest_with_gravity():
    ur5 = load_robot("ur5")
    res = simulate(ur5, Passive(), 1.0)
    assert np.max(np.abs(res.q - ur5.q_star)) < 1e-12


def test_bad_law_state_is_named():
    class Wrong(Controller):
        def start(self, systems):
            super().start(systems)
            return np.zeros((systems.nb, 3))

        def control(self, k, t, state):
            return np.zeros_like(state.q)

    with pytest.raises(ConfigurationError, match=r"expected \(1, 8\)"):
        simulate(load_robot("paper-hw"), Wrong(), 0.1)
