"""Tests of sea_pin.dynamics.nnm (nonlinear normal modes, SPEC §10), its views and ``sea-pin nnm``.

References kept here, independent of the library: the pendulum's exact period
4 K(sin^2(a/2)) / omega0, an LSODA integration (ODEPACK, another integrator) of the
held-motor dynamics written with ``pin.aba``, and central finite differences of a DOP853
flow of that same hand-written right-hand side.
"""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import odeint, solve_ivp
from scipy.optimize import brentq
from scipy.special import ellipk

from sea_pin.cli import main
from sea_pin.dynamics.nnm import (
    STOP_REASONS,
    HeldMotorSystem,
    NnmSettings,
    brake_orbit,
    linear_limit_energy,
    nnm_family,
)
from sea_pin.dynamics.robots import load_robot
from sea_pin.errors import (
    ConfigurationError,
    DimensionError,
    ParameterError,
    RobotModelError,
    SeaPinError,
)

LINEAR_LIMIT_TOL = 1e-7  # |T / T_lin - 1| at 1e-6 J
CLOSURE_TOL = 1e-9  # |x(T) - x(0)|, relative to the orbit's range
ENERGY_TOL = 1e-10  # max_t |E(t) - E| / E
RETURN_TOL = 1e-9  # an LSODA integration back at the turning point after k periods, k <= 20
MONODROMY_FD_TOL = 1e-6  # variational Phi(T) against central differences (scaled, relative)
PENDULUM_TOL = 1e-8  # period against 4 K(m) / omega0
RECIPROCAL_TOL = 1e-9  # |mu mu' - 1| of a pair, |det Phi - 1|
TRIVIAL_TOL = 1e-5  # the trivial pair is a Jordan block: it splits as sqrt(error of Phi)
DERIVATIVE_TOL = 1e-8  # the cosine series' q'' and q''' against the dynamics, relative
G = 9.81  # Pinocchio's default gravity [m/s^2]


# --------------------------------------------------------------------------- references
def pendulum_link(name: str, mass: float, com: float, inertia: float, *, y: float = 0.0,
                  limit: float = 3.14159) -> str:
    """A URDF link hanging from the base on a revolute joint about y (gravity along -z)."""
    return f"""
  <joint name="{name}" type="revolute">
    <parent link="base"/><child link="{name}_bob"/><origin xyz="0 {y} 0"/><axis xyz="0 1 0"/>
    <limit lower="{-limit}" upper="{limit}" effort="100" velocity="100"/>
  </joint>
  <link name="{name}_bob">
    <inertial><origin xyz="0 0 {-com}"/><mass value="{mass}"/>
      <inertia ixx="{inertia}" ixy="0" ixz="0" iyy="{inertia}" iyz="0" izz="{inertia}"/></inertial>
  </link>"""


def urdf(*links: str) -> pin.Model:
    return pin.buildModelFromXML(f'<?xml version="1.0"?><robot name="pendula"><link name="base"/>'
                                 f'{"".join(links)}</robot>')


PENDULUM = {"mass": 1.3, "com": 0.4, "inertia": 0.02}


def pendulum_omega0(mass: float, com: float, inertia: float) -> float:
    return float(np.sqrt(mass * G * com / (inertia + mass * com**2)))


def aba_rhs(system: HeldMotorSystem):
    """x' = (v, q'') of M q'' + c + g + K (q - theta*) = 0, written with pin.aba only."""
    model, data, n = system.model, system.model.createData(), system.n

    def f(y: np.ndarray, _t: float) -> np.ndarray:
        q, v = y[:n], y[n:]
        return np.concatenate([v, pin.aba(model, data, q, v, system.stiffness * (system.theta_star - q))])

    return f


# ------------------------------------------------------------------------------ fixtures
@pytest.fixture(scope="module")
def sim() -> HeldMotorSystem:
    return HeldMotorSystem.from_robot(load_robot("paper-sim"))


@pytest.fixture(scope="module")
def ur5() -> HeldMotorSystem:
    return HeldMotorSystem.from_robot(load_robot("ur5"))


@pytest.fixture(scope="module")
def sim_family(sim):
    return nnm_family(sim, max_energy=150.0, points=6)


@pytest.fixture(scope="module")
def ur5_family(ur5):
    return nnm_family(ur5, max_energy=linear_limit_energy(ur5), points=8)


@pytest.fixture(scope="module")
def pendulum() -> HeldMotorSystem:
    return HeldMotorSystem.from_model(urdf(pendulum_link("swing", **PENDULUM)), 0.0, name="pendulum")


@pytest.fixture(scope="module")
def pendulum_family(pendulum):
    mgl = PENDULUM["mass"] * G * PENDULUM["com"]
    return nnm_family(pendulum, max_energy=2 * mgl * np.sin(2.8 / 2) ** 2, points=8)  # a = 2.8 rad


@pytest.fixture(scope="module")
def families(sim_family, ur5_family, pendulum_family):
    return {"paper-sim": sim_family, "ur5": ur5_family, "pendulum": pendulum_family}


# ---------------------------------------------------------------------------- the system
def test_held_motor_system_holds_q_star_against_gravity(ur5):
    robot = load_robot("ur5")
    g = ur5.gravity(ur5.q_star)
    assert np.max(np.abs(g)) > 30.0  # the shoulder carries 37 Nm
    np.testing.assert_allclose(ur5.theta_star, robot.theta_star(), rtol=0, atol=1e-15)
    np.testing.assert_allclose(ur5.acceleration(ur5.q_star, np.zeros(6)), 0.0, atol=1e-12)
    assert ur5.energy(ur5.q_star, np.zeros(6)) == 0.0
    stiffer = HeldMotorSystem.from_robot(robot, 2 * robot.params.stiffness)
    np.testing.assert_allclose(stiffer.theta_star - stiffer.q_star, 0.5 * (ur5.theta_star - ur5.q_star),
                               rtol=1e-14, atol=1e-15)


def test_state_jacobian_matches_finite_differences(ur5):
    rng = np.random.default_rng(12)
    h = 1e-6
    for _ in range(3):
        q = ur5.q_star + rng.uniform(-0.4, 0.4, 6)
        v = rng.uniform(-1.0, 1.0, 6)
        A = ur5.state_jacobian(q, v)
        fd = np.empty((12, 12))
        for j in range(12):
            e = np.zeros(12)
            e[j] = h
            plus = np.concatenate([v + e[6:], ur5.acceleration(q + e[:6], v + e[6:])])
            minus = np.concatenate([v - e[6:], ur5.acceleration(q - e[:6], v - e[6:])])
            fd[:, j] = (plus - minus) / (2 * h)
        assert np.max(np.abs(A - fd)) <= 1e-7 * np.max(np.abs(A))


def test_potential_is_the_gravity_and_spring_potential_without_cancellation(ur5):
    rng = np.random.default_rng(3)
    data = ur5.model.createData()
    K, th = ur5.stiffness, ur5.theta_star

    def pinocchio_potential(q):
        return pin.computePotentialEnergy(ur5.model, data, q) + 0.5 * (q - th) @ (K * (q - th))

    q = ur5.q_star + rng.uniform(-0.8, 0.8, 6)
    expected = pinocchio_potential(q) - pinocchio_potential(ur5.q_star)
    assert abs(ur5.potential(q) - expected) <= 1e-12 * abs(expected)
    # micro-joules: the quadratic form of K_eff, which the difference of potentials cannot give
    delta = 1e-5 * rng.uniform(-1, 1, 6)
    quadratic = 0.5 * delta @ ur5.effective_stiffness() @ delta
    assert abs(ur5.potential(ur5.q_star + delta) / quadratic - 1) <= 1e-4  # third-order terms only


# ------------------------------------------------------------------------ low-energy limit
@pytest.mark.parametrize(("robot", "mode"), [("paper-sim", 0), ("paper-sim", 1), ("paper-hw", 0),
                                             ("paper-hw", 1), ("ur5", 0)])
def test_period_tends_to_the_linear_period(robot, mode):
    system = HeldMotorSystem.from_robot(load_robot(robot))
    lam = system.linear_modes()[0][mode]
    T_lin = 2 * np.pi / np.sqrt(lam)
    small = brake_orbit(system, 1e-6, mode=mode)
    assert abs(small.period / T_lin - 1) <= LINEAR_LIMIT_TOL
    # the deviation is an energy-proportional correction: 100 x the energy, 100 x the deviation
    larger = brake_orbit(system, 1e-4, mode=mode)
    ratio = (larger.period / T_lin - 1) / (small.period / T_lin - 1)
    assert abs(ratio / 100 - 1) <= 0.02, ratio


def test_stiff_springs_at_tiny_amplitude_give_both_linear_modes():
    system = HeldMotorSystem.from_robot(load_robot("paper-sim"), [800.0, 800.0])
    lam, shapes = system.linear_modes()
    M = system.mass_matrix(system.q_star)
    for mode in (0, 1):
        orbit = brake_orbit(system, 1e-6, mode=mode)
        assert abs(orbit.period * np.sqrt(lam[mode]) / (2 * np.pi) - 1) <= LINEAR_LIMIT_TOL
        delta = orbit.q_turning - system.q_star
        np.testing.assert_allclose(delta / np.sqrt(delta @ M @ delta), shapes[:, mode], rtol=0, atol=1e-7)
        # a pure cosine: the higher harmonics are below 1e-6 of the fundamental
        assert np.max(np.abs(orbit.fourier[2:]), initial=0.0) <= 1e-6 * np.max(np.abs(orbit.fourier[1]))


# -------------------------------------------------------------------------- orbit quality
@pytest.mark.parametrize("name", ["paper-sim", "ur5", "pendulum"])
def test_every_orbit_closes_and_keeps_its_energy(families, name):
    family = families[name]
    assert len(family.orbits) >= 6
    for orbit in family.orbits:
        assert orbit.closure_error <= CLOSURE_TOL
        assert orbit.energy_error <= ENERGY_TOL
        np.testing.assert_allclose(orbit.q[0], orbit.q_turning, rtol=0, atol=1e-14)
        at_rest = orbit.dq[[0, len(orbit.t) // 2]]  # t = 0 and T/2
        np.testing.assert_allclose(at_rest, 0.0, atol=1e-10 * np.max(np.abs(orbit.dq)))
    print(f"{name}: closure <= {max(o.closure_error for o in family.orbits):.1e}, energy <= "
          f"{max(o.energy_error for o in family.orbits):.1e}, {family.runtime:.2f} s")


def test_family_lands_on_the_requested_energies(sim_family):
    assert sim_family.stop_reason == "energy reached" and sim_family.stop_reason in STOP_REASONS
    np.testing.assert_allclose(sim_family.energy[1:], 150.0 * np.arange(1, 6) / 5, rtol=1e-12)
    assert sim_family.energy[0] == pytest.approx(150e-6, rel=1e-12)
    assert np.all(np.diff(sim_family.amplitude) > 0)
    assert sim_family.amplitude[-1] > 0.8  # large: M(q) varies a lot along these orbits


def test_an_independent_integration_returns_to_the_turning_point_for_20_periods(sim_family, ur5_family):
    for family in (sim_family, ur5_family):
        orbit, system = family.orbits[-1], family.system
        n = system.n
        times = orbit.period * np.arange(21)
        x0 = np.concatenate([orbit.q_turning, np.zeros(n)])
        lsoda = odeint(aba_rhs(system), x0, times, rtol=1e-13, atol=1e-13, mxstep=10**6)
        amplitude = np.max(np.abs(orbit.q - system.q_star))
        assert np.max(np.abs(lsoda[1:, :n] - orbit.q_turning)) <= RETURN_TOL * amplitude
        assert np.max(np.abs(lsoda[1:, n:])) <= RETURN_TOL * np.max(np.abs(orbit.dq))


def test_monodromy_matches_central_differences(sim_family, ur5_family):
    for family in (sim_family, ur5_family):
        orbit, system = family.orbits[-1], family.system
        n, w = system.n, orbit.omega
        f = aba_rhs(system)
        x0 = np.concatenate([orbit.q_turning, np.zeros(n)])

        def flow(x, orbit=orbit, f=f):
            return solve_ivp(lambda t, y: f(y, t), (0.0, orbit.period), x, method="DOP853", rtol=1e-13,
                             atol=1e-14).y[:, -1]

        amplitude = np.max(np.abs(orbit.q - system.q_star))
        fd = np.empty((2 * n, 2 * n))
        for j in range(2 * n):
            h = 1e-5 * amplitude * (1.0 if j < n else w)
            e = np.zeros(2 * n)
            e[j] = h
            fd[:, j] = (flow(x0 + e) - flow(x0 - e)) / (2 * h)
        # dimensionless: velocities in units of omega
        S = np.diag(np.concatenate([np.ones(n), np.full(n, w)]))
        variational = np.linalg.solve(S, orbit.monodromy @ S)
        differences = np.linalg.solve(S, fd @ S)
        assert np.max(np.abs(variational - differences)) <= MONODROMY_FD_TOL * np.max(np.abs(variational))


@pytest.mark.parametrize("name", ["paper-sim", "ur5", "pendulum"])
def test_floquet_multipliers_come_in_reciprocal_pairs_with_two_equal_to_one(families, name):
    family = families[name]
    system, n = family.system, family.system.n
    for orbit in family.orbits:
        Phi, mu = orbit.monodromy, orbit.multipliers
        assert abs(np.linalg.det(Phi) - 1) <= RECIPROCAL_TOL  # Liouville
        np.testing.assert_allclose(mu[:2], 1.0, rtol=0, atol=TRIVIAL_TOL)
        rest = mu[2:]
        for m in rest:
            assert np.min(np.abs(m * rest - 1)) <= RECIPROCAL_TOL
        # the exact statements behind the trivial pair: Phi f(x0) = f(x0), dE Phi = dE
        f0 = np.concatenate([np.zeros(n), system.acceleration(orbit.q_turning, np.zeros(n))])
        assert np.max(np.abs(Phi @ f0 - f0)) <= 1e-10 * np.max(np.abs(f0))
        dE = np.concatenate([system.potential_gradient(orbit.q_turning), np.zeros(n)])
        assert np.max(np.abs(dE @ Phi - dE)) <= 1e-10 * np.max(np.abs(dE))
        assert orbit.stable == bool(np.all(np.abs(rest) <= 1 + 1e-6))
    assert np.all(family.stable)  # these families are stable: every multiplier on the unit circle


# ---------------------------------------------------------------------------- known answers
def test_pendulum_period_is_the_complete_elliptic_integral(pendulum, pendulum_family):
    omega0 = pendulum_omega0(**PENDULUM)
    mgl = PENDULUM["mass"] * G * PENDULUM["com"]
    assert pendulum.stiffness[0] == 0.0 and pendulum.theta_star[0] == 0.0
    assert pendulum_family.stop_reason == "energy reached"
    for orbit in pendulum_family.orbits:
        a = abs(orbit.q_turning[0])
        exact = 4 * ellipk(np.sin(a / 2) ** 2) / omega0
        assert abs(orbit.period / exact - 1) <= PENDULUM_TOL
        assert abs(orbit.energy / (2 * mgl * np.sin(a / 2) ** 2) - 1) <= 1e-12
        assert orbit.q_opposite[0] == pytest.approx(-orbit.q_turning[0], rel=1e-10)
    assert abs(pendulum_family.orbits[-1].q_turning[0]) == pytest.approx(2.8, rel=1e-12)
    assert pendulum_family.period[-1] / pendulum_family.linear_period > 1.8  # far from linear


def test_branch_points_where_the_slow_pendulums_period_is_3_and_4_fast_periods():
    slow = {"mass": 1.0, "com": 0.5, "inertia": 0.01}
    fast = {"mass": 0.5, "com": 0.5 / 2.2**2, "inertia": 1e-4}
    system = HeldMotorSystem.from_model(urdf(pendulum_link("slow", **slow),
                                             pendulum_link("fast", **fast, y=0.3)), 0.0)
    w1, w2 = pendulum_omega0(**slow), pendulum_omega0(**fast)
    mgl = slow["mass"] * G * slow["com"]
    family = nnm_family(system, max_energy=2 * mgl * np.sin(1.4) ** 2, points=12)
    # the fast pendulum's multipliers exp(+-i w2 T) pass through 1 where T = k 2 pi / w2, and a
    # family of brake orbits with the fast pendulum swinging too branches off
    exact = [2 * mgl * brentq(lambda m, k=k: 4 * ellipk(m) / w1 - k * 2 * np.pi / w2, 0.0, 1 - 1e-12)
             for k in (3, 4)]
    assert len(family.branch_points) == 2
    for (lo, hi), E in zip(family.branch_points, exact, strict=True):
        assert lo <= E <= hi
    assert family.stop_reason == "energy reached" and np.all(family.stable)


def test_ur5_mode_0_family_with_gravity(ur5_family, ur5):
    family = ur5_family
    assert family.stop_reason == "deflection limit" and "wrist_1_joint" in family.stop_message
    assert len(family.orbits) == 6
    assert abs(family.period[0] / family.linear_period - 1) <= LINEAR_LIMIT_TOL
    # gravity breaks the symmetry q(T/2) - q* = -(q0 - q*) that the planar arm has
    assert np.max(np.abs(family.q_opposite[-1] + family.q_turning[-1] - 2 * ur5.q_star)) > 0.05
    # every orbit stays within the deflection limit it was stopped by
    for orbit in family.orbits:
        assert np.max(np.abs(orbit.q - ur5.theta_star)) <= 0.3
    print(f"UR5 mode 0: {len(family.orbits)} orbits, {family.steps} steps, {family.runtime:.2f} s")


@pytest.mark.parametrize(("limit", "reason"), [(2.0, "joint range"), (3.14159, "period limit")])
def test_family_stops_at_the_joint_range_or_near_the_separatrix(limit, reason):
    system = HeldMotorSystem.from_model(urdf(pendulum_link("swing", **PENDULUM, limit=limit)), 0.0)
    mgl = PENDULUM["mass"] * G * PENDULUM["com"]
    family = nnm_family(system, max_energy=2.2 * mgl, points=4)  # beyond the separatrix at 2 mgl
    assert family.stop_reason == reason
    assert "swing" in family.stop_message or "period" in family.stop_message
    assert family.energy[-1] < 2 * mgl and np.max(np.abs(family.q_turning)) <= limit


# ---------------------------------------------------------------- orbits as trajectories
@pytest.mark.parametrize("name", ["paper-sim", "ur5"])
def test_cosine_series_derivatives_follow_the_dynamics(families, name):
    orbit = families[name].orbits[-1]
    system = families[name].system
    d = orbit.derivatives(orbit.t, order=4)
    scale = [np.max(np.abs(x)) for x in d]
    assert np.max(np.abs(d[0] - orbit.q)) <= 1e-10 * np.max(np.abs(orbit.q - system.q_star))
    assert np.max(np.abs(d[1] - orbit.dq)) <= 1e-10 * scale[1]
    acc = np.array([system.acceleration(q, v) for q, v in zip(d[0], d[1], strict=True)])
    assert np.max(np.abs(d[2] - acc)) <= DERIVATIVE_TOL * scale[2]
    jerk = np.array([(system.state_jacobian(q, v) @ np.concatenate([v, a]))[system.n:]
                     for q, v, a in zip(d[0], d[1], d[2], strict=True)])
    assert np.max(np.abs(d[3] - jerk)) <= 10 * DERIVATIVE_TOL * scale[3]
    # periodic: the series at t + T equals the series at t, derivative by derivative
    np.testing.assert_allclose(orbit.derivatives(orbit.t + orbit.period, 4), d, rtol=0,
                               atol=1e-9 * max(scale))


def test_orbit_at_an_energy_or_an_amplitude(sim_family):
    E = 0.5 * (sim_family.energy[2] + sim_family.energy[3])
    orbit = sim_family.orbit_at(E)
    assert orbit.energy == pytest.approx(E, rel=1e-12)
    assert sim_family.period[2] > orbit.period > sim_family.period[3]  # hardening
    assert orbit.closure_error <= CLOSURE_TOL
    A = 0.5 * (sim_family.amplitude[3] + sim_family.amplitude[4])
    by_amplitude = sim_family.orbit_at(amplitude=A)
    assert by_amplitude.amplitude == pytest.approx(A, rel=1e-10)
    assert sim_family.energy[3] < by_amplitude.energy < sim_family.energy[4]


# -------------------------------------------------------------------------------- input
def test_bad_input_is_rejected_with_the_value_and_the_fix(sim):
    model = urdf(pendulum_link("swing", **PENDULUM))
    with pytest.raises(ParameterError, match=r"stiffness=\[-1.0\].*non-negative"):
        HeldMotorSystem.from_model(model, -1.0)
    with pytest.raises(DimensionError, match="expected \\(1,\\)"):
        HeldMotorSystem.from_model(model, [1.0, 2.0])
    with pytest.raises(RobotModelError, match="not an equilibrium.*'swing'.*no spring"):
        HeldMotorSystem.from_model(model, 0.0, q_star=[0.5])
    with pytest.raises(RobotModelError, match="not a stable equilibrium.*K_eff"):
        HeldMotorSystem.from_model(model, 0.0, q_star=[np.pi])  # balanced upside down
    armature = model.copy()
    armature.armature[:] = 0.1
    with pytest.raises(RobotModelError, match="armature"):
        HeldMotorSystem.from_model(armature, 1.0)
    twins = HeldMotorSystem.from_model(urdf(pendulum_link("a", **PENDULUM),
                                            pendulum_link("b", **PENDULUM, y=0.3)), 0.0)
    with pytest.raises(ConfigurationError, match="degenerate"):
        nnm_family(twins, max_energy=1.0)
    with pytest.raises(ParameterError, match="mode=2 is out of range.*0..1"):
        brake_orbit(sim, 1e-3, mode=2)
    with pytest.raises(ParameterError, match="max_energy=-1.0 must be a positive"):
        nnm_family(sim, max_energy=-1.0)
    with pytest.raises(ParameterError, match="points=1"):
        nnm_family(sim, max_energy=1.0, points=1)
    with pytest.raises(ParameterError, match="start_energy"):
        nnm_family(sim, max_energy=1.0, points=3, start_energy=0.6)
    with pytest.raises(ParameterError, match="samples=5"):
        NnmSettings(samples=5)
    assert issubclass(RobotModelError, SeaPinError) and issubclass(RobotModelError, ValueError)


def test_orbit_at_rejects_values_outside_the_family(sim_family):
    with pytest.raises(ParameterError, match="outside this family's range"):
        sim_family.orbit_at(1e3)
    with pytest.raises(ParameterError, match="exactly one"):
        sim_family.orbit_at(10.0, amplitude=0.5)


def test_linear_limit_energy_puts_a_spring_at_its_deflection_limit(sim):
    E = linear_limit_energy(sim)
    lam, shapes = sim.linear_modes()
    s = np.sqrt(2 * E / lam[0])
    assert np.max(np.abs(s * shapes[:, 0])) == pytest.approx(1.0, rel=1e-12)  # paper-sim: 1 rad


# -------------------------------------------------------------------------------- files
def test_save_writes_the_documented_arrays(sim_family, tmp_path):
    sim_family.save(tmp_path)
    n, points, S = 2, len(sim_family.orbits), sim_family.settings.samples + 1
    with np.load(tmp_path / "backbone.npz") as z:
        np.testing.assert_array_equal(z["energy"], sim_family.energy)
        np.testing.assert_array_equal(z["frequency"], 1 / z["period"])
        assert z["q_turning"].shape == (points, n) and z["floquet"].shape == (points, 2 * n)
        assert z["floquet"].dtype == np.complex128 and z["stable"].dtype == bool
    with np.load(tmp_path / "orbits.npz") as z:
        assert z["t"].shape == (points, S) and z["q"].shape == z["dq"].shape == (points, S, n)
        np.testing.assert_array_equal(z["q"][-1], sim_family.orbits[-1].q)
        # the zero-padded cosine series reproduces the samples
        k = np.arange(z["fourier"].shape[1])
        series = np.cos(2 * np.pi * np.outer(z["t"][-1] / z["period"][-1], k)) @ z["fourier"][-1]
        np.testing.assert_allclose(series, z["q"][-1], rtol=0, atol=1e-10)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["stop_reason"] == "energy reached"
    assert summary["linear_frequency_hz"] == pytest.approx(sim_family.linear_frequency, rel=1e-15)
    np.testing.assert_allclose(summary["energy_range_j"], [150e-6, 150.0], rtol=1e-12)


# -------------------------------------------------------------------------------- views
def test_figures_show_the_backbone_and_the_generator_curve(sim_family, pendulum_family):
    from sea_pin.views.nnm import backbone_figure, generator_figure, orbit_shapes_figure

    ax = backbone_figure(sim_family).axes[0]
    (linear,) = [line for line in ax.lines if line.get_linestyle() == "--"]
    np.testing.assert_allclose(linear.get_ydata(), sim_family.linear_frequency)
    np.testing.assert_allclose(ax.lines[0].get_ydata(), sim_family.frequency)
    left = generator_figure(sim_family).axes[0]
    (curve,) = [line for line in left.lines if line.get_label() == "turning points"]
    x, y = curve.get_data()
    assert len(x) == 2 * len(sim_family.orbits) + 1 and (x[len(x) // 2], y[len(x) // 2]) == (0.0, 0.0)
    assert len(generator_figure(pendulum_family).axes) == 1  # one joint: the energy panel only
    assert len(orbit_shapes_figure(sim_family).axes) == 2


def test_family_motion_plays_orbits_of_increasing_energy(sim_family):
    from sea_pin.views.nnm import family_motion, pick_orbits

    picked = pick_orbits(sim_family, 3)
    assert picked == [0, 2, 5]
    t, q = family_motion(sim_family, orbits=3, periods=2, samples_per_period=40)
    assert np.all(np.diff(t) > 0) and q.shape == (3 * 81, 2)
    np.testing.assert_allclose(q[[0, 81, 162]], sim_family.q_turning[picked], rtol=0, atol=1e-10)
    np.testing.assert_allclose(q[[80, 161, 242]], sim_family.q_turning[picked], rtol=0, atol=1e-10)
    T = sim_family.period[picked]
    assert t[-1] == pytest.approx(2 * T.sum() + T[1:].sum() / 40, rel=1e-12)


def test_meshcat_scene_draws_the_turning_point_curve_and_the_held_motors(sim_family):
    import meshcat

    from sea_pin.views.meshcat import SeaViewer

    class RecordingWindow:
        web_url = "http://127.0.0.1:0/static/"

        def __init__(self):
            self.commands = []

        def send(self, command):
            self.commands.append(command.lower())

    window = RecordingWindow()
    robot = load_robot("paper-sim")
    viewer = SeaViewer(robot, meshcat.Visualizer(window=window), show_desired=False)
    curve = np.concatenate([sim_family.q_opposite[::-1], robot.q_star[None], sim_family.q_turning])
    viewer.draw_path("turning_points", curve)
    (line,) = [c for c in window.commands if c["path"] == "/meshcat/sea_pin/turning_points"]
    points = np.frombuffer(line["object"]["geometries"][0]["data"]["attributes"]["position"]["array"].data,
                           dtype=np.float32).reshape(-1, 3)
    np.testing.assert_allclose(points, viewer.ee_positions(curve), atol=1e-6)
    t = np.linspace(0.0, 1.0, 11)
    q = np.outer(t, [0.3, -0.2])
    anim = viewer.record_motion(t, q, np.zeros_like(q), fps=10)
    track = anim.clips[meshcat.path.Path(("meshcat", "sea_pin", "motor", "visuals", "link2_0"))]
    assert np.ptp(np.array(track.tracks["position"].values), axis=0).max() == 0.0  # held motors
    assert len(track.tracks["position"].frames) == 11


# ---------------------------------------------------------------------------------- CLI
@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    """One ``sea-pin nnm`` run on paper-hw with a page: (output folder, page, printed text)."""
    import contextlib
    import io

    folder = tmp_path_factory.mktemp("nnm_cli")
    out, page = folder / "hw", folder / "hw.html"
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        code = main(["nnm", "--robot", "paper-hw", "--points", "4", "--max-energy", "0.3", "--out", str(out),
                     "--html", str(page)])
    assert code == 0
    return out, page, text.getvalue()


def test_cli_writes_data_plots_and_a_page(cli_run):
    from sea_pin.views.meshcat import animation_duration

    out, page, text = cli_run
    assert "stop: energy reached" in text and "linear frequency" in text
    for name in ("backbone.npz", "orbits.npz", "summary.json", "backbone.png", "generator.png", "orbits.png"):
        assert (out / name).stat().st_size > 0
    with np.load(out / "backbone.npz") as z:
        assert z["energy"][-1] == pytest.approx(0.3, rel=1e-12) and z["q_turning"].shape == (4, 2)
        period = z["period"]
    # 4 orbits of one period each, slowed so that the linear period lasts 1.5 s
    summary = json.loads((out / "summary.json").read_text())
    expected = 1.5 * (period.sum() + period[1:].sum() / 90) / summary["linear_period_s"]
    assert abs(animation_duration(page.read_text()) - expected) <= 1 / 30


@pytest.mark.browser
def test_cli_page_plays_in_chromium(cli_run, tmp_path):
    from test_visualization import page_info

    _, page, _ = cli_run
    info, _ = page_info(page, tmp_path)
    assert info["errors"] == "[]", info["errors"]
    assert int(info["animation-clips"]) == 4 * 2  # link and motor geometry of both links


def test_cli_json_and_bad_input(tmp_path, capsys):
    assert main(["nnm", "--robot", "paper-hw", "--points", "2", "--max-energy", "0.01", "--json",
                 "--stiffness", "6.5,3", "--out", str(tmp_path)]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["stiffness"] == [6.5, 3.0] and summary["points"] == 2
    assert summary["stop_reason"] == "energy reached"
    # a joint without spring and without gravity has no restoring force: K_eff is singular
    assert main(["nnm", "--robot", "paper-hw", "--stiffness", "7,0", "--out", str(tmp_path)]) == 2
    assert "not a stable equilibrium" in capsys.readouterr().err
    assert main(["nnm", "--robot", "paper-hw", "--mode", "3", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("sea-pin: error: mode=3 is out of range") and err.count("\n") == 1
    assert main(["nnm", "--robot", "paper-hw", "--stiffness", "7", "--out", str(tmp_path)]) == 2
    assert "expected (2,)" in capsys.readouterr().err
