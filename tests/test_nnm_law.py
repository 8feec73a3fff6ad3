"""Motion on the Eigenmanifold: the NNM law, its chart and time law, the CLI and the comparison.

What issue 12 asks the law to show: on paper-sim with D = 0 the motors stand still on an NNM
of amplitude >= 1 rad; with the paper's D, alpha at the amplitude where the linear method's
alpha crosses 1 is > 1; a batch equals each system alone, bit for bit; theta_ddot_d equals the
finite differences of theta_dot_d.
"""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from sea_pin import DampingSchedule, Experiment, Phase, load_robot, run_experiment, simulate
from sea_pin.cli import main
from sea_pin.dynamics.nnm import HeldMotorSystem, nnm_family
from sea_pin.engine.loop import make_systems
from sea_pin.errors import ConfigurationError, ParameterError
from sea_pin.laws.nnm import (
    NnmChart,
    NnmLaw,
    NnmMotion,
    chain_rule,
    family_for,
    from_experiment,
    linear_energy,
    nnm_chart,
    nnm_motion,
    ramp,
)
from sea_pin.studies.reproduce import nnm_study, run_energy
from sea_pin.views import report

BEFORE = json.loads((Path(__file__).parent / "data" / "before_engine.json").read_text())

#: Where the reproduction's amplitude series (paper-sim at the sweep argmax) crosses alpha = 1.
ARGMAX = (700.0, 200.0)
CROSSING = BEFORE["reproduce"]["fig6"]["amplitude_series"]["crossing_amplitude"]

#: The motors' excursion from theta* on an NNM with D = 0 that the issue allows [rad].
STILL = 1e-6
#: The chart reproduces its orbits' cosine series to rounding [rad].
NODE_TOL = 1e-12
#: Relative error of a sixth-order central difference over the samples of a smooth signal.
FD_TOL = 1e-6
#: Target energy of the paper-hw runs [J] (an amplitude of 0.13 rad).
HW_ENERGY = 0.1


def held(robot):
    return HeldMotorSystem(robot.model, robot.params.stiffness, robot.q_star, np.full(robot.n, np.inf),
                           name=robot.name)


@pytest.fixture(scope="module")
def sim():
    """Bundled paper-sim (k = 400, 400) with D = 0 and its family to 1 rad."""
    robot = load_robot("paper-sim").replace(damping=np.zeros(2))
    return robot, family_for(held(robot), amplitude=1.0)


@pytest.fixture(scope="module")
def argmax():
    """paper-sim at the sweep argmax (700, 200), the paper's D, and its family past the crossing."""
    robot = load_robot("paper-sim").replace(stiffness=np.array(ARGMAX))
    return robot, family_for(held(robot), amplitude=CROSSING)


@pytest.fixture(scope="module")
def hw():
    """paper-hw and a second stiffness, with families landing on 0.1 J (no orbit solved in the tests)."""
    robots = [load_robot("paper-hw"), load_robot("paper-hw").replace(stiffness=np.array([6.0, 2.8]))]
    return robots, [family_for(held(r), energy=HW_ENERGY, nodes=3) for r in robots]


@pytest.fixture(scope="module")
def still(sim):
    robot, family = sim
    return simulate(robot, NnmLaw(1.0, family=family), 3.5)


def window(result):
    t1, t2 = result.summary["window"]
    return (result.t >= t1 - 1e-9) & (result.t <= t2 + 1e-9)


def central(x, dt):
    """Sixth-order central difference of samples x (T, ...) at the interior samples 3 .. T-4."""
    return ((x[6:] - x[:-6]) - 9.0 * (x[5:-1] - x[1:-5]) + 45.0 * (x[4:-2] - x[2:-4])) / (60.0 * dt)


# ---------------------------------------------------------------------------- pure functions
def test_ramp_is_c4_from_zero_to_one():
    u = np.linspace(-0.5, 1.5, 2001)
    S = ramp(u)
    np.testing.assert_array_equal(S[0][u <= 0], 0.0)
    np.testing.assert_array_equal(S[0][u >= 1], 1.0)
    assert np.all(np.diff(S[0]) >= 0)
    for j in range(1, 5):  # the first four derivatives vanish at both ends
        np.testing.assert_allclose(ramp(np.array([0.0, 1.0]))[j], 0.0, atol=1e-9)
    inner = (u[3:-3] > 0.01) & (u[3:-3] < 0.99)
    h = u[1] - u[0]
    for j in range(4):
        np.testing.assert_allclose(central(S[j], h)[inner], S[j + 1][3:-3][inner], rtol=0,
                                   atol=1e-9 * np.max(np.abs(S[j + 1])))


def test_chain_rule_of_a_known_composition():
    t = np.linspace(0.1, 2.0, 7)
    y = [2 * t, 2 + 0 * t, 0 * t, 0 * t]  # y = t^2
    f = [np.sin(t**2), np.cos(t**2), -np.sin(t**2), -np.cos(t**2), np.sin(t**2)]
    g = chain_rule(f, y)
    s, c = np.sin(t**2), np.cos(t**2)
    exact = [s, 2 * t * c, 2 * c - 4 * t**2 * s, -12 * t * s - 8 * t**3 * c,
             -12 * s - 48 * t**2 * c + 16 * t**4 * s]
    for a, b in zip(g, exact, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-12)
    with pytest.raises(ParameterError, match="fourth"):
        chain_rule([t] * 6, [t] * 5)


def test_nnm_family_lands_on_the_given_energies(sim):
    _, family = sim
    system = family.system
    # family_for: 8 orbits equally spaced in sqrt(E) and one at the linear estimate of the target's energy
    guess = linear_energy(system, 1.0)
    E = family.energy[1:]
    extra = np.abs(E - guess) <= 1e-10 * guess
    assert extra.sum() == 1 and len(E) == 9
    nodes = E[~extra]
    np.testing.assert_allclose(nodes / nodes[-1], (np.arange(1, 9) / 8) ** 2, rtol=1e-10)
    assert nodes[-1] == pytest.approx(1.3 * guess, rel=1e-10)
    assert family.amplitude[-1] >= 1.0
    with pytest.raises(ParameterError, match="ascending"):
        nnm_family(system, energies=[2.0, 1.0])
    with pytest.raises(ParameterError, match="differs"):
        nnm_family(system, energies=[1.0, 2.0], max_energy=3.0)
    with pytest.raises(ParameterError, match="neither"):
        nnm_family(system)


# ---------------------------------------------------------------------------- the chart
def test_chart_passes_through_its_orbits_and_rest(sim):
    _, family = sim
    chart = nnm_chart(family, amplitude=1.0)
    assert chart.target.amplitude == pytest.approx(1.0, rel=1e-9)
    assert chart.orbits[-1] is chart.target and chart.nodes[-1] == 1.0
    for x, orbit in zip(chart.nodes, chart.orbits, strict=True):
        c = chart.series(np.array(x))
        np.testing.assert_allclose(c[: len(orbit.fourier)], orbit.fourier, rtol=0, atol=NODE_TOL)
        np.testing.assert_allclose(c[len(orbit.fourier):], 0.0, atol=NODE_TOL)
    rest = chart.series(np.array(0.0))
    np.testing.assert_allclose(rest[0], chart.q_star, atol=NODE_TOL)
    np.testing.assert_allclose(rest[1:], 0.0, atol=NODE_TOL)
    # the other turning point half a period later: c_k(-x) = (-1)^k c_k(x)
    x = np.array([0.3, 0.71])
    sign = (-1.0) ** np.arange(chart.harmonics)
    np.testing.assert_allclose(chart.series(-x), chart.series(x) * sign[:, None], atol=1e-12)
    w = chart.frequency(np.array([0.0, 1.0]))[0]
    assert w[0] == pytest.approx(chart.linear_omega, rel=1e-15)
    assert w[1] == pytest.approx(chart.target.omega, rel=1e-14)
    assert chart.frequency_residual < 1e-4
    np.testing.assert_allclose(chart.amplitude(np.array([0.0, 1.0])), [0.0, 1.0], atol=1e-9)


def test_chart_errors(sim):
    _, family = sim
    with pytest.raises(ParameterError, match="exactly one"):
        nnm_chart(family)
    with pytest.raises(ParameterError, match="exactly one"):
        nnm_chart(family, amplitude=0.5, energy=1.0)
    with pytest.raises(ParameterError, match="positive"):
        nnm_chart(family, amplitude=-1.0)
    with pytest.raises(ParameterError, match="range"):
        nnm_chart(family, amplitude=5.0)
    with pytest.raises(ParameterError, match="ascending"):
        NnmChart.from_orbits(family.orbits[::-1], 1.0)


# ---------------------------------------------------------------------------- the time law
def test_motion_derivatives_match_finite_differences(sim):
    robot, family = sim
    motion = nnm_motion(nnm_chart(family, amplitude=1.0), robot.params.dt)
    dt = 2e-4
    for t0 in (0.3 * motion.excite, motion.excite + 0.37 * motion.sustain,
               motion.stop_start + 0.4 * motion.stop):
        t = t0 + dt * np.arange(-3, 4)
        q = motion.evaluate(t, 4)[0]
        for j in range(4):
            fd = central(q[j], dt)[0]
            np.testing.assert_allclose(fd, q[j + 1, 3], rtol=0, atol=FD_TOL * np.max(np.abs(q[j + 1])) + 1e-9)


def test_sustain_phase_is_the_target_orbit(sim):
    robot, family = sim
    motion = nnm_motion(nnm_chart(family, amplitude=1.0), robot.params.dt)
    orbit = motion.chart.target
    t = motion.excite + np.linspace(0.0, motion.sustain, 101)
    q = motion.evaluate(t, 4)[0]
    _, phi = motion.schedule(t)
    np.testing.assert_allclose(phi[1], orbit.omega, rtol=1e-14)
    np.testing.assert_allclose(phi[2:], 0.0, atol=0)
    on_orbit = orbit.phase_derivatives(phi[0], 4) * (orbit.omega ** np.arange(5))[:, None, None]
    scale = np.max(np.abs(on_orbit), axis=(1, 2))
    assert np.all(np.abs(q - on_orbit) <= 1e-11 * scale[:, None, None])  # measured 7e-16
    # C^4 junctions: q_d and its first four derivatives across each phase switch differ by O(eps)
    for ts in (motion.sustain_start, motion.stop_start, motion.rest_start):
        gaps = []
        for eps in (1e-6, 1e-7):
            a, b = motion.evaluate(np.array([ts - eps, ts + eps]), 4)[0].transpose(1, 0, 2)
            gaps.append(np.max(np.abs(a - b), axis=1))
        assert np.all((gaps[1] <= 0.11 * gaps[0]) | (gaps[1] < 1e-12 * scale)), gaps
    rest = motion.evaluate(np.array([0.0, motion.rest_start + 0.1]), 4)[0]
    np.testing.assert_allclose(rest[0], np.broadcast_to(robot.q_star, (2, 2)), atol=1e-15)
    np.testing.assert_allclose(rest[1:], 0.0, atol=1e-12)
    times = np.array([0.0, t[0], t[-1], motion.rest_start])
    np.testing.assert_array_equal(motion.phase_index(times), [0, 1, 2, 2])


def test_motion_rejects_bad_lengths(sim):
    _, family = sim
    chart = nnm_chart(family, energy=family.energy[2])
    with pytest.raises(ParameterError, match="positive duration"):
        NnmMotion(chart, excite=1.0, sustain=0.0, stop=1.0)
    with pytest.raises(ParameterError, match="excite_periods"):
        nnm_motion(chart, 1e-3, excite_periods=-1.0)


# ---------------------------------------------------------------------------- what it must show
def test_with_d_zero_the_motors_stand_still_on_an_nnm_of_one_radian(still, sim):
    robot, _ = sim
    s = still.summary
    assert s["law"] == "nnm" and s["sustain_amplitude"] >= 1.0 - 1e-12
    w = window(still)
    link = np.max(np.abs(still.q[w] - robot.q_star), axis=0)
    assert np.max(link) >= 1.0 - 1e-6  # the links swing a full radian
    motor = np.max(np.abs(still.theta[w] - robot.theta_star()))
    desired = np.max(np.abs(still.desired.theta_d[w] - robot.theta_star()))
    assert motor <= STILL, motor  # measured 2.7e-8 rad
    assert desired <= 1e-8  # the motor filter returns theta* on the orbit (measured 1e-9)
    assert s["window"][1] - s["window"][0] == pytest.approx(4 * s["nnm_period"], abs=1e-9)
    assert [p[0] for p in s["phases"]] == ["excite", "sustain", "stop"]
    assert s["phases"][1][1] == s["window"][0] == s["nnm_excite_end"]


@pytest.mark.parametrize("rate", [1000.0, 2000.0, 4000.0])
def test_on_an_undamped_nnm_the_motors_do_no_net_work_while_a_rigid_robot_would(rate):
    """Issue 13: net motor work per sustain cycle <= 1e-9 J on paper-hw's NNM with D = 0 (0.1 J,
    0.16 rad); the rigid robot moving the links the same way does 0.96 J of positive work per cycle.

    What is left is the O(dt^3) interpolation of the feed-forward between samples: the net work
    falls 8x per doubling of the control rate (measured 4.9e-8, 6.2e-9, 7.7e-10 J at 1, 2, 4 kHz).
    """
    robot = load_robot("paper-hw").replace(damping=np.zeros(2), rate_hz=rate)
    family = family_for(held(robot), energy=HW_ENERGY, nodes=3)
    res = simulate(robot, NnmLaw(energy=HW_ENERGY, family=family), 0.9)
    assert res.status == "ok"
    e = run_energy(res, res.summary["nnm_period"])
    assert e["cycles"] == pytest.approx(4.0, abs=1e-9)
    net = abs(e["net_work_per_cycle"])
    assert net <= 1e-9 * (4000.0 / rate) ** 3 * 1.5  # 1e-9 J at 4 kHz, the O(dt^3) law below
    assert e["rigid_positive_work_per_cycle"] == pytest.approx(0.960, rel=0.01)
    assert e["rigid_positive_work_per_cycle"] > 1e7 * net
    assert res.energy.damping_loss == 0.0


def test_the_quartic_feedforward_keeps_the_motors_still_at_the_bundled_rate():
    """With the O(dt^5) "quartic" feed-forward the net work on the same NNM is below 1e-9 J at
    1 kHz already (measured 1.2e-10 J; "continuous" 4.9e-8 J), the motors within 1e-8 rad."""
    robot = load_robot("paper-hw").replace(damping=np.zeros(2))
    family = family_for(held(robot), energy=HW_ENERGY, nodes=3)
    res = simulate(robot, NnmLaw(energy=HW_ENERGY, family=family, feedforward="quartic"), 0.9)
    assert res.status == "ok"
    e = run_energy(res, res.summary["nnm_period"])
    assert abs(e["net_work_per_cycle"]) <= 1e-9
    assert e["rigid_positive_work_per_cycle"] == pytest.approx(0.960, rel=0.01)
    motor = np.max(np.abs(res.theta[window(res)] - robot.theta_star()))
    assert motor <= 1e-8  # measured 2.3e-9 rad


def test_at_the_argmax_the_feedforward_sampling_sets_how_still_the_motors_stand(argmax):
    """(700, 200) Nm/rad: the NNM carries a 7th harmonic (7 omega ~ omega_2); the O(dt^3) feed-forward
    interpolation between 1 kHz samples leaves the motors 2e-6 rad from theta*, 2 kHz 8x less."""
    robot, family = argmax
    still = robot.replace(damping=np.zeros(2))
    energy = family.energy[np.argmax(family.amplitude >= 1.0)]  # the first orbit of >= 1 rad
    motors = []
    for rate in (1000.0, 2000.0):
        r = still.replace(rate_hz=rate)
        res = simulate(r, NnmLaw(energy=energy, family=family), 2.8)
        motors.append(np.max(np.abs(res.theta[window(res)] - r.theta_star())))
    assert motors[1] <= STILL < motors[0] < 5e-6
    assert motors[0] / motors[1] == pytest.approx(8.0, rel=0.2)


def test_with_the_papers_damping_alpha_stays_above_one_where_the_linear_method_falls_to_one(argmax):
    robot, family = argmax
    nnm = simulate(robot, NnmLaw(CROSSING, family=family), 3.1)
    assert nnm.summary["nnm_amplitude"] == pytest.approx(CROSSING, rel=1e-9)
    assert nnm.alpha > 1.0  # measured 1.346
    paper = run_experiment(Experiment(robot="paper-sim", sea={"stiffness": list(ARGMAX)},
                                      schedule=DampingSchedule.excite_sustain_stop(amplitude=CROSSING),
                                      duration=5.0))
    assert paper.alpha == pytest.approx(1.0, abs=0.02)
    assert nnm.alpha > paper.alpha + 0.3
    # the motors move "just enough": alpha ~ K_i / (D_i omega) per joint for a sinusoidal orbit, lower
    # with the orbit's harmonics
    omega = 2 * math.pi / nnm.summary["nnm_period"]
    assert nnm.alpha < np.max(robot.params.stiffness / (robot.params.damping * omega))


def test_a_batch_equals_each_system_alone_bit_for_bit(hw):
    robots, families = hw
    alone = [simulate(r, NnmLaw(energy=HW_ENERGY, family=f), 0.9, substeps=5)
             for r, f in zip(robots, families, strict=True)]
    both = simulate(robots, NnmLaw(energy=HW_ENERGY, family=families), 0.9, substeps=5)
    for a, b in zip(alone, both, strict=True):
        assert a.status == "ok"
        assert json.dumps(a.summary, sort_keys=True) == json.dumps(b.summary, sort_keys=True)
    assert alone[0].summary["nnm_period"] != alone[1].summary["nnm_period"]  # one family per system
    chunked = simulate(robots[0], NnmLaw(energy=HW_ENERGY, family=families[0]), 0.9, substeps=5, chunk=37)
    np.testing.assert_array_equal(chunked.theta, alone[0].theta)
    assert json.dumps(chunked.summary, sort_keys=True) == json.dumps(alone[0].summary, sort_keys=True)


def desired(robot, law, duration, dt):
    """The law's desired trajectory alone (no plant) at the sample period dt."""
    systems = make_systems(robot.replace(rate_hz=1.0 / dt), duration, substeps=1, keep=True)
    law.start(systems)
    law.prepare(0, systems.steps + 1)
    return law.desired_trajectory(0)


@pytest.mark.parametrize("damping", [(8.0, 3.2), (0.0, 0.0), (8.0, 0.0)])
def test_theta_ddot_matches_finite_differences_of_theta_dot(damping, sim):
    """Central differences converge to theta_ddot_d at second order (a wrong one would leave O(1))."""
    robot, family = sim
    robot = robot.replace(damping=np.array(damping))
    k = int(np.argmin(np.abs(family.amplitude - 0.5)))
    errors = []
    for dt in (4e-4, 2e-4):
        law = NnmLaw(energy=family.energy[k], family=family, excite_periods=2.0, sustain_periods=1.0,
                     stop_periods=1.0)
        d = desired(robot, law, 2.0, dt)
        fd = (d.dtheta_d[2:] - d.dtheta_d[:-2]) / (2 * dt)
        err = np.abs(fd - d.ddtheta_d[1:-1]).max(axis=1) / np.abs(d.ddtheta_d).max()
        if 0.0 in damping:
            # theta_d''' holds q_d^(5), which jumps where a ramp starts or ends (the motion is C^4):
            # the samples whose stencil straddles one are left out
            m = law.motions[0]
            for switch in (m.sustain_start, m.stop_start, m.rest_start):
                err[np.abs(d.t[1:-1] - switch) < dt * (1 + 1e-9)] = 0.0
        errors.append(err.max())
        fd_v = (d.theta_d[2:] - d.theta_d[:-2]) / (2 * dt)
        assert np.abs(fd_v - d.dtheta_d[1:-1]).max() / np.abs(d.dtheta_d).max() < 1e-4
    assert errors[1] < 1e-4, errors
    assert errors[0] / errors[1] > 3.5, errors  # O(dt^2)


def test_a_run_too_short_for_the_sustain_phase_is_incomplete(hw):
    robots, families = hw
    res = simulate(robots[0], NnmLaw(energy=HW_ENERGY, family=families[0]), 0.2)
    assert res.status == "incomplete"
    assert "before the sustain phase on the NNM starts" in res.reason and "--duration" in res.reason


def test_a_target_beyond_the_family_fails_with_the_reason():
    robot = load_robot("paper-sim").replace(stiffness=np.array([450.0, 100.0]))  # folds near 0.8 rad
    res = simulate(robot, NnmLaw(1.5), 1.0)
    assert res.status == "failed"
    assert "fold" in res.reason and "1.5 rad" in res.reason and "lower the target" in res.reason


def test_law_errors(sim):
    _, family = sim
    with pytest.raises(ParameterError, match="exactly one"):
        NnmLaw()
    with pytest.raises(ParameterError, match="nodes"):
        NnmLaw(0.5, nodes=0)
    with pytest.raises(ParameterError, match="stop_periods"):
        NnmLaw(0.5, stop_periods=0.0)
    other = load_robot("paper-sim").replace(stiffness=np.array([300.0, 300.0]))
    res = simulate(other, NnmLaw(0.5, family=family), 0.5)
    assert res.status == "failed" and "is not the one of" in res.reason
    with pytest.raises(ConfigurationError, match="one per system"):
        simulate([other, other], NnmLaw(0.5, family=[family]), 0.5)


# ---------------------------------------------------------------------------- experiments, CLI
def test_from_experiment_takes_the_target_from_law_options_or_the_schedule():
    law = from_experiment(Experiment(robot="paper-hw", law="nnm"))
    assert (law.amplitude, law.energy, law.periods) == (0.15, None, (5.0, 4.0, 5.0))  # the default schedule
    schedule = DampingSchedule((Phase("excite", -0.2, until_amplitude=0.3),
                                Phase("sustain", 0.0, periods=6.0), Phase("stop", 0.3)))
    law = from_experiment(Experiment(robot="paper-hw", law="nnm", schedule=schedule, mode=1))
    assert (law.amplitude, law.periods[1], law.mode) == (0.3, 6.0, 1)
    law = from_experiment(Experiment(robot="paper-hw", law="nnm", schedule=schedule,
                                     law_options={"energy": 0.2, "sustain_periods": 2, "nodes": 3}))
    assert (law.amplitude, law.energy, law.periods[1], law.nodes) == (None, 0.2, 2.0, 3)
    with pytest.raises(ConfigurationError, match="amplitude_rad.*did you mean 'amplitude'"):
        from_experiment(Experiment(robot="paper-hw", law="nnm", law_options={"amplitude_rad": 0.2}))
    with pytest.raises(ConfigurationError, match="not both"):
        from_experiment(Experiment(robot="paper-hw", law="nnm",
                                   law_options={"amplitude": 0.2, "energy": 1.0}))
    timed = DampingSchedule.excite_sustain_stop(amplitude=None, excite_duration=1.0)
    with pytest.raises(ConfigurationError, match="needs a target"):
        from_experiment(Experiment(robot="paper-hw", law="nnm", schedule=timed))
    with pytest.raises(ConfigurationError, match="give numbers"):
        from_experiment(Experiment(robot="paper-hw", law="nnm", law_options={"nodes": "many"}))


def test_cli_simulate_law_nnm(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["simulate", "--robot", "paper-hw", "--law", "nnm", "--amplitude", "0.2", "--duration", "1.0",
                 "--out", str(out)])
    assert code == 0
    printed = capsys.readouterr().out
    assert "alpha = " in printed and "wrote" in printed
    s = json.loads((out / "summary.json").read_text())
    assert (s["law"], s["status"]) == ("nnm", "ok")
    assert s["nnm_amplitude"] == pytest.approx(0.2, rel=1e-9)
    assert s["sustain_amplitude"] == pytest.approx(0.2, rel=1e-9)
    assert s["parameters"]["experiment"]["law"] == "nnm"
    with np.load(out / "trajectory.npz") as z:
        assert {"q", "theta", "q_d", "theta_d", "ddtheta_d"} <= set(z.files)
    # the written experiment file reproduces the run
    again = run_experiment(Experiment.from_toml(out / "experiment.toml")).summary
    assert again["alpha"] == s["alpha"] and again["nnm_energy"] == s["nnm_energy"]


# ---------------------------------------------------------------------------- the comparison
@pytest.fixture(scope="module")
def hw_study():
    return nnm_study("paper-hw", orbits=2, max_amplitude=0.3, crossing_amplitude=0.2)


def test_nnm_study_compares_both_laws_at_the_same_amplitudes(hw_study):
    st = hw_study
    assert len(st["runs"]) == 2 and st["family"]["stop_reason"] == "energy reached"
    for row in [*st["runs"], st["crossing"]]:
        paper, nnm = row["paper"], row["nnm"]
        # the linear law's amplitude trigger is checked once per sample (paper-hw: 2 % growth per sample)
        assert 0.0 <= paper["sustain_amplitude"] / row["amplitude"] - 1.0 < 0.04
        assert nnm["sustain_amplitude"] == pytest.approx(row["amplitude"], rel=1e-9)
        assert nnm["alpha"] > paper["alpha"] > 1.0  # paper-hw: the NNM of the springs beats the linear mode
        assert nnm["positive_work_per_cycle"] < paper["positive_work_per_cycle"]
        assert row["period_ratio"] == pytest.approx(1.0, abs=1e-3)  # nearly linear at these amplitudes
        assert nnm["cycles"] == pytest.approx(4.0, abs=1e-9)  # whole periods of the orbit
        assert paper["cycles"] == pytest.approx(round(paper["cycles"]), abs=1e-9)
    assert st["crossing"]["amplitude"] == pytest.approx(0.2, rel=1e-9)
    assert st["nnm_alpha_above_paper"] is True


def test_run_energy_rescales_to_the_orbit_period(hw):
    robots, families = hw
    res = simulate(robots[0], NnmLaw(energy=HW_ENERGY, family=families[0]), 0.9)
    period = res.summary["nnm_period"]
    e = run_energy(res, period)
    assert e["cycles"] == pytest.approx(4.0, abs=1e-9)
    total = res.energy.elastic.positive_work_per_cycle * res.energy.cycles
    assert e["positive_work_per_cycle"] * e["cycles"] == pytest.approx(total, rel=1e-12)


def test_report_section_and_figure(hw_study, tmp_path):
    lines = report.nnm_section({"paper-hw": hw_study})
    text = "\n".join(lines)
    assert text.startswith("## Beyond the paper: motion on the nonlinear normal mode")
    table = [ln for ln in lines if ln.startswith("| 0.")]
    assert len(table) == 6 and sum("(linear alpha = 1)" in ln for ln in table) == 2  # two tables
    assert all(ln.count(" | ") == 7 for ln in table)  # eight cells, no pipe of a value shifts them
    assert "above the linear law's at every amplitude" in text
    assert report.nnm_section(None) == [] and report.nnm_section({}) == []
    folded = {**hw_study, "runs": [], "crossing": None}
    text = "\n".join(report.nnm_section({"paper-hw": folded}))
    assert "No orbit to compare" in text and "nnm_comparison.png" not in text
    assert report.cell("max |q1 - q2|") == "max \\|q1 - q2\\|"
    assert report.table_row(["a|b", 1]) == "| a\\|b | 1 |"
    from sea_pin.views.nnm import law_comparison_figure
    from sea_pin.views.plotting import save_figure

    path = save_figure(law_comparison_figure({"paper-hw": hw_study}), tmp_path / "cmp.png")
    assert path.stat().st_size > 10_000
    with pytest.raises(ConfigurationError, match="at least one study"):
        law_comparison_figure({})


def test_linear_energy_is_the_linear_modes(sim):
    _, family = sim
    system = family.system
    lam, shapes = system.linear_modes()
    E = linear_energy(system, 0.01)
    s = 0.01 / np.max(np.abs(shapes[:, 0]))
    assert E == pytest.approx(0.5 * lam[0] * s * s, rel=1e-15)
    assert family.orbits[0].amplitude == pytest.approx(
        math.sqrt(family.energy[0] / E) * 0.01, rel=1e-4)  # nearly linear at the start orbit
