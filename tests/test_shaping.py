"""Eigenmode shaping (eq. 5-12, 22): property tests and known answers."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fixtures import fft_peak_hz, passive_run, write_one_joint_sea
from sea_pin import load_robot
from sea_pin.dynamics.shaping import (
    desired_stiffness,
    first_eigenvalue,
    first_eigenvalue_batch,
    intrinsic_modes,
    modal_damping,
    shape_robot,
)
from sea_pin.errors import DimensionError, ParameterError, RobotModelError
from sea_pin.studies.modes import modes_report

TOL = 1e-9


@st.composite
def spd_and_stiffness(draw):
    n = draw(st.integers(2, 6))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    M = A @ A.T + draw(st.floats(0.05, 2.0)) * np.eye(n)
    K = np.diag(rng.uniform(0.5, 100.0, n))
    return M, K


@settings(max_examples=60, deadline=None)
@given(spd_and_stiffness())
def test_modal_matrix_is_mass_normalised(mk):
    M, K = mk
    lam, Q = intrinsic_modes(K, M)
    np.testing.assert_allclose(Q.T @ M @ Q, np.eye(len(M)), atol=TOL)
    np.testing.assert_allclose(Q.T @ K @ Q, np.diag(lam), atol=TOL * np.max(lam))
    assert np.all(np.diff(lam) >= 0)
    assert first_eigenvalue(K, M) == pytest.approx(lam[0], rel=1e-10)


@settings(max_examples=60, deadline=None)
@given(spd_and_stiffness())
def test_desired_stiffness_has_one_mode(mk):
    M, K = mk
    lam0 = first_eigenvalue(K, M)
    Kd = desired_stiffness(M, lam0)
    w, Q = intrinsic_modes(Kd, M)
    np.testing.assert_allclose(w, lam0, rtol=1e-9)
    # with the intrinsic Q (eq. 11): Q^T K_d Q = lambda0 I
    _, Qi = intrinsic_modes(K, M)
    np.testing.assert_allclose(Qi.T @ Kd @ Qi, lam0 * np.eye(len(M)), atol=1e-9 * lam0)


@settings(max_examples=60, deadline=None)
@given(spd_and_stiffness(), st.data())
def test_modal_damping_definiteness_follows_xi_signs(mk, data):
    M, K = mk
    n = len(M)
    lam0 = first_eigenvalue(K, M)
    _, Q = intrinsic_modes(K, M)
    mags = np.array(data.draw(st.lists(st.floats(0.01, 2.0), min_size=n, max_size=n)))
    neg = np.linalg.eigvalsh(modal_damping(M, Q, -mags, lam0))
    pos = np.linalg.eigvalsh(modal_damping(M, Q, mags, lam0))
    assert np.all(neg < 0) and np.all(pos > 0)
    signs = np.ones(n)
    signs[data.draw(st.integers(0, n - 1))] = -1.0
    mixed = np.linalg.eigvalsh(modal_damping(M, Q, signs * mags, lam0))
    assert mixed.min() < 0 < mixed.max()
    # in modal coordinates D_d is diagonal: Q^T D_d Q = 2 diag(xi sqrt(lambda0)) (eq. 12, 21)
    D = modal_damping(M, Q, -mags, lam0)
    np.testing.assert_allclose(Q.T @ D @ Q, np.diag(-2 * mags * np.sqrt(lam0)), atol=1e-8 * np.abs(D).max())


def test_equal_xi_damping_is_proportional_to_mass():
    M = np.array([[2.0, 0.3], [0.3, 0.5]])
    K = np.diag([10.0, 4.0])
    lam0 = first_eigenvalue(K, M)
    _, Q = intrinsic_modes(K, M)
    np.testing.assert_allclose(modal_damping(M, Q, -0.2, lam0), 2 * -0.2 * np.sqrt(lam0) * M, rtol=1e-12)


def test_batched_first_eigenvalue_matches_scalar():
    robot = load_robot("paper-sim")
    rng = np.random.default_rng(3)
    qs = rng.uniform(-2, 2, size=(30, 2))
    Ms = np.stack([robot.mass_matrix(q) for q in qs])
    K = np.diag(robot.params.stiffness)
    np.testing.assert_allclose(
        first_eigenvalue_batch(K, Ms), [first_eigenvalue(K, M) for M in Ms], rtol=1e-10
    )


def test_bad_shapes_and_values():
    with pytest.raises(DimensionError):
        intrinsic_modes(np.eye(2), np.eye(3))
    with pytest.raises(RobotModelError, match="not positive definite"):
        intrinsic_modes(np.eye(2), np.array([[1.0, 0.0], [0.0, -1.0]]))
    with pytest.raises(ParameterError, match="lambda0"):
        modal_damping(np.eye(2), np.eye(2), -0.1, -1.0)
    with pytest.raises(ParameterError, match="lambda0"):
        shape_robot(load_robot("paper-sim"), lambda0=0.0)


def test_paper_sim_lambda0_known_answer():
    # det(K - lambda M(0)) = 0 for the planar 2-link arm, solved by hand
    robot = load_robot("paper-sim")
    M = robot.mass_matrix(np.zeros(2))
    k1, k2 = robot.params.stiffness
    a = np.linalg.det(M)
    b = -(k1 * M[1, 1] + k2 * M[0, 0])
    c = k1 * k2
    lam = (-b - np.sqrt(b * b - 4 * a * c)) / (2 * a)
    assert shape_robot(robot).lambda0 == pytest.approx(lam, rel=1e-12)


# ------------------------------------------------------------------ one-joint SEA
MASS, COM, J, K, B = 1.0, 0.1, 0.02, 50.0, 0.03


@pytest.fixture
def one_joint(tmp_path):
    return write_one_joint_sea(tmp_path, mass=MASS, com=COM, J=J, K=K, B=B)


def test_one_joint_modes_are_the_two_mass_frequencies(one_joint):
    rep = modes_report(str(one_joint))
    locked = np.sqrt(K / J) / (2 * np.pi)  # motor held: link on its spring
    free = np.sqrt(K * (J + B) / (J * B)) / (2 * np.pi)  # free motor: two masses on one spring
    assert rep["frequencies_hz"][0] == pytest.approx(locked, rel=1e-12)
    assert rep["lambda0"] == pytest.approx(K / J, rel=1e-12)
    assert rep["free_motor_frequencies_hz"][0] == pytest.approx(0.0, abs=1e-6)
    assert rep["free_motor_frequencies_hz"][1] == pytest.approx(free, rel=1e-12)
    # PD-held motor: roots of det([[K - w^2 J, -K], [-K, K + K_P - w^2 B]]) = 0
    kp = 1000.0
    a, b, c = J * B, -(K * B + (K + kp) * J), K * kp
    roots = np.sort(
        np.sqrt(
            [
                (-b - np.sqrt(b * b - 4 * a * c)) / (2 * a),
                (-b + np.sqrt(b * b - 4 * a * c)) / (2 * a),
            ]
        )
    )
    np.testing.assert_allclose(rep["pd_held_frequencies_hz"], roots / (2 * np.pi), rtol=1e-10)


def test_one_joint_simulated_spectrum(one_joint):
    robot = load_robot(one_joint)
    free = np.sqrt(K * (J + B) / (J * B)) / (2 * np.pi)
    t, xs = passive_run(robot, np.array([0.1, 0.0, 0.0, 0.0]), 20.0, substeps=4)
    df = 1.0 / 20.0
    assert fft_peak_hz(t, xs[:, 0]) == pytest.approx(free, abs=df)
    # with a very heavy motor the motor barely moves: the link rings at the locked frequency
    heavy = load_robot(one_joint, motor_inertia=[1e6])
    t, xs = passive_run(heavy, np.array([0.1, 0.0, 0.0, 0.0]), 20.0, substeps=4)
    assert fft_peak_hz(t, xs[:, 0]) == pytest.approx(np.sqrt(K / J) / (2 * np.pi), abs=df)


@settings(max_examples=80, deadline=None)
@given(st.integers(2, 4), st.integers(0, 2**32 - 1), st.floats(-50.0, 50.0))
def test_batched_first_eigenvalue_general_stiffness(n, seed, shift):
    # the 2-joint closed form and the Cholesky path against scipy's generalised eigh, for
    # coupled, possibly indefinite K (gravity makes K_eff indefinite) and one K per matrix
    import scipy.linalg

    rng = np.random.default_rng(seed)
    A = rng.normal(size=(8, n, n))
    Ms = A @ np.swapaxes(A, 1, 2) + 0.1 * np.eye(n)
    C = rng.normal(size=(8, n, n))
    Ks = C @ np.swapaxes(C, 1, 2) + shift * np.eye(n)
    expected = [scipy.linalg.eigh(K, M, eigvals_only=True)[0] for K, M in zip(Ks, Ms, strict=True)]
    scale = max(1.0, max(abs(e) for e in expected))
    np.testing.assert_allclose(first_eigenvalue_batch(Ks, Ms), expected, rtol=1e-9,
                               atol=1e-11 * scale)
    np.testing.assert_allclose(first_eigenvalue_batch(Ks[0], Ms)[0], expected[0], rtol=1e-9,
                               atol=1e-11 * scale)
