r"""The flexible-joint plant (paper eq. 13-15) and its fixed-step integrator.

State x = (q, dq, theta, dtheta) in R^{4n}. Link accelerations come from Pinocchio's
ABA with the spring torque as joint torque; the motors are a state of their own.

Only the ABA is nonlinear: with a = ABA(q, dq, tau) the derivative is affine,

.. math::

    \dot x = F x + G \tau_m + E a, \qquad \tau = L x = K(\theta - q) + D(\dot\theta - \dot q),

so every RK4 stage argument (q, dq, tau) of a step, and the step's result, is an affine
function of the step's start state, its motor torques and the link accelerations of the
earlier stages. :class:`AffineRK4` precomputes these maps; a step is then one matrix-vector
product and one ABA call per stage (:meth:`FlexibleJointPlant.rk4_step` is the plain form).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .._validation import FloatArray
from ..errors import DivergenceError
from .model import SeaRobot

#: A state entry larger than this (rad or rad/s) is treated as divergence.
DIVERGENCE_BOUND = 1e6


class FlexibleJointPlant:
    """Reduced flexible-joint model of one robot.

    Args:
        robot: The SEA robot.
    """

    def __init__(self, robot: SeaRobot) -> None:
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        self.n = robot.n
        self.K = np.array(robot.params.stiffness)
        self.D = np.array(robot.params.damping)
        self.B = np.array(robot.params.motor_inertia)
        self._steps: dict[float, AffineRK4] = {}

    def derivative(self, x: FloatArray, tau_m: FloatArray) -> FloatArray:
        """dx/dt for state x (4n,) under motor torque tau_m (n,)."""
        n = self.n
        q, dq, th, dth = x[:n], x[n : 2 * n], x[2 * n : 3 * n], x[3 * n :]
        tau = self.K * (th - q) + self.D * (dth - dq)
        ddq = pin.aba(self.model, self.data, q, dq, tau)
        return np.concatenate((dq, ddq, dth, (tau_m - tau) / self.B))

    def rk4_step(self, x: FloatArray, tau_m: FloatArray, h: float) -> FloatArray:
        """One classical Runge-Kutta step of length h [s] with tau_m held."""
        k1 = self.derivative(x, tau_m)
        k2 = self.derivative(x + 0.5 * h * k1, tau_m)
        k3 = self.derivative(x + 0.5 * h * k2, tau_m)
        k4 = self.derivative(x + h * k3, tau_m)
        return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    def advance(self, x: FloatArray, tau_m: FloatArray, dt: float, substeps: int, t: float) -> FloatArray:
        """Integrate over one sample period dt with ``substeps`` RK4 steps; check divergence.

        Raises:
            DivergenceError: If the new state is non-finite or exceeds :data:`DIVERGENCE_BOUND`.
        """
        return self.advance_stages(x, np.broadcast_to(tau_m, (2 * substeps + 1, self.n)), dt, substeps, t)

    def advance_stages(
        self, x: FloatArray, tau_stages: FloatArray, dt: float, substeps: int, t: float
    ) -> FloatArray:
        """Like :meth:`advance` with a motor torque that varies within the sample period.

        ``tau_stages`` (2 substeps + 1, n) holds tau_m at the RK4 stage times t + j dt / (2
        substeps); substep s uses rows 2s, 2s+1 (twice) and 2s+2.
        """
        h = dt / substeps
        step = self._steps.get(h)
        if step is None:
            step = self._steps[h] = AffineRK4(self, h)
        for s in range(substeps):
            x = step(x, tau_stages[2 * s : 2 * s + 3])
        # one dot product screens for NaN, inf and entries beyond the bound at once
        if not x.dot(x) < DIVERGENCE_BOUND * DIVERGENCE_BOUND:
            check_state(x, t + dt, self.n)
        return x

    def simulate_passive(
        self,
        x0: FloatArray,
        duration: float,
        dt: float,
        substeps: int = 1,
        tau_m: FloatArray | None = None,
    ) -> tuple[FloatArray, FloatArray]:
        """Run from x0 with a constant motor torque tau_m [Nm] (default 0: free motors).

        Returns:
            ``(t, x)`` with shapes (T,) and (T, 4n).
        """
        steps = int(round(duration / dt))
        xs = np.empty((steps + 1, 4 * self.n))
        xs[0] = x0
        held = np.zeros(self.n) if tau_m is None else np.array(tau_m, dtype=float)
        x = np.array(x0, dtype=float)
        for k in range(steps):
            x = self.advance(x, held, dt, substeps, k * dt)
            xs[k + 1] = x
        return np.arange(steps + 1) * dt, xs

    def energy(self, x: FloatArray) -> float:
        """Total energy [J] of state x (SPEC §1)."""
        n = self.n
        return self.robot.total_energy(x[:n], x[n : 2 * n], x[2 * n : 3 * n], x[3 * n :])


def check_state(x: FloatArray, t: float, n: int) -> None:
    """Raise :class:`DivergenceError` if x is non-finite or blown up."""
    if np.all(np.isfinite(x)) and float(np.max(np.abs(x))) < DIVERGENCE_BOUND:
        return
    what = "non-finite" if not np.all(np.isfinite(x)) else f"larger than {DIVERGENCE_BOUND:g}"
    raise DivergenceError(
        f"simulation diverged at t={t:.6g} s: state {what} (q={x[:n].tolist()}, "
        f"dq={x[n : 2 * n].tolist()}, theta={x[2 * n : 3 * n].tolist()}, dtheta={x[3 * n :].tolist()}). "
        "Reduce the time step (more substeps or a higher rate), |xi| or the amplitude, or "
        "raise the motor gains.",
        time=t,
        state=np.array(x),
    )


class AffineRK4:
    r"""One RK4 step of a plant, of fixed length h, through precomputed affine maps.

    A step works on the vector s = (x, u_1, u_2, u_3, a_1, a_2, a_3, a_4): the start state x
    (4n), the motor torques at the step's start, middle and end (n each) and the link
    accelerations a_j = ABA(q_j, dq_j, tau_j) of the four stages (n each). With the affine
    derivative k = F y + G u + E a (module docstring), the RK4 formulas

    .. math::

        y_1 = x,\quad y_2 = x + \tfrac h2 k_1,\quad y_3 = x + \tfrac h2 k_2,\quad
        y_4 = x + h k_3,\qquad x' = x + \tfrac h6 (k_1 + 2k_2 + 2k_3 + k_4),

    with k_j = F y_j + G u + E a_j (u_1 for k_1, u_2 for k_2 and k_3, u_3 for k_4), make
    y_j and x' matrices over s. Stage j's ABA arguments (q_j, dq_j, L y_j) then come from the
    first 7n + (j - 1) n entries of s, which are known when it runs. The result equals
    :meth:`FlexibleJointPlant.rk4_step`'s (with the torque varying) up to rounding.

    Args:
        plant: The plant (its model, K, D, B).
        h: Step [s].
    """

    def __init__(self, plant: FlexibleJointPlant, h: float) -> None:
        n = plant.n
        self.model, self.data = plant.model, plant.data
        size = 11 * n
        rows = np.eye(size)
        X = rows[: 4 * n]
        U = [rows[(4 + i) * n : (5 + i) * n] for i in range(3)]
        A = [rows[(7 + j) * n : (8 + j) * n] for j in range(4)]
        eye, zero = np.eye(n), np.zeros((n, n))
        K, D = np.diag(plant.K), np.diag(plant.D)
        L = np.hstack((-K, -D, K, D))  # spring torque tau = L x
        # dq/dt = a, dtheta/dt = dtheta, B ddtheta = tau_m - L x
        F = np.vstack((np.block([[zero, eye, zero, zero], [zero, zero, zero, zero],
                                 [zero, zero, zero, eye]]), -L / plant.B[:, None]))
        G = np.vstack((zero, zero, zero, np.diag(1.0 / plant.B)))
        E = np.vstack((zero, eye, zero, zero))

        def rate(y: FloatArray, u: FloatArray, a: FloatArray) -> FloatArray:
            return F @ y + G @ u + E @ a

        Y1 = X
        K1 = rate(Y1, U[0], A[0])
        Y2 = X + 0.5 * h * K1
        K2 = rate(Y2, U[1], A[1])
        Y3 = X + 0.5 * h * K2
        K3 = rate(Y3, U[1], A[2])
        Y4 = X + h * K3
        K4 = rate(Y4, U[2], A[3])
        #: (q, dq, tau) of stage j = 0..3 is stages[j] @ s[: 7n + j n], (3n, 7n + j n).
        self.stages = [
            np.vstack((Y[: 2 * n], L @ Y))[:, : (7 + j) * n] for j, Y in enumerate((Y1, Y2, Y3, Y4))
        ]
        #: The step's result x' = out @ s, (4n, 11n).
        self.out = X + (h / 6.0) * (K1 + 2.0 * K2 + 2.0 * K3 + K4)
        self.s = np.zeros(size)
        self._x, self._u = self.s[: 4 * n], self.s[4 * n : 7 * n].reshape(3, n)
        self._known = [self.s[: (7 + j) * n] for j in range(4)]
        self._a = [self.s[(7 + j) * n : (8 + j) * n] for j in range(4)]
        self._z = np.empty(3 * n)
        self._zq, self._zv, self._zt = self._z[:n], self._z[n : 2 * n], self._z[2 * n :]

    def __call__(self, x: FloatArray, tau_m: FloatArray) -> FloatArray:
        """The state after one step from x with motor torques tau_m (3, n) at its start, middle, end."""
        self._x[:] = x
        self._u[:] = tau_m
        z = self._z
        for W, known, a in zip(self.stages, self._known, self._a, strict=True):
            np.dot(W, known, out=z)
            a[:] = pin.aba(self.model, self.data, self._zq, self._zv, self._zt)
        return self.out.dot(self.s)
