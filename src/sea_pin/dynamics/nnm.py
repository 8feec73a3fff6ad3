r"""Nonlinear normal modes of the link dynamics with the motors held (SPEC §10).

With the motors held at :math:`\theta^*` the links obey the conservative system

.. math::

    M(q)\ddot q + c(q,\dot q) + g(q) + K(q - \theta^*) = 0, \qquad
    E = \tfrac12 \dot q^T M(q) \dot q + V(q) - V(q^*), \quad
    V(q) = U_g(q) + \tfrac12 (q - \theta^*)^T K (q - \theta^*),

whose linearisation at the rest configuration :math:`q^*` is the intrinsic problem of
SPEC §2, :math:`K_\mathrm{eff} v = \lambda M(q^*) v` with
:math:`K_\mathrm{eff} = K + \partial g/\partial q(q^*)`.
A nonlinear normal mode (NNM) continues intrinsic mode i to finite energy as a one-parameter
family of periodic orbits. The system is time-reversible, and the NNMs are *brake orbits*:
at rest at a turning point :math:`q_0` at t = 0 and again at T/2, and even in time, so
:math:`q(t) = \sum_k c_k \cos(k\omega t)` (``NnmOrbit.fourier``).

**Shooting.** Unknowns :math:`z = (q_0 - q^*, T/T_\mathrm{lin})`; n conditions
:math:`\dot q(T/2) = 0` and one more: the energy :math:`V(q_0) - V(q^*) = E` (a single orbit,
:func:`brake_orbit`) or the pseudo-arclength condition :math:`t^T(z - z_\mathrm{pred}) = 0`
(:func:`nnm_family`). Newton's Jacobian is exact: :math:`\partial \dot q(T/2)/\partial q_0` is
a block of the state transition matrix :math:`\Phi(T/2)` from the variational equations
:math:`\dot\Phi = A(x)\Phi`, :math:`\partial\dot q(T/2)/\partial T = \tfrac12\ddot q(T/2)`.
:math:`A` comes from Pinocchio's analytical ``computeABADerivatives``. Its
:math:`\partial\ddot q/\partial q` is taken at fixed joint torque, and the spring torque
:math:`\tau = -K(q - \theta^*)` depends on q, so the q-block of A is
:math:`\partial\ddot q/\partial q - M^{-1}K`. Every joint is revolute with nq = nv, so the
configuration tangent is q itself.

**Continuation.** From the linear mode at a small energy the family is followed by
pseudo-arclength steps in z (step halved when Newton fails or is slow, doubled when it
converges in at most three iterations). A step whose predicted energy passes the next
requested energy lands on it instead, with the energy condition. Along the way it watches
for folds (dE/ds changes sign: the energy turns back, the family is not continued) and for
branch points (the determinant of the augmented Jacobian :math:`[G_z; t^T]` changes sign
while dE/ds does not: another family of brake orbits crosses). It stops at the last
requested energy or at a limit: spring deflection :math:`|q - \theta^*|` beyond
``deflection_limit``, the joint range when it is finite, or the period leaving
:math:`[T_\mathrm{lin}/r, r\,T_\mathrm{lin}]`.

**Integrator.** scipy's DOP853 (Dormand-Prince 8(5,3)) at ``rtol = 1e-13``, with absolute
tolerances ``rtol`` times the orbit's own scale (the turning-point deviation
:math:`\|q_0 - q^*\|_\infty` for positions, times :math:`\omega_i` for velocities, 1 and
:math:`\omega_i` for the variations). The error is then uniformly relative from
:math:`10^{-6}` J to large orbits. Why this one: an 8th-order explicit method with
step-size control reaches such tolerances in a few dozen (UR5) to a few hundred (paper-sim,
whose second mode is ten times faster) steps per period, and finds the short time scales of
large orbits by itself, with nothing to tune per robot. Its 7th-order dense output gives the
uniform samples of the Fourier series. ``1e-13`` rather than ``1e-12`` because that dense
output's interpolation noise (~1e-13 relative at 1e-12) is what bounds the derivatives of
the series; the cost is ~30 % more steps. A symplectic scheme would not help: no orbit is
integrated for more than one period. Measured on paper-sim, paper-hw, UR5 and a pendulum:
closure :math:`|x(T) - x(0)|` 1e-15 .. 3e-11 relative, energy 1e-15 .. 1e-11 relative
(the worst at micro-joule orbits of UR5, where the net joint force is a small difference of
gravity and spring torques).

**Energy without cancellation.** :math:`U_g(q) - U_g(q^*)` of a robot carrying tens of
joules of gravity potential loses all digits at micro-joule orbits when it is computed as a
difference. :meth:`HeldMotorSystem.potential` therefore integrates the generalised gravity
along the segment from :math:`q^*` to q (16-point Gauss-Legendre, exact to rounding for the
trigonometric polynomial g is along a segment of a few radians).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, get_args

import numpy as np
import pinocchio as pin
import scipy.optimize
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import solve_ivp

from .._validation import FloatArray, as_positive_vector, as_vector, frozen
from ..errors import ConfigurationError, ConvergenceError, ParameterError, RobotFileError, RobotModelError
from .model import SeaRobot, check_supported_joints
from .shaping import intrinsic_modes

__all__ = [
    "STOP_REASONS",
    "HeldMotorSystem",
    "NnmFamily",
    "NnmOrbit",
    "NnmSettings",
    "StopReason",
    "brake_orbit",
    "linear_limit_energy",
    "nnm_family",
]

#: Why a continuation ended.
StopReason = Literal[
    "energy reached",
    "deflection limit",
    "joint range",
    "period limit",
    "fold",
    "no convergence",
    "step limit",
]
#: Every :data:`StopReason`, in the order of the documentation.
STOP_REASONS: tuple[str, ...] = get_args(StopReason)

ComplexArray = NDArray[np.complex128]

# Gauss-Legendre nodes and weights on [0, 1] for the gravity potential along a segment.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(16)
_GL_S, _GL_W = 0.5 * (_GL_X + 1.0), 0.5 * _GL_W

# Two linear eigenvalues closer than this (relative) make the mode's continuation ambiguous.
_DEGENERATE = 1e-6
# A Newton residual that stops falling below this is the integrator's noise floor (orbits near
# a separatrix amplify the integration error beyond newton_tol): accepted as converged.
_NOISE_FLOOR = 1e-9
# Generalised gravity at q* on a joint without spring below this (relative) counts as zero.
_EQUILIBRIUM_TOL = 1e-9


# ------------------------------------------------------------------------------ the system
@dataclass(frozen=True, eq=False)
class HeldMotorSystem:
    r"""Link dynamics with the motors held at :math:`\theta^*` (SPEC §10).

    Build it with :meth:`from_robot` or :meth:`from_model`; the constructor validates.
    The motor positions are derived, :math:`\theta^*_i = q^*_i + g_i(q^*)/K_i`, so that
    q* is an equilibrium. A joint with :math:`K_i = 0` has no spring (a pendulum joint): it
    needs :math:`g_i(q^*) = 0`, and its :math:`\theta^*_i` is set to :math:`q^*_i`
    (unused). The object is immutable, but it keeps one Pinocchio ``Data`` as scratch space:
    use one system per thread.

    Attributes:
        model: Pinocchio model, all joints 1-DoF revolute (nq = nv = n), zero armature.
        stiffness: Spring stiffness K [Nm/rad], shape (n,), K_i >= 0.
        q_star: Rest configuration q* [rad], shape (n,).
        deflection_limit: Admissible spring deflection |q - theta*| [rad] per joint (inf: none).
        name: Short name (for reports).
        theta_star: Motor positions holding q*, theta* [rad] (derived).
        joint_names: Joint names in configuration order (derived).

    Raises:
        RobotModelError: Unsupported joints, non-zero armature, a singular M(q*), a joint
            without spring that gravity loads at q*, or K_eff(q*) not positive definite.
        DimensionError: Vectors whose length differs from the joint count.
        ParameterError: Negative stiffness, non-positive deflection limits.
    """

    model: pin.Model = field(repr=False)
    stiffness: FloatArray
    q_star: FloatArray
    deflection_limit: FloatArray
    name: str = "robot"
    theta_star: FloatArray = field(init=False)
    joint_names: tuple[str, ...] = field(init=False)
    _data: Any = field(init=False, repr=False)

    def __post_init__(self) -> None:
        model = self.model
        check_supported_joints(model)
        if np.any(model.armature != 0):
            raise RobotModelError(
                f"model.armature={model.armature.tolist()} is non-zero: with the motors held the "
                "rotor inertia does not move with the links; build the model with zero armature"
            )
        n = int(model.nv)
        set_ = object.__setattr__
        set_(self, "_data", model.createData())
        set_(self, "joint_names", tuple(model.names)[1:])
        set_(self, "stiffness",
             as_positive_vector(self.stiffness, n, "stiffness", allow_zero=True, unit="Nm/rad"))
        set_(self, "q_star", as_vector(self.q_star, n, "q_star"))
        set_(self, "deflection_limit",
             as_positive_vector(self.deflection_limit, n, "deflection_limit", allow_inf=True, unit="rad"))
        M = self.mass_matrix(self.q_star)
        w = np.linalg.eigvalsh(M)
        if not np.all(np.isfinite(w)) or w[0] <= 1e-12 * max(abs(w[-1]), 1e-300):
            raise RobotModelError(
                f"mass matrix M(q*) of '{self.name}' is singular (eigenvalues {w.tolist()}); give "
                "every link a positive mass and inertia"
            )
        g = self.gravity(self.q_star)
        K = self.stiffness
        loaded = (K == 0) & (np.abs(g) > _EQUILIBRIUM_TOL * (1.0 + np.max(np.abs(g))))
        if np.any(loaded):
            bad = ", ".join(f"'{self.joint_names[i]}' (g = {g[i]:.6g} Nm)" for i in np.flatnonzero(loaded))
            raise RobotModelError(
                f"q*={self.q_star.tolist()} is not an equilibrium: the joints {bad} have no spring "
                "(K = 0) but carry gravity torque; give them a spring or choose a q* where gravity "
                "does not load them (a pendulum hanging straight down)"
            )
        theta = self.q_star + np.divide(g, K, out=np.zeros(n), where=K > 0)
        set_(self, "theta_star", frozen(theta))
        lam = self.linear_modes()[0]
        if lam[0] <= 0:
            raise RobotModelError(
                f"q*={self.q_star.tolist()} is not a stable equilibrium of '{self.name}' with the "
                f"motors held: K_eff = K + dg/dq(q*) is not positive definite (smallest intrinsic "
                f"eigenvalue {lam[0]:.6g} 1/s^2, K = {K.tolist()} Nm/rad); raise the stiffness of the "
                "joints gravity pulls away from q*, or choose another q*"
            )

    # ----------------------------------------------------------------- construction
    @classmethod
    def from_robot(cls, robot: SeaRobot, stiffness: ArrayLike | None = None) -> HeldMotorSystem:
        """The held-motor system of a SEA robot at its q*, motors at ``robot.theta_star()``.

        Args:
            robot: The robot; its stiffness, q* and deflection limits are used.
            stiffness: Optional stiffness K [Nm/rad] replacing the robot's (K_i >= 0; zero is
                a joint without spring). theta* is then the one holding q* with this K.
        """
        K = robot.params.stiffness if stiffness is None else np.asarray(stiffness)
        return cls(robot.model, K, robot.q_star, robot.params.deflection_limit, name=robot.name)

    @classmethod
    def from_model(
        cls,
        model: pin.Model,
        stiffness: ArrayLike,
        q_star: ArrayLike | None = None,
        deflection_limit: ArrayLike = np.inf,
        name: str = "model",
    ) -> HeldMotorSystem:
        """The held-motor system of a bare Pinocchio model.

        Args:
            model: All joints 1-DoF revolute.
            stiffness: K [Nm/rad], scalar or one per joint, K_i >= 0.
            q_star: Rest configuration [rad]; default ``pin.neutral(model)``.
            deflection_limit: Admissible |q - theta*| [rad]; default none (inf).
            name: Short name.
        """
        q = pin.neutral(model) if q_star is None else q_star
        return cls(model, np.asarray(stiffness), np.asarray(q), np.asarray(deflection_limit), name=name)

    # ----------------------------------------------------------------- dynamics
    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.model.nv)

    @property
    def position_limits(self) -> tuple[FloatArray, FloatArray]:
        """Joint range (lower, upper) [rad] from the model (inf where unbounded)."""
        return np.array(self.model.lowerPositionLimit), np.array(self.model.upperPositionLimit)

    def mass_matrix(self, q: ArrayLike) -> FloatArray:
        """M(q) [kg m^2], shape (n, n), from CRBA."""
        M = pin.crba(self.model, self._data, np.asarray(q, float))
        return np.triu(M) + np.triu(M, 1).T

    def gravity(self, q: ArrayLike) -> FloatArray:
        """Generalised gravity g(q) [Nm]."""
        return np.array(pin.computeGeneralizedGravity(self.model, self._data, np.asarray(q, float)))

    def acceleration(self, q: ArrayLike, v: ArrayLike) -> FloatArray:
        """Link acceleration q'' [rad/s^2] of M q'' + c + g + K (q - theta*) = 0 (ABA)."""
        q = np.asarray(q, float)
        tau = -self.stiffness * (q - self.theta_star)
        return np.array(pin.aba(self.model, self._data, q, np.asarray(v, float), tau))

    def state_jacobian(self, q: ArrayLike, v: ArrayLike) -> FloatArray:
        r"""A = d(q', q'')/d(q, v), shape (2n, 2n): [[0, I], [dq''/dq - M^-1 K, dq''/dv]].

        From ``computeABADerivatives``, whose dq''/dq holds the torque fixed; the spring
        torque -K(q - theta*) adds M^-1 d tau/dq = -M^-1 K.
        """
        q = np.asarray(q, float)
        tau = -self.stiffness * (q - self.theta_star)
        dq, dv, Minv = pin.computeABADerivatives(self.model, self._data, q, np.asarray(v, float), tau)
        n = self.n
        return np.block([[np.zeros((n, n)), np.eye(n)], [dq - Minv * self.stiffness, dv]])

    def potential(self, q: ArrayLike) -> float:
        r"""V(q) - V(q*) [J]: spring and gravity potential above the rest configuration.

        .. math::

            V(q) - V(q^*) = \tfrac12\Delta^T K\Delta + \Delta^T r
                + \int_0^1 (g(q^* + s\Delta) - g(q^*))^T \Delta\, ds,

        with :math:`\Delta = q - q^*` and :math:`r = K(q^* - \theta^*) + g(q^*)` (zero up to
        rounding). The integral is 16-point Gauss-Legendre: no difference of two large
        potentials is formed.
        """
        delta = np.asarray(q, float) - self.q_star
        g0 = self.gravity(self.q_star)
        r = self.stiffness * (self.q_star - self.theta_star) + g0
        grav = sum(w * float((self.gravity(self.q_star + s * delta) - g0) @ delta)
                   for s, w in zip(_GL_S, _GL_W, strict=True))
        return float(0.5 * delta @ (self.stiffness * delta) + delta @ r + grav)

    def potential_gradient(self, q: ArrayLike) -> FloatArray:
        """dV/dq = K (q - theta*) + g(q) [Nm]."""
        q = np.asarray(q, float)
        return self.stiffness * (q - self.theta_star) + self.gravity(q)

    def energy(self, q: ArrayLike, v: ArrayLike) -> float:
        """E = 1/2 v^T M(q) v + V(q) - V(q*) [J] (SPEC §10)."""
        v = np.asarray(v, float)
        return float(0.5 * v @ self.mass_matrix(q) @ v) + self.potential(q)

    def effective_stiffness(self) -> FloatArray:
        """K_eff = K + dg/dq(q*) [Nm/rad], symmetrised (SPEC §2)."""
        dg = np.array(pin.computeGeneralizedGravityDerivatives(self.model, self._data, self.q_star))
        K = np.diag(self.stiffness) + dg
        return 0.5 * (K + K.T)

    def linear_modes(self) -> tuple[FloatArray, FloatArray]:
        """Intrinsic eigenvalues [1/s^2] (ascending) and M(q*)-normalised shapes (columns) at q*."""
        return intrinsic_modes(self.effective_stiffness(), self.mass_matrix(self.q_star))

    def _variational_rhs(self, columns: int) -> Callable[[float, FloatArray], FloatArray]:
        """Right-hand side of the state (q - q*, v) and ``columns`` columns of Phi, flattened.

        Phi is stored row-major (2n, columns), so its lower half (the v rows) is one contiguous
        slice: d/dt Phi_q = Phi_v is a copy, d/dt Phi_v = [dq''/dq - M^-1 K, dq''/dv] Phi one
        product. (Written for few numpy calls: it runs ~10^5 times per family.)
        """
        model, data, n = self.model, self.model.createData(), self.n
        K, q_star, theta = self.stiffness, self.q_star, self.theta_star
        n2, mid = 2 * n, 2 * n + n * columns
        derivatives = pin.computeABADerivatives

        def rhs(_t: float, y: FloatArray) -> FloatArray:
            q = q_star + y[:n]
            dq, dv, Minv = derivatives(model, data, q, y[n:n2], K * (theta - q))
            dq -= Minv * K
            out = np.empty_like(y)
            out[:n] = y[n:n2]
            out[n:n2] = data.ddq
            out[n2:mid] = y[mid:]
            np.dot(np.hstack((dq, dv)), y[n2:].reshape(n2, columns), out=out[mid:].reshape(n, columns))
            return out

        return rhs


# ------------------------------------------------------------------------------ results
@dataclass(frozen=True)
class NnmSettings:
    """Numerical settings of the shooting and the continuation.

    Attributes:
        rtol: Relative tolerance of the DOP853 integrator (see the module docstring).
        newton_tol: Newton stops when |q'(T/2)| / (omega_i |q0 - q*|) and the relative energy
            residual are below it (or when they stop falling below 1e-9: the noise floor of
            the integration on orbits that amplify errors strongly, near a separatrix).
        max_newton: Newton iterations per orbit before the step counts as failed.
        max_newton_step: Largest Newton update of z = (q0 - q* [rad], T / T_lin) accepted.
        samples: Intervals per period of ``NnmOrbit.t`` (even: T/2 is a sample).
        fourier_tol: Harmonics of the cosine series are added until the rest are below this,
            relative to the largest coefficient.
        max_steps: Continuation steps (accepted or not) before stopping with "step limit".
        max_step: Largest pseudo-arclength step in z.
        min_step: Smallest step; below it the continuation stops with "no convergence".
        max_period_ratio: The family stops when T / T_lin leaves [1/r, r].
        stability_tol: An orbit is stable when every non-trivial multiplier has |mu| <= 1 + tol.
    """

    rtol: float = 1e-13
    newton_tol: float = 1e-11
    max_newton: int = 10
    max_newton_step: float = 0.5
    samples: int = 200
    fourier_tol: float = 1e-12
    max_steps: int = 500
    max_step: float = 0.1
    min_step: float = 1e-6
    max_period_ratio: float = 5.0
    stability_tol: float = 1e-6

    def __post_init__(self) -> None:
        for name in ("rtol", "newton_tol", "max_newton_step", "fourier_tol", "max_step", "min_step",
                     "stability_tol"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ParameterError(f"NnmSettings.{name}={value!r} must be a positive number")
        if self.samples < 4 or self.samples % 2:
            raise ParameterError(f"NnmSettings.samples={self.samples!r} must be an even number >= 4")
        if self.max_newton < 1 or self.max_steps < 1:
            raise ParameterError(
                f"NnmSettings.max_newton={self.max_newton!r} and max_steps={self.max_steps!r} must be >= 1")
        if not self.max_period_ratio > 1:
            raise ParameterError(f"NnmSettings.max_period_ratio={self.max_period_ratio!r} must be > 1")
        if self.min_step >= self.max_step:
            raise ParameterError(
                f"NnmSettings.min_step={self.min_step!r} must be below max_step={self.max_step!r}")


@dataclass(frozen=True)
class NnmOrbit:
    r"""One brake orbit of a nonlinear normal mode, over one period (SPEC §10).

    Time starts at the turning point: q(0) = q_turning, q'(0) = 0; q'(T/2) = 0 again.

    Attributes:
        mode: Intrinsic mode it continues (0 = the first).
        energy: E above the rest configuration [J].
        period: T [s].
        q_turning: Turning point q0 [rad], shape (n,).
        q_star: Rest configuration [rad].
        t: Sample times [s], ``samples + 1`` from 0 to T.
        q: Link positions at t [rad], shape (samples + 1, n).
        dq: Link velocities at t [rad/s].
        monodromy: Phi(T) [mixed units], shape (2n, 2n), state order (q, v).
        multipliers: Eigenvalues of Phi(T), shape (2n,): the trivial pair (the two closest to
            1) first, then the others by angle. The trivial pair is a Jordan block, so
            numerically it splits as 1 +- sqrt(error of Phi), ~1e-6.
        stable: Whether every non-trivial multiplier lies on or inside the unit circle
            (within ``stability_tol``); conservative, so stable means on the circle.
        closure_error: max(|q(T) - q0| / max|q - q*|, |q'(T)| / max|q'|) (inf-norms).
        energy_error: max over the samples of |E(t) - E| / E.
        fourier: Cosine series q(t) = sum_k fourier[k] cos(k omega t), shape (H + 1, n) [rad].
        iterations: Newton iterations of the last solve.
    """

    mode: int
    energy: float
    period: float
    q_turning: FloatArray
    q_star: FloatArray
    t: FloatArray = field(repr=False)
    q: FloatArray = field(repr=False)
    dq: FloatArray = field(repr=False)
    monodromy: FloatArray = field(repr=False)
    multipliers: ComplexArray = field(repr=False)
    stable: bool
    closure_error: float
    energy_error: float
    fourier: FloatArray = field(repr=False)
    iterations: int

    @property
    def omega(self) -> float:
        """Angular frequency 2 pi / T [rad/s]."""
        return 2.0 * np.pi / self.period

    @property
    def frequency(self) -> float:
        """Frequency 1 / T [Hz]."""
        return 1.0 / self.period

    @property
    def q_opposite(self) -> FloatArray:
        """The other turning point q(T/2) [rad]."""
        return np.asarray(self.q[len(self.t) // 2])

    @property
    def amplitude(self) -> float:
        """Largest joint excursion from q* at either turning point [rad]."""
        return float(max(np.max(np.abs(self.q_turning - self.q_star)),
                         np.max(np.abs(self.q_opposite - self.q_star))))

    def phase_derivatives(self, phase: ArrayLike, order: int = 4) -> FloatArray:
        r"""The positions q and their derivatives with respect to the phase :math:`\varphi = \omega t`.

        Args:
            phase: Phases [rad], any shape S (periodic, 0 = the turning point q0).
            order: Highest derivative.

        Returns:
            Shape (order + 1, *S, n): :math:`d^j q / d\varphi^j` for j = 0..order
            [rad/rad^j], from the cosine series.
        """
        if order < 0:
            raise ParameterError(f"order={order!r} must be a non-negative integer")
        phi = np.asarray(phase, float)
        k = np.arange(len(self.fourier), dtype=float)
        arg = phi[..., None] * k
        cos, sin = np.cos(arg), np.sin(arg)
        out = np.empty((order + 1, *phi.shape, self.fourier.shape[1]))
        for j in range(order + 1):
            trig = (cos, -sin, -cos, sin)[j % 4]
            out[j] = (trig * k**j) @ self.fourier
        return out

    def derivatives(self, t: ArrayLike, order: int = 4) -> FloatArray:
        """q(t) and its time derivatives along the orbit, from the cosine series.

        Args:
            t: Times [s], any shape S (periodic with the period; 0 = the turning point).
            order: Highest derivative (4 gives q, q', q'', q''', q'''').

        Returns:
            Shape (order + 1, *S, n): d^j q / dt^j [rad/s^j] for j = 0..order.
        """
        out = self.phase_derivatives(self.omega * np.asarray(t, float), order)
        return out * (self.omega ** np.arange(order + 1)).reshape((-1,) + (1,) * (out.ndim - 1))


@dataclass(frozen=True)
class NnmFamily:
    """A nonlinear normal mode: brake orbits of increasing energy continuing mode i.

    Attributes:
        system: The held-motor system.
        mode: Intrinsic mode continued (0 = the first).
        eigenvalue: Its linear eigenvalue lambda_i [1/s^2].
        shape: Its M(q*)-normalised linear mode shape, shape (n,).
        settings: Numerical settings used.
        orbits: The orbits at the requested energies that were reached, ascending.
        stop_reason: Why the continuation ended (one of :data:`STOP_REASONS`).
        stop_message: One sentence with the numbers behind ``stop_reason``.
        stop_energy: Energy [J] of the last converged step (where the stop was detected).
        branch_points: Energy brackets (E_before, E_after) [J] of the continuation steps between
            which a branch point was passed.
        fold_energy: Energy [J] at the fold, if the family folded.
        steps: Continuation steps taken.
        runtime: Wall time of the computation [s].
    """

    system: HeldMotorSystem = field(repr=False)
    mode: int
    eigenvalue: float
    shape: FloatArray
    settings: NnmSettings = field(repr=False)
    orbits: tuple[NnmOrbit, ...] = field(repr=False)
    stop_reason: StopReason
    stop_message: str
    stop_energy: float
    branch_points: tuple[tuple[float, float], ...]
    fold_energy: float | None
    steps: int
    runtime: float

    # ------------------------------------------------------------------ backbone
    @property
    def linear_period(self) -> float:
        """2 pi / sqrt(lambda_i) [s]."""
        return float(2.0 * np.pi / np.sqrt(self.eigenvalue))

    @property
    def linear_frequency(self) -> float:
        """sqrt(lambda_i) / 2 pi [Hz]."""
        return 1.0 / self.linear_period

    @property
    def energy(self) -> FloatArray:
        """Orbit energies [J] above the rest configuration, shape (points,)."""
        return np.array([o.energy for o in self.orbits])

    @property
    def period(self) -> FloatArray:
        """Periods [s], shape (points,)."""
        return np.array([o.period for o in self.orbits])

    @property
    def frequency(self) -> FloatArray:
        """Frequencies [Hz], shape (points,)."""
        return 1.0 / self.period

    @property
    def amplitude(self) -> FloatArray:
        """Largest joint excursion from q* [rad], shape (points,) (:attr:`NnmOrbit.amplitude`)."""
        return np.array([o.amplitude for o in self.orbits])

    @property
    def q_turning(self) -> FloatArray:
        """Turning points q0 [rad], shape (points, n)."""
        return np.array([o.q_turning for o in self.orbits])

    @property
    def q_opposite(self) -> FloatArray:
        """The other turning points q(T/2) [rad], shape (points, n)."""
        return np.array([o.q_opposite for o in self.orbits])

    @property
    def floquet(self) -> ComplexArray:
        """Floquet multipliers, shape (points, 2n), ordered as :attr:`NnmOrbit.multipliers`."""
        return np.array([o.multipliers for o in self.orbits])

    @property
    def stable(self) -> NDArray[np.bool_]:
        """Stability of each orbit, shape (points,)."""
        return np.array([o.stable for o in self.orbits], dtype=bool)

    # ------------------------------------------------------------------ look-up
    def orbit_at(self, energy: float | None = None, *, amplitude: float | None = None) -> NnmOrbit:
        """The orbit of this family through a given energy or amplitude, solved afresh.

        Newton starts from the family's orbits on either side (interpolated in energy). An
        amplitude (:attr:`NnmOrbit.amplitude`) is matched by Brent's method on the energy.

        Args:
            energy: Energy above the rest configuration [J], within the family's range.
            amplitude: Largest joint excursion from q* [rad], within the family's range.

        Raises:
            ParameterError: Neither or both given, or a value outside the family's range.
            ConfigurationError: Asked by amplitude on a family whose amplitude is not monotonic.
            ConvergenceError: Newton failed (should not happen inside the range).
        """
        if (energy is None) == (amplitude is None):
            raise ParameterError(
                f"orbit_at(energy={energy!r}, amplitude={amplitude!r}): give exactly one of them")
        ctx = _Context.of(self.system, self.mode, self.settings)
        if energy is not None:
            E = self._check_range(float(energy), self.energy, "energy", "J")
            return _build_orbit(ctx, _shoot(ctx, self._guess(E), _energy_condition(ctx, E)))
        assert amplitude is not None
        amps = self.amplitude
        if np.any(np.diff(amps) <= 0):
            raise ConfigurationError(
                f"the amplitude of this family is not increasing ({amps.tolist()} rad); ask for an "
                "orbit by energy instead")
        A = self._check_range(float(amplitude), amps, "amplitude", "rad")
        k = int(np.clip(np.searchsorted(amps, A), 1, len(amps) - 1))
        if A in (amps[k - 1], amps[k]):
            return self.orbits[k - 1 if A == amps[k - 1] else k]

        def excess(E: float) -> float:
            point = _shoot(ctx, self._guess(E), _energy_condition(ctx, E))
            return point.amplitude(ctx) - A

        E = scipy.optimize.brentq(excess, self.orbits[k - 1].energy, self.orbits[k].energy,
                                  xtol=1e-300, rtol=1e-13)
        return _build_orbit(ctx, _shoot(ctx, self._guess(E), _energy_condition(ctx, E)))

    def _check_range(self, value: float, values: FloatArray, what: str, unit: str) -> float:
        if not len(values) or not values[0] <= value <= values[-1]:
            lo, hi = (values[0], values[-1]) if len(values) else (np.nan, np.nan)
            raise ParameterError(
                f"{what}={value!r} {unit} is outside this family's range [{lo:.6g}, {hi:.6g}] {unit}; "
                f"continue the family further (nnm_family(..., max_energy=...)) or ask for a value "
                "inside it")
        return value

    def _guess(self, energy: float) -> FloatArray:
        """The unknowns z = (q0 - q*, T / T_lin) interpolated in energy between neighbouring orbits."""
        zs = [np.append(o.q_turning - o.q_star, o.period / self.linear_period) for o in self.orbits]
        if len(zs) == 1:
            return zs[0]
        E = self.energy
        k = int(np.clip(np.searchsorted(E, energy), 1, len(E) - 1))
        s = (energy - E[k - 1]) / (E[k] - E[k - 1])
        return (1 - s) * zs[k - 1] + s * zs[k]

    # ------------------------------------------------------------------ files
    def to_summary(self) -> dict[str, Any]:
        """JSON-ready summary: the linear limit, the range reached and why it stopped."""
        sys_ = self.system
        has = bool(self.orbits)
        return {
            "robot": sys_.name,
            "joints": list(sys_.joint_names),
            "mode": self.mode,
            "stiffness": sys_.stiffness.tolist(),
            "q_star": sys_.q_star.tolist(),
            "theta_star": sys_.theta_star.tolist(),
            "linear_eigenvalue": self.eigenvalue,
            "linear_frequency_hz": self.linear_frequency,
            "linear_period_s": self.linear_period,
            "linear_mode_shape": self.shape.tolist(),
            "points": len(self.orbits),
            "energy_range_j": [float(self.energy[0]), float(self.energy[-1])] if has else [],
            "frequency_range_hz": [float(self.frequency.min()), float(self.frequency.max())] if has else [],
            "amplitude_range_rad": [float(self.amplitude[0]), float(self.amplitude[-1])] if has else [],
            "stable": self.stable.tolist(),
            "stop_reason": self.stop_reason,
            "stop_message": self.stop_message,
            "stop_energy_j": self.stop_energy,
            "branch_points_j": [list(b) for b in self.branch_points],
            "fold_energy_j": self.fold_energy,
            "steps": self.steps,
            "runtime_s": self.runtime,
            "max_closure_error": max((o.closure_error for o in self.orbits), default=None),
            "max_energy_error": max((o.energy_error for o in self.orbits), default=None),
            "integrator": f"scipy DOP853, rtol={self.settings.rtol:g}",
        }

    def save(self, folder: str | Path) -> Path:
        """Write ``backbone.npz``, ``orbits.npz`` and ``summary.json`` into ``folder``.

        ``backbone.npz``: ``energy`` [J, above q*], ``period`` [s], ``frequency`` [Hz],
        ``amplitude`` [rad], ``q_turning`` and ``q_opposite`` (points x n) [rad], ``floquet``
        (points x 2n, complex), ``stable`` (bool).

        ``orbits.npz``: every orbit over one period on the same number of samples, so plain
        arrays with a leading orbit axis: ``t`` (points x S+1) [s], ``q`` and ``dq``
        (points x S+1 x n) [rad, rad/s], ``fourier`` (points x H+1 x n) [rad], the cosine
        series q(t) = sum_k fourier[k] cos(2 pi k t / period) zero-padded to the longest,
        plus ``energy``, ``period``, ``q_star`` and ``theta_star``.

        Returns:
            The folder.

        Raises:
            RobotFileError: The folder cannot be created.
        """
        out = Path(folder)
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise RobotFileError(f"output folder '{out}' cannot be created: {exc}") from exc
        n = self.system.n
        np.savez(out / "backbone.npz", energy=self.energy, period=self.period, frequency=self.frequency,
                 amplitude=self.amplitude, q_turning=self.q_turning.reshape(-1, n),
                 q_opposite=self.q_opposite.reshape(-1, n),
                 floquet=self.floquet.reshape(-1, 2 * n), stable=self.stable)
        harmonics = max((len(o.fourier) for o in self.orbits), default=1)
        fourier = np.zeros((len(self.orbits), harmonics, n))
        for i, o in enumerate(self.orbits):
            fourier[i, : len(o.fourier)] = o.fourier
        S = self.settings.samples + 1
        np.savez(out / "orbits.npz",
                 t=np.array([o.t for o in self.orbits]).reshape(-1, S),
                 q=np.array([o.q for o in self.orbits]).reshape(-1, S, n),
                 dq=np.array([o.dq for o in self.orbits]).reshape(-1, S, n),
                 fourier=fourier, energy=self.energy, period=self.period,
                 q_star=self.system.q_star, theta_star=self.system.theta_star)
        (out / "summary.json").write_text(json.dumps(self.to_summary(), indent=2) + "\n")
        return out


# ------------------------------------------------------------------------------ entry points
def linear_limit_energy(system: HeldMotorSystem, mode: int = 0) -> float:
    """Energy [J] at which the linear mode i first reaches a spring's deflection limit or the joint range.

    The linear mode q = q* +- s phi_i (phi_i M(q*)-normalised, energy s^2 lambda_i / 2) is
    scaled until some joint with a spring has |q - theta*| at its ``deflection_limit``, or
    some joint reaches its position limit. A first estimate of how far a family can go.

    Returns:
        The energy, or inf when no limit is finite.
    """
    lam, shapes = _mode(system, mode)
    phi = np.abs(shapes[:, mode])
    lower, upper = system.position_limits
    moving = phi > 1e-12 * np.max(phi)
    with np.errstate(divide="ignore", invalid="ignore"):
        static = np.abs(system.q_star - system.theta_star)
        spring = np.where(system.stiffness > 0, (system.deflection_limit - static) / phi, np.inf)
        room = np.minimum(upper - system.q_star, system.q_star - lower) / phi
    s = float(np.min(np.where(moving, np.minimum(spring, room), np.inf)))
    return 0.5 * s**2 * float(lam[mode])


def brake_orbit(
    system: HeldMotorSystem,
    energy: float,
    *,
    mode: int = 0,
    guess: NnmOrbit | None = None,
    settings: NnmSettings | None = None,
) -> NnmOrbit:
    """The brake orbit of mode i at one energy, by Newton shooting (no continuation).

    Args:
        system: The held-motor system.
        energy: E above the rest configuration [J], positive.
        mode: Intrinsic mode (0 = the first).
        guess: An orbit of the same mode nearby (scaled to the energy); default the linear
            mode at this energy, fine while the motion is nearly linear.
        settings: Numerical settings.

    Raises:
        ConvergenceError: Newton did not converge from the guess; continue the family with
            :func:`nnm_family` (or pass a nearer ``guess``).
    """
    ctx = _Context.of(system, mode, settings or NnmSettings())
    E = _positive(energy, "energy")
    if guess is None:
        z = ctx.linear_guess(E)
    else:
        z = np.append((guess.q_turning - system.q_star) * np.sqrt(E / guess.energy),
                      guess.period / ctx.linear_period)
    return _build_orbit(ctx, _shoot(ctx, z, _energy_condition(ctx, E)))


def nnm_family(
    system: HeldMotorSystem,
    *,
    mode: int = 0,
    max_energy: float | None = None,
    points: int = 20,
    start_energy: float | None = None,
    settings: NnmSettings | None = None,
    energies: ArrayLike | None = None,
) -> NnmFamily:
    """Continue intrinsic mode i into its nonlinear normal mode, up to ``max_energy``.

    The family's orbits are at ``start_energy`` and at ``points - 1`` equally spaced energies
    ``max_energy * k / (points - 1)``, k = 1 .. points - 1 (or at the given ``energies``);
    the pseudo-arclength steps in between adapt to the curvature of the family (module
    docstring).

    Args:
        system: The held-motor system.
        mode: Intrinsic mode (0 = the first).
        max_energy: Last energy [J] above the rest configuration (required without
            ``energies``).
        points: Orbits in the family (>= 2), the start orbit included (unused with ``energies``).
        start_energy: Energy [J] of the first orbit, solved from the linear mode; default
            1e-6 max_energy.
        settings: Numerical settings.
        energies: The energies [J] of the orbits after the start orbit, strictly ascending,
            instead of equal steps (e.g. the nodes of an interpolation); ``max_energy`` is then
            their last (give it only if equal).

    Returns:
        The family, stopped at ``max_energy`` or earlier (see its ``stop_reason``).

    Raises:
        ParameterError: Bad energies, points or mode.
        ConfigurationError: The linear mode is degenerate (its continuation is not unique).
        ConvergenceError: Not even the first, nearly linear orbit converged.
    """
    started = time.perf_counter()
    s = settings or NnmSettings()
    ctx = _Context.of(system, mode, s)
    if energies is None:
        if max_energy is None:
            raise ParameterError("nnm_family needs max_energy (with points) or energies; got neither")
        E_max = _positive(max_energy, "max_energy")
        if int(points) != points or points < 2:
            raise ParameterError(f"points={points!r} must be an integer >= 2 (the start orbit and the last)")
        targets = E_max * np.arange(1, int(points)) / (int(points) - 1)
    else:
        targets = np.array([_positive(E, f"energies[{i}]")
                            for i, E in enumerate(np.atleast_1d(np.asarray(energies, float)))])
        if not len(targets) or np.any(np.diff(targets) <= 0):
            raise ParameterError(f"energies={targets.tolist()} must be a non-empty, strictly ascending "
                                 "sequence of energies [J]")
        E_max = float(targets[-1])
        if max_energy is not None and float(max_energy) != E_max:
            raise ParameterError(f"max_energy={max_energy!r} J differs from the last of energies "
                                 f"({E_max!r} J); give one of them")
    E0 = 1e-6 * E_max if start_energy is None else _positive(start_energy, "start_energy")
    if E0 >= targets[0]:
        raise ParameterError(
            f"start_energy={E0!r} J must be below the first requested energy {targets[0]:.6g} J; "
            "lower it or leave it at its default")
    point = _shoot(ctx, ctx.linear_guess(E0), _energy_condition(ctx, E0))
    orbits = [_build_orbit(ctx, point)]
    tangent = _tangent(point.jacobian, point.energy_gradient)
    det_prev = float(np.linalg.det(np.vstack([point.jacobian, tangent])))
    slope_prev = float(point.energy_gradient @ tangent)
    h, k, steps = s.max_step, 0, 0
    branches: list[tuple[float, float]] = []
    fold: float | None = None
    reason: StopReason = "step limit"
    message = f"{s.max_steps} continuation steps taken (NnmSettings.max_steps) before reaching {E_max:.6g} J"
    while steps < s.max_steps:
        steps += 1
        to_target = (targets[k] - point.energy) / slope_prev
        step = min(h, to_target)
        landing = to_target <= h
        z_pred = point.z + step * tangent
        condition = (_energy_condition(ctx, float(targets[k])) if landing
                     else _arclength_condition(tangent, z_pred))
        try:
            new = _shoot(ctx, z_pred, condition)
        except ConvergenceError as exc:
            h = 0.5 * step
            if h < s.min_step:
                reason = "no convergence"
                message = (f"the corrector failed with steps down to {s.min_step:g} after "
                           f"E = {point.energy:.6g} J: {exc}")
                break
            continue
        new_tangent = _tangent(new.jacobian, tangent)
        slope = float(new.energy_gradient @ new_tangent)
        det = float(np.linalg.det(np.vstack([new.jacobian, new_tangent])))
        if slope <= 0:
            fold = max(point.energy, new.energy)
            reason, message = "fold", (f"the energy turns back along the family near E = {fold:.6g} J "
                                       "(a fold: dE/ds changed sign); the family is not continued")
            break
        if np.sign(det) != np.sign(det_prev):
            branches.append((point.energy, new.energy))
        violation = _limit_violation(ctx, new.q_nodes, new.period(ctx), new.energy)
        orbit = _build_orbit(ctx, new) if landing and violation is None else None
        if orbit is not None:
            violation = _limit_violation(ctx, orbit.q, orbit.period, orbit.energy)
        if violation is not None:
            reason, message = violation
            point = new
            break
        if orbit is not None:
            orbits.append(orbit)
            k += 1
            if k == len(targets):
                reason, message = "energy reached", f"reached max_energy = {E_max:.6g} J"
                point = new
                break
        elif new.iterations <= 3:
            h = min(2.0 * h, s.max_step)
        elif new.iterations >= 6:
            h = max(0.5 * h, s.min_step)
        point, tangent, det_prev, slope_prev = new, new_tangent, det, slope
    return NnmFamily(
        system=system, mode=mode, eigenvalue=ctx.eigenvalue, shape=frozen(ctx.shape), settings=s,
        orbits=tuple(orbits), stop_reason=reason, stop_message=message, stop_energy=point.energy,
        branch_points=tuple(branches), fold_energy=fold, steps=steps,
        runtime=time.perf_counter() - started,
    )


# ------------------------------------------------------------------------------ internals
def _positive(value: float, name: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{name}={value!r} is not a number; expected a positive energy [J]") from exc
    if not np.isfinite(x) or x <= 0:
        raise ParameterError(f"{name}={value!r} must be a positive, finite energy [J]")
    return x


def _mode(system: HeldMotorSystem, mode: int) -> tuple[FloatArray, FloatArray]:
    lam, shapes = system.linear_modes()
    if int(mode) != mode or not 0 <= mode < len(lam):
        raise ParameterError(f"mode={mode!r} is out of range; '{system.name}' has modes 0..{len(lam) - 1}")
    return lam, shapes


@dataclass(frozen=True)
class _Context:
    """What every shooting step of one mode needs."""

    system: HeldMotorSystem
    mode: int
    eigenvalue: float
    shape: FloatArray
    settings: NnmSettings

    @classmethod
    def of(cls, system: HeldMotorSystem, mode: int, settings: NnmSettings) -> _Context:
        lam, shapes = _mode(system, mode)
        others = np.delete(lam, mode)
        if np.any(np.abs(others - lam[mode]) <= _DEGENERATE * lam[mode]):
            raise ConfigurationError(
                f"mode {mode} of '{system.name}' is degenerate (eigenvalues {lam.tolist()} 1/s^2): "
                "its continuation is not unique; make the joints' stiffnesses differ slightly")
        return cls(system, int(mode), float(lam[mode]), shapes[:, mode], settings)

    @property
    def omega(self) -> float:
        return float(np.sqrt(self.eigenvalue))

    @property
    def linear_period(self) -> float:
        return 2.0 * np.pi / self.omega

    def linear_guess(self, energy: float) -> FloatArray:
        """The unknowns z of the linear mode with this energy: q0 - q* = sqrt(2E / lambda) phi, T = T_lin."""
        return np.append(np.sqrt(2.0 * energy / self.eigenvalue) * self.shape, 1.0)

    def integrate(self, delta0: FloatArray, duration: float, columns: int, dense: bool) -> Any:
        """DOP853 from (q0 - q*, 0) with Phi's first ``columns`` identity columns."""
        n, s = self.system.n, self.settings
        scale = max(float(np.max(np.abs(delta0))), 1e-300)
        y0 = np.concatenate([delta0, np.zeros(n), np.eye(2 * n)[:, :columns].ravel()])
        ones = np.ones((n, columns))
        atol = s.rtol * np.concatenate([np.full(n, scale), np.full(n, scale * self.omega),
                                        ones.ravel(), (self.omega * ones).ravel()])
        sol = solve_ivp(self.system._variational_rhs(columns), (0.0, duration), y0, method="DOP853",
                        rtol=s.rtol, atol=atol, dense_output=dense)
        if sol.status != 0 or not np.all(np.isfinite(sol.y[:, -1])):
            raise ConvergenceError(
                f"the integration from q0 - q* = {delta0.tolist()} rad over {duration:.6g} s failed "
                f"({sol.message}); the orbit guess is too far from a periodic orbit")
        return sol


@dataclass(frozen=True)
class _Point:
    """A converged half-period shot."""

    z: FloatArray
    energy: float
    jacobian: FloatArray  # d q'(T/2) / dz, shape (n, n + 1)
    energy_gradient: FloatArray  # dE/dz, shape (n + 1,)
    delta_half: FloatArray  # q(T/2) - q*
    q_nodes: FloatArray  # q at the integrator's steps over the half period, (k, n)
    iterations: int

    def period(self, ctx: _Context) -> float:
        return float(self.z[-1] * ctx.linear_period)

    def amplitude(self, ctx: _Context) -> float:
        n = ctx.system.n
        return float(max(np.max(np.abs(self.z[:n])), np.max(np.abs(self.delta_half))))


Condition = Callable[[FloatArray], tuple[float, FloatArray]]


def _energy_condition(ctx: _Context, energy: float) -> Condition:
    system, n = ctx.system, ctx.system.n

    def condition(z: FloatArray) -> tuple[float, FloatArray]:
        q0 = system.q_star + z[:n]
        gradient = np.append(system.potential_gradient(q0) / energy, 0.0)
        return (system.potential(q0) - energy) / energy, gradient

    return condition


def _arclength_condition(tangent: FloatArray, z_pred: FloatArray) -> Condition:
    def condition(z: FloatArray) -> tuple[float, FloatArray]:
        return float(tangent @ (z - z_pred)), tangent

    return condition


def _shoot(ctx: _Context, z0: FloatArray, condition: Condition) -> _Point:
    """Newton on (q'(T/2) = 0, condition = 0) from z0; raises ConvergenceError."""
    system, s, n = ctx.system, ctx.settings, ctx.system.n
    z = np.array(z0, float)
    previous = np.inf
    for iteration in range(s.max_newton + 1):
        delta0, T = z[:n], z[n] * ctx.linear_period
        if T <= 0 or not np.all(np.isfinite(z)):
            raise ConvergenceError(f"Newton left the admissible region (T = {T:.6g} s)")
        sol = ctx.integrate(delta0, 0.5 * T, n, dense=False)
        end = sol.y[:, -1]
        q_half, v_half = system.q_star + end[:n], end[n : 2 * n]
        phi = end[2 * n :].reshape(2 * n, n)
        acc = system.acceleration(q_half, v_half)
        jac = np.column_stack([phi[n:], 0.5 * ctx.linear_period * acc])
        c, dc = condition(z)
        scale = ctx.omega * max(float(np.max(np.abs(delta0))), 1e-300)
        residual = max(float(np.max(np.abs(v_half))) / scale, abs(c))
        stalled = iteration >= 1 and residual <= _NOISE_FLOOR and residual > 0.5 * previous
        if residual <= s.newton_tol or stalled:
            q0 = system.q_star + delta0
            return _Point(z=z, energy=system.potential(q0), jacobian=jac,
                          energy_gradient=np.append(system.potential_gradient(q0), 0.0),
                          delta_half=end[:n].copy(), q_nodes=system.q_star + sol.y[:n].T,
                          iterations=iteration)
        if iteration == s.max_newton or (iteration >= 2 and residual > previous):
            break
        previous = residual
        try:
            dz = np.linalg.solve(np.vstack([jac, dc]), -np.append(v_half, c))
        except np.linalg.LinAlgError:
            break
        if not np.all(np.isfinite(dz)) or np.max(np.abs(dz)) > s.max_newton_step:
            break
        z = z + dz
    raise ConvergenceError(
        f"the shooting Newton did not converge (residual {residual:.3g} > newton_tol "
        f"{s.newton_tol:g} after {iteration} iterations, T = {T:.6g} s); start from a nearer "
        "orbit (brake_orbit(..., guess=...)) or continue the family with nnm_family")


def _tangent(jacobian: FloatArray, reference: FloatArray) -> FloatArray:
    """Unit null vector of the (n, n+1) Jacobian, oriented so that reference . t > 0."""
    rhs = np.zeros(len(reference))
    rhs[-1] = 1.0
    t = np.linalg.solve(np.vstack([jacobian, reference]), rhs)
    return t / np.linalg.norm(t)


def _limit_violation(ctx: _Context, q: FloatArray, period: float,
                     energy: float) -> tuple[StopReason, str] | None:
    system, r = ctx.system, ctx.settings.max_period_ratio
    ratio = period / ctx.linear_period
    if not 1.0 / r <= ratio <= r:
        return "period limit", (f"the period reached {ratio:.4g} x the linear period at E = {energy:.6g} J "
                                f"(NnmSettings.max_period_ratio = {r:g})")
    deflection = np.max(np.abs(q - system.theta_star), axis=0)
    over = (system.stiffness > 0) & (deflection > system.deflection_limit)
    if np.any(over):
        i = int(np.argmax(np.where(over, deflection / system.deflection_limit, 0.0)))
        return "deflection limit", (f"the spring deflection |q - theta*| of joint '{system.joint_names[i]}' "
                                    f"reached {deflection[i]:.4g} rad > deflection_limit "
                                    f"{system.deflection_limit[i]:.4g} rad at E = {energy:.6g} J")
    lower, upper = system.position_limits
    outside = (np.min(q, axis=0) < lower) | (np.max(q, axis=0) > upper)
    if np.any(outside):
        i = int(np.argmax(outside))
        return "joint range", (f"joint '{system.joint_names[i]}' left its range [{lower[i]:.4g}, "
                               f"{upper[i]:.4g}] rad at E = {energy:.6g} J")
    return None


def _cosine_series(sample: Callable[[FloatArray], FloatArray], period: float, tol: float) -> FloatArray:
    """Coefficients c_k of q(t) = sum_k c_k cos(2 pi k t / T) from uniform samples, (H + 1, n).

    The sample count doubles (64 .. 2^14) until the upper half of the harmonics is below
    ``tol`` times the largest non-constant one; trailing negligible harmonics are dropped.
    """
    count = 64
    while True:
        q = sample(np.arange(count) * period / count)
        c = np.fft.rfft(q, axis=0).real * (2.0 / count)
        c[0] *= 0.5
        c = c[: count // 2]  # the Nyquist term is aliased
        size = max(float(np.max(np.abs(c[1:]))), 1e-300)
        if np.max(np.abs(c[count // 4 :])) <= tol * size or count >= 2**14:
            break
        count *= 2
    keep = np.flatnonzero(np.max(np.abs(c), axis=1) > tol * size)
    return c[: max(int(keep[-1]) + 1, 2)]


def _build_orbit(ctx: _Context, point: _Point) -> NnmOrbit:
    """Integrate the converged orbit over a full period with the variational equations."""
    system, s, n = ctx.system, ctx.settings, ctx.system.n
    delta0, T = point.z[:n], point.period(ctx)
    sol = ctx.integrate(delta0, T, 2 * n, dense=True)
    end = sol.y[:, -1]
    t = np.linspace(0.0, T, s.samples + 1)
    y = sol.sol(t)
    y[:, -1] = end
    dq_s = y[n : 2 * n].T
    q_s = system.q_star + y[:n].T
    span_q = max(float(np.max(np.abs(y[:n]))), 1e-300)
    span_v = max(float(np.max(np.abs(dq_s))), 1e-300)
    closure = max(float(np.max(np.abs(end[:n] - delta0))) / span_q,
                  float(np.max(np.abs(end[n : 2 * n]))) / span_v)
    energies = np.array([system.energy(q, v) for q, v in zip(q_s, dq_s, strict=True)])
    monodromy = end[2 * n :].reshape(2 * n, 2 * n)
    mu = np.linalg.eigvals(monodromy)
    trivial = np.argsort(np.abs(mu - 1.0))[:2]
    rest = np.delete(mu, trivial)
    rest = rest[np.lexsort((np.abs(rest), np.angle(rest)))]
    multipliers = np.concatenate([mu[trivial], rest])
    multipliers.setflags(write=False)
    fourier = _cosine_series(lambda tt: sol.sol(tt)[:n].T, T, s.fourier_tol)
    fourier[0] += system.q_star
    return NnmOrbit(
        mode=ctx.mode, energy=point.energy, period=T, q_turning=frozen(system.q_star + delta0),
        q_star=frozen(system.q_star), t=frozen(t), q=frozen(q_s), dq=frozen(dq_s),
        monodromy=frozen(monodromy), multipliers=multipliers,
        stable=bool(np.all(np.abs(rest) <= 1.0 + s.stability_tol)),
        closure_error=closure, energy_error=float(np.max(np.abs(energies - point.energy)) / point.energy),
        fourier=frozen(fourier), iterations=point.iterations,
    )
