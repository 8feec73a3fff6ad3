"""The torque-threshold switching law: turning points, the switching rule, the limit cycle, batches."""

import numpy as np
import pytest

from sea_pin import Checkpoint, Experiment, load_robot, run_experiment, shape_robot, simulate
from sea_pin.dynamics.schedule import DampingSchedule, Phase
from sea_pin.engine.loop import Engine, make_systems
from sea_pin.errors import ConfigurationError
from sea_pin.laws import threshold as th
from sea_pin.laws.threshold import ThresholdLaw, from_experiment
from sea_pin.studies.compare import measure, nnm_distance

#: A limit cycle: the amplitude changes by less than this between turning points a period apart
#: (issue 13), relative to the target.
LIMIT_CYCLE = 1e-4
#: The sustained amplitude's mean error against the target (the outer loop's integral).
AMPLITUDE_ERROR = 1e-4
#: Peak of a sampled oscillation from the local polynomial fit, relative (measured 3e-8).
PEAK = 1e-7


def test_turning_points_of_a_sampled_cosine():
    # two joints in phase along w, amplitude 0.2 rad on the larger one, 11 Hz sampled at 1 kHz
    dt, omega, phase = 1e-3, 2 * np.pi * 11.0, 0.3
    t = np.arange(0.0, 0.5, dt)
    w = np.array([0.8, 0.6])
    s = 0.25 * np.cos(omega * t + phase)
    q = 0.1 + s[:, None] * w
    dq = -0.25 * omega * np.sin(omega * t + phase)[:, None] * w
    times, amps, signs = th.turning_points(t, q, dq, np.full(2, 0.1), w)
    exact = (np.arange(1, len(times) + 1) * np.pi - phase) / omega
    np.testing.assert_allclose(times, exact, atol=(omega * dt) ** 2 * dt)
    np.testing.assert_allclose(amps, 0.2, rtol=PEAK)
    assert signs.tolist() == [(-1.0) ** (k + 1) for k in range(len(times))]  # first turn at the - side
    # with the ripple of a faster mode the fit still finds the peak, wherever the samples fall
    # (a parabola through three samples is off by 1e-4 here, and by a different amount each turn)
    ripple = 0.003 * np.cos(3.06 * omega * t + 1.0)
    q2 = q + ripple[:, None] * np.array([-0.6, 0.8])
    dq2 = dq - (0.003 * 3.06 * omega * np.sin(3.06 * omega * t + 1.0))[:, None] * np.array([-0.6, 0.8])
    times2, amps2, _ = th.turning_points(t, q2, dq2, np.full(2, 0.1), w)
    fine = np.linspace(0.0, 0.5, 500001)
    x_fine = np.abs(0.2 * np.cos(omega * fine + phase) - 0.6 * 0.003 * np.cos(3.06 * omega * fine + 1.0))
    for tk, ak in zip(times2, amps2, strict=True):
        near = np.abs(fine - tk) < 2e-3
        assert ak == pytest.approx(np.max(x_fine[near]), rel=1e-6)
    assert th.period_amplitude([0.19, 0.21]) == 0.21
    # an asymmetric oscillation is controlled on its larger side
    assert th.controlled_amplitude([0.21, 0.19, 0.2]) == pytest.approx(0.2 * 0.21 / 0.21)
    assert th.controlled_amplitude([0.19, 0.21, 0.18]) == pytest.approx(0.18 * 0.21 / 0.19)


def test_the_switching_rule_and_its_hysteresis():
    sigma = np.array([1.0, 1.0, -1.0, -1.0])
    tau = np.array([-0.6, -0.4, 0.6, 0.4])
    assert th.switch_due(sigma, tau, 0.5).tolist() == [True, False, True, False]
    # after a switch by 2a the torque moves 2 k_w a away from the new threshold: no chattering
    k_w, a, tau_th = 6.0, 0.02, 0.1
    before = -tau_th  # the switch happens here, sigma = +1 -> -1
    after = before - 2 * k_w * a
    assert not th.switch_due(np.array([-1.0]), np.array([after]), tau_th)[0]
    lvl, rate = th.set_point(np.array([0.02]), np.array([-0.02]), np.array([1.0]), np.array([0.1]), 1.05)
    assert lvl[0] == pytest.approx(0.0) and rate[0] == pytest.approx(-0.04 * 1.875 / 0.1)


@pytest.fixture(scope="module")
def hw():
    robot = load_robot("paper-hw")
    law = ThresholdLaw(0.15)
    return robot, law, simulate(robot, law, 3.2)


@pytest.fixture(scope="module")
def sim():
    robot = load_robot("paper-sim")
    law = ThresholdLaw(0.5)
    return robot, law, simulate(robot, law, 21.0)


@pytest.mark.parametrize("case", ["hw", "sim"])
def test_a_stable_limit_cycle_at_the_target(case, request):
    robot, law, res = request.getfixturevalue(case)
    target = law.amplitude
    assert res.status == "ok", res.reason
    assert [p[0] for p in res.phases] == ["excite", "sustain", "stop"]
    info = res.info
    assert info["window_amplitude_change"] < LIMIT_CYCLE
    assert abs(info["window_amplitude_error"]) < AMPLITUDE_ERROR
    # the same from the kept link motion, measured as sea-pin compare measures every law
    m = measure(res, robot, target, th.mode_direction(shape_robot(robot)))
    assert m["amplitude_change"] < LIMIT_CYCLE and abs(m["amplitude_error"]) < AMPLITUDE_ERROR
    assert m["bounded"] and m["time_to_target"] < info["settle_time"]
    # the window is whole measured periods
    t1, t2 = res.metrics.window
    assert (t2 - t1) / m["measured_period"] == pytest.approx(4.0, abs=0.01)
    # one switch per half period, never two within a switching time
    switches = np.array(law.switch_times[0])
    assert np.min(np.diff(switches)) >= law.T_s[0] - 1e-12
    in_window = np.sum((switches >= t1) & (switches < t2))
    assert in_window == 8
    # the motor moves much less than the links
    assert res.alpha > 2.5


@pytest.mark.parametrize("case", ["hw", "sim"])
def test_distance_from_the_nnm_of_the_same_energy(case, request):
    # measured: paper-hw period -3.5 %, distance 9.5 % of the amplitude; paper-sim +7.0 %, 5.7 %
    robot, _, res = request.getfixturevalue(case)
    d = nnm_distance(res, robot)
    assert d["nnm_amplitude"] == pytest.approx(d["amplitude"], rel=0.05)
    assert abs(d["period_error"]) < 0.1
    assert 0.01 < d["distance"] < 0.15


def test_the_stop_phase_lets_the_oscillation_decay(hw):
    _, law, res = hw
    t, amp, _ = law.turning_history(0)
    stop = law.t_stop[0]
    assert res.phases[-1][0] == "stop" and res.phases[-1][1] == pytest.approx(stop)
    assert amp[-1] < 0.5 * law.amplitude < amp[t < stop][-1]


def test_batch_equals_single_and_a_resumed_run(tmp_path):
    hw = load_robot("paper-hw")
    robots = [hw, hw.with_stiffness([6.0, 3.0])]
    batch = simulate(robots, ThresholdLaw(0.1), 3.0, substeps=5)
    assert all(r.status == "ok" for r in batch)
    for b, robot in enumerate(robots):
        alone = simulate(robot, ThresholdLaw(0.1), 3.0, substeps=5, keep=False)
        assert alone.summary == batch[b].summary
        np.testing.assert_array_equal(alone.final_state, batch[b].final_state)
    ckpt = Checkpoint(tmp_path / "state.pkl", every=0.0, key="threshold")
    calls = []

    def stop_after_four(seconds):
        calls.append(seconds)
        if len(calls) == 4:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        Engine(make_systems(robots, 3.0, substeps=5), ThresholdLaw(0.1), chunk=300).run(
            checkpoint=ckpt, progress=stop_after_four)
    resumed = Engine(make_systems(robots, 3.0, substeps=5), ThresholdLaw(0.1), chunk=300).run(checkpoint=ckpt)
    for a, b in zip(resumed, batch, strict=True):
        assert a.summary == b.summary


def test_from_an_experiment_and_its_options():
    exp = Experiment(robot="paper-hw", law="threshold", duration=2.5,
                     schedule=DampingSchedule.excite_sustain_stop(amplitude=0.12, sustain_periods=3),
                     law_options={"gains": [0.2, 0.05], "settle_tolerance": 1e-3})
    law = from_experiment(exp)
    assert (law.amplitude, law.sustain_periods, law.stop, law.settle_tolerance) == (0.12, 3.0, True, 1e-3)
    res = run_experiment(exp)
    s = res.summary
    assert s["status"] == "ok" and s["law"] == "threshold" and s["beta"] is None
    assert s["target_amplitude"] == 0.12 and s["switches"] > 10
    assert s["parameters"]["experiment"]["law_options"] == {"gains": [0.2, 0.05], "settle_tolerance": 1e-3}
    # the option wins over the schedule; no stop phase after a last sustain phase
    last = DampingSchedule((Phase("excite", -0.3, until_amplitude=0.1), Phase("sustain", 0.0)))
    law = from_experiment(exp.replace(schedule=last, law_options={"amplitude": 0.2}))
    assert (law.amplitude, law.sustain_periods, law.stop) == (0.2, None, False)


@pytest.mark.parametrize(("options", "match"), [
    ({"gain": [0.1, 0.1]}, r"unknown option 'gain' \(did you mean 'gains'\?\)"),
    ({"gains": [0.1]}, r"gains=\[0.1\]: expected \[k_p, k_i\]"),
    ({"switch_time": -1.0}, r"switch_time=-1.0: expected a positive finite number \[s\]"),
    ({"direction": "mode2"}, r"differs from the experiment's mode 1"),
    ({"settle_turns": 0}, r"settle_turns=0 must be a positive integer"),
])
def test_bad_options_are_named(options, match):
    with pytest.raises(ConfigurationError, match=match):
        from_experiment(Experiment(robot="paper-hw", law="threshold", law_options=options))


def test_a_sustain_duration_is_refused():
    sched = DampingSchedule((Phase("excite", -0.3, until_amplitude=0.1), Phase("sustain", 0.0, duration=1.0),
                             Phase("stop", 0.3)))
    with pytest.raises(ConfigurationError, match="periods = N instead"):
        from_experiment(Experiment(robot="paper-hw", law="threshold", schedule=sched))


def test_a_short_run_is_incomplete_and_says_why_and_max_excite_fails():
    hw = load_robot("paper-hw")
    short = simulate(hw, ThresholdLaw(0.15), 0.5)
    assert short.status == "incomplete"
    assert "in phase 'excite'" in short.reason and "--duration" in short.reason
    failed = simulate(hw, ThresholdLaw(0.15, max_excite=0.4, max_switch_amplitude=0.01), 0.6)
    assert failed.status == "failed" and "did not settle within max_excite=0.4 s" in failed.reason


def test_gravity_is_held_and_the_ur5_oscillates_along_its_first_mode():
    ur5 = load_robot("ur5")
    law = ThresholdLaw(0.1, sustain_periods=None)
    res = simulate(ur5, law, 6.0)
    _, amp, _ = law.turning_history(0)
    assert res.status == "incomplete"  # still settling after 6 s (it settles after ~15 s)
    assert amp[-1] == pytest.approx(0.1, rel=0.1)
    w = th.mode_direction(shape_robot(ur5))
    x = res.q[-700:] - ur5.q_star
    big = np.linalg.norm(x, axis=1) > 0.5 * np.max(np.linalg.norm(x, axis=1))
    cosines = np.abs(x[big] @ w) / np.linalg.norm(x[big], axis=1)
    assert np.min(cosines) > 0.95
