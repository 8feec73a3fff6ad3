r"""Motor filter (paper eq. 17-18, SPEC §4): desired link motion -> motor trajectory.

With delta = theta_d - q_d the filter reads

.. math::

    D\dot\delta + K\delta = \tau_d, \qquad
    \tau_d = M(q_d)\ddot q_d + n(q_d, \dot q_d)
            = -D_d\dot q_d - K_d(q_d - q^*) + n(q_d, \dot q_d),

so the spring transmits exactly the desired joint torque and the Coriolis,
centrifugal and gravity forces of the links are cancelled. Joints with D_i > 0
carry delta_i as a state; joints with D_i = 0 are algebraic (delta_i = tau_d,i/K_i).

The methods work on one sample, arrays (n,), or on stacks of samples, arrays (..., n).
"""

from __future__ import annotations

from functools import cached_property

import numpy as np
import pinocchio as pin

from .._validation import FloatArray
from ..dynamics.model import SeaRobot


class MotorFilter:
    """The motor filter of one robot.

    Args:
        robot: The SEA robot (its K and D are used).
    """

    def __init__(self, robot: SeaRobot) -> None:
        self.robot = robot
        self.K = robot.params.stiffness
        self.D = robot.params.damping
        #: Joints whose filter is a differential equation (D_i > 0).
        self.dynamic = self.D > 0
        self.K_dyn = self.K[self.dynamic]
        self.D_dyn = self.D[self.dynamic]

    @property
    def rate(self) -> float:
        """Fastest filter pole max K_i/D_i [1/s] (0 if every joint is algebraic)."""
        return float(np.max(self.K_dyn / self.D_dyn)) if self.dynamic.any() else 0.0

    @cached_property
    def _pool(self) -> pin.ModelPool:
        """One model/data pair for Pinocchio's batched RNEA (used with one thread)."""
        return pin.ModelPool(self.robot.model, 1)

    def torque(self, q: FloatArray, dq: FloatArray, ddq: FloatArray) -> FloatArray:
        """Desired joint torque tau_d = RNEA(q_d, dq_d, ddq_d) [Nm] (eq. 18)."""
        if np.ndim(q) == 1:
            return np.array(pin.rnea(self.robot.model, self.robot.data, q, dq, ddq))
        shape = np.shape(q)
        n = shape[-1]
        Q, V, A = (np.reshape(x, (-1, n)) for x in (q, dq, ddq))
        tau = np.empty(Q.shape)
        # Pinocchio takes one sample per column; the transposes are (n, N) views
        pin.rneaInParallel(1, self._pool, Q.T, V.T, A.T, tau.T)
        return tau.reshape(shape)

    def torque_rate(
        self, q: FloatArray, dq: FloatArray, ddq: FloatArray, dddq: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """tau_d and d tau_d/dt = dtau/dq dq + dtau/dv ddq + M dddq [Nm, Nm/s] (SPEC §4)."""
        model, data = self.robot.model, self.robot.data
        shape = np.shape(q)
        n = shape[-1]
        Q, V, A, J = (np.reshape(x, (-1, n)) for x in (q, dq, ddq, dddq))
        dtau_dq = np.empty((len(Q), n, n))
        dtau_dv = np.empty_like(dtau_dq)
        M = np.empty_like(dtau_dq)
        for k in range(len(Q)):
            # the returned matrices are views of `data`: copy them before the next call
            dtau_dq[k], dtau_dv[k], M[k] = pin.computeRNEADerivatives(model, data, Q[k], V[k], A[k])
        M = np.triu(M) + np.triu(M, 1).swapaxes(1, 2)  # only M's upper triangle is filled in
        dtau = (
            np.einsum("kij,kj->ki", dtau_dq, V)
            + np.einsum("kij,kj->ki", dtau_dv, A)
            + np.einsum("kij,kj->ki", M, J)
        )
        return self.torque(q, dq, ddq), dtau.reshape(shape)

    def delta_rate(self, delta_dyn: FloatArray, tau: FloatArray) -> FloatArray:
        """D delta/dt = D^-1 (tau_d - K delta) for the joints with D > 0."""
        return (tau[..., self.dynamic] - self.K_dyn * delta_dyn) / self.D_dyn

    def initial_delta(self, tau: FloatArray) -> FloatArray:
        """Quasi-static start delta(0) = K^-1 tau_d(0) for the dynamic joints."""
        return tau[..., self.dynamic] / self.K_dyn

    def rk4_step(self, delta_dyn: FloatArray, tau_stages: FloatArray, h: float) -> FloatArray:
        """One RK4 step of length h [s] of the dynamic joints' filter.

        Args:
            delta_dyn: Filter state at the step's start, (..., n_dyn).
            tau_stages: tau_d at the four RK4 stages (t, the two at t + h/2, t + h), (..., 4, n).
            h: Step [s].

        Returns:
            The state after the step, (..., n_dyn).
        """
        d1 = self.delta_rate(delta_dyn, tau_stages[..., 0, :])
        d2 = self.delta_rate(delta_dyn + 0.5 * h * d1, tau_stages[..., 1, :])
        d3 = self.delta_rate(delta_dyn + 0.5 * h * d2, tau_stages[..., 2, :])
        d4 = self.delta_rate(delta_dyn + h * d3, tau_stages[..., 3, :])
        return delta_dyn + (h / 6.0) * (d1 + 2.0 * d2 + 2.0 * d3 + d4)

    def integrate(self, delta0_dyn: FloatArray, tau_stages: FloatArray, h: float) -> FloatArray:
        r"""Filter state after each of a sequence of RK4 steps, all at once.

        The filter is linear, so one RK4 step is affine in the state,
        :math:`\delta_{s+1} = R\,\delta_s + g_s` per joint, with the amplification
        R = :meth:`rk4_step` (delta = 1, tau = 0) (the Taylor polynomial of exp(-h K/D) to fourth
        order) and the forcing :math:`g_s` = :meth:`rk4_step` (delta = 0, tau_s). The
        recurrence is solved by a parallel prefix scan: after the pass with offset o, entry s
        holds the sum over the last 2o forcing terms, :math:`\sum_{i} R^{s-i} g_i`, so
        ceil(log2 N) vectorised passes cover all N steps.

        Args:
            delta0_dyn: State before the first step, (n_dyn,).
            tau_stages: tau_d at the RK4 stages of every step, (N, 4, n).
            h: Step [s].

        Returns:
            The state after each step, (N, n_dyn).
        """
        n_dyn = len(self.K_dyn)
        R = self.rk4_step(np.ones(n_dyn), np.zeros((4, len(self.K))), h)
        y = self.rk4_step(np.zeros(n_dyn), tau_stages, h)
        y[:1] += R * delta0_dyn
        power, offset = R, 1
        while offset < len(y):
            y[offset:] = y[offset:] + power * y[:-offset]
            power, offset = power * power, 2 * offset
        return y

    def motor_trajectory(
        self,
        q: FloatArray,
        dq: FloatArray,
        ddq: FloatArray,
        delta_dyn: FloatArray,
        tau: FloatArray,
        dtau: FloatArray,
        ddtau: FloatArray | None,
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """theta_d, dtheta_d, ddtheta_d from the filter state and the desired torque.

        ``ddtau`` (second derivative of tau_d) is only used by joints with D = 0.
        """
        delta = np.empty(np.shape(q))
        ddelta = np.empty_like(delta)
        dddelta = np.empty_like(delta)
        dyn = self.dynamic
        delta[..., dyn] = delta_dyn
        ddelta[..., dyn] = (tau[..., dyn] - self.K_dyn * delta_dyn) / self.D_dyn
        dddelta[..., dyn] = (dtau[..., dyn] - self.K_dyn * ddelta[..., dyn]) / self.D_dyn
        alg = ~dyn
        if alg.any():
            assert ddtau is not None
            delta[..., alg] = tau[..., alg] / self.K[alg]
            ddelta[..., alg] = dtau[..., alg] / self.K[alg]
            dddelta[..., alg] = ddtau[..., alg] / self.K[alg]
        return q + delta, dq + ddelta, ddq + dddelta
