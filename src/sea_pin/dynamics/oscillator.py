r"""The desired one-mode oscillator with equal damping ratios (paper eq. 16 and 21; SPEC §4).

With K_d = lambda0 M (eq. 8) and equal xi, the desired link dynamics are n identical damped
linear oscillators in e = q_d - q*: :math:`\ddot e = -2\xi\sqrt{\lambda_0}\,\dot e - \lambda_0 e`.
:func:`acceleration` is that formula, :func:`jerk` and :func:`snap` its time derivatives with a
time-varying xi, and :func:`linear_period` its undamped period 2 pi / sqrt(lambda0). The
generator (:mod:`sea_pin.laws.generator`) integrates it; the damping schedule
(:func:`sea_pin.dynamics.ramps.ramp_transition`) maps it over a ramp.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validation import FloatArray


def acceleration(e: ArrayLike, de: ArrayLike, xi: ArrayLike, omega0: ArrayLike, lambda0: ArrayLike) -> Any:
    """Desired acceleration with equal xi, e'' = -2 xi w0 e' - lambda0 e [rad/s^2] (eq. 16, 21).

    Any broadcastable shapes; also coefficient matrices (the formula is linear in (e, de)).

    Args:
        e: q_d - q* [rad].
        de: dq_d [rad/s].
        xi: Damping ratio.
        omega0: sqrt(lambda0) [rad/s].
        lambda0: One-mode eigenvalue [1/s^2].
    """
    return -2.0 * xi * omega0 * de - lambda0 * e  # type: ignore[operator]


def jerk(
    de: FloatArray, dde: FloatArray, xi: FloatArray, dxi: FloatArray, omega0: ArrayLike, lambda0: ArrayLike
) -> FloatArray:
    """Third derivative of q_d with equal xi [rad/s^3]: d/dt of :func:`acceleration`."""
    return -2.0 * omega0 * (dxi * de + xi * dde) - lambda0 * de  # type: ignore[operator]


def snap(
    de: FloatArray,
    dde: FloatArray,
    ddde: FloatArray,
    xi: FloatArray,
    dxi: FloatArray,
    ddxi: FloatArray,
    omega0: ArrayLike,
    lambda0: ArrayLike,
) -> FloatArray:
    """Fourth derivative of q_d with equal xi [rad/s^4]: d/dt of :func:`jerk`."""
    return -2.0 * omega0 * (ddxi * de + 2.0 * dxi * dde + xi * ddde) - lambda0 * dde  # type: ignore[operator]


def linear_period(lambda0: ArrayLike) -> Any:
    """Period 2 pi / sqrt(lambda0) [s] of the one-mode oscillation (eq. 16 with xi = 0).

    A float for a scalar ``lambda0`` [1/s^2], else an array of the same shape (elementwise).
    """
    out = 2.0 * np.pi / np.sqrt(lambda0)
    return float(out) if np.ndim(out) == 0 else out
