"""The desired oscillation amplitude: the invariant a_i of SPEC §3 and the damped oscillator's envelope.

The amplitude trigger of a damping schedule ends a phase when the desired amplitude crosses a
target; :func:`envelope_amplitude` is what it compares (compiled as a ufunc from the one scalar
formula :func:`envelope`), :func:`desired_amplitude` SPEC §3's a_i.
"""

from __future__ import annotations

from typing import no_type_check

import numpy as np
from numpy.typing import ArrayLike

from .._jit import jit, jitable, vectorize
from .._validation import FloatArray


def envelope_amplitude(
    q_d: ArrayLike, dq_d: ArrayLike, q_star: ArrayLike, lambda0: ArrayLike, xi: ArrayLike = 0.0
) -> FloatArray:
    r"""Per-joint oscillation amplitude of the desired motion at damping ratio xi [rad].

    .. math:: a_i = \sqrt{e_i^2 + \big((\dot e_i + \xi\omega_0 e_i)/\omega_d\big)^2},
        \quad e = q_d - q^*, \ \omega_0 = \sqrt{\lambda_0}, \ \omega_d = \omega_0\sqrt{1-\xi^2}

    For xi = 0 it is SPEC §3's a_i (:func:`desired_amplitude`), the invariant of the undamped
    oscillator. For constant |xi| < 1 it is the exact envelope A exp(-xi omega0 t) of the damped
    one (eq. 21): it grows smoothly, where a_i grows in steps with plateaus at the turning
    points. |xi| >= 1 falls back to a_i.

    ``lambda0`` and ``xi`` may be arrays that broadcast against ``q_d`` (one value per sample
    or per system); every element gets the scalar formula's value.
    """
    e = np.asarray(q_d, float) - np.asarray(q_star, float)
    return _envelope(e, np.asarray(dq_d, float), np.asarray(lambda0, float), np.asarray(xi, float))


@jitable
def envelope(e: float, de: float, lambda0: float, xi: float) -> float:
    """One joint's :func:`envelope_amplitude` from e = q_d - q* [rad] and de = dq_d [rad/s]."""
    if xi != 0.0 and abs(xi) < 1.0:
        w0 = np.sqrt(lambda0)
        z = (de + xi * w0 * e) / (w0 * np.sqrt(1.0 - xi * xi))
        return np.sqrt(e * e + z * z)
    return np.sqrt(e * e + de * de / lambda0)


#: :func:`envelope` as a compiled ufunc (broadcasting, elementwise).
_envelope = vectorize(["float64(float64, float64, float64, float64)"])(envelope)


@jit
@no_type_check
def trigger_amplitudes(e, de, systems, index, use, xi_next, phi, xi_now, lam, out):  # pragma: no cover
    """max_i envelope of each selected system (see ScheduleState.trigger_amplitude), (S,).

    Where ``use[phase]``, (e, de) first goes through the ramp's transition ``phi[phase, b]`` and
    the envelope takes the next phase's xi; else the current xi ``xi_now[b]``. NaN propagates.
    """
    for r in range(systems.shape[0]):
        b = systems[r]
        p = index[b]
        xi = xi_next[p] if use[p] else xi_now[b]
        best = -np.inf
        for i in range(e.shape[1]):
            ee, dd = e[r, i], de[r, i]
            if use[p]:
                ee, dd = (phi[p, b, 0, 0] * ee + phi[p, b, 0, 1] * dd,
                          phi[p, b, 1, 0] * ee + phi[p, b, 1, 1] * dd)
            a = envelope(ee, dd, lam[b], xi)
            if np.isnan(a) or a > best:
                best = a
        out[r] = best


def desired_amplitude(q_d: ArrayLike, dq_d: ArrayLike, q_star: ArrayLike, lambda0: float) -> FloatArray:
    """Per-joint amplitude a_i = sqrt((q_d,i - q*_i)^2 + dq_d,i^2 / lambda0) [rad] (SPEC §3)."""
    e = np.asarray(q_d, float) - np.asarray(q_star, float)
    dq = np.asarray(dq_d, float)
    return np.sqrt(e * e + dq * dq / lambda0)
