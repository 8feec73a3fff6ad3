r"""Motor PD controller with feed-forward (paper eq. 19-20, SPEC §5).

.. math::

    \tau_m = \underbrace{B\ddot\theta_d + \tau_v}_{\text{feed-forward}}
             \underbrace{- K_P(\theta - \theta_d) - K_D(\dot\theta - \dot\theta_d)}_{\text{feedback}},
    \qquad \tau_v = M(q_d)\ddot q_d + n(q_d, \dot q_d) = \tau_d .

The feedback is sampled at the controller rate and held (zero-order hold); the feed-forward
is a precomputed signal that the laws apply at the integrator's stage times
(:func:`stage_feedforward`). Every function works on (n,) or (..., n) arrays.
"""

from __future__ import annotations

import numpy as np

from .._validation import FloatArray
from ..errors import ConfigurationError


def pd_feedback(
    kp: FloatArray,
    kd: FloatArray,
    theta: FloatArray,
    dtheta: FloatArray,
    theta_d: FloatArray,
    dtheta_d: FloatArray,
) -> FloatArray:
    """Feedback part of eq. (19), -K_P (theta - theta_d) - K_D (dtheta - dtheta_d) [Nm]."""
    return -kp * (theta - theta_d) - kd * (dtheta - dtheta_d)


def feedforward(motor_inertia: FloatArray, ddtheta_d: FloatArray, tau_v: FloatArray) -> FloatArray:
    """Feed-forward part of eq. (19)-(20), B ddtheta_d + tau_v [Nm]."""
    return motor_inertia * ddtheta_d + tau_v


def motor_torque(feedback: FloatArray, feedforward: FloatArray) -> FloatArray:
    """Motor torque tau_m [Nm] of eq. (19): the feedback (:func:`pd_feedback`) plus the feed-forward.

    The engine applies it to a law's :class:`~sea_pin.laws.base.Command`: the feedback held
    over the sample, shape (nb, 1, n), plus the feed-forward B ddtheta_d + tau_v
    (:func:`feedforward`) at the RK4 stage times, (nb, 2m + 1, n).
    """
    return feedback + feedforward


#: Feed-forward modes of the sampled controller (see :func:`stage_feedforward` and
#: :func:`quartic_feedforward`).
FEEDFORWARD_MODES = ("continuous", "average", "sample", "quartic")

#: Degree of the "quartic" feed-forward's interpolating polynomial.
QUARTIC_DEGREE = 4


def stage_fractions(substeps: int) -> FloatArray:
    """Times of the RK4 stages within one sample period, as fractions u = j / (2 substeps)."""
    return np.arange(2 * substeps + 1) / (2.0 * substeps)


def stage_feedforward(
    ff: FloatArray, feedforward: str, substeps: int, *, first: bool = True, last: bool = True
) -> FloatArray:
    """Sampled feed-forward ff (T, ...) at the RK4 stage times, shape (T, 2m+1, ...).

    Row k, column j is the feed-forward applied at t_k + u_j dt (:func:`stage_fractions`).
    The PD part of eq. (19) is always sampled at t_k and held; the feed-forward is

    * ``"continuous"`` (default): a continuous signal, as from an inner current loop fed with
      the precomputed trajectory, here the quadratic through the samples k-1, k, k+1 (linear
      on the run's first interval). Its error is O(dt^3): the simulated links follow q_d to
      ~1e-6 rad on paper-hw at 1 kHz, so the two links coincide as in the paper's Fig. 6-7.
    * ``"average"``: held at its trapezoidal mean over [t_k, t_k+1] (a ZOH without the
      half-sample lag; ~1e-4 rad link error on paper-hw).
    * ``"sample"``: held at its value at t_k (a plain ZOH; ~4e-4 rad).
    * ``"quartic"``: the degree-4 polynomial through k-2 .. k+2, O(dt^5); it needs two samples
      on each side and is :func:`quartic_feedforward`, not this function.

    The run's last sample is held at ff[T-1] in every mode.

    Args:
        ff: Feed-forward at consecutive samples (rows).
        feedforward: One of :data:`FEEDFORWARD_MODES`.
        substeps: Plant RK4 steps per sample.
        first: Whether row 0 is the run's first sample (else it is only the previous sample of
            a chunk, and rows 1 .. are evaluated).
        last: Whether the last row is the run's last sample (else it is only the next sample).

    Returns:
        The stage values of the rows that are evaluated: all rows, without row 0 unless
        ``first`` and without the last row unless ``last``.
    """
    if feedforward not in FEEDFORWARD_MODES:
        raise ConfigurationError(f"feedforward={feedforward!r}: expected one of {list(FEEDFORWARD_MODES)}")
    if feedforward == "quartic":
        raise ConfigurationError(
            "feedforward='quartic' needs two samples on each side: use quartic_feedforward")
    T = ff.shape[0]
    J = 2 * substeps + 1
    if feedforward == "sample":
        out = np.repeat(ff[:, None], J, axis=1)
    elif feedforward == "average":
        held = np.array(ff)
        held[:-1] = 0.5 * (ff[:-1] + ff[1:])
        out = np.repeat(held[:, None], J, axis=1)
    else:
        u = stage_fractions(substeps).reshape((1, J) + (1,) * (ff.ndim - 1))
        out = np.repeat(ff[:, None], J, axis=1)
        if T >= 2 and first:
            out[0] = (1.0 - u[0]) * ff[0] + u[0] * ff[1]
        if T >= 3:
            prev, cur, nxt = ff[:-2, None], ff[1:-1, None], ff[2:, None]
            out[1:-1] = 0.5 * u * (u - 1.0) * prev + (1.0 - u * u) * cur + 0.5 * u * (u + 1.0) * nxt
    if last:
        out[-1] = ff[-1]
    return out[(0 if first else 1) : (T if last else T - 1)]


def lagrange_weights(nodes: FloatArray, x: FloatArray) -> FloatArray:
    """Weights w_j(x) of the Lagrange polynomial through ``nodes`` at points x, shape (len(x), len(nodes))."""
    nodes, x = np.asarray(nodes, float), np.asarray(x, float)
    w = np.ones((x.size, nodes.size))
    for j, xj in enumerate(nodes):
        for m, xm in enumerate(nodes):
            if m != j:
                w[:, j] *= (x - xm) / (xj - xm)
    return w


def quartic_stencils(k0: int, k1: int, end: int) -> tuple[FloatArray, int]:
    """First node of the stencil of each sample k0 .. k1 - 1 of a run ending at sample ``end``.

    The stencil is the degree + 1 samples centred on k, shifted to stay inside 0 .. end.

    Returns:
        The first nodes (k1 - k0,) and the degree (4, or ``end`` for a run of fewer than five
        samples). Samples ``first[0]`` .. ``first[-1] + degree`` are needed.
    """
    degree = min(QUARTIC_DEGREE, end)
    ks = np.arange(k0, k1)
    return np.clip(ks - degree // 2, 0, max(end - degree, 0)), degree


def quartic_feedforward(ff: FloatArray, start: int, k0: int, k1: int, end: int, substeps: int) -> FloatArray:
    """Feed-forward at the RK4 stage times of samples k0 .. k1 - 1 from a quartic through 5 samples.

    The ``"quartic"`` mode: at t_k + u dt the feed-forward is the degree-4 polynomial through
    the samples k-2 .. k+2 (shifted to stay inside the run near its ends; a lower degree for a
    run of fewer than five samples). Its error is O(dt^5) against the O(dt^3) of
    ``"continuous"``: on an NNM with D = 0 the motors stand still to ~1e-9 rad at 1 kHz. The
    run's last sample is held at its value, as in every mode.

    Args:
        ff: Feed-forward at the consecutive samples start, start + 1, ... (rows), covering the
            stencils of :func:`quartic_stencils` (k0 - 2 .. k1 + 1 away from the run's ends).
        start: Sample index of row 0.
        k0: First sample to evaluate.
        k1: One past the last sample to evaluate.
        end: The run's last sample index.
        substeps: Plant RK4 steps per sample.

    Returns:
        Shape (k1 - k0, 2 substeps + 1, ...).
    """
    u = stage_fractions(substeps)
    ks = np.arange(k0, k1)
    first, degree = quartic_stencils(k0, k1, end)
    if ks.size and (first[0] < start or first[-1] + degree >= start + len(ff)):
        raise ValueError(f"quartic feed-forward of samples {k0}..{k1 - 1} needs samples {first[0]}.."
                         f"{first[-1] + degree}, given {start}..{start + len(ff) - 1}")
    out = np.empty((ks.size, u.size) + ff.shape[1:])
    offsets = np.arange(degree + 1)
    position = ks - first  # of each sample in its stencil
    for d in np.unique(position).tolist():
        rows = np.flatnonzero(position == d)
        w = lagrange_weights(offsets, d + u)  # (2m + 1, degree + 1)
        nodes = ff[(first[rows] - start)[:, None] + offsets]  # (rows, degree + 1, ...)
        shape = (1, u.size) + (1,) * (ff.ndim - 1)
        acc = w[:, 0].reshape(shape) * nodes[:, 0, None]
        for m in range(1, degree + 1):  # elementwise, in one order: the same bits in any batch
            acc = acc + w[:, m].reshape(shape) * nodes[:, m, None]
        out[rows] = acc
    held = ks >= end
    if held.any():
        out[held] = ff[end - start]
    return out
