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

from .._jit import sparse_apply
from .._validation import FloatArray
from ..errors import DivergenceError
from .model import SeaRobot
from .rk4 import rk4_step

#: A state entry whose magnitude reaches this (rad or rad/s), or a non-finite one, is divergence.
DIVERGENCE_BOUND = 1e6

#: ABA over a batch into a buffer: (q, dq, tau, out), each (B, n) (1-D for a batch of one).
AbaInto = Callable[[FloatArray, FloatArray, FloatArray, FloatArray], None]

#: Entries per joint of a plant step's work row (:class:`AffineRK4`).
WORK = 27
#: Where a work row's parts start, in entries per joint: motor torques, link accelerations, stages.
U_AT, A_AT, Z_AT = 4, 7, 11
#: Which of a step's three motor torques (start, middle, end) each RK4 stage uses.
U_OF_STAGE = (0, 1, 1, 2)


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


def affine_step_maps(K: FloatArray, D: FloatArray, B: FloatArray, h: float) -> list[FloatArray]:
    """The affine maps of one RK4 step of the plant per system (see :class:`AffineRK4`).

    Built by :func:`~sea_pin.dynamics.rk4.rk4_step` on coefficient matrices with
    :func:`spring_torque` and :func:`motor_acceleration`. Returns the four stage maps
    (systems, 4n, 7n + j n) and the step's map (systems, 4n, 11n), for parameters (systems, n).
    """
    nb, n = np.shape(K)
    size = 11 * n
    basis = np.eye(size)
    u_rows = [basis[(4 + i) * n : (5 + i) * n] for i in range(3)]
    a_rows = [basis[(7 + j) * n : (8 + j) * n] for j in range(4)]
    Kc, Dc, Bc = (np.asarray(v, float)[:, :, None] for v in (K, D, B))
    stage_rows: list[FloatArray] = []

    def rate(j: int, Y: FloatArray) -> FloatArray:
        q, dq, th, dth = Y[:, :n], Y[:, n : 2 * n], Y[:, 2 * n : 3 * n], Y[:, 3 * n :]
        tau = spring_torque(q, dq, th, dth, Kc, Dc)
        stage_rows.append(np.concatenate((q, dq, tau, dth), axis=1)[:, :, : (7 + j) * n])
        u = u_rows[U_OF_STAGE[j]]
        return np.concatenate(
            (dq, np.broadcast_to(a_rows[j], dq.shape), dth, motor_acceleration(u, tau, Bc)), axis=1
        )

    out = rk4_step(np.broadcast_to(basis[: 4 * n], (nb, 4 * n, size)), h, rate)
    return [np.ascontiguousarray(W) for W in (*stage_rows, out)]


def _compressed(W: FloatArray, pattern: np.ndarray) -> tuple[FloatArray, np.ndarray, np.ndarray]:
    """Maps W (systems, R, m) on a sparsity pattern (R, m): (values (systems, nnz), columns, row offsets).

    Entries of W outside the pattern (none, unless a parameter is non-finite) join it.
    """
    rows, cols = np.nonzero(pattern | np.any(W != 0, axis=0))
    offsets = np.searchsorted(rows, np.arange(pattern.shape[0] + 1)).astype(np.int64)
    return np.ascontiguousarray(W[:, rows, cols]), cols.astype(np.int64), offsets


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

    Every system gets its own maps (its K, D, B), stored by their structural sparsity pattern
    (a joint's rows involve only that joint's entries of s: for two joints a quarter of the
    dense entries). They are applied by one compiled loop over the systems
    (``sea_pin._jit.sparse_apply``), the same code for a batch of one and a batch of
    thousands, so a system's bits do not depend on its batch.

    A step's numbers live in a row of :data:`WORK` entries per system (the stage record:
    the integrands of the energy accounting are read from it):

    ======================  =============================================
    columns (times n)       content
    ======================  =============================================
    0-4                     x = (q, dq, theta, dtheta) at the step's start
    4-7                     u_1, u_2, u_3: motor torques (start, middle, end)
    7-11                    a_1 .. a_4: link accelerations of the stages
    11 + 4j .. 15 + 4j      (q, dq, tau, dtheta) of stage j = 0..3
    ======================  =============================================

    Args:
        K, D, B: Stiffness [Nm/rad], damping [Nms/rad], motor inertia [kg m^2], (systems, n).
        h: Step [s].
        aba: ``aba(q, dq, tau, out)`` writes the link accelerations of the batch into ``out``
            (arrays (systems, n), rows possibly strided; 1-D (n,) for a batch of one:
            :meth:`~sea_pin.engine.backend.Backend.plant_aba`).
    """

    def __init__(self, K: FloatArray, D: FloatArray, B: FloatArray, h: float, aba: AbaInto) -> None:
        nb, n = np.shape(K)
        self.n, self.nb, self.h, self.aba = n, nb, float(h), aba
        maps = affine_step_maps(K, D, B, self.h)
        #: (q, dq, tau, dtheta) of stage j is stages[j] @ s[: 7n + j n]; (systems, 4n, 7n + j n).
        self.stages = maps[:4]
        #: The step's result x' = out @ s, (systems, 4n, 11n).
        self.out = maps[4]
        # the structural sparsity pattern: where the maps of generic parameters are non-zero
        g = np.random.default_rng(0).uniform(1.0, 2.0, (3, 1, n))
        generic = affine_step_maps(g[0], g[1], g[2], self.h)
        #: Each map as (values (systems, nnz), columns, row offsets) of that pattern.
        self.sparse = [_compressed(W, G[0] != 0) for W, G in zip(maps, generic, strict=True)]
        self._next = np.zeros((nb, 4 * n))
        self._work = np.zeros((0, nb, WORK * n))

    def _own(self, steps: int) -> FloatArray:
        """The work rows for ``steps`` steps, and views of them for every stage."""
        if len(self._work) != steps:
            n, nb = self.n, self.nb
            self._work = np.zeros((steps, nb, WORK * n))
            # a batch of one: 1-D views (pin.aba takes vectors), else (systems, n) strided views
            rows = [w[0] if nb == 1 else w for w in self._work]
            self._views = [
                (
                    self._work[j],
                    r[..., U_AT * n : A_AT * n].reshape(r.shape[:-1] + (3, n)),
                    [
                        (
                            *self.sparse[i],
                            (Z_AT + 4 * i) * n,
                            r[..., (Z_AT + 4 * i) * n : (Z_AT + 1 + 4 * i) * n],
                            r[..., (Z_AT + 1 + 4 * i) * n : (Z_AT + 2 + 4 * i) * n],
                            r[..., (Z_AT + 2 + 4 * i) * n : (Z_AT + 3 + 4 * i) * n],
                            r[..., (A_AT + i) * n : (A_AT + 1 + i) * n],
                        )
                        for i in range(4)
                    ],
                    self._work[j + 1] if j + 1 < steps else self._next,
                )
                for j, r in enumerate(rows)
            ]
        return self._work

    @property
    def work(self) -> FloatArray:
        """The last :meth:`advance`'s work rows, (steps, systems, WORK n) (see the class docstring)."""
        return self._work

    def __call__(self, x: FloatArray, u: FloatArray) -> FloatArray:
        """States after one step from x (systems, 4n) with motor torques u (systems, 3, n).

        u holds the torque at the step's start, middle and end.
        """
        return self.advance(x, u, 1).copy()

    def advance(self, x: FloatArray, U: FloatArray, steps: int) -> FloatArray:
        """States after ``steps`` steps from x (systems, 4n); every step's numbers stay in :attr:`work`.

        Args:
            x: Start states.
            U: Motor torques at the 2 steps + 1 stage times, (systems, 2 steps + 1, n); step s
                uses rows 2s, 2s+1 (twice) and 2s+2.
            steps: Number of steps.

        Returns:
            The states after the steps, (systems, 4n): a buffer that the next call overwrites.
        """
        aba = self.aba
        work = self._own(steps)
        work[0, :, : 4 * self.n] = x
        Us = U[0] if self.nb == 1 else U
        out_values, out_cols, out_rows = self.sparse[4]
        for j, (w, u, stages, dst) in enumerate(self._views):
            u[...] = Us[..., 2 * j : 2 * j + 3, :]
            for values, cols, rows, col, zq, zv, zt, a in stages:
                sparse_apply(values, cols, rows, w, w, col)
                aba(zq, zv, zt, a)
            sparse_apply(out_values, out_cols, out_rows, w, dst, 0)
        return self._next
