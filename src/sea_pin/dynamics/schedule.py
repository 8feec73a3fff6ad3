"""Damping schedules xi(t): excite (xi < 0), sustain (xi = 0), stop (xi > 0) (SPEC §3).

A phase ends after a duration (seconds or oscillation periods) or when the desired
oscillation amplitude crosses a target (the *amplitude trigger*). Between phases
xi changes along a quintic (C^2) ramp over a transition time, by default a quarter
of the period 2 pi / sqrt(lambda0); a step is available as the explicit choice
``transition=0``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validation import FloatArray, as_scalar, reject_unknown
from ..errors import ConfigurationError
from .envelope import trigger_amplitudes
from .oscillator import linear_period
from .ramps import ramp_transition, ramp_values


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
            if value is not None:
                value = as_scalar(value, f"phase '{self.name}': {key}", positive=True,
                                  error=ConfigurationError)
                object.__setattr__(self, key, value)
        xi: Any = self.xi.tolist() if isinstance(self.xi, np.ndarray) else self.xi
        scalar = not isinstance(xi, list | tuple)
        if not scalar and not xi:
            raise ConfigurationError(f"phase '{self.name}': xi=[]: expected a number, or one per mode")
        # a nested list fails here too: each entry must be a number
        values = [as_scalar(x, f"phase '{self.name}': xi", error=ConfigurationError)
                  for x in ([xi] if scalar else xi)]
        object.__setattr__(self, "xi", values[0] if scalar else tuple(values))
        xis = np.atleast_1d(np.asarray(self.xi, float))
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
        if not isinstance(data, Mapping):
            raise ConfigurationError(f"schedule={data!r}: expected a [schedule] table of [[schedule.phase]]")
        phases = data.get("phase", [])
        if not phases or not isinstance(phases, list) or not all(isinstance(p, Mapping) for p in phases):
            raise ConfigurationError("[schedule] needs at least one [[schedule.phase]] table")
        reject_unknown(data, ("phase", "transition"), "[schedule]", error=ConfigurationError)
        known = ("name", "xi", "duration", "periods", "until_amplitude", "max_duration")
        built = []
        for i, p in enumerate(phases):
            reject_unknown(p, known, f"[[schedule.phase]] #{i + 1}", error=ConfigurationError)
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
        else:
            name = '[schedule] transition ("quarter-period", "step" or a ramp time [s])'
            transition = as_scalar(transition, name, error=ConfigurationError)
        return cls(tuple(built), transition)

    def to_dict(self) -> dict[str, Any]:
        """Plain representation (inverse of :meth:`from_mapping`)."""
        out: dict[str, Any] = {"phase": [p.to_dict() for p in self.phases]}
        out["transition"] = "quarter-period" if self.transition is None else self.transition
        return out

    def index(self, name: str) -> int | None:
        """Index of the first phase called ``name``, or ``None``."""
        return next((i for i, p in enumerate(self.phases) if p.name == name), None)

    def phase(self, name: str) -> Phase | None:
        """The first phase called ``name``, or ``None``."""
        i = self.index(name)
        return None if i is None else self.phases[i]

    def excite_index(self) -> int | None:
        """The excitation phase: the one called "excite", else the first with a negative xi, else ``None``."""
        named = self.index("excite")
        if named is not None:
            return named
        return next((i for i, p in enumerate(self.phases) if float(np.max(p.xi)) < 0), None)

    def with_excite(self, *, xi: float | None = None, amplitude: float | None = None) -> DampingSchedule:
        """This schedule with its excitation phase (:meth:`excite_index`, else the first) changed.

        Args:
            xi: Its damping ratio, negative (xi < 0 injects energy); ``None`` keeps it.
            amplitude: End it when the desired amplitude reaches this [rad] (an amplitude
                trigger in place of its duration or periods); ``None`` keeps its end.

        Raises:
            ConfigurationError: A non-negative ``xi`` or a non-positive ``amplitude``, naming the
                command-line flag that sets it.
        """
        if xi is not None and not (math.isfinite(xi) and xi < 0):
            raise ConfigurationError(f"--xi={xi} must be negative to excite (xi < 0 injects energy)")
        if amplitude is not None and not (math.isfinite(amplitude) and amplitude > 0):
            raise ConfigurationError(f"--amplitude={amplitude!r} must be a positive angle [rad]")
        phases = list(self.phases)
        k = self.excite_index() or 0
        p = phases[k]
        end: dict[str, float | None] = (
            {"duration": p.duration, "periods": p.periods, "until_amplitude": p.until_amplitude}
            if amplitude is None else {"until_amplitude": float(amplitude)})
        phases[k] = Phase(p.name, p.xi if xi is None else float(xi), **end, max_duration=p.max_duration)
        return DampingSchedule(tuple(phases), self.transition)

    @property
    def per_mode(self) -> bool:
        """Whether any phase gives different xi to different modes."""
        return any(np.ndim(p.xi) > 0 and len(set(p.xi)) > 1 for p in self.phases)  # type: ignore[arg-type]

    def check(self, lambda0: float) -> ConfigurationError | None:
        """The error a run at eigenvalue lambda0 [1/s^2] would hit, or None.

        A timed phase shorter than the transition ramp cannot be ramped into.
        """
        period = linear_period(lambda0)
        ramp = period / 4.0 if self.transition is None else float(self.transition)
        for p in self.phases:
            length = (
                p.duration
                if p.duration is not None
                else (p.periods * period if p.periods is not None else None)
            )
            if length is not None and ramp > 0 and length < ramp - 1e-12:
                return ConfigurationError(
                    f"phase '{p.name}' lasts {length:.4g} s, shorter than the {ramp:.4g} s "
                    "transition ramp; lengthen it or shorten `transition`"
                )
        return None

    def start(self, n: int, lambda0: ArrayLike) -> ScheduleState:
        """Runtime state for a batch of runs with n modes at eigenvalues lambda0 [1/s^2], (nb,).

        Raises:
            ConfigurationError: See :meth:`check` (the first failing system).
        """
        lam = np.atleast_1d(np.asarray(lambda0, dtype=float))
        for value in lam:
            err = self.check(float(value))
            if err is not None:
                raise err
        return ScheduleState(self, n, lam)


class ScheduleState:
    """The evolving state of a :class:`DampingSchedule` for a batch of nb runs.

    xi(t) and its derivatives are pure functions of t between phase switches, so they may be
    evaluated at intermediate integration stages; switches happen only at step boundaries
    through :meth:`advance`. Every system has its own period, ramp, phase and switch times;
    every formula is elementwise, so a system's numbers do not depend on its batch.

    Args:
        schedule: The schedule.
        n: Number of modes (joints).
        lambda0: One-mode eigenvalue of each system [1/s^2], (nb,).
    """

    def __init__(self, schedule: DampingSchedule, n: int, lambda0: FloatArray) -> None:
        self.schedule = schedule
        self.n = n
        #: xi of every phase, (phases, n).
        self.xis = np.array([p.xi_vector(n) for p in schedule.phases])
        nb = len(lambda0)
        self.nb = nb
        #: Oscillation period 2 pi / sqrt(lambda0) [s], (nb,).
        self.period = linear_period(lambda0)
        #: Ramp time [s], (nb,).
        quarter = self.period / 4.0
        self.ramp = quarter if schedule.transition is None else np.full(nb, float(schedule.transition))
        self.index = np.zeros(nb, dtype=np.int64)
        self.switch = np.zeros(nb)
        self.has_from = np.zeros(nb, dtype=bool)
        self.xi_from = np.zeros((nb, n))
        self.switch_times: list[list[float]] = [[0.0] for _ in range(nb)]
        self._ramp_end = -np.inf  # latest end of a ramp in progress, over the batch
        self._phi: dict[int, FloatArray] = {}
        self._triggers: dict[bool, tuple[np.ndarray, FloatArray, FloatArray]] = {}
        #: Whether each phase ends on an amplitude trigger, (phases,).
        self.waits = np.array([p.until_amplitude is not None for p in schedule.phases])
        self._update_checks(np.arange(nb))
        w0 = 2.0 * np.pi / self.period
        #: lambda0 of the envelope the amplitude trigger computes, (nb,).
        self._lambda_envelope = w0 * w0

    def _update_checks(self, systems: np.ndarray) -> None:
        """Earliest time each system's phase may end (inf: never), for :meth:`pending`."""
        if not hasattr(self, "next_check"):
            self.next_check = np.full(self.nb, np.inf)
            #: Switches so far, over the batch (a cheap test of "anything changed").
            self.switches = 0
        for b in systems.tolist():
            p = int(self.index[b])
            ph = self.schedule.phases[p]
            start = float(self.switch[b])
            if p >= self.last:
                when = np.inf
            elif ph.duration is not None:
                when = start + ph.duration
            elif ph.periods is not None:
                when = start + ph.periods * float(self.period[b])
            elif ph.until_amplitude is not None:
                when = start + float(self.ramp[b])
            else:
                when = np.inf
            # a little early: the exact test (with its tolerance) is made by pending/advance
            self.next_check[b] = when - 1e-6 * max(1.0, abs(when)) if np.isfinite(when) else when
        #: The earliest :attr:`next_check` [s].
        self.first_check = float(np.min(self.next_check))

    @property
    def steady_after(self) -> float:
        """Time from which no ramp is in progress for any system [s]."""
        return self._ramp_end

    def target(self) -> FloatArray:
        """Xi of each system's current phase, (nb, n) (its value outside ramps)."""
        return self.xis[self.index]

    @property
    def last(self) -> int:
        """Index of the last phase."""
        return len(self.schedule.phases) - 1

    def xi(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Damping ratio, its rate and curvature at times t of any shape S, each S + (nb, n).

        Valid for times at or after each system's last switch (the current phase).
        """
        tt = np.asarray(t, dtype=float)[..., None]  # (*S, 1)
        target = self.xis[self.index]  # (nb, n)
        shape = tt.shape[:-1] + target.shape
        if not self.has_from.any() or float(np.min(tt)) >= self._ramp_end:
            zero = np.zeros(shape)
            return np.broadcast_to(target, shape), zero, zero
        out = np.empty((3,) + shape)
        ramp_values(tt.reshape(-1), self.switch, self.ramp, self.has_from, self.xi_from, target,
               out.reshape((3, -1) + target.shape))
        return out[0], out[1], out[2]

    def _ramp_transition(self, p: int) -> FloatArray:
        """Phi (nb, 2, 2) of one joint's desired motion over the ramp from phase p into p + 1.

        (e, de/dt) at the ramp's end = Phi (e, de/dt) at its start (:func:`ramp_transition`);
        for per-mode xi the mode with the smallest xi.
        """
        cached = self._phi.get(p)
        if cached is None:
            cur, nxt = self.xis[p], self.xis[p + 1]
            i = int(np.argmin(cur))
            cached = self._phi[p] = ramp_transition(float(cur[i]), float(nxt[i]),
                                                    2.0 * np.pi / self.period, self.ramp)
        return cached

    def trigger_amplitude(self, e: FloatArray, de: FloatArray, t: float, systems: np.ndarray,
                          per_mode: bool = False) -> FloatArray:
        """The amplitude an amplitude trigger compares with its target [rad], per system.

        For an amplitude-triggered phase followed by a ramp, the amplitude the oscillation
        will have once the ramp into the next phase is over, so that the next phase runs at
        the target; otherwise the envelope at xi(t) (SPEC §3's a_i for per-mode xi).

        Args:
            e: q_d - q* of the selected systems, (S, n).
            de: dq_d of the selected systems, (S, n).
            t: Time [s] (a step boundary).
            systems: Indices of the selected systems, (S,).
            per_mode: Whether the schedule gives different xi to different modes.
        """
        use, xi_next, phi = self._trigger_phases(per_mode)
        index = self.index[systems]
        if per_mode or use[index].all():
            xi_now = np.zeros(self.nb)
        else:  # the envelope at the current xi (of the first mode)
            xi_now = np.ascontiguousarray(self.xi(t)[0][:, 0])
        out = np.empty(len(systems))
        trigger_amplitudes(np.ascontiguousarray(e, dtype=float), np.ascontiguousarray(de, dtype=float),
                            np.asarray(systems, dtype=np.int64), self.index, use, xi_next, phi, xi_now,
                            self._lambda_envelope, out)
        return out

    def _trigger_phases(self, per_mode: bool) -> tuple[np.ndarray, FloatArray, FloatArray]:
        """What the amplitude trigger needs per phase (cached).

        Whether it looks past the ramp into the next phase, that phase's xi, and the ramp's
        transition (phases, nb, 2, 2) (zero where unused).
        """
        cache = self._triggers
        if per_mode not in cache:
            phases = self.schedule.phases
            use = np.array([not per_mode and ph.until_amplitude is not None and p < self.last
                            and self.schedule.transition != 0.0 for p, ph in enumerate(phases)])
            xi_next = np.array([float(self.xis[p + 1][0]) if u else 0.0 for p, u in enumerate(use)])
            phi = np.zeros((len(phases), self.nb, 2, 2))
            for p in np.flatnonzero(use).tolist():
                phi[p] = self._ramp_transition(p)
            cache[per_mode] = (use, xi_next, phi)
        return cache[per_mode]

    def pending(self, t: float) -> np.ndarray:
        """Systems whose phase may end at step boundary t (not in the last phase, and armed).

        An amplitude-triggered phase is armed once its own ramp is over.
        """
        out = self.next_check <= t
        if not out.any():
            return out
        elapsed = t - self.switch
        tol = 1e-9 * max(1.0, abs(t))
        out &= self.index < self.last
        for p in np.unique(self.index[out]).tolist():
            ph = self.schedule.phases[p]
            sel = out & (self.index == p)
            if ph.until_amplitude is not None:
                out[sel] = elapsed[sel] >= self.ramp[sel] - tol
            elif ph.duration is None and ph.periods is None:
                out[sel] = False
        return out

    def advance(self, t: float, amplitude: FloatArray, systems: np.ndarray
                ) -> tuple[np.ndarray, dict[int, ConfigurationError]]:
        """Check the end condition of the selected systems' phases at step boundary t; switch.

        Args:
            t: Time [s] (a step boundary).
            amplitude: :meth:`trigger_amplitude` of the selected systems (NaN where unused).
            systems: Indices of the selected systems (usually :meth:`pending`).

        Returns:
            The systems that switched, and the systems whose amplitude-triggered phase gave
            up waiting (``max_duration``) with their errors.
        """
        elapsed = t - self.switch[systems]
        tol = 1e-9 * max(1.0, abs(t))
        done = np.zeros(len(systems), dtype=bool)
        failures: dict[int, ConfigurationError] = {}
        index = self.index[systems]
        for p in np.unique(index).tolist():
            sel = index == p
            ph = self.schedule.phases[p]
            if ph.duration is not None:
                done[sel] = elapsed[sel] >= ph.duration - tol
            elif ph.periods is not None:
                done[sel] = elapsed[sel] >= ph.periods * self.period[systems[sel]] - tol
            elif ph.until_amplitude is not None:
                # growing if any mode injects energy (per-mode phases damp the other modes)
                growing = float(np.min(self.xis[p])) < 0
                a = amplitude[sel]
                done[sel] = a >= ph.until_amplitude if growing else a <= ph.until_amplitude
                if ph.max_duration is not None:
                    late = ~done[sel] & (elapsed[sel] > ph.max_duration)
                    for b, waited, amp in zip(systems[sel][late].tolist(), elapsed[sel][late].tolist(),
                                              a[late].tolist(), strict=True):
                        failures[b] = ConfigurationError(
                            f"phase '{ph.name}' waited {waited:.3g} s for the amplitude to reach "
                            f"{ph.until_amplitude} rad but it is {amp:.3g} rad; choose a larger |xi| "
                            "or a smaller target"
                        )
        switched = systems[done]
        if switched.size:
            self.xi_from[switched] = self.xi(t)[0][switched]
            self.index[switched] += 1
            self.switch[switched] = t
            self.has_from[switched] = True
            for b in switched.tolist():
                self.switch_times[b].append(t)
            if self.schedule.transition != 0.0:
                self._ramp_end = max(self._ramp_end, float(np.max(t + self.ramp[switched])))
            self.switches += len(switched)
            self._update_checks(switched)
        return switched, failures

    def phase_spans(self, b: int, t_end: float) -> list[tuple[str, float, float]]:
        """(name, start, end) of every phase system b entered so far."""
        times = self.switch_times[b]
        ends = times[1:] + [t_end]
        return [(self.schedule.phases[i].name, times[i], ends[i]) for i in range(len(times))]

    def state_dict(self) -> dict[str, object]:
        """Everything that evolves during a run (for checkpoints)."""
        return {"index": self.index.copy(), "switch": self.switch.copy(), "has_from": self.has_from.copy(),
                "xi_from": self.xi_from.copy(), "switch_times": [list(s) for s in self.switch_times],
                "ramp_end": self._ramp_end, "switches": self.switches}

    def load_state_dict(self, state: dict[str, object]) -> None:
        """Restore :meth:`state_dict`."""
        self.index = np.array(state["index"])
        self.switch = np.array(state["switch"])
        self.has_from = np.array(state["has_from"])
        self.xi_from = np.array(state["xi_from"])
        self.switch_times = [list(s) for s in state["switch_times"]]  # type: ignore[attr-defined]
        self._ramp_end = float(state["ramp_end"])  # type: ignore[arg-type]
        self.switches = int(state["switches"])  # type: ignore[call-overload]
        self._update_checks(np.arange(self.nb))
