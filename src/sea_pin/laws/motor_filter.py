r"""Motor filter (paper eq. 17-18, SPEC §4): desired link motion -> motor trajectory.

With delta = theta_d - q_d the filter reads

.. math::

    D\dot\delta + K\delta = \tau_d, \qquad
    \tau_d = M(q_d)\ddot q_d + n(q_d, \dot q_d) = \mathrm{RNEA}(q_d, \dot q_d, \ddot q_d)
            = -D_d\dot q_d - K_d(q_d - q^*) + n(q_d, \dot q_d),

so the spring transmits exactly the desired joint torque and the Coriolis, centrifugal and
gravity forces of the links are cancelled. Joints with D_i > 0 carry delta_i as a state;
joints with D_i = 0 are algebraic (delta_i = tau_d,i / K_i). Differentiating the filter gives
the exact motor velocity and acceleration (:meth:`MotorFilter.motor_trajectory`), which need
d tau_d/dt (and d^2 tau_d/dt^2 for D = 0 joints): :func:`torque_rates`.

Everything works on a batch of systems (leading axis nb, joints last) and on whole chunks of
samples at once, through the engine's Pinocchio backend.
"""

from __future__ import annotations

import math
from typing import Any, no_type_check

import numpy as np

from .._jit import jit
from .._validation import FloatArray
from ..dynamics.rk4 import rk4_step
from ..errors import ConfigurationError

#: Step of the d tau_d/dt difference along the desired motion, as the largest joint motion
#: s |dq_d| [rad] (see :func:`torque_rates`).
FD_STEP = 3e-3

#: Step of the d^2 tau_d/dt^2 difference, as s sqrt(lambda0) (see :func:`torque_rates`).
FD_STEP_2 = 1e-2

_OFFSETS = np.array([-3.0, -2.0, -1.0, 1.0, 2.0, 3.0])


def filter_substeps(stiffness: FloatArray, damping: FloatArray, dt: float) -> int:
    """RK4 substeps per sample of the filter (and generator): h K/D <= 0.5 for every D > 0 joint."""
    dyn = np.asarray(damping) > 0
    rate = float(np.max(np.asarray(stiffness)[dyn] / np.asarray(damping)[dyn])) if dyn.any() else 0.0
    return max(1, math.ceil(dt * rate / 0.5 - 1e-12))


def _central(rnea: Any, s: FloatArray, path: Any) -> FloatArray:
    """RNEA at s = 0, -3, -2, -1, 1, 2, 3 steps along ``path(o)`` (one batched call), (7, ...)."""
    o = _OFFSETS.reshape((6,) + (1,) * s.ndim) * s
    qs, vs, as_ = path(o)
    return rnea(qs, vs, as_)


def _along(x: FloatArray, o: FloatArray, dx: FloatArray) -> FloatArray:
    """Rows x and x + o dx stacked, (1 + len(o), ..., nb, n), for x, dx (..., nb, n), o (R, ..., nb, 1)."""
    out = np.empty((1 + len(o),) + x.shape)
    _along_rows(x.reshape(-1, x.shape[-1]), o.reshape(len(o), -1), dx.reshape(-1, x.shape[-1]),
                out.reshape(1 + len(o), -1, x.shape[-1]))
    return out


@jit
@no_type_check
def _along_rows(x, o, dx, out):  # pragma: no cover (compiled)
    """out[0] = x, out[1 + r] = x + o[r] dx for rows (N, n) and offsets o (R, N)."""
    N, n = x.shape
    for i in range(N):
        for k in range(n):
            out[0, i, k] = x[i, k]
    for r in range(o.shape[0]):
        for i in range(N):
            oi = o[r, i]
            for k in range(n):
                out[1 + r, i, k] = x[i, k] + oi * dx[i, k]


def torque_rates(
    rnea: Any,
    omega0: FloatArray,
    q: FloatArray,
    dq: FloatArray,
    ddq: FloatArray,
    dddq: FloatArray,
    ddddq: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray | None]:
    r"""tau_d, d tau_d/dt and (with ``ddddq``) d^2 tau_d/dt^2 at samples (..., nb, n) [Nm, Nm/s, Nm/s^2].

    tau_d = RNEA(q_d, dq_d, ddq_d) (eq. 18). Its time derivatives are derivatives of
    s -> RNEA(path(s)) at s = 0 along the Taylor path of the desired motion, from batched RNEA
    calls at s = 0, +-1, +-2, +-3 steps (6th-order central differences):

    * d tau_d/dt along the straight path (q + s dq, dq + s ddq, ddq + s dddq). RNEA is quadratic
      in the velocity and linear in the acceleration, so only its dependence on q is truncated,
      ~(s |dq|)^6 / 140 with s |dq| = :data:`FD_STEP`: 1e-13 relative, as exact as
      ``computeRNEADerivatives`` (dtau/dq dq + dtau/dv ddq + M dddq) in double precision.
    * d^2 tau_d/dt^2 (for D = 0 joints) along the quadratic path, whose second derivative is
      (ddq, dddq, ddddq), with steps s sqrt(lambda0) = :data:`FD_STEP_2`: truncation
      ~(s sqrt(lambda0))^6, rounding ~1e-16 / (s sqrt(lambda0))^2, both below 1e-11.

    Args:
        rnea: ``rnea(q, v, a)`` over (..., nb, n) arrays (the backend's).
        omega0: sqrt(lambda0) per system [rad/s], (nb,); sets a floor on the step at rest.
        q: Desired link positions q_d [rad], (..., nb, n).
        dq: Their first derivative [rad/s].
        ddq: Second derivative [rad/s^2].
        dddq: Third derivative [rad/s^3].
        ddddq: Fourth derivative [rad/s^4], or ``None`` (then no d^2 tau_d/dt^2).
    """
    scale = np.maximum(np.max(np.abs(dq), axis=-1), 1e-3 * omega0)  # (..., nb)
    s = (FD_STEP / scale)[..., None]  # (..., nb, 1)

    def line(o: FloatArray) -> tuple[FloatArray, ...]:
        return _along(q, o, dq), _along(dq, o, ddq), _along(ddq, o, dddq)

    tau, m3, m2, m1, p1, p2, p3 = _central(rnea, s, line)
    dtau = ((p3 - m3) - 9.0 * (p2 - m2) + 45.0 * (p1 - m1)) / (60.0 * s)
    if ddddq is None:
        return tau, dtau, None
    s2 = np.broadcast_to((FD_STEP_2 / omega0)[:, None], s.shape)
    d4 = ddddq

    def parabola(o: FloatArray) -> tuple[FloatArray, ...]:
        h = 0.5 * o * o
        return (
            np.concatenate((q[None], q + o * dq + h * ddq)),
            np.concatenate((dq[None], dq + o * ddq + h * dddq)),
            np.concatenate((ddq[None], ddq + o * dddq + h * d4)),
        )

    f0, m3, m2, m1, p1, p2, p3 = _central(rnea, s2, parabola)
    ddtau = (2.0 * (p3 + m3) - 27.0 * (p2 + m2) + 270.0 * (p1 + m1) - 490.0 * f0) / (180.0 * s2 * s2)
    return tau, dtau, ddtau


class MotorFilter:
    """The motor filter of a batch of systems.

    Args:
        K: Nominal spring stiffness [Nm/rad], (nb, n).
        D: Nominal spring damping [Nms/rad], (nb, n); which joints have D = 0 must be the same
            for every system of the batch.
    """

    def __init__(self, K: FloatArray, D: FloatArray) -> None:
        self.K = np.asarray(K, float)
        self.D = np.asarray(D, float)
        dyn = self.D > 0
        if np.any(dyn != dyn[:1]):
            raise ConfigurationError(
                "the systems of a batch must agree on which joints have spring damping D = 0 "
                f"(damping {self.D.tolist()}); run them in separate batches"
            )
        #: Joints whose filter is a differential equation (D_i > 0), (n,).
        self.dynamic = dyn[0]
        self.algebraic = ~self.dynamic
        self.K_dyn = self.K[:, self.dynamic]
        self.D_dyn = self.D[:, self.dynamic]

    @property
    def needs_snap(self) -> bool:
        """Whether d^2 tau_d/dt^2 (and so the fourth derivative of q_d) is needed (D = 0 joints)."""
        return bool(self.algebraic.any())

    def delta_rate(self, delta_dyn: FloatArray, tau: FloatArray) -> FloatArray:
        """D delta/dt = D^-1 (tau_d - K delta) of the joints with D > 0 (eq. 17)."""
        return (tau[..., self.dynamic] - self.K_dyn * delta_dyn) / self.D_dyn

    def initial_delta(self, tau: FloatArray) -> FloatArray:
        """Quasi-static start delta(0) = K^-1 tau_d(0) of the dynamic joints, (nb, n_dyn)."""
        return tau[..., self.dynamic] / self.K_dyn

    def integrate(self, delta0: FloatArray, tau_stages: FloatArray, h: float) -> FloatArray:
        r"""Filter states after each of a sequence of RK4 steps of length h [s].

        The filter is linear, so one RK4 step is affine in the state,
        :math:`\delta_{s+1} = R\,\delta_s + g_s` per joint and system, with R and g_s from
        :func:`~sea_pin.dynamics.rk4.rk4_step` itself (state 1 without forcing, state 0 with
        the stage torques); the recurrence then runs sample by sample, so the result does not
        depend on how a run is cut into chunks.

        Args:
            delta0: State before the first step, (nb, n_dyn).
            tau_stages: tau_d at the four RK4 stages of every step, (N, 4, nb, n).
            h: Step [s].

        Returns:
            The state after each step, (N, nb, n_dyn).
        """
        zero = np.zeros(tau_stages.shape[2:])
        R = rk4_step(np.ones_like(delta0), h, lambda j, d: self.delta_rate(d, zero))
        g = rk4_step(
            np.zeros(tau_stages.shape[:1] + delta0.shape),
            h,
            lambda j, d: self.delta_rate(d, tau_stages[:, j]),
        )
        out = np.empty_like(g)
        d = delta0
        for s in range(len(g)):
            d = R * d + g[s]
            out[s] = d
        return out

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
        """theta_d, dtheta_d, ddtheta_d from the filter state and the desired torque (..., nb, n).

        ``ddtau`` (second derivative of tau_d) is needed only for joints with D = 0.
        """
        delta = np.empty(np.shape(q))
        ddelta = np.empty_like(delta)
        dddelta = np.empty_like(delta)
        dyn, alg = self.dynamic, self.algebraic
        delta[..., dyn] = delta_dyn
        ddelta[..., dyn] = self.delta_rate(delta_dyn, tau)
        dddelta[..., dyn] = (dtau[..., dyn] - self.K_dyn * ddelta[..., dyn]) / self.D_dyn
        if alg.any():
            if ddtau is None:
                raise ConfigurationError("joints with D = 0 need d^2 tau_d/dt^2 (ddtau)")
            K = self.K[:, alg]
            delta[..., alg] = tau[..., alg] / K
            ddelta[..., alg] = dtau[..., alg] / K
            dddelta[..., alg] = ddtau[..., alg] / K
        return q + delta, dq + ddelta, ddq + dddelta
