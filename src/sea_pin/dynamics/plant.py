r"""The flexible-joint plant (paper eq. 13-15) and its fixed-step integrator.

State x = (q, dq, theta, dtheta) in R^{4n} (a batch of systems stacks states on a leading
axis, joints last). The equations, each written once:

.. math::

    \tau = K(\theta - q) + D(\dot\theta - \dot q) \quad (15), \qquad
    \ddot q = \mathrm{ABA}(q, \dot q, \tau) = M(q)^{-1}(\tau - c(q,\dot q) - g(q)) \quad (13),
    \qquad \ddot\theta = B^{-1}(\tau_m - \tau) \quad (14).

:class:`FlexibleJointPlant` evaluates them on plain states, for one system;
:class:`PlantRK4` takes the same RK4 steps for a whole batch, its stages in compiled loops
(:func:`spring_torque`, :func:`motor_acceleration` and the RK4 formulas compiled into them)
around one batched ABA call per stage.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import no_type_check

import numpy as np
import pinocchio as pin

from .._jit import jit, jitable
from .._validation import FloatArray
from ..errors import DivergenceError
from .model import SeaRobot
from .rk4 import rk4_combine, rk4_stage, rk4_step

#: A state entry whose magnitude reaches this (rad or rad/s), or a non-finite one, is divergence.
DIVERGENCE_BOUND = 1e6

#: ABA over a batch into a buffer: (q, dq, tau, out), each (nb, n) (1-D for a batch of one).
AbaInto = Callable[[FloatArray, FloatArray, FloatArray, FloatArray], None]

#: Entries per joint of a plant step's work row (:class:`PlantRK4`).
WORK = 27
#: Where a work row's parts start, in entries per joint: motor torques, link accelerations, stages.
U_AT, A_AT, Z_AT = 4, 7, 11
#: Which of a step's three motor torques (start, middle, end) each RK4 stage uses.
U_OF_STAGE = (0, 1, 1, 2)


@jitable
def spring_torque(
    q: FloatArray, dq: FloatArray, theta: FloatArray, dtheta: FloatArray, K: FloatArray, D: FloatArray
) -> FloatArray:
    """Joint torque the springs transmit, tau = K (theta - q) + D (dtheta - dq) [Nm] (eq. 15)."""
    return K * (theta - q) + D * (dtheta - dq)


@jitable
def motor_acceleration(tau_m: FloatArray, tau: FloatArray, B: FloatArray) -> FloatArray:
    """Motor acceleration ddtheta = B^-1 (tau_m - tau) [rad/s^2] (eq. 14)."""
    return (tau_m - tau) / B


def split_state(x: FloatArray, n: int) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Views (q, dq, theta, dtheta) of states x (..., 4n)."""
    return x[..., :n], x[..., n : 2 * n], x[..., 2 * n : 3 * n], x[..., 3 * n :]


def diverged(x: FloatArray) -> np.ndarray:
    """Per system of x (nb, 4n): whether some |entry| >= DIVERGENCE_BOUND or is non-finite."""
    out = np.empty(len(x), dtype=np.bool_)
    _diverged(np.ascontiguousarray(x, dtype=float), DIVERGENCE_BOUND, out)
    return out


@jit
@no_type_check
def _diverged(x, bound, out):  # pragma: no cover (compiled)
    """out[b] = some entry of x[b] is not below the bound in magnitude (NaN is not)."""
    for b in range(x.shape[0]):
        bad = False
        for k in range(x.shape[1]):
            if not abs(x[b, k]) < bound:
                bad = True
                break
        out[b] = bad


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
        ddq = pin.aba(self.model, self.data, q, dq, tau, pin.Convention.WORLD)  # as the engine's backend
        return np.concatenate((dq, ddq, dth, motor_acceleration(tau_m, tau, self.B)))

    def rk4_step(self, x: FloatArray, tau_m: FloatArray, h: float) -> FloatArray:
        """One RK4 step of length h [s] with tau_m held (the plain form of :class:`PlantRK4`)."""
        return rk4_step(x, h, lambda j, y: self.derivative(y, tau_m))

    def energy(self, x: FloatArray) -> float:
        """Total energy [J] of state x (SPEC §1)."""
        return self.robot.total_energy(*split_state(x, self.n))


class PlantRK4:
    r"""RK4 steps of fixed length h of a batch of plants (eq. 13-15), between batched ABA calls.

    The stages of one step run for every system at once: a compiled loop writes every
    system's stage arguments (q_j, dq_j, tau_j), one batched ABA gives the link accelerations
    a_j, and the next loop takes the next stage, until the step's result. The loops evaluate
    :func:`~sea_pin.dynamics.rk4.rk4_stage`, :func:`~sea_pin.dynamics.rk4.rk4_combine`,
    :func:`spring_torque` and :func:`motor_acceleration` themselves (compiled into them), in
    the order that :meth:`FlexibleJointPlant.rk4_step` uses on a plain state: the same RK4 with
    the torque varying over the step, and the same code for a batch of one and a batch of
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
        self.K, self.D, self.B = (np.ascontiguousarray(v, dtype=float) for v in (K, D, B))
        nb, n = self.K.shape
        self.n, self.nb, self.h, self.aba = n, nb, float(h), aba
        self._next = np.zeros((nb, 4 * n))
        #: The work row of the step in progress (see the class docstring), (systems, WORK n).
        self.work = np.zeros((nb, WORK * n))
        # a batch of one: 1-D views (pin.aba takes vectors), else (systems, n) strided views
        r = self.work[0] if nb == 1 else self.work
        self._stages = [
            tuple(r[..., (Z_AT + 4 * i + f) * n : (Z_AT + 4 * i + f + 1) * n] for f in range(3))
            + (r[..., (A_AT + i) * n : (A_AT + 1 + i) * n],)
            for i in range(4)
        ]

    def __call__(self, x: FloatArray, u: FloatArray) -> FloatArray:
        """States after one step from x (systems, 4n) with motor torques u (systems, 3, n).

        u holds the torque at the step's start, middle and end.
        """
        return self.advance(x, u, 1).copy()

    def advance(
        self, x: FloatArray, U: FloatArray, steps: int, each: Callable[[int, FloatArray], None] | None = None
    ) -> FloatArray:
        """States after ``steps`` steps from x (systems, 4n).

        Args:
            x: Start states.
            U: Motor torques at the 2 steps + 1 stage times, (systems, 2 steps + 1, n); step s
                uses rows 2s, 2s+1 (twice) and 2s+2.
            steps: Number of steps.
            each: Called as ``each(s, work)`` after step s with its work row :attr:`work`
                (valid until the next step starts).

        Returns:
            The states after the steps, (systems, 4n): a buffer that the next call overwrites.
        """
        aba, K, D, B, h, w, nxt = self.aba, self.K, self.D, self.B, self.h, self.work, self._next
        start = np.ascontiguousarray(x, dtype=float)
        for s in range(steps):
            _first_stage(w, start, U, s, K, D)
            for j, (zq, zv, zt, a) in enumerate(self._stages):
                if j:
                    _next_stage(w, j, K, D, B, h)
                aba(zq, zv, zt, a)
            _finish(w, nxt, B, h)
            if each is not None:
                each(s, w)
            start = nxt
        return nxt


@jitable
@no_type_check
def _store_stage(w, b, at, n, q, dq, th, dth, K, D):  # pragma: no cover (compiled)
    """One joint's stage record (q, dq, tau, dtheta) at column ``at`` (stride n) of system b's row."""
    w[b, at] = q
    w[b, at + n] = dq
    w[b, at + 2 * n] = spring_torque(q, dq, th, dth, K, D)
    w[b, at + 3 * n] = dth


@jit
@no_type_check
def _first_stage(w, x, U, s, K, D):  # pragma: no cover (compiled)
    """Step s's start x (systems, 4n), motor torques (rows 2s..2s+2 of U) and stage 0 (y_0 = x) into w."""
    nb, n = K.shape
    z = Z_AT * n
    for b in range(nb):
        for i in range(n):
            for r in range(3):
                w[b, (U_AT + r) * n + i] = U[b, 2 * s + r, i]
            q, dq, th, dth = x[b, i], x[b, n + i], x[b, 2 * n + i], x[b, 3 * n + i]
            w[b, i] = q
            w[b, n + i] = dq
            w[b, 2 * n + i] = th
            w[b, 3 * n + i] = dth
            _store_stage(w, b, z + i, n, q, dq, th, dth, K[b, i], D[b, i])


@jit
@no_type_check
def _next_stage(w, j, K, D, B, h):  # pragma: no cover (compiled)
    """Stage j = 1..3's (q, dq, tau, dtheta) from stage j - 1 and its link acceleration."""
    nb, n = K.shape
    p = (Z_AT + 4 * (j - 1)) * n
    z = (Z_AT + 4 * j) * n
    u = (U_AT + U_OF_STAGE[j - 1]) * n
    a = (A_AT + j - 1) * n
    for b in range(nb):
        for i in range(n):
            ddth = motor_acceleration(w[b, u + i], w[b, p + 2 * n + i], B[b, i])
            q = rk4_stage(w[b, i], h, j, w[b, p + n + i])
            dq = rk4_stage(w[b, n + i], h, j, w[b, a + i])
            th = rk4_stage(w[b, 2 * n + i], h, j, w[b, p + 3 * n + i])
            dth = rk4_stage(w[b, 3 * n + i], h, j, ddth)
            _store_stage(w, b, z + i, n, q, dq, th, dth, K[b, i], D[b, i])


@jit
@no_type_check
def _finish(w, dst, B, h):  # pragma: no cover (compiled)
    """The step's result x' (systems, 4n) into dst.

    k_j = (dq_j, a_j, dtheta_j, B^-1 (u_j - tau_j)) of the four stages, combined per entry.
    """
    nb, n = B.shape
    z0, z1, z2, z3 = Z_AT * n, (Z_AT + 4) * n, (Z_AT + 8) * n, (Z_AT + 12) * n
    u0, u1, u2, u3 = ((U_AT + U_OF_STAGE[0]) * n, (U_AT + U_OF_STAGE[1]) * n,
                      (U_AT + U_OF_STAGE[2]) * n, (U_AT + U_OF_STAGE[3]) * n)
    a = A_AT * n
    for b in range(nb):
        for i in range(n):
            Bi = B[b, i]
            dst[b, i] = rk4_combine(w[b, i], h, w[b, z0 + n + i], w[b, z1 + n + i],
                                    w[b, z2 + n + i], w[b, z3 + n + i])
            dst[b, n + i] = rk4_combine(w[b, n + i], h, w[b, a + i], w[b, a + n + i],
                                        w[b, a + 2 * n + i], w[b, a + 3 * n + i])
            dst[b, 2 * n + i] = rk4_combine(w[b, 2 * n + i], h, w[b, z0 + 3 * n + i], w[b, z1 + 3 * n + i],
                                            w[b, z2 + 3 * n + i], w[b, z3 + 3 * n + i])
            dst[b, 3 * n + i] = rk4_combine(
                w[b, 3 * n + i],
                h,
                motor_acceleration(w[b, u0 + i], w[b, z0 + 2 * n + i], Bi),
                motor_acceleration(w[b, u1 + i], w[b, z1 + 2 * n + i], Bi),
                motor_acceleration(w[b, u2 + i], w[b, z2 + 2 * n + i], Bi),
                motor_acceleration(w[b, u3 + i], w[b, z3 + 2 * n + i], Bi),
            )
