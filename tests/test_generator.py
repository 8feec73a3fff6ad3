"""Trajectory generator (eq. 16, 21) and damping schedule (SPEC §3-4)."""

import dataclasses

import numpy as np
import pytest

from sea_pin import DampingSchedule, Phase, Seed, TrajectoryGenerator, load_robot, shape_robot
from sea_pin.dynamics.envelope import desired_amplitude
from sea_pin.dynamics.ramps import smoothstep5
from sea_pin.errors import ConfigurationError, ParameterError
from sea_pin.laws.base import DesiredTrajectory
from sea_pin.laws.generator import per_mode_acceleration, per_mode_jerk
from sea_pin.laws.motor_filter import MotorFilter

LOCKSTEP = 1e-9  # rad
#: Linear vs general generator path, relative to each signal's largest magnitude. Both take
#: the same RK4 steps; the general path carries q_d = q* + e, so with q* != 0 it rounds at
#: ulp(q*) while e is still the tiny seed motion (a one-ulp change of its start moves it by
#: ~1e-11 on paper-hw with q* = (0.3, -0.2)).
SAME_STEPS = 1e-10


@pytest.mark.parametrize("name", ["paper-sim", "paper-hw"])
def test_equal_xi_along_one_one_moves_joints_in_lockstep(name):
    robot = load_robot(name)
    sh = shape_robot(robot)
    sched = DampingSchedule.excite_sustain_stop(amplitude=0.3)
    d = TrajectoryGenerator(robot, sh, sched, Seed(1e-3, (1.0, 1.0))).run(3.0, robot.params.dt)
    assert np.max(np.abs(d.q_d[:, 0] - d.q_d[:, 1])) <= LOCKSTEP
    assert np.max(np.abs(d.dq_d[:, 0] - d.dq_d[:, 1])) <= LOCKSTEP
    assert d.amplitude.max() > 0.3  # it really oscillated
    # ... while the motors do not move in lockstep (they must shape the one-mode behaviour)
    assert np.max(np.abs(d.theta_d[:, 0] - d.theta_d[:, 1])) > 1e-3


def test_amplitude_grows_as_exp_of_minus_xi_sqrt_lambda0_t():
    robot = load_robot("paper-sim")
    sh = shape_robot(robot)
    xi, eps = -0.05, 1e-3
    d = TrajectoryGenerator(robot, sh, DampingSchedule.constant(xi), Seed(eps, (1.0, 1.0))).run(
        6.0, robot.params.dt
    )
    w = sh.omega0
    wd = w * np.sqrt(1 - xi**2)
    envelope = eps / np.sqrt(2) / wd * np.exp(-xi * w * d.t)
    analytic = envelope * np.sin(wd * d.t)
    rel = np.abs(d.q_d[:, 0] - analytic) / envelope
    assert rel.max() < 1e-6, rel.max()
    assert envelope[-1] / envelope[0] == pytest.approx(np.exp(-xi * w * 6.0))
    assert np.exp(-xi * w * 6.0) > 2.0  # a real growth, not a flat line


def test_amplitude_trigger_switches_within_one_step():
    robot = load_robot("paper-hw")
    sh = shape_robot(robot)
    target = 0.1
    sched = DampingSchedule.excite_sustain_stop(amplitude=target)
    d = TrajectoryGenerator(robot, sh, sched, Seed(1e-3, (1.0, 1.0))).run(1.0, robot.params.dt)
    name, t0, t_switch = d.phase_spans[0]
    assert name == "excite" and d.phase_spans[1][0] == "sustain"
    k = int(round(t_switch / robot.params.dt))
    assert d.phase_index[k] == 1 and d.phase_index[k - 1] == 0
    a = d.trigger_amplitude
    assert a[k] >= target > a[k - 1]
    assert a[k] - target <= a[k] - a[k - 1]


@pytest.mark.parametrize(
    ("name", "target"), [("paper-sim", 0.5), ("paper-sim", 1.1), ("paper-hw", 0.15), ("paper-hw", 0.3)]
)
def test_sustain_phase_runs_at_the_target_amplitude(name, target):
    # the trigger predicts the amplitude after the quarter-period ramp to xi = 0 (the
    # generator is linear with equal xi), so the sustain amplitude is the target up to the
    # growth of one step, exp(-xi sqrt(lambda0) dt) - 1 < 2.1 % (paper-hw), 0.5 % (paper-sim)
    robot = load_robot(name)
    sh = shape_robot(robot)
    sched = DampingSchedule.excite_sustain_stop(amplitude=target)
    d = TrajectoryGenerator(robot, sh, sched, Seed(1e-3, (1.0, 1.0))).run(4.0, robot.params.dt)
    start = d.phase_spans[1][1] + d.ramp
    sustain = (d.t > start + 1e-9) & (d.phase_index == 1)
    assert sustain.sum() > 100
    reached = d.amplitude[sustain]
    assert np.ptp(reached) < 1e-8 * target  # a_i is invariant at xi = 0
    step_growth = np.exp(0.42 / np.sqrt(2) * sh.omega0 * robot.params.dt) - 1
    assert 0.0 <= reached[0] / target - 1 <= 1.5 * step_growth


def test_schedule_ramp_is_c2_and_reaches_target():
    s, ds, dds = zip(*(smoothstep5(x) for x in np.linspace(-0.1, 1.1, 1201)), strict=True)
    assert s[0] == 0 and s[-1] == 1 and ds[0] == ds[-1] == 0 and dds[0] == dds[-1] == 0
    assert np.max(np.abs(np.diff(s))) < 2e-3 and np.max(np.abs(np.diff(ds))) < 0.1
    robot = load_robot("paper-sim")
    sh = shape_robot(robot)
    d = TrajectoryGenerator(
        robot, sh, DampingSchedule.excite_sustain_stop(amplitude=0.1), Seed(1e-3, (1, 1))
    ).run(3.0, robot.params.dt)
    xi = d.xi[:, 0]
    assert xi[0] == pytest.approx(-0.42 / np.sqrt(2))
    assert np.max(np.abs(np.diff(xi))) < 0.02  # no step
    sustain = d.phase_spans[1]
    k = int(round((sustain[1] + d.ramp) / robot.params.dt)) + 1
    assert xi[k] == 0.0
    assert d.ramp == pytest.approx(sh.period / 4)


def test_step_transition_is_an_explicit_choice():
    sched = DampingSchedule.excite_sustain_stop(amplitude=0.1, transition=0.0)
    robot = load_robot("paper-sim")
    d = TrajectoryGenerator(robot, shape_robot(robot), sched, Seed(1e-3, (1, 1))).run(2.0, 1e-3)
    assert np.max(np.abs(np.diff(d.xi[:, 0]))) == pytest.approx(0.42 / np.sqrt(2))


def test_per_mode_excitation_converges_to_the_excited_mode():
    robot = load_robot("paper-sim")
    sh = shape_robot(robot)
    sched = DampingSchedule(
        (
            Phase("excite", (-0.2, 0.5), until_amplitude=0.05),
            Phase("sustain", (0.0, 0.5), periods=3),
        )
    )
    d = TrajectoryGenerator(robot, sh, sched, Seed(1e-3, (1.0, 1.0))).run(4.0, 1e-3)
    e = d.q_d[-1000:] - sh.q_star
    shape = sh.mode_shapes[:, 0] / np.linalg.norm(sh.mode_shapes[:, 0])
    big = np.linalg.norm(e, axis=1) > 0.3 * np.linalg.norm(e, axis=1).max()
    cos = np.abs(e[big] @ shape) / np.linalg.norm(e[big], axis=1)
    assert cos.min() > 0.995


def test_per_mode_jerk_matches_finite_difference():
    robot = load_robot("paper-hw")
    sh = shape_robot(robot)
    rng = np.random.default_rng(5)
    w, lam = sh.omega0, sh.lambda0

    def acc(q, dq, xi):
        return per_mode_acceleration(robot, sh.K_eff, q, dq, xi, w, lam, sh.q_star)

    for _ in range(5):
        q, dq = rng.uniform(-1, 1, 2), rng.uniform(-3, 3, 2)
        xi, dxi = np.array([-0.3, 0.2]), np.array([0.7, -0.4])
        a = acc(q, dq, xi)
        h = 1e-6
        fd = (acc(q + h * dq, dq + h * a, xi + h * dxi) - acc(q - h * dq, dq - h * a, xi - h * dxi)) / (2 * h)
        jerk = per_mode_jerk(robot, sh.K_eff, q, dq, a, xi, dxi, w, lam)
        np.testing.assert_allclose(jerk, fd, rtol=1e-6, atol=1e-6 * np.abs(fd).max())


def test_per_mode_damping_matches_eq12():
    robot = load_robot("paper-sim")
    sh = shape_robot(robot)
    q, dq = np.array([0.3, -0.4]), np.array([1.0, 2.0])
    M = robot.mass_matrix(q)
    D_d = sh.modal_damping(M, [-0.3, 0.2])
    expected = -np.linalg.solve(M, D_d @ dq + sh.lambda0 * M @ (q - sh.q_star))
    got = per_mode_acceleration(
        robot, sh.K_eff, q, dq, np.array([-0.3, 0.2]), sh.omega0, sh.lambda0, sh.q_star
    )
    np.testing.assert_allclose(got, expected, rtol=1e-12)


def test_amplitude_helper():
    a = desired_amplitude([0.3, 0.0], [0.0, 2.0], [0.0, 0.0], 4.0)
    np.testing.assert_allclose(a, [0.3, 1.0])


def test_schedule_errors():
    with pytest.raises(ConfigurationError, match="only one of"):
        Phase("x", -0.1, duration=1.0, until_amplitude=0.2)
    with pytest.raises(ConfigurationError, match="never"):
        Phase("x", 0.0, until_amplitude=0.2)
    with pytest.raises(ConfigurationError, match="transition"):
        DampingSchedule((Phase("x", -0.1),), -1.0)
    with pytest.raises(ConfigurationError, match="shorter than"):
        DampingSchedule((Phase("x", -0.1, duration=0.001), Phase("y", 0.0)), 0.5).start(2, [100.0])
    with pytest.raises(ConfigurationError, match="per-mode xi"):
        Phase("x", (-0.1, 0.1, 0.2)).xi_vector(2)
    with pytest.raises(ParameterError, match="epsilon"):
        Seed(0.0)
    with pytest.raises(ParameterError, match="zero vector"):
        Seed(1e-3, (0.0, 0.0)).velocity(shape_robot(load_robot("paper-sim")))
    robot = load_robot("paper-sim")
    sched = DampingSchedule((Phase("excite", -0.01, until_amplitude=5.0, max_duration=0.5), Phase("s", 0.0)))
    with pytest.raises(ConfigurationError, match="waited"):
        TrajectoryGenerator(robot, shape_robot(robot), sched).run(2.0, 1e-3)


@pytest.mark.parametrize(
    ("name", "sea", "schedule", "duration"),
    [
        ("paper-sim", None, DampingSchedule.excite_sustain_stop(amplitude=0.3), 3.0),
        ("paper-hw", None, DampingSchedule.excite_sustain_stop(amplitude=0.15), 2.0),
        ("paper-hw", {"q_star": [0.3, -0.2]}, DampingSchedule.excite_sustain_stop(amplitude=0.15), 2.0),
        (
            "paper-hw",
            None,
            DampingSchedule.excite_sustain_stop(amplitude=None, excite_duration=0.3, transition=0.0),
            1.0,
        ),
        ("ur5", None, DampingSchedule.excite_sustain_stop(amplitude=0.02), 2.0),
    ],
)
def test_sample_maps_take_the_plain_rk4_steps(name, sea, schedule, duration):
    # equal xi: the generator advances by 2x2 sample maps; the plain form integrates the
    # per-mode dynamics (which reduce to eq. 21) stage by stage
    robot = load_robot(name)
    if sea is not None:
        robot = robot.replace(**sea)
    gen = TrajectoryGenerator(robot, shape_robot(robot), schedule)
    fast = gen.run(duration, robot.params.dt)
    plain = gen.run(duration, robot.params.dt, plain=True)
    assert fast.phase_spans == plain.phase_spans
    assert len(fast.phase_spans) >= 2  # a switch happened
    for f in dataclasses.fields(DesiredTrajectory):
        a, b = getattr(fast, f.name), getattr(plain, f.name)
        if not isinstance(b, np.ndarray):
            assert a == b, f.name
            continue
        assert a.shape == b.shape, f.name
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg=f.name)
        scale = max(float(np.nanmax(np.abs(b))), 1e-300)
        assert np.nanmax(np.abs(a - b)) <= SAME_STEPS * scale, f.name


def test_filter_integrate_matches_its_rk4_steps():
    p = load_robot("paper-hw").params
    filt = MotorFilter(p.stiffness[None], p.damping[None])
    rng = np.random.default_rng(3)
    tau = rng.normal(size=(1000, 4, 1, 2))
    h = 0.5 / np.max(p.stiffness / p.damping)  # the generator's largest step
    delta = np.array([[0.01, -0.02]])
    steps = []
    K, D = p.stiffness, p.damping
    for tau_s in tau:  # the RK4 formulas of D delta' + K delta = tau
        k1 = (tau_s[0] - K * delta) / D
        k2 = (tau_s[1] - K * (delta + 0.5 * h * k1)) / D
        k3 = (tau_s[2] - K * (delta + 0.5 * h * k2)) / D
        k4 = (tau_s[3] - K * (delta + h * k3)) / D
        delta = delta + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        steps.append(delta)
    np.testing.assert_allclose(filt.integrate(np.array([[0.01, -0.02]]), tau, h), steps, rtol=0, atol=1e-15)
