"""Evaluation criteria (paper §4.3, eq. 23-24; SPEC §7).

Pure functions over sampled time series; integrals use the trapezoidal rule on
the sample grid.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validation import FloatArray
from ..errors import ConfigurationError


def _trapz(y: FloatArray, t: FloatArray) -> float:
    return float(np.trapezoid(y, t))


def motion_embodiment(t: ArrayLike, dq: ArrayLike, dtheta: ArrayLike) -> float:
    """Motion embodiment alpha = int ||dq|| dt / int ||dtheta|| dt (eq. 24).

    Larger is better: alpha > 1 means the links move faster than the motors.

    Args:
        t: Sample times [s], shape (T,).
        dq: Link velocities [rad/s], shape (T, n).
        dtheta: Motor velocities [rad/s], shape (T, n).
    """
    t = np.asarray(t, float)
    den = _trapz(np.linalg.norm(np.asarray(dtheta, float), axis=-1), t)
    if den <= 0:
        raise ConfigurationError("motion embodiment undefined: the motors do not move in the window")
    return _trapz(np.linalg.norm(np.asarray(dq, float), axis=-1), t) / den


def stiffness_embodiment(t: ArrayLike, K: ArrayLike, K_d: ArrayLike) -> float:
    """Stiffness embodiment beta = int ||K - K_d(t)||_F dt / int ||K||_F dt (eq. 23).

    Smaller is better: 0 means the springs alone realise the desired stiffness.

    Args:
        t: Sample times [s], shape (T,).
        K: Joint stiffness [Nm/rad], diagonal (n,) or matrix (n, n).
        K_d: Desired stiffness lambda0 M(q_d(t)) [Nm/rad], shape (T, n, n).
    """
    t = np.asarray(t, float)
    Km = np.asarray(K, float)
    Km = np.diag(Km) if Km.ndim == 1 else Km
    K_d = np.asarray(K_d, float)
    num = _trapz(np.linalg.norm(Km[None] - K_d, axis=(1, 2)), t)
    return num / (float(np.linalg.norm(Km)) * float(t[-1] - t[0]))


def eigenvalue_variation(lambda1: ArrayLike, lambda0: float) -> float:
    """max_t |lambda_1(K_eff, M(q(t))) - lambda0| / lambda0 (SPEC §7; paper: 58.3 % limit)."""
    return float(np.max(np.abs(np.asarray(lambda1, float) - lambda0)) / lambda0)


def motor_energy(t: ArrayLike, tau_m: ArrayLike, dtheta: ArrayLike) -> tuple[float, float]:
    """Net int tau_m . dtheta dt and gross int |tau_m . dtheta| dt [J]."""
    t = np.asarray(t, float)
    p = np.sum(np.asarray(tau_m, float) * np.asarray(dtheta, float), axis=-1)
    return _trapz(p, t), _trapz(np.abs(p), t)


def sustain_window(
    t: FloatArray, phase_spans: list[tuple[str, float, float]], period: float, ramp: float
) -> tuple[float, float]:
    """Default evaluation window: whole periods of the sustain phase (after its ramp).

    The sustain phase is the one named "sustain"; without one, the whole run's whole
    periods. If the sustain phase is shorter than a period, all of it is used.
    """
    span = next((s for s in phase_spans if s[0] == "sustain"), None)
    if span is None:
        t1, end = float(t[0]), float(t[-1])
    else:
        t1, end = span[1] + ramp, span[2]
        t1 = min(t1, end)
    whole = np.floor((end - t1) / period + 1e-9)
    t2 = t1 + whole * period if whole >= 1 else end
    return t1, min(t2, float(t[-1]))


def window_mask(t: FloatArray, window: tuple[float, float]) -> np.ndarray:
    """Boolean mask of samples inside [t1, t2] (with half-sample tolerance)."""
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.0
    mask = (t >= window[0] - 0.5 * dt) & (t <= window[1] + 0.5 * dt)
    if mask.sum() < 2:
        raise ConfigurationError(
            f"evaluation window {window} holds fewer than two samples; lengthen the sustain phase or the run"
        )
    return mask


@dataclass(frozen=True)
class Metrics:
    """Summary numbers of one run (SPEC §7). Angles [rad], energies [J]."""

    alpha: float
    beta: float
    eigenvalue_variation: float
    max_link_tracking_error: float
    max_motor_tracking_error: float
    motor_energy: float
    motor_energy_abs: float
    window: tuple[float, float]

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (for JSON)."""
        d = asdict(self)
        d["window"] = list(self.window)
        return d
