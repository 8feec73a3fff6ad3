"""The ramps of a damping schedule: xi moves between phases along a quintic (C^2) step (SPEC §3).

:func:`smoothstep5` is the ramp's shape and its derivatives, :func:`ramped_xi` the damping
ratio on a ramp (compiled into the schedule's kernels), and :func:`ramp_transition` the
state-transition matrix of the one-mode oscillator across one ramp (what the amplitude trigger
looks ahead by).
"""

from __future__ import annotations

from typing import Any, no_type_check

import numpy as np
from numpy.typing import ArrayLike

from .._jit import jit, jitable
from .._validation import FloatArray
from .oscillator import acceleration
from .rk4 import STAGE_TIMES, rk4_step


def smoothstep5(s: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Quintic ramp 10s^3 - 15s^4 + 6s^5 on [0, 1] and its first two derivatives (elementwise).

    Value, slope and curvature are continuous at both ends (C^2); s is clipped to [0, 1]
    (:func:`quintic`).
    """
    return quintic(np.clip(np.asarray(s, dtype=float), 0.0, 1.0))


@jitable
def quintic(u: Any) -> Any:
    """10u^3 - 15u^4 + 6u^5 and its first two derivatives at u in [0, 1] (arrays or numbers)."""
    u2 = u * u
    return (
        u2 * u * (10.0 - 15.0 * u + 6.0 * u2),
        30.0 * u2 * (1.0 - u) * (1.0 - u),
        60.0 * u * (1.0 - u) * (1.0 - 2.0 * u),
    )


@jitable
def ramped_xi(
    t: float, switch: float, ramp: float, xi_from: float, target: float
) -> tuple[float, float, float]:
    """xi, its rate and curvature at time t [s] on a ramp from ``xi_from`` (at ``switch``) to ``target``.

    The quintic (:func:`quintic`) over ``ramp`` > 0 seconds; the target after it.
    """
    s, ds, dds = quintic(min(max((t - switch) / ramp, 0.0), 1.0))
    diff = target - xi_from
    return xi_from + s * diff, (ds / ramp) * diff, (dds / (ramp * ramp)) * diff


@jit
@no_type_check
def ramp_values(tt, switch, ramp, has_from, xi_from, target, out):  # pragma: no cover (compiled)
    """xi, rate, curvature (3, T, nb, n) at times tt (T,): on a ramp while one lasts, else the target."""
    nb, n = target.shape
    for a in range(tt.shape[0]):
        t = tt[a]
        for b in range(nb):
            r = ramp[b]
            on = has_from[b] and r > 0.0 and t < switch[b] + r
            for i in range(n):
                if on:
                    out[0, a, b, i], out[1, a, b, i], out[2, a, b, i] = ramped_xi(
                        t, switch[b], r, xi_from[b, i], target[b, i]
                    )
                else:
                    out[0, a, b, i] = target[b, i]
                    out[1, a, b, i] = 0.0
                    out[2, a, b, i] = 0.0


#: RK4 steps over one ramp in :func:`ramp_transition`.
RAMP_TRANSITION_STEPS = 400


def ramp_transition(xi_from: float, xi_to: float, omega0: ArrayLike, ramp: ArrayLike) -> FloatArray:
    """State-transition matrix of e'' = -2 xi(s) w0 e' - w0^2 e across one quintic ramp.

    With equal xi the generator is n copies of this linear oscillator (eq. 21), so
    (e, de/dt) at the ramp's end = Phi (e, de/dt) at its start, for every joint. xi(s) goes
    from ``xi_from`` to ``xi_to`` along :func:`smoothstep5` over ``ramp`` seconds; Phi is
    integrated with :data:`RAMP_TRANSITION_STEPS` RK4 steps of the generator's own
    acceleration (:func:`sea_pin.dynamics.oscillator.acceleration`).

    Args:
        xi_from: Damping ratio before the ramp.
        xi_to: Damping ratio after it.
        omega0: Natural frequency sqrt(lambda0) [rad/s], scalar or array (one per system).
        ramp: Ramp length [s], broadcastable with ``omega0``, positive.

    Returns:
        Phi with shape ``broadcast(omega0, ramp).shape + (2, 2)``. Elementwise arithmetic
        only, so one system's Phi is the same whether computed alone or in a batch.
    """
    w0, T = np.broadcast_arrays(np.asarray(omega0, dtype=float), np.asarray(ramp, dtype=float))
    h = T / RAMP_TRANSITION_STEPS
    lam = (w0 * w0)[..., None]
    w = w0[..., None]
    Y = np.zeros(w0.shape + (2, 2))
    Y[..., 0, 0] = Y[..., 1, 1] = 1.0
    hh = h[..., None, None]
    for k in range(RAMP_TRANSITION_STEPS):
        s0 = k * h

        def rate(j: int, Yj: FloatArray, s0: FloatArray = s0) -> FloatArray:
            u = smoothstep5((s0 + STAGE_TIMES[j] * h) / T)[0]
            xi = (xi_from + (xi_to - xi_from) * u)[..., None]
            return np.stack((Yj[..., 1, :], acceleration(Yj[..., 0, :], Yj[..., 1, :], xi, w, lam)), axis=-2)

        Y = rk4_step(Y, hh, rate)
    return Y
