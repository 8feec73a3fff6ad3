"""The paper's law: one-mode generator, motor filter and motor PD (Petit et al. 2012, §4).

The desired link motion is the shaped one-mode system of eq. (16), excited and stopped by
a damping schedule xi(t) (SPEC §3); the motor filter (eq. 17-18) and the PD controller with
feed-forward (eq. 19-20) come from :class:`~sea_pin.laws.tracking.FilteredTracking`. The
evaluation window is whole periods of the sustain phase, after its ramp (SPEC §7).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._validation import FloatArray
from ..dynamics.schedule import DampingSchedule, Phase
from ..errors import ConfigurationError, SeaPinError
from .base import DesiredTrajectory, Systems
from .generator import LinkChunk, LinkGenerator, Seed
from .tracking import FilteredTracking


def sustain_end(
    phase: Phase, is_last: bool, t_s: float, period: float, dt: float, j: int, last_index: int
) -> float:
    """Time [s] at which a sustain phase entered at sample j (time t_s) ends.

    The first sample at which :meth:`~sea_pin.dynamics.schedule.ScheduleState.advance` would
    end it (duration or periods), or the run's end.
    """
    t_end = last_index * dt
    if is_last:
        return t_end
    length = phase.duration if phase.duration is not None else float(phase.periods) * period  # type: ignore[arg-type]
    kk = max(j + 1, j + int(length / dt) - 3)
    while kk <= last_index:
        t = kk * dt
        if t - t_s >= length - 1e-9 * max(1.0, abs(t)):
            return t
        kk += 1
    return t_end


def evaluation_window(
    t_start: float, end: float, ramp: float, period: float, t_last: float
) -> tuple[float, float]:
    """Whole periods of a phase [t_start, end] after its ramp; all of it if shorter (SPEC §7)."""
    t1 = min(t_start + ramp, end)
    whole = np.floor((end - t1) / period + 1e-9)
    t2 = t1 + whole * period if whole >= 1 else end
    return float(t1), float(min(t2, t_last))


class PaperLaw(FilteredTracking):
    """The method of the paper as a closed-loop law.

    Args:
        schedule: Damping schedule (default: excite to 0.5 rad, sustain 4 periods, stop).
        seed: Initial velocity seed of the generator (SPEC §4).
        feedforward: "continuous" (default), "average", "sample" (see
            :func:`~sea_pin.laws.pd.stage_feedforward`) or "quartic"
            (:func:`~sea_pin.laws.pd.quartic_feedforward`).
        plain: Integrate the generator step by step even where its sample maps apply (equal to
            rounding; for tests).
    """

    name = "paper"

    def __init__(
        self,
        schedule: DampingSchedule | None = None,
        seed: Seed | None = None,
        feedforward: str = "continuous",
        plain: bool = False,
    ) -> None:
        super().__init__(feedforward)
        self.plain = plain
        self.schedule = schedule or DampingSchedule.excite_sustain_stop()
        self.seed = seed or Seed()
        self.sustain_k = self.schedule.index("sustain")
        if self.sustain_k is not None:
            p = self.schedule.phases[self.sustain_k]
            if self.sustain_k + 1 < len(self.schedule.phases) and p.duration is None and p.periods is None:
                raise ConfigurationError(
                    f"the sustain phase '{p.name}' is followed by another phase but has no duration or "
                    "periods: the evaluation window needs its length; give it `periods` or `duration`"
                )

    def start(self, systems: Systems) -> FloatArray:
        """Set up the generator and, without a sustain phase, the whole-run window."""
        x0 = super().start(systems)
        if self.sustain_k is None:
            for b, period in enumerate(self.generator.sched.period):
                self.window[b] = evaluation_window(0.0, systems.t_end, 0.0, float(period), systems.t_end)
        else:
            self.window[:] = np.nan
        return x0

    def motion_start(self) -> LinkChunk:
        """q_d(0) = q*, dq_d(0) = epsilon e (SPEC §4)."""
        s = self.systems
        self.generator = LinkGenerator(
            s,
            self.schedule,
            self.seed,
            self.m,
            snap=self.filter.needs_snap,
            plain=self.plain,
        )
        g = self.generator
        e, de = (x[None] for x in g.initial())
        xi, dxi, ddxi = (x[None] for x in g.sched.xi(0.0))
        dde, ddde, dddde = g.derivatives(e, de, xi, dxi, ddxi)
        empty = np.empty((1, self.m, 4) + e.shape[1:])
        return LinkChunk(
            q=g.q_star + e,
            dq=de,
            ddq=dde,
            dddq=ddde,
            ddddq=dddde,
            stage_q=empty,
            stage_dq=empty,
            stage_ddq=empty,
            xi=xi,
            dxi=dxi,
            amplitude=g.amplitude(e, de, xi),
            trigger=np.full((1, s.nb), np.nan),
            phase=np.zeros((1, s.nb), dtype=np.int64),
        )

    def motion(self, k0: int, G: int) -> LinkChunk:
        """Eq. (16) over G samples; fixes each system's window when it enters the sustain phase."""
        before = self.generator.sched.index.copy()
        chunk = self.generator.advance(k0, G)
        if self.sustain_k is not None:
            prev = np.concatenate((before[None], chunk.phase[:-1]))
            entered = (chunk.phase == self.sustain_k) & (prev != self.sustain_k)
            sched = self.generator.sched
            phase = self.schedule.phases[self.sustain_k]
            is_last = self.sustain_k + 1 == len(self.schedule.phases)
            dt, last = self.systems.dt, self.systems.steps
            for c, b in zip(*np.nonzero(entered), strict=True):
                j = k0 + int(c) + 1
                period, ramp = float(sched.period[b]), float(sched.ramp[b])
                end = sustain_end(phase, is_last, j * dt, period, dt, j, last)
                self.window[b] = evaluation_window(j * dt, end, ramp, period, last * dt)
        return chunk

    def motion_failures(self) -> dict[int, SeaPinError]:
        """Generator divergence, or an amplitude trigger that gave up waiting."""
        return self.generator.failures

    def phases(self, b: int) -> list[tuple[str, float, float]]:
        """The schedule's phases system b went through."""
        return self.generator.sched.phase_spans(b, self.systems.t_end)

    def unfinished(self, b: int) -> str:
        """Why system b never reached its evaluation window."""
        g = self.generator
        p = self.schedule.phases[int(g.sched.index[b])]
        amp = float(np.max(self.buffer["amplitude"][-1:, b])) if "amplitude" in self.buffer else float("nan")
        target = next((ph.until_amplitude for ph in self.schedule.phases if ph.until_amplitude), None)
        goal = f" of the {target} rad target" if target is not None else ""
        return (
            f"the run ended at t={self.systems.t_end:.4g} s in phase '{p.name}', before the sustain "
            f"phase's evaluation window (desired amplitude {amp:.3g} rad{goal}); lengthen the run "
            "(--duration) or excite faster (a more negative xi)"
        )

    def info(self, b: int) -> dict[str, Any]:
        """The generator's substeps and the ramp time of system b."""
        return {"generator_substeps": self.m, "ramp": float(self.generator.sched.ramp[b])}

    def desired_trajectory(self, b: int) -> DesiredTrajectory:
        """System b's desired trajectory over the whole run (runs that keep time series)."""
        d = self.desired(b)
        T = len(d["q_d"])
        return DesiredTrajectory(
            t=np.arange(T) * self.systems.dt,
            q_d=d["q_d"],
            dq_d=d["dq_d"],
            ddq_d=d["ddq_d"],
            dddq_d=d["dddq_d"],
            tau_d=d["tau_d"],
            dtau_d=d["dtau_d"],
            theta_d=d["theta_d"],
            dtheta_d=d["dtheta_d"],
            ddtheta_d=d["ddtheta_d"],
            xi=d["xi"],
            dxi=d["dxi"],
            amplitude=d["amplitude"],
            phase_index=d["phase_index"],
            trigger_amplitude=d["trigger_amplitude"],
            phase_spans=self.phases(b),
            lambda0=float(self.systems.lambda0[b]),
            ramp=float(self.generator.sched.ramp[b]),
        )

    def state_dict(self) -> dict[str, Any]:
        """The tracking state plus the generator's."""
        return {**super().state_dict(), "generator": self.generator.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`."""
        super().load_state_dict(state)
        self.generator.load_state_dict(state["generator"])

