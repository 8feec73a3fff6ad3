"""Laws that generate a desired link motion, filter it into motor trajectories and track them.

:class:`FilteredTracking` is the common part of the paper's law and the NNM law: a desired
link motion q_d(t) (from a subclass, a chunk of samples at a time, with its derivatives and
its values at the RK4 stages between samples) goes through the motor filter (eq. 17-18,
:class:`~sea_pin.laws.motor_filter.MotorFilter`) to theta_d, and the motor PD controller with
feed-forward (eq. 19-20, :mod:`sea_pin.laws.pd`) tracks it. The plant starts in the desired
state (q_d, dq_d, theta_d, dtheta_d)(0), so no transient is excited at t = 0 (SPEC §3).
"""

from __future__ import annotations

from abc import abstractmethod
from typing import Any

import numpy as np

from .._validation import FloatArray
from ..budget import check_work
from ..errors import ConfigurationError
from .base import Command, Controller, PlantState, Reference, Systems
from .generator import LinkChunk
from .motor_filter import MotorFilter, filter_substeps, torque_rates
from .pd import (
    FEEDFORWARD_MODES,
    feedforward,
    pd_feedback,
    quartic_feedforward,
    quartic_stencils,
    stage_feedforward,
)

#: Largest number of system-substeps (samples x substeps x systems) of desired motion generated
#: in one block: its RK4-stage arrays take ~50 float64 per system-substep and joint, so a block
#: stays within ~13 MiB per joint however fine the filter's substeps (h K/D <= 0.5) are.
GENERATE_BLOCK = 1 << 15


class FilteredTracking(Controller):
    """Desired link motion -> motor filter -> motor PD with feed-forward (eq. 17-20).

    Subclasses implement :meth:`motion_start`, :meth:`motion` and :meth:`motion_substeps`.

    Args:
        feedforward: How the feed-forward B ddtheta_d + tau_v is applied within a sample:
            "continuous" (default), "average" or "sample" (:func:`~sea_pin.laws.pd.stage_feedforward`),
            or "quartic" (:func:`~sea_pin.laws.pd.quartic_feedforward`).
    """

    name = "tracking"

    def __init__(self, feedforward: str = "continuous") -> None:
        if feedforward not in FEEDFORWARD_MODES:
            raise ConfigurationError(
                f"feedforward={feedforward!r}: expected one of {list(FEEDFORWARD_MODES)}"
            )
        self.feedforward = feedforward

    # ------------------------------------------------------------------ subclass API
    def motion_substeps(self, systems: Systems) -> int:
        """RK4 substeps per sample of the desired motion (and of the filter)."""
        return self._filter_m

    @abstractmethod
    def motion_start(self) -> LinkChunk:
        """The desired motion at t = 0 as a chunk of one sample (stage fields unused)."""

    @abstractmethod
    def motion(self, k0: int, G: int) -> LinkChunk:
        """The desired motion at samples k0+1 .. k0+G, with its RK4 stage values."""

    def motion_failures(self) -> dict[int, Any]:
        """Systems whose desired motion failed (generator divergence, ...), with the error."""
        return {}

    # ------------------------------------------------------------------ Controller
    def start(self, systems: Systems) -> FloatArray:
        """Set up the filter and the desired motion; the plant starts in the desired state."""
        super().start(systems)
        self.filter = MotorFilter(systems.K, systems.D)
        ms = {filter_substeps(r.params.stiffness, r.params.damping, systems.dt) for r in systems.models}
        if len(ms) > 1:
            raise ConfigurationError(
                f"the systems need different filter substeps {sorted(ms)} (h K/D <= 0.5); run "
                "them in separate batches (sea_pin.studies.sweep groups them)"
            )
        self._filter_m = ms.pop()
        self.m = self.motion_substeps(systems)
        check_work(
            f"the desired motion and motor filter of {systems.nb} run(s) x {systems.steps + 1} samples x "
            f"{self.m} RK4 substeps (h K/D <= 0.5 with K = {systems.models[0].params.stiffness.tolist()} "
            f"Nm/rad, D = {systems.models[0].params.damping.tolist()} Nms/rad)",
            float(systems.nb) * systems.steps * self.m,
            "raise the spring damping D or lower the stiffness K, shorten the run, or coarsen the grid",
        )
        self.omega0 = np.sqrt(np.where(np.isfinite(systems.lambda0), systems.lambda0, 1.0))
        self._kp, self._kd, self._B = systems.kp, systems.kd, systems.B
        first = self.motion_start()
        tau, dtau, ddtau = torque_rates(
            systems.backend.rnea, self.omega0, first.q, first.dq, first.ddq, first.dddq, first.ddddq
        )
        self.delta = self.filter.initial_delta(tau[0])
        self._tau_last = tau[0]  # tau_d at the last sample generated
        self.buffer: dict[str, FloatArray] = {}
        self.buffer_start = 0
        self.generated = 0
        self._append(first, tau, dtau, ddtau, self.delta[None])
        self.record: dict[str, list[FloatArray]] | None = (
            {k: [v] for k, v in self.buffer.items()} if systems.keep else None
        )
        b = self.buffer
        return np.concatenate((b["q_d"][0], b["dq_d"][0], b["theta_d"][0], b["dtheta_d"][0]), axis=1)

    def _append(
        self, chunk: LinkChunk, tau: FloatArray, dtau: FloatArray, ddtau: FloatArray | None, delta: FloatArray
    ) -> dict[str, FloatArray]:
        th, dth, ddth = self.filter.motor_trajectory(chunk.q, chunk.dq, chunk.ddq, delta, tau, dtau, ddtau)
        rows = {
            "q_d": chunk.q,
            "dq_d": chunk.dq,
            "ddq_d": chunk.ddq,
            "dddq_d": chunk.dddq,
            "tau_d": tau,
            "dtau_d": dtau,
            "theta_d": th,
            "dtheta_d": dth,
            "ddtheta_d": ddth,
            "ff": feedforward(self._B, ddth, tau),
            "xi": chunk.xi,
            "dxi": chunk.dxi,
            "amplitude": chunk.amplitude,
            "trigger_amplitude": chunk.trigger,
            "phase_index": chunk.phase,
        }
        for key, value in rows.items():
            old = self.buffer.get(key)
            self.buffer[key] = value if old is None else np.concatenate((old, value))
        return rows

    def _generate(self, upto: int) -> None:
        """Desired signals up to sample ``upto`` (inclusive), in blocks of :data:`GENERATE_BLOCK`."""
        block = max(1, GENERATE_BLOCK // (self.m * self.systems.nb))
        while self.generated < upto:
            self._generate_block(min(upto, self.generated + block))

    def _generate_block(self, upto: int) -> None:
        G = upto - self.generated
        chunk = self.motion(self.generated, G)
        for b, exc in self.motion_failures().items():
            self.failures.setdefault(b, exc)
        h = self.systems.dt / self.m
        rnea = self.systems.backend.rnea
        c = chunk
        tau, dtau, ddtau = torque_rates(rnea, self.omega0, c.q, c.dq, c.ddq, c.dddq, c.ddddq)
        # tau_d at every RK4 stage of the filter, (G, 4m, nb, n): a step's first stage is the sample it
        # starts from, whose tau_d is known (the previous one of each sample); the rest in one call
        shape = (G, 4 * self.m) + chunk.stage_q.shape[3:]
        q_st, v_st, a_st = (x.reshape(shape)[:, 1:] for x in (chunk.stage_q, chunk.stage_dq, chunk.stage_ddq))
        tau_st = np.concatenate((np.concatenate((self._tau_last[None], tau[:-1]))[:, None],
                                 rnea(q_st, v_st, a_st)), axis=1)
        self._tau_last = tau[-1]
        deltas = self.filter.integrate(self.delta, tau_st.reshape((G * self.m, 4) + shape[2:]), h)
        delta = deltas[self.m - 1 :: self.m]
        self.delta = deltas[-1]
        rows = self._append(chunk, tau, dtau, ddtau, delta)
        if self.record is not None:
            for key, value in rows.items():
                self.record[key].append(value)
        self.generated = upto

    def prepare(self, k0: int, k1: int) -> None:
        """Desired signals and the stage feed-forward of samples k0 .. k1 - 1."""
        last = self.systems.steps
        quartic = self.feedforward == "quartic"
        if quartic:  # the samples its stencils need
            first, degree = quartic_stencils(k0, min(k1, last + 1), last)
            keep_from, upto = int(first[0]), int(first[-1]) + degree
        else:  # one sample each side
            keep_from, upto = max(k0 - 1, 0), min(k1, last)
        self._generate(upto)
        if keep_from > self.buffer_start:
            cut = keep_from - self.buffer_start
            self.buffer = {k: v[cut:] for k, v in self.buffer.items()}
            self.buffer_start = keep_from
        if quartic:
            stages = quartic_feedforward(self.buffer["ff"], self.buffer_start, k0, min(k1, last + 1), last,
                                         self.systems.substeps)
        else:
            lo = keep_from - self.buffer_start
            hi = min(k1, last) - self.buffer_start + 1
            stages = stage_feedforward(
                self.buffer["ff"][lo:hi], self.feedforward, self.systems.substeps, first=k0 == 0,
                last=k1 > last
            )
        self._ff_stages = np.swapaxes(stages, 1, 2)  # (samples, nb, 2m + 1, n)
        self._k0 = k0
        self._theta_d = self.buffer["theta_d"]
        self._dtheta_d = self.buffer["dtheta_d"]

    def control(self, k: int, t: float, state: PlantState) -> Command:
        """Eq. (19): the PD on the sampled state, the feed-forward at the stage times."""
        i = k - self.buffer_start
        held = pd_feedback(self._kp, self._kd, state.theta, state.dtheta, self._theta_d[i], self._dtheta_d[i])
        return Command(held, self._ff_stages[k - self._k0])

    def reference(self, k0: int, k1: int) -> Reference:
        """q_d, theta_d and the desired amplitude at samples k0 .. k1 - 1."""
        sl = slice(k0 - self.buffer_start, k1 - self.buffer_start)
        b = self.buffer
        return Reference(b["q_d"][sl], b["theta_d"][sl], b["amplitude"][sl])

    def desired(self, b: int) -> dict[str, FloatArray]:
        """System b's recorded desired signals over the whole run (``systems.keep``)."""
        if self.record is None:
            raise ConfigurationError("the desired signals are recorded only for runs that keep time series")
        return {k: np.concatenate(v)[:, b] for k, v in self.record.items()}

    def state_dict(self) -> dict[str, Any]:
        """Filter state, buffers and recorded signals (for checkpoints)."""
        return {
            "delta": self.delta.copy(),
            "tau_last": self._tau_last.copy(),
            "buffer": dict(self.buffer),
            "buffer_start": self.buffer_start,
            "generated": self.generated,
            "failures": dict(self.failures),
            "window": self.window.copy(),
            "record": None if self.record is None else {k: list(v) for k, v in self.record.items()},
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`."""
        self.delta = state["delta"]
        self._tau_last = state["tau_last"]
        self.buffer = dict(state["buffer"])
        self.buffer_start = state["buffer_start"]
        self.generated = state["generated"]
        self.failures = dict(state["failures"])
        self.window = state["window"].copy()
        self.record = state["record"]
