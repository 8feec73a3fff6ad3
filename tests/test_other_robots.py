"""Any URDF robot (SPEC §6): the example-robot-data UR5 and Panda with gravity.

Loading and unsupported joints, the gravity terms (K_eff, theta*), rest and energy of the
plant, intrinsic frequencies against a simulated spectrum, and per-mode excitation.
"""

import numpy as np
import pinocchio as pin
import pytest

from fixtures import passive_run
from sea_pin.dynamics.model import SeaRobot
from sea_pin.dynamics.plant import FlexibleJointPlant
from sea_pin.dynamics.robots import load_robot
from sea_pin.dynamics.shaping import shape_robot, two_mass_modes
from sea_pin.errors import RobotModelError
from sea_pin.laws.generator import Seed
from sea_pin.studies.design import mode_excitation_schedule
from sea_pin.studies.experiment import Experiment, run_experiment

REST_DRIFT = 1e-9  # [rad] over 5 s
ENERGY_DRIFT = 1e-6  # relative, over 5 s
FD_STEP = 1e-6  # [rad], central differences of g(q)
FD_RTOL = 1e-6  # relative to the largest entry of dg/dq
MODE_COSINE = 0.999  # |cos| between the joint motion and the excited mode shape
ARM_JOINTS = {"ur5": 6, "panda": 7}


@pytest.fixture(scope="module")
def ur5():
    return load_robot("ur5")


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


def rest_state(robot):
    n = robot.n
    return np.concatenate((robot.q_star, np.zeros(n), robot.theta_star(), np.zeros(n)))


# ---------------------------------------------------------------------- loading
@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_loads_arm_joints_with_documented_defaults(name):
    robot = load_robot(name)
    assert robot.n == ARM_JOINTS[name]
    assert all(robot.model.joints[j].shortname().startswith("JointModelR")
               for j in range(1, robot.model.njoints))
    assert not any("finger" in j for j in robot.joint_names)
    assert np.all(robot.model.armature == 0.0)
    assert robot.has_gravity
    # q* inside every joint range, with room for the oscillation
    lo, hi = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
    assert np.all(robot.q_star > lo + 0.05) and np.all(robot.q_star < hi - 0.05)
    # the springs hold q* with a clear margin: K_eff keeps >= 80 % of K, deflection in limits
    K = robot.params.stiffness
    K_eff = robot.effective_stiffness()
    assert np.linalg.eigvalsh(K_eff / np.sqrt(np.outer(K, K)))[0] > 0.8
    deflection = np.abs(robot.theta_star() - robot.q_star)
    assert np.all(deflection < 0.6 * robot.params.deflection_limit)
    assert np.max(deflection) > 0.05  # gravity really loads the springs
    # first mode of a sensible frequency, motor loops well faster than the fastest link mode
    shaping = shape_robot(robot)
    assert 1.0 < shaping.f0_hz < 2.0
    assert np.min(np.sqrt(robot.params.kp / robot.params.motor_inertia)) > 3.0 * np.sqrt(
        shaping.eigenvalues[-1])


def test_panda_fingers_must_be_locked():
    with pytest.raises(RobotModelError, match="panda_finger_joint1"):
        load_robot("panda", params={"locked_joints": {}})


def test_free_flyer_root_is_rejected(ur5):
    model = pin.buildModelFromUrdf(ur5.urdf_path, pin.JointModelFreeFlyer())
    with pytest.raises(RobotModelError, match="JointModelFreeFlyer.*nq=7, nv=6"):
        SeaRobot(model, ur5.params)


# ---------------------------------------------------------------------- gravity
@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_gravity_term_of_effective_stiffness_matches_finite_differences(name):
    robot = load_robot(name)
    rng = np.random.default_rng(6)
    for q in (robot.q_star, *rng.uniform(-1.5, 1.5, (3, robot.n))):
        G = robot.effective_stiffness(q) - np.diag(robot.params.stiffness)
        fd = np.empty_like(G)
        for j in range(robot.n):
            e = np.zeros(robot.n)
            e[j] = FD_STEP
            fd[:, j] = (robot.gravity(q + e) - robot.gravity(q - e)) / (2 * FD_STEP)
        scale = np.max(np.abs(fd))
        assert scale > 1.0  # gravity is not negligible at these configurations
        np.testing.assert_allclose(G, fd, rtol=0, atol=FD_RTOL * scale)


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_theta_star_balances_gravity(name):
    robot = load_robot(name)
    spring = robot.params.stiffness * (robot.theta_star() - robot.q_star)
    np.testing.assert_allclose(spring, robot.gravity(robot.q_star), rtol=1e-12, atol=1e-12)
    # with the holding torque tau_m = g(q*) the rest state is an equilibrium of the plant
    plant = FlexibleJointPlant(robot)
    xdot = plant.derivative(rest_state(robot), robot.gravity(robot.q_star))
    assert np.max(np.abs(xdot)) < 1e-10


def test_ur5_stays_at_rest_with_motors_at_theta_star(ur5):
    """Motors at theta* and their holding torque tau_m = K (theta* - q*) = g(q*) held."""
    _, xs = passive_run(ur5, rest_state(ur5), 5.0, substeps=2, torque=ur5.gravity(ur5.q_star))
    drift = float(np.max(np.abs(xs[:, : ur5.n] - ur5.q_star)))
    assert drift < REST_DRIFT


def test_passive_experiment_starts_and_stays_at_rest():
    """``sea-pin simulate --robot ur5 --passive`` without an initial state: at rest at q*.

    Needs the passive run to hold the motors' static torque g(q*): with tau_m = 0 the free
    motors are pushed back by the loaded springs (B dtheta/dt^2 = -g(q*)) and the arm falls.
    """
    result = run_experiment(Experiment(robot="ur5", passive=True, duration=2.0))
    robot = load_robot("ur5")
    np.testing.assert_array_equal(result.q[0], robot.q_star)
    np.testing.assert_array_equal(result.theta[0], robot.theta_star())
    assert np.max(np.abs(result.q - robot.q_star)) < REST_DRIFT


def test_passive_energy_with_gravity_is_conserved(ur5):
    """D = 0, tau_m = 0 from q*, theta*: the free motors let the arm fall through large
    motions; total energy including the gravity potential is conserved."""
    robot = ur5.replace(damping=[0.0] * ur5.n)
    plant = FlexibleJointPlant(robot)
    _, xs = passive_run(robot, rest_state(robot), 5.0, substeps=2)
    E = np.array([plant.energy(x) for x in xs[::20]])
    n = robot.n
    kinetic = max(0.5 * x[n:2 * n] @ robot.mass_matrix(x[:n]) @ x[n:2 * n] for x in xs[::20])
    assert kinetic > 10.0  # [J]: a real fall, not a rest
    assert np.max(np.abs(E - E[0])) / abs(E[0]) < ENERGY_DRIFT
    # the potential energy has an arbitrary origin: also relative to the energy exchanged
    assert np.max(np.abs(E - E[0])) / kinetic < ENERGY_DRIFT


def test_unholdable_rest_configuration_is_rejected(ur5):
    weak = ur5.replace(stiffness=[360.0, 20.0, 125.0, 38.0, 40.0, 2.7])  # dg/dq = -32 Nm/rad
    with pytest.raises(RobotModelError, match="cannot be held"):
        shape_robot(weak)


# ---------------------------------------------------------------------- modes
def spectrum_peaks(t, signals, pad=16):
    """Frequencies [Hz] of the largest peak of each column (Hann window, zero padding)."""
    x = signals - signals.mean(axis=0)
    w = np.hanning(len(t))[:, None]
    nfft = pad * len(t)
    spec = np.abs(np.fft.rfft(x * w, n=nfft, axis=0))
    freqs = np.fft.rfftfreq(nfft, d=t[1] - t[0])
    return freqs[np.argmax(spec[1:], axis=0) + 1], freqs[1] - freqs[0]


def test_ur5_intrinsic_frequencies_match_small_amplitude_spectrum(ur5):
    """shape_robot's eigenvalues assume held motors. The passive UR5 (tau_m = 0, free motors)
    cannot be used: with free motors the arm at q* is unstable (two_mass_modes has a negative
    eigenvalue, from dg/dq < 0 on the shoulder). So the motors are made heavy, B = 1e6 kg m^2
    under their constant holding torque g(q*): held to ~1e-6 in frequency (checked with
    two_mass_modes). D = 0 (the intrinsic problem is undamped). The plant starts 1e-4 rad along
    every mode at once; the FFT peak (Hann window, 16x zero padding, 5 s) of each modal
    coordinate eta = Q^T M(q*) (q - q*) must be within one padded bin (0.0125 Hz) of
    sqrt(lambda_i) / 2 pi."""
    free_motors, _ = two_mass_modes(ur5.mass_matrix(ur5.q_star), ur5.params.motor_inertia,
                                    ur5.params.stiffness, ur5.effective_stiffness())
    assert free_motors[0] < 0  # passive UR5 at q*: unstable
    robot = ur5.replace(motor_inertia=[1e6] * ur5.n, damping=[0.0] * ur5.n)
    shaping = shape_robot(robot)
    held = shaping.frequencies_hz
    free, _ = two_mass_modes(shaping.M_star, robot.params.motor_inertia,
                             robot.params.stiffness, shaping.K_eff)
    free_hz = np.sqrt(free[free > 1.0]) / (2 * np.pi)  # the n link modes; motors ~ 0 Hz
    np.testing.assert_allclose(free_hz, held, rtol=1e-5)
    Q = shaping.mode_shapes
    x = rest_state(robot)
    x[: robot.n] += Q @ np.full(robot.n, 1e-4 / np.max(np.abs(Q)))
    slow = robot.replace(rate_hz=500.0)  # dt = 2 ms, one RK4 step per sample
    t, xs = passive_run(slow, x, 5.0, substeps=1, torque=robot.gravity(robot.q_star))
    eta = (xs[:, : robot.n] - robot.q_star) @ shaping.M_star @ Q
    peaks, bin_hz = spectrum_peaks(t, eta)
    assert bin_hz == pytest.approx(0.0125, rel=1e-3)
    np.testing.assert_array_less(np.abs(peaks - held), bin_hz)


# ---------------------------------------------------------------------- per-mode excitation
def mode_run(robot_name, mode, **schedule):
    sched = mode_excitation_schedule(ARM_JOINTS[robot_name], mode, sustain_periods=3, **schedule)
    exp = Experiment(robot=robot_name, seed=Seed(epsilon=1e-2, direction=mode), mode=mode,
                     duration=3.5, schedule=sched)
    return run_experiment(exp)


def min_mode_cosine(result, robot, mode):
    shaping = shape_robot(robot, mode=mode)
    v = shaping.mode_shapes[:, mode] / np.linalg.norm(shaping.mode_shapes[:, mode])
    d = result.desired
    span = next(p for p in d.phase_spans if p[0] == "sustain")
    w = (d.t >= span[1] + d.ramp) & (d.t <= span[2])
    out = []
    for e in (d.q_d[w] - robot.q_star, result.q[w] - robot.q_star):
        norm = np.linalg.norm(e, axis=1)
        big = norm > 0.3 * norm.max()  # away from the zero crossings
        out.append(float(np.min(np.abs(e[big] @ v) / norm[big])))
    return out, float(np.max(np.linalg.norm(d.q_d[w] - robot.q_star, axis=1)))


@pytest.mark.parametrize("mode", [0, 1])
def test_excited_mode_keeps_its_shape(ur5, mode):
    result = mode_run("ur5", mode, amplitude=None, excite_duration=1.2)
    assert result.summary["lambda0"] == pytest.approx(shape_robot(ur5).eigenvalues[mode])
    assert result.summary["status"] == "ok"
    cosines, size = min_mode_cosine(result, ur5, mode)
    assert 0.02 < size < 0.3  # [rad]: a real, still small oscillation
    assert min(cosines) >= MODE_COSINE, cosines
    # and not along the other mode
    other = shape_robot(ur5).mode_shapes[:, 1 - mode]
    e = result.q[-1500:] - ur5.q_star
    big = np.linalg.norm(e, axis=1) > 0.3 * np.linalg.norm(e, axis=1).max()
    assert np.max(np.abs(e[big] @ other) / np.linalg.norm(e[big], axis=1)
                  / np.linalg.norm(other)) < 0.5


def test_mode_excitation_amplitude_trigger_reaches_target():
    """The excite phase has xi < 0 on one mode and xi > 0 on the others; its amplitude
    trigger must wait for the amplitude to grow to the target."""
    result = mode_run("ur5", 1, amplitude=0.05)
    excite = result.summary["phases"][0]
    assert excite[0] == "excite"
    # the trigger fires at 0.05 rad; the amplitude still grows during the quarter-period ramp
    assert 0.05 <= result.summary["max_amplitude"] < 0.075
    assert excite[2] > 0.5  # [s]: growing from 1e-2 rad/s takes a while
