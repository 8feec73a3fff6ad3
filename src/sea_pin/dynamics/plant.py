r"""The flexible-joint plant (paper eq. 13-15) and its fixed-step integrator.

State x = (q, dq, theta, dtheta) in R^{4n} (a batch of systems stacks states on a leading
axis, joints last). The equations, each written once:

.. math::

    \tau = K(\theta - q) + D(\dot\theta - \dot q) \quad (15), \qquad
    \ddot q = \mathrm{ABA}(q, \dot q, \tau) = M(q)^{-1}(\tau - c(q,\dot q) - g(q)) \quad (13),
    \qquad \ddot\theta = B^{-1}(\tau_m - \tau) \quad (14).

Only the ABA is nonlinear: with a = ABA(q, dq, tau) the derivative is affine in the state,
the motor torque and a, so every RK4 stage argument (q, dq, tau) of a step, and the step's
result, is an affine function of the step's start state, its motor torques and the link
accelerations of the earlier stages. :class:`AffineRK4` builds these maps by running
:func:`~sea_pin.dynamics.rk4.rk4_step` on coefficient matrices with the same equation functions
(:func:`spring_torque`, :func:`motor_acceleration`); a step is then one matrix-vector product
and one ABA call per stage. :class:`FlexibleJointPlant` evaluates the same equations on
plain states, for one system.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin

from .._validation import FloatArray
from ..errors import DivergenceError
from .model import SeaRobot
from .rk4 import rk4_step

#: A state entry whose magnitude reaches this (rad or rad/s), or a non-finite one, is divergence.
DIVERGENCE_BOUND = 1e6

#: ABA over a batch: (q, dq, tau), each (B, n) -> ddq (B, n).
AbaFunction = Callable[[FloatArray, FloatArray, FloatArray], FloatArray]


def spring_torque(
    q: FloatArray, dq: FloatArray, theta: FloatArray, dtheta: FloatArray, K: FloatArray, D: FloatArray
) -> FloatArray:
    """Joint torque the springs transmit, tau = K (theta - q) + D (dtheta - dq) [Nm] (eq. 15)."""
    return K * (theta - q) + D * (dtheta - dq)


def motor_acceleration(tau_m: FloatArray, tau: FloatArray, B: FloatArray) -> FloatArray:
    """Motor acceleration ddtheta = B^-1 (tau_m - tau) [rad/s^2] (eq. 14)."""
    return (tau_m - tau) / B


def split_state(x: FloatArray, n: int) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Views (q, dq, theta, dtheta) of states x (..., 4n)."""
    return x[..., :n], x[..., n : 2 * n], x[..., 2 * n : 3 * n], x[..., 3 * n :]


def diverged(x: FloatArray) -> np.ndarray:
    """Per system of x (B, 4n): whether some |entry| >= DIVERGENCE_BOUND or is non-finite.

    One dot product per system screens for all three at once (NaN fails the comparison);
    the exact rule is applied only to the flagged systems, so the answer is exactly "some
    entry at or beyond the bound, or non-finite", whatever the batch.
    """
    if len(x) == 1:  # one system: a plain dot product screens it
        flat = x[0]
        if flat.dot(flat) < DIVERGENCE_BOUND * DIVERGENCE_BOUND:
            return np.zeros(1, dtype=bool)
    flagged = ~(np.einsum("bi,bi->b", x, x) < DIVERGENCE_BOUND * DIVERGENCE_BOUND)
    if flagged.any():
        rows = x[flagged]
        flagged[flagged] = ~np.all(np.abs(rows) < DIVERGENCE_BOUND, axis=1)
    return flagged


def divergence_error(x: FloatArray, t: float, n: int) -> DivergenceError:
    """The error of a plant whose state x (4n,) diverged at time t [s]."""
    q, dq, th, dth = split_state(np.asarray(x), n)
    what = "non-finite" if not np.all(np.isfinite(x)) else f"larger than {DIVERGENCE_BOUND:g}"
    return DivergenceError(
        f"simulation diverged at t={t:.6g} s: state {what} (q={q.tolist()}, dq={dq.tolist()}, "
        f"theta={th.tolist()}, dtheta={dth.tolist()}). Reduce the time step (more substeps or a "
        "higher rate), |xi| or the amplitude, or raise the motor gains.",
        time=t,
        state=np.array(x),
    )


class FlexibleJointPlant:
    """The reduced flexible-joint model of one robot, evaluated on plain states (4n,).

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

    def derivative(self, x: FloatArray, tau_m: FloatArray) -> FloatArray:
        """dx/dt for state x (4n,) under motor torque tau_m (n,) (eq. 13-15)."""
        q, dq, th, dth = split_state(x, self.n)
        tau = spring_torque(q, dq, th, dth, self.K, self.D)
        ddq = pin.aba(self.model, self.data, q, dq, tau)
        return np.concatenate((dq, ddq, dth, motor_acceleration(tau_m, tau, self.B)))

    def rk4_step(self, x: FloatArray, tau_m: FloatArray, h: float) -> FloatArray:
        """One RK4 step of length h [s] with tau_m held (the plain form of :class:`AffineRK4`)."""
        return rk4_step(x, h, lambda j, y: self.derivative(y, tau_m))

    def energy(self, x: FloatArray) -> float:
        """Total energy [J] of state x (SPEC §1)."""
        return self.robot.total_energy(*split_state(x, self.n))


class AffineRK4:
    r"""RK4 steps of fixed length h of a batch of plants, through precomputed affine maps.

    A step works, per system, on the vector s = (x, u_1, u_2, u_3, a_1, a_2, a_3, a_4): the
    start state x (4n), the motor torques at the step's start, middle and end (n each) and
    the link accelerations a_j = ABA(q_j, dq_j, tau_j) of the four stages (n each). The
    derivative k = (dq, a, dtheta, B^-1 (u - tau)) is linear in the coefficients of s, so
    :func:`~sea_pin.dynamics.rk4.rk4_step` applied to the coefficient matrix of x gives the
    coefficient matrices of the stage states y_j and of the result x'; stage j's ABA
    arguments (q_j, dq_j, tau_j) then come from the first 7n + j n entries of s, which are
    known when it runs. The result equals :meth:`FlexibleJointPlant.rk4_step` (with the
    torque varying over the step) up to rounding.

    Every system gets its own maps (its K, D, B) and they are applied with one stacked
    matrix product per stage; a batch of one uses the plain 2-D product, which numpy
    evaluates with the same BLAS kernel, so a system's bits do not depend on its batch.

    Args:
        K, D, B: Stiffness [Nm/rad], damping [Nms/rad], motor inertia [kg m^2], (systems, n).
        h: Step [s].
        aba: The link accelerations of a batch (:data:`AbaFunction`; 1-D arrays for a batch
            of one).
    """

    def __init__(self, K: FloatArray, D: FloatArray, B: FloatArray, h: float, aba: AbaFunction) -> None:
        nb, n = np.shape(K)
        self.n, self.nb, self.h, self.aba = n, nb, float(h), aba
        size = 11 * n
        basis = np.eye(size)
        u_rows = [basis[(4 + i) * n : (5 + i) * n] for i in range(3)]
        a_rows = [basis[(7 + j) * n : (8 + j) * n] for j in range(4)]
        u_of_stage = (0, 1, 1, 2)  # torque at the step's start, middle (twice) and end
        Kc, Dc, Bc = (np.asarray(v, float)[:, :, None] for v in (K, D, B))
        stage_rows: list[FloatArray] = []

        def rate(j: int, Y: FloatArray) -> FloatArray:
            q, dq, th, dth = Y[:, :n], Y[:, n : 2 * n], Y[:, 2 * n : 3 * n], Y[:, 3 * n :]
            tau = spring_torque(q, dq, th, dth, Kc, Dc)
            stage_rows.append(np.concatenate((q, dq, tau, dth), axis=1)[:, :, : (7 + j) * n])
            u = u_rows[u_of_stage[j]]
            return np.concatenate(
                (dq, np.broadcast_to(a_rows[j], dq.shape), dth, motor_acceleration(u, tau, Bc)), axis=1
            )

        X = np.broadcast_to(basis[: 4 * n], (nb, 4 * n, size))
        out = rk4_step(X, self.h, rate)
        #: (q, dq, tau, dtheta) of stage j is stages[j] @ s[: 7n + j n]; (systems, 4n, 7n + j n).
        self.stages = [np.ascontiguousarray(W) for W in stage_rows]
        #: The step's result x' = out @ s, (systems, 4n, 11n).
        self.out = np.ascontiguousarray(out)
        self.s = np.zeros((nb, size))
        self._next = np.empty((nb, 4 * n))
        #: The last :meth:`advance`'s stage record (see there), (steps, 4, systems, 5n).
        self.record = np.zeros((0, 4, nb, 5 * n))
        if nb == 1:
            s1 = self.s[0]
            self._x1, self._u1 = s1[: 4 * n], s1[4 * n : 7 * n].reshape(3, n)
            self._W1 = [W[0] for W in self.stages]
            self._out1 = self.out[0]
            self._known1 = [s1[: (7 + j) * n] for j in range(4)]
            self._a1 = [s1[(7 + j) * n : (8 + j) * n] for j in range(4)]
            self._views: list[list[tuple[FloatArray, ...]]] = []

    def _record(self, steps: int) -> None:
        """Allocate the stage record for ``steps`` steps (and, for one system, its views)."""
        n = self.n
        self.record = np.zeros((steps, 4, self.nb, 5 * n))
        if self.nb == 1:
            self._views = [
                [
                    (W, known, a, z[: 4 * n], z[:n], z[n : 2 * n], z[2 * n : 3 * n])
                    for W, known, a, z in zip(
                        self._W1, self._known1, self._a1, self.record[j, :, 0], strict=True
                    )
                ]
                for j in range(steps)
            ]
            self._acc0 = self.record[0, 0, 0, 4 * n :]

    def __call__(self, x: FloatArray, u: FloatArray) -> FloatArray:
        """States after one step from x (systems, 4n) with motor torques u (systems, 3, n).

        u holds the torque at the step's start, middle and end.
        """
        return self.advance(x, u, 1).copy()

    def advance(self, x: FloatArray, U: FloatArray, steps: int, record: bool = True) -> FloatArray:
        """States after ``steps`` steps from x (systems, 4n).

        Every stage's (q, dq, tau, dtheta) goes to :attr:`record`, (steps, 4, systems, 5n), and
        the link acceleration ABA at the start state to the last n entries of the first stage
        of the first step: the integrands of the energy accounting.

        Args:
            x: Start states.
            U: Motor torques at the 2 steps + 1 stage times, (systems, 2 steps + 1, n); step s
                uses rows 2s, 2s+1 (twice) and 2s+2.
            steps: Number of steps.
            record: Fill :attr:`record` (a batch of one always does: it costs nothing there).

        Returns:
            The states after the steps, (systems, 4n): a buffer that the next call overwrites.
        """
        n, s = self.n, self.s
        if len(self.record) != steps:
            self._record(steps)
        if self.nb == 1:
            x1, u1, nxt, out1 = self._x1, self._u1, self._next[0], self._out1
            x1[:] = x[0]
            aba, s0 = self.aba, s[0]
            for j, views in enumerate(self._views):
                u1[:] = U[0, 2 * j : 2 * j + 3]
                for W, known, a, z, zq, zv, zt in views:
                    np.dot(W, known, out=z)
                    a[:] = aba(zq, zv, zt)
                if j == 0:
                    self._acc0[:] = self._a1[0]
                np.dot(out1, s0, out=nxt)
                x1[:] = nxt
            return self._next
        rec = self.record
        s[:, : 4 * n] = x
        for j in range(steps):
            s[:, 4 * n : 7 * n] = U[:, 2 * j : 2 * j + 3].reshape(self.nb, 3 * n)
            for i, W in enumerate(self.stages):
                z = np.matmul(W, s[:, : (7 + i) * n, None])[:, :, 0]
                s[:, (7 + i) * n : (8 + i) * n] = self.aba(z[:, :n], z[:, n : 2 * n], z[:, 2 * n : 3 * n])
                if record:
                    rec[j, i, :, : 4 * n] = z
            if j == 0 and record:
                rec[0, 0, :, 4 * n :] = s[:, 7 * n : 8 * n]
            np.matmul(self.out, s[:, :, None], out=self._next[:, :, None])
            s[:, : 4 * n] = self._next
        return self._next
