r"""Motor filter (paper eq. 17-18, SPEC §4): desired link motion -> motor trajectory.

With delta = theta_d - q_d the filter reads

.. math::

    D\dot\delta + K\delta = \tau_d, \qquad
    \tau_d = M(q_d)\ddot q_d + n(q_d, \dot q_d)
            = -D_d\dot q_d - K_d(q_d - q^*) + n(q_d, \dot q_d),

so the spring transmits exactly the desired joint torque and the Coriolis,
centrifugal and gravity forces of the links are cancelled. Joints with D_i > 0
carry delta_i as a state; joints with D_i = 0 are algebraic (delta_i = tau_d,i/K_i).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ._validation import FloatArray
from .model import SeaRobot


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

    def torque(self, q: FloatArray, dq: FloatArray, ddq: FloatArray) -> FloatArray:
        """Desired joint torque tau_d = RNEA(q_d, dq_d, ddq_d) [Nm] (eq. 18)."""
        return np.array(pin.rnea(self.robot.model, self.robot.data, q, dq, ddq))

    def torque_rate(
        self, q: FloatArray, dq: FloatArray, ddq: FloatArray, dddq: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """tau_d and d tau_d/dt = dtau/dq dq + dtau/dv ddq + M dddq [Nm, Nm/s] (SPEC §4)."""
        model, data = self.robot.model, self.robot.data
        dtau_dq, dtau_dv, M = pin.computeRNEADerivatives(model, data, q, dq, ddq)
        M = np.triu(M) + np.triu(M, 1).T
        tau = np.array(pin.rnea(model, data, q, dq, ddq))
        return tau, dtau_dq @ dq + dtau_dv @ ddq + M @ dddq

    def delta_rate(self, delta_dyn: FloatArray, tau: FloatArray) -> FloatArray:
        """D delta/dt = D^-1 (tau_d - K delta) for the joints with D > 0."""
        return (tau[self.dynamic] - self.K_dyn * delta_dyn) / self.D_dyn

    def initial_delta(self, tau: FloatArray) -> FloatArray:
        """Quasi-static start delta(0) = K^-1 tau_d(0) for the dynamic joints."""
        return tau[self.dynamic] / self.K_dyn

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
        n = q.shape[0]
        delta = np.empty(n)
        ddelta = np.empty(n)
        dddelta = np.empty(n)
        dyn = self.dynamic
        delta[dyn] = delta_dyn
        ddelta[dyn] = (tau[dyn] - self.K_dyn * delta_dyn) / self.D_dyn
        dddelta[dyn] = (dtau[dyn] - self.K_dyn * ddelta[dyn]) / self.D_dyn
        alg = ~dyn
        if alg.any():
            assert ddtau is not None
            delta[alg] = tau[alg] / self.K[alg]
            ddelta[alg] = dtau[alg] / self.K[alg]
            dddelta[alg] = ddtau[alg] / self.K[alg]
        return q + delta, dq + ddelta, ddq + dddelta
