"""Damping schedules xi(t): excite (xi < 0), sustain (xi = 0), stop (xi > 0) (SPEC §3).

A phase ends after a duration (seconds or oscillation periods) or when the desired
oscillation amplitude crosses a target (the *amplitude trigger*). Between phases
xi changes along a quintic (C^2) ramp over a transition time, by default a quarter
of the period 2 pi / sqrt(lambda0); a step is available as the explicit choice
``transition=0``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validation import FloatArray
from ..errors import ConfigurationError


def smoothstep5(s: float) -> tuple[float, float, float]:
    """Quintic ramp 10s^3 - 15s^4 + 6s^5 on [0, 1] and its first two derivatives.

    Value, slope and curvature are continuous at both ends (C^2).
    """
    if s <= 0.0:
        return 0.0, 0.0, 0.0
    if s >= 1.0:
        return 1.0, 0.0, 0.0
    s2 = s * s
    return (
        s2 * s * (10.0 - 15.0 * s + 6.0 * s2),
        30.0 * s2 * (1.0 - s) ** 2,
        60.0 * s * (1.0 - s) * (1.0 - 2.0 * s),
    )


@dataclass(frozen=True)
class Phase:
    """One phase of a damping schedule.

    Attributes:
        name: Label ("excite", "sustain", "stop", ...).
        xi: Damping ratio, scalar (all modes) or one value per mode.
        duration: Length [s]; or
        periods: length in oscillation periods 2 pi / sqrt(lambda0); or
        until_amplitude: end when the desired amplitude max_i a_i crosses this value [rad]
            (upwards when xi < 0, downwards when xi > 0). Armed once the phase's ramp is done.
        max_duration: Give up waiting for the amplitude after this long [s] (error).
        At most one of duration/periods/until_amplitude; none means "until the run ends".
    """

    name: str
    xi: float | tuple[float, ...]
    duration: float | None = None
    periods: float | None = None
    until_amplitude: float | None = None
    max_duration: float | None = None

    def __post_init__(self) -> None:
        ends = [x for x in (self.duration, self.periods, self.until_amplitude) if x is not None]
        if len(ends) > 1:
            raise ConfigurationError(
                f"phase '{self.name}' gives {len(ends)} ends; use only one of duration, periods, "
                "until_amplitude"
            )
        for key in ("duration", "periods", "until_amplitude", "max_duration"):
            value = getattr(self, key)
            if value is not None and (not np.isfinite(value) or value <= 0):
                raise ConfigurationError(f"phase '{self.name}': {key}={value!r} must be positive")
        xi = self.xi
        if np.ndim(xi) == 0:
            object.__setattr__(self, "xi", float(np.asarray(xi)))
        else:
            object.__setattr__(self, "xi", tuple(float(x) for x in np.atleast_1d(xi)))
        xis = np.atleast_1d(np.asarray(self.xi, float))
        if not np.all(np.isfinite(xis)):
            raise ConfigurationError(f"phase '{self.name}': xi={self.xi!r} must be finite")
        if self.until_amplitude is not None and np.all(xis == 0):
            raise ConfigurationError(
                f"phase '{self.name}' has xi = 0 and an amplitude trigger: the amplitude never "
                "changes, so it would never end. Give it a duration or periods."
            )

    def xi_vector(self, n: int) -> FloatArray:
        """Xi as an (n,) vector."""
        xi = np.asarray(self.xi, float)
        if xi.ndim == 0:
            return np.full(n, float(xi))
        if xi.shape != (n,):
            raise ConfigurationError(
                f"phase '{self.name}' has {xi.size} per-mode xi values {list(xi)}, expected {n}"
                " (one per mode) or a single value"
            )
        return xi

    def to_dict(self) -> dict[str, Any]:
        """Plain representation for experiment files and summaries."""
        out: dict[str, Any] = {
            "name": self.name,
            "xi": self.xi if isinstance(self.xi, float) else list(self.xi),
        }
        for key in ("duration", "periods", "until_amplitude", "max_duration"):
            if getattr(self, key) is not None:
                out[key] = getattr(self, key)
        return out


@dataclass(frozen=True)
class DampingSchedule:
    """A sequence of phases and how xi moves between them.

    Attributes:
        phases: The phases, in order (at least one).
        transition: Ramp time [s]; ``None`` = a quarter period; ``0`` = a step.
    """

    phases: tuple[Phase, ...]
    transition: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "phases", tuple(self.phases))
        if not self.phases:
            raise ConfigurationError("a damping schedule needs at least one phase")
        if self.transition is not None and (not np.isfinite(self.transition) or self.transition < 0):
            raise ConfigurationError(
                f"transition={self.transition!r} must be >= 0 seconds (0 = step, omit for a quarter period)"
            )

    @classmethod
    def excite_sustain_stop(
        cls,
        xi_excite: float | Sequence[float] = -0.42 / np.sqrt(2.0),
        *,
        amplitude: float | None = 0.5,
        excite_duration: float | None = None,
        sustain_periods: float = 4.0,
        xi_stop: float | Sequence[float] = 0.3,
        stop_duration: float | None = None,
        transition: float | None = None,
    ) -> DampingSchedule:
        """The paper's three-phase schedule (Fig. 6(e), Fig. 7).

        Args:
            xi_excite: Damping ratio while exciting (negative).
            amplitude: Amplitude trigger [rad] ending the excitation; or
            excite_duration: a timed excitation [s] (then ``amplitude=None``).
            sustain_periods: Length of the xi = 0 phase in periods.
            xi_stop: Damping ratio while stopping (positive).
            stop_duration: Length of the stop phase [s]; ``None`` = until the run ends.
            transition: Ramp time [s] (``None`` = quarter period, ``0`` = step).
        """
        if (amplitude is None) == (excite_duration is None):
            raise ConfigurationError("give exactly one of amplitude= or excite_duration=")
        return cls(
            (
                Phase(
                    "excite",
                    tuple(xi_excite) if np.ndim(xi_excite) else float(xi_excite),  # type: ignore[arg-type]
                    duration=excite_duration,
                    until_amplitude=amplitude,
                ),
                Phase("sustain", 0.0, periods=sustain_periods),
                Phase(
                    "stop",
                    tuple(xi_stop) if np.ndim(xi_stop) else float(xi_stop),  # type: ignore[arg-type]
                    duration=stop_duration,
                ),
            ),
            transition,
        )

    @classmethod
    def constant(cls, xi: float | Sequence[float]) -> DampingSchedule:
        """A single phase with constant xi."""
        return cls((Phase("constant", tuple(xi) if np.ndim(xi) else float(xi)),), 0.0)  # type: ignore[arg-type]

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any]) -> DampingSchedule:
        """Build from an experiment file's ``[schedule]`` table (``[[schedule.phase]]`` list)."""
        phases = data.get("phase", [])
        if not phases:
            raise ConfigurationError("[schedule] needs at least one [[schedule.phase]] table")
        known = {"name", "xi", "duration", "periods", "until_amplitude", "max_duration"}
        built = []
        for i, p in enumerate(phases):
            extra = set(p) - known
            if extra:
                raise ConfigurationError(f"[[schedule.phase]] #{i + 1}: unknown keys {sorted(extra)}")
            if "xi" not in p:
                raise ConfigurationError(f"[[schedule.phase]] #{i + 1} needs 'xi'")
            built.append(
                Phase(
                    **{
                        "name": p.get("name", f"phase{i + 1}"),
                        **{k: v for k, v in p.items() if k != "name"},
                    }
                )
            )
        transition = data.get("transition")
        if transition == "step":
            transition = 0.0
        elif transition in (None, "quarter-period"):
            transition = None
        return cls(tuple(built), None if transition is None else float(transition))

    def to_dict(self) -> dict[str, Any]:
        """Plain representation (inverse of :meth:`from_mapping`)."""
        out: dict[str, Any] = {"phase": [p.to_dict() for p in self.phases]}
        out["transition"] = "quarter-period" if self.transition is None else self.transition
        return out

    @property
    def per_mode(self) -> bool:
        """Whether any phase gives different xi to different modes."""
        return any(np.ndim(p.xi) > 0 and len(set(p.xi)) > 1 for p in self.phases)  # type: ignore[arg-type]

    def start(self, n: int, lambda0: float) -> ScheduleState:
        """Runtime state for a run with n modes at eigenvalue lambda0."""
        period = 2.0 * np.pi / np.sqrt(lambda0)
        ramp = period / 4.0 if self.transition is None else float(self.transition)
        xis = [p.xi_vector(n) for p in self.phases]
        for p in self.phases:
            length = (
                p.duration
                if p.duration is not None
                else (p.periods * period if p.periods is not None else None)
            )
            if length is not None and ramp > 0 and length < ramp - 1e-12:
                raise ConfigurationError(
                    f"phase '{p.name}' lasts {length:.4g} s, shorter than the {ramp:.4g} s "
                    "transition ramp; lengthen it or shorten `transition`"
                )
        return ScheduleState(self, xis, period, ramp)


@dataclass
class ScheduleState:
    """The evolving state of a :class:`DampingSchedule` during one run.

    ``xi(t)`` and its derivatives are pure functions of t between phase switches, so
    they may be evaluated at intermediate integration stages; switches happen only at
    step boundaries through :meth:`advance`.
    """

    schedule: DampingSchedule
    xis: list[FloatArray]
    period: float
    ramp: float
    index: int = 0
    switch_times: list[float] = field(default_factory=lambda: [0.0])
    xi_from: FloatArray | None = None
    _phi: dict[int, FloatArray] = field(default_factory=dict)
    _steady: tuple[FloatArray, FloatArray, FloatArray] | None = None

    @property
    def phase(self) -> Phase:
        """The current phase."""
        return self.schedule.phases[self.index]

    def xi(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Damping ratio, its rate and its curvature at t, for the current phase (t >= its start)."""
        target = self.xis[self.index]
        start = self.switch_times[-1]
        if self.xi_from is None or self.ramp == 0.0 or t >= start + self.ramp:
            # hot path of every integration stage: no ramp in progress
            if self._steady is None or self._steady[0] is not target:
                zero = np.zeros_like(target)
                self._steady = (target, zero, zero)
            return self._steady
        s, ds, dds = smoothstep5((t - start) / self.ramp)
        diff = target - self.xi_from
        return self.xi_from + s * diff, ds / self.ramp * diff, dds / self.ramp**2 * diff

    def _ramp_transition(self) -> FloatArray:
        """State-transition matrix Phi of one joint's desired motion over the next ramp.

        (e, de/dt) at the ramp's end = Phi (e, de/dt) at its start; see
        :func:`ramp_transition`. For per-mode xi: the mode with the smallest xi.
        """
        cached = self._phi.get(self.index)
        if cached is not None:
            return cached
        cur, nxt = self.xis[self.index], self.xis[self.index + 1]
        i = int(np.argmin(cur))
        Y = ramp_transition(float(cur[i]), float(nxt[i]), 2.0 * np.pi / self.period, self.ramp)
        self._phi[self.index] = Y
        return Y

    def trigger_amplitude(self, e: FloatArray, de: FloatArray, t: float, per_mode: bool = False) -> float:
        """The amplitude an amplitude trigger compares with its target [rad].

        For an amplitude-triggered phase followed by a ramp, the amplitude the oscillation will
        have once the ramp into the next phase is over (:meth:`_ramp_transition`), so that the
        sustain phase runs at the target; otherwise the envelope at xi(t). ``e = q_d - q*``.
        """
        p = self.phase
        w0 = 2.0 * np.pi / self.period
        lam0 = w0 * w0
        zero = np.zeros_like(e)
        last = self.index + 1 >= len(self.xis)
        if per_mode or p.until_amplitude is None or last or self.ramp == 0.0:
            xi = 0.0 if per_mode else float(self.xi(t)[0][0])
            return float(np.max(envelope_amplitude(e, de, zero, lam0, xi)))
        Phi = self._ramp_transition()
        e2 = Phi[0, 0] * e + Phi[0, 1] * de
        de2 = Phi[1, 0] * e + Phi[1, 1] * de
        return float(np.max(envelope_amplitude(e2, de2, zero, lam0, float(self.xis[self.index + 1][0]))))

    def advance(self, t: float, amplitude: float) -> bool:
        """Check the current phase's end condition at step boundary t; switch if met.

        ``amplitude`` is :meth:`trigger_amplitude` of the desired state at t.

        Returns:
            True if a switch happened.
        """
        if self.index + 1 >= len(self.schedule.phases):
            return False
        p = self.phase
        elapsed = t - self.switch_times[-1]
        tol = 1e-9 * max(1.0, abs(t))
        done = False
        if p.duration is not None:
            done = elapsed >= p.duration - tol
        elif p.periods is not None:
            done = elapsed >= p.periods * self.period - tol
        elif p.until_amplitude is not None and elapsed >= self.ramp - tol:
            # growing if any mode injects energy (per-mode phases damp the other modes)
            growing = float(np.min(self.xis[self.index])) < 0
            done = amplitude >= p.until_amplitude if growing else amplitude <= p.until_amplitude
            if not done and p.max_duration is not None and elapsed > p.max_duration:
                raise ConfigurationError(
                    f"phase '{p.name}' waited {elapsed:.3g} s for the amplitude to reach "
                    f"{p.until_amplitude} rad but it is {amplitude:.3g} rad; choose a larger |xi| or "
                    "a smaller target"
                )
        if done:
            self.xi_from = self.xi(t)[0].copy()
            self.index += 1
            self.switch_times.append(t)
        return done

    def phase_spans(self, t_end: float) -> list[tuple[str, float, float]]:
        """(name, start, end) of every phase entered so far."""
        ends = self.switch_times[1:] + [t_end]
        return [
            (self.schedule.phases[i].name, self.switch_times[i], ends[i])
            for i in range(len(self.switch_times))
        ]


#: RK4 steps over one ramp in :func:`ramp_transition`.
RAMP_TRANSITION_STEPS = 400


def ramp_transition(xi_from: float, xi_to: float, omega0: ArrayLike, ramp: ArrayLike) -> FloatArray:
    """State-transition matrix of e'' = -2 xi(s) w0 e' - w0^2 e across one quintic ramp.

    With equal xi the generator is n copies of this linear oscillator (eq. 21), so
    (e, de/dt) at the ramp's end = Phi (e, de/dt) at its start, for every joint. xi(s) goes
    from ``xi_from`` to ``xi_to`` along :func:`smoothstep5` over ``ramp`` seconds; Phi is
    integrated with :data:`RAMP_TRANSITION_STEPS` RK4 steps.

    Args:
        xi_from: Damping ratio before the ramp.
        xi_to: Damping ratio after it.
        omega0: Natural frequency sqrt(lambda0) [rad/s], scalar or array (one per system).
        ramp: Ramp length [s], broadcastable with ``omega0``, positive.

    Returns:
        Phi with shape ``broadcast(omega0, ramp).shape + (2, 2)``. Elementwise arithmetic
        only, so one system's Phi is the same whether computed alone or in a batch.
    """
    w0 = np.asarray(omega0, dtype=float)
    T = np.asarray(ramp, dtype=float)
    w0, T = np.broadcast_arrays(w0, T)
    h = T / RAMP_TRANSITION_STEPS
    stiff = (-w0 * w0)[..., None]
    Y = np.zeros(w0.shape + (2, 2))
    Y[..., 0, 0] = Y[..., 1, 1] = 1.0

    def rhs(s: FloatArray, Y: FloatArray) -> FloatArray:
        u = np.clip(s / T, 0.0, 1.0)  # smoothstep5's value (exactly 0 and 1 at the ends)
        u2 = u * u
        xi = xi_from + (xi_to - xi_from) * (u2 * u * (10.0 - 15.0 * u + 6.0 * u2))
        out = np.empty_like(Y)
        out[..., 0, :] = Y[..., 1, :]
        out[..., 1, :] = stiff * Y[..., 0, :] + (-2.0 * xi * w0)[..., None] * Y[..., 1, :]
        return out

    for k in range(RAMP_TRANSITION_STEPS):
        s = k * h
        k1 = rhs(s, Y)
        k2 = rhs(s + 0.5 * h, Y + 0.5 * h[..., None, None] * k1)
        k3 = rhs(s + 0.5 * h, Y + 0.5 * h[..., None, None] * k2)
        k4 = rhs(s + h, Y + h[..., None, None] * k3)
        Y = Y + (h / 6.0)[..., None, None] * (k1 + 2 * k2 + 2 * k3 + k4)
    return Y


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
    dq = np.asarray(dq_d, float)
    lam = np.asarray(lambda0, float)
    xi = np.asarray(xi, float)
    plain = np.sqrt(e * e + dq * dq / lam)
    damped = (xi != 0.0) & (np.abs(xi) < 1.0)
    if not np.any(damped):
        return plain
    x = np.where(damped, xi, 0.0)
    w0 = np.sqrt(lam)
    z = (dq + x * w0 * e) / (w0 * np.sqrt(1.0 - x * x))
    return np.where(damped, np.sqrt(e * e + z * z), plain)


def desired_amplitude(q_d: ArrayLike, dq_d: ArrayLike, q_star: ArrayLike, lambda0: float) -> FloatArray:
    """Per-joint amplitude a_i = sqrt((q_d,i - q*_i)^2 + dq_d,i^2 / lambda0) [rad] (SPEC §3)."""
    e = np.asarray(q_d, float) - np.asarray(q_star, float)
    dq = np.asarray(dq_d, float)
    return np.sqrt(e * e + dq * dq / lambda0)
