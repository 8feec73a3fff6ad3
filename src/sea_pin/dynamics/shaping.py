"""Eigenmode shaping (paper §3.1–3.2, eq. 5–12 and 22).

Pure functions over matrices, plus :func:`shape_robot` that evaluates them for a
robot at its rest configuration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from .._validation import FloatArray, frozen
from ..errors import DimensionError, ParameterError, RobotModelError
from .model import SeaRobot
from .oscillator import linear_period


def _square_pair(K: ArrayLike, M: ArrayLike) -> tuple[FloatArray, FloatArray]:
    K = np.asarray(K, dtype=float)
    M = np.asarray(M, dtype=float)
    if K.ndim != 2 or K.shape[0] != K.shape[1] or K.shape != M.shape:
        raise DimensionError(
            f"stiffness and mass matrices must be square and equal in shape, got {K.shape} and {M.shape}"
        )
    return K, M


def intrinsic_modes(K_eff: ArrayLike, M: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Solve the generalised symmetric eigenproblem K_eff v = lambda M v (eq. 5-6).

    Args:
        K_eff: Effective stiffness [Nm/rad], shape (n, n), symmetric.
        M: Mass matrix [kg m^2], shape (n, n), symmetric positive definite.

    Returns:
        ``(eigenvalues, Q)``: eigenvalues [1/s^2] ascending, and the M-normalised
        mode shapes as columns of Q (Q^T M Q = I, eq. 10), each signed so that its
        largest-magnitude entry is positive.

    Raises:
        RobotModelError: If M is not positive definite.
    """
    K, M = _square_pair(K_eff, M)
    try:
        w, Q = scipy.linalg.eigh(0.5 * (K + K.T), 0.5 * (M + M.T))
    except np.linalg.LinAlgError as exc:
        raise RobotModelError(
            f"mass matrix is not positive definite (eigenvalues {np.linalg.eigvalsh(M).tolist()})"
            "; a link without mass or inertia cannot be shaped"
        ) from exc
    idx = np.argmax(np.abs(Q), axis=0)
    signs = np.sign(Q[idx, np.arange(Q.shape[1])])
    return w, Q * signs


def first_eigenvalue(K_eff: ArrayLike, M: ArrayLike) -> float:
    """Smallest eigenvalue lambda_1 of (K_eff, M) [1/s^2] (eq. 22)."""
    K, M = _square_pair(K_eff, M)
    return float(scipy.linalg.eigh(K, M, eigvals_only=True, subset_by_index=[0, 0])[0])


def first_eigenvalue_batch(K_eff: ArrayLike, M_batch: ArrayLike) -> FloatArray:
    """lambda_1(K_eff, M_k) for a stack of mass matrices, shape (T, n, n) -> (T,).

    Two joints: the smaller root of det(K - lambda M) = a lambda^2 - b lambda + c = 0 in
    closed form, with a = det M, b = K11 M22 + K22 M11 - K12 M21 - K21 M12, c = det K,
    written without cancellation (2c / (b + sqrt(b^2 - 4ac)) for b >= 0). More joints:
    M = L L^T and the symmetric eigenvalues of L^-1 K L^-T, which is the same generalised
    problem in a form numpy evaluates for the whole stack at once. K_eff may be one matrix
    or one per mass matrix.
    """
    M = np.asarray(M_batch, dtype=float)
    K = np.asarray(K_eff, dtype=float)
    if M.shape[-1] == 2:
        K = np.broadcast_to(K, M.shape)
        m11, m12, m21, m22 = M[..., 0, 0], M[..., 0, 1], M[..., 1, 0], M[..., 1, 1]
        k11, k12, k21, k22 = K[..., 0, 0], K[..., 0, 1], K[..., 1, 0], K[..., 1, 1]
        a = m11 * m22 - m12 * m21
        b = k11 * m22 + k22 * m11 - k12 * m21 - k21 * m12
        c = k11 * k22 - k12 * k21
        disc = np.sqrt(np.maximum(b * b - 4.0 * a * c, 0.0))
        # roots (b -+ disc) / 2a; the smaller one without cancellation for either sign of b
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(b >= 0.0, 2.0 * c / (b + disc), (b - disc) / (2.0 * a))
    L = np.linalg.cholesky(M)
    X = np.linalg.solve(L, np.broadcast_to(K, M.shape))
    A = np.linalg.solve(L, np.swapaxes(X, -1, -2))
    return np.linalg.eigvalsh(0.5 * (A + np.swapaxes(A, -1, -2)))[..., 0]


def desired_stiffness(M: ArrayLike, lambda0: float) -> FloatArray:
    """One-mode desired stiffness K_d = lambda0 M (eq. 8) [Nm/rad]."""
    return float(lambda0) * np.asarray(M, dtype=float)


def modal_damping(M: ArrayLike, Q: ArrayLike, xi: ArrayLike, lambda0: float) -> FloatArray:
    """Desired damping D_d = 2 Q^-T diag(xi_i sqrt(lambda0)) Q^-1 (eq. 12) [Nms/rad].

    With Q^T M Q = I, Q^-1 = Q^T M and Q^-T = M Q, so no inverse is formed.

    Args:
        M: Mass matrix, shape (n, n).
        Q: M-normalised modal matrix, shape (n, n).
        xi: Modal damping ratios, scalar or shape (n,); negative values inject energy.
        lambda0: The one-mode eigenvalue [1/s^2], positive.
    """
    M = np.asarray(M, dtype=float)
    Q = np.asarray(Q, dtype=float)
    n = M.shape[0]
    xi_v = np.broadcast_to(np.asarray(xi, dtype=float), (n,))
    if lambda0 <= 0:
        raise ParameterError(f"lambda0={lambda0} must be positive")
    MQ = M @ Q
    return 2.0 * np.sqrt(lambda0) * (MQ * xi_v) @ MQ.T


def motor_loop_margin(kp: ArrayLike, motor_inertia: ArrayLike, lambda_max: float) -> FloatArray:
    """Singular-perturbation margin sqrt(K_P,i / B_i) / sqrt(lambda_max) per joint (SPEC §5).

    Values well above 1 mean the motor loop is much faster than the fastest link mode.
    """
    return np.sqrt(np.asarray(kp, float) / np.asarray(motor_inertia, float)) / np.sqrt(lambda_max)


def two_mass_modes(
    M: ArrayLike,
    B: ArrayLike,
    K: ArrayLike,
    K_link: ArrayLike,
    K_motor_extra: ArrayLike | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Eigenvalues of the linearised link+motor system (2n DoF).

    Mass blkdiag(M, B); stiffness [[K_link, -K], [-K, K + K_motor_extra]] where K_link is
    K + dg/dq. ``K_motor_extra`` is 0 for free motors (tau_m = 0) and K_P for motors held
    by the PD loop.

    Returns:
        ``(eigenvalues, modes)`` ascending, eigenvectors (q-part first) M-normalised.
    """
    M = np.asarray(M, float)
    n = M.shape[0]
    Kd = np.diag(np.asarray(K, float))
    extra = np.zeros((n, n)) if K_motor_extra is None else np.diag(np.asarray(K_motor_extra, float))
    mass = scipy.linalg.block_diag(M, np.diag(np.asarray(B, float)))
    stiff = np.block([[np.asarray(K_link, float), -Kd], [-Kd, Kd + extra]])
    w, V = scipy.linalg.eigh(stiff, mass)
    return w, V


@dataclass(frozen=True)
class Shaping:
    """Result of eigenmode shaping at the rest configuration q* (SPEC §2).

    Attributes:
        lambda0: One-mode eigenvalue lambda0 = min eig(K_eff, M(q*)) [1/s^2] (eq. 22).
        eigenvalues: All intrinsic eigenvalues at q* [1/s^2], ascending.
        mode_shapes: M(q*)-normalised mode shapes as columns, shape (n, n).
        q_star: Rest configuration [rad].
        K_eff: Effective stiffness K + dg/dq(q*) [Nm/rad].
        M_star: M(q*) [kg m^2].
    """

    lambda0: float
    eigenvalues: FloatArray
    mode_shapes: FloatArray
    q_star: FloatArray
    K_eff: FloatArray
    M_star: FloatArray

    @property
    def omega0(self) -> float:
        """sqrt(lambda0) [rad/s]."""
        return float(np.sqrt(self.lambda0))

    @property
    def f0_hz(self) -> float:
        """Natural frequency f0 = sqrt(lambda0) / 2 pi [Hz]."""
        return self.omega0 / (2.0 * np.pi)

    @property
    def period(self) -> float:
        """Oscillation period 2 pi / sqrt(lambda0) [s]."""
        return float(linear_period(self.lambda0))

    @property
    def frequencies_hz(self) -> FloatArray:
        """Intrinsic natural frequencies sqrt(lambda_i) / 2 pi [Hz]."""
        return np.sqrt(self.eigenvalues) / (2.0 * np.pi)

    def desired_stiffness(self, M: ArrayLike) -> FloatArray:
        """K_d(q0) = lambda0 M(q0) (eq. 8)."""
        return desired_stiffness(M, self.lambda0)

    def modal_matrix(self, M: ArrayLike) -> FloatArray:
        """Q(q0): M(q0)-normalised eigenvectors of (K_eff, M(q0)) (eq. 10, SPEC §2)."""
        return intrinsic_modes(self.K_eff, M)[1]

    def modal_damping(self, M: ArrayLike, xi: ArrayLike) -> FloatArray:
        """D_d(q0) for damping ratios xi (eq. 12)."""
        return modal_damping(M, self.modal_matrix(M), xi, self.lambda0)


def shape_robot(robot: SeaRobot, *, mode: int = 0, lambda0: float | None = None) -> Shaping:
    """Eigenmode shaping of ``robot`` at its rest configuration q*.

    Args:
        robot: The SEA robot.
        mode: Which intrinsic mode sets lambda0 (0 = the first, as in eq. 22).
        lambda0: Explicit lambda0 [1/s^2] overriding ``mode``.

    Raises:
        RobotModelError: If K_eff is not positive definite, i.e. the springs cannot hold q*
            against gravity.
    """
    q_star = robot.q_star
    M = robot.mass_matrix(q_star)
    K_eff = robot.effective_stiffness(q_star)
    K_eff = 0.5 * (K_eff + K_eff.T)
    w, Q = intrinsic_modes(K_eff, M)
    if w[0] <= 0:
        raise RobotModelError(
            f"the rest configuration q*={q_star.tolist()} cannot be held: K_eff = K + dg/dq(q*) "
            f"is not positive definite (smallest eigenvalue {w[0]:.4g} 1/s^2). Increase the "
            "stiffness of the joints that carry the most gravity load, or choose another q*."
        )
    if lambda0 is None:
        if not 0 <= mode < len(w):
            raise ParameterError(f"mode={mode} is out of range; the robot has modes 0..{len(w) - 1}")
        lam = float(w[mode])
    else:
        lam = float(lambda0)
        if not np.isfinite(lam) or lam <= 0:
            raise ParameterError(f"lambda0={lambda0!r} must be a positive number [1/s^2]")
    return Shaping(
        lambda0=lam,
        eigenvalues=frozen(w),
        mode_shapes=frozen(Q),
        q_star=frozen(q_star),
        K_eff=frozen(K_eff),
        M_star=frozen(M),
    )
