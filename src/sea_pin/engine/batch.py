"""Batched engine: many independent runs (grid points) advanced together.

Same numerics as the reference path (:func:`sea_pin.studies.experiment.run_experiment`): the
generator's RK4 with the same substeps rule (h K/D <= 0.5), the amplitude trigger at step
boundaries, the PD controller with zero-order hold plus the feed-forward ("continuous",
"average" or "sample") at the RK4 stage times as in
:func:`sea_pin.studies.experiment.stage_feedforward`, and the RK4 plant with the same substeps.
The systems share one Pinocchio model (only K differs); K, D, B, lambda0 and the schedule
state are per-system arrays of shape (B,) or (n, B).

The work is organised in time chunks of a few dozen to a thousand samples, so that every
rigid-body term except the plant's comes from a few large Pinocchio calls:

1. *Link generator*, step by step, numpy over the batch. With equal xi the desired link
   motion obeys q_dd = -2 xi w0 q_d' - lambda0 (q_d - q*) (eq. 16 with K_d = lambda0 M,
   D_d = 2 xi w0 M), which does not involve the filter state, so its RK4 stages need no
   Pinocchio call. The amplitude trigger and the phase switches are vectorised too.
2. *Filter and feed-forward*, for the whole chunk: tau_d at every generator RK4 stage and
   the finite-difference stencil of d tau_d/dt from one ``rneaInParallel`` call; then the
   filter's RK4 (D delta' + K delta = tau_d, the same stage formulas) step by step.
3. *Plant*, step by step: ``abaInParallel`` at every RK4 stage (M(q) x = rnea(q, 0, x) - g(q)
   is used for the mass matrices only).
4. *Metrics* over the chunk: alpha, beta, the eigenvalue variation (mass matrices of the
   window samples from one batched RNEA), tracking errors, energy, limits.

Only per-point summaries are kept (memory grows with the batch, not with batch x steps;
a chunk holds about :data:`CHUNK_SYSTEM_SAMPLES` system-samples); time series only with
``keep_trajectories=True``.

Supported: equal xi over modes and D > 0 on every joint. Per-mode xi and D = 0 joints need
the reference engine (``engine="reference"``; :func:`sea_pin.studies.sweep.run_sweep` falls back
automatically).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from .._validation import FloatArray
from ..dynamics.model import SeaRobot
from ..dynamics.plant import DIVERGENCE_BOUND
from ..dynamics.schedule import DampingSchedule, ScheduleState, envelope_amplitude, ramp_transition
from ..dynamics.shaping import first_eigenvalue_batch, motor_loop_margin, shape_robot
from ..errors import ConfigurationError, ParameterError, SeaPinError
from ..laws.generator import generator_diverged, generator_divergence
from ..studies.experiment import Experiment, auto_substeps, stage_feedforward

#: Pinocchio threads used by default. One: on the 2-core target machine two OpenMP threads
#: made W2 slower (fork/join per call, spin-waiting while other jobs run). Use both cores
#: through processes instead: ``run_sweep(..., executor=ProcessPoolExecutor(2))`` (CLI
#: ``--workers 2``).
DEFAULT_THREADS = 1

#: Step of the "fd" d tau_d/dt along the line, as the largest joint motion s |dq| [rad].
FD_STEP = 3e-3

#: Batches smaller than this run Pinocchio on one thread.
SMALL_BATCH = 32

#: System-samples per time chunk (chunk length = this / batch size, within 8..1000 samples).
CHUNK_SYSTEM_SAMPLES = 32768

#: How d tau_d/dt is evaluated: "exact" = computeRNEADerivatives per system (the reference
#: formula); "fd" = 6th-order central difference of batched RNEA along the line
#: (q + s dq, dq + s ddq, ddq + s dddq) with s |dq| = FD_STEP; agrees with "exact" to ~1e-13.
DTAU_METHODS = ("exact", "fd")

#: Offsets of the "fd" stencil (in steps s).
_FD_OFFSETS = (-3.0, -2.0, -1.0, 1.0, 2.0, 3.0)

_POOLS: dict[int, tuple[Any, pin.ModelPool, int]] = {}


def model_pool(model: pin.Model, threads: int) -> pin.ModelPool:
    """A :class:`pinocchio.ModelPool` for ``model`` with at least ``threads`` datas (cached)."""
    key = id(model)
    hit = _POOLS.get(key)
    if hit is None or hit[0] is not model or hit[2] < threads:
        _POOLS.clear()
        hit = (model, pin.ModelPool(model, max(threads, 1)), max(threads, 1))
        _POOLS[key] = hit
    return hit[1]


def batch_supported(base: Experiment, robot: SeaRobot) -> str | None:
    """``None`` if the batched engine can run ``base``, else the reason it cannot."""
    schedule = base.resolved_schedule()
    if schedule.per_mode:
        return "per-mode xi (different xi per mode)"
    if np.any(robot.params.damping <= 0):
        return f"joints with D = 0 (damping={robot.params.damping.tolist()})"
    if base.passive:
        return "passive runs"
    if base.feedforward not in ("continuous", "average", "sample"):
        return f"feedforward={base.feedforward!r}"
    names = [p.name for p in schedule.phases]
    if "sustain" in names:
        k = names.index("sustain")
        p = schedule.phases[k]
        if k + 1 < len(names) and p.duration is None and p.periods is None:
            return "a sustain phase that ends on an amplitude trigger"
    return None


class _Schedule:
    """Many equal-xi :class:`sea_pin.dynamics.schedule.ScheduleState` objects at once.

    xi(t), dxi/dt, the trigger amplitude and the end conditions of
    :meth:`ScheduleState.advance` are evaluated for the whole batch with the same
    elementwise formulas; the rare switches themselves go through each system's own
    ScheduleState (which stays the authority on phases) and are copied back with
    :meth:`sync`.
    """

    def __init__(self, schedule: DampingSchedule, n: int, lambda0: FloatArray) -> None:
        self.schedule = schedule
        self.phases = schedule.phases
        self.xis = np.array([p.xi_vector(n)[0] for p in self.phases])
        b = lambda0.shape[0]
        self.period = 2.0 * np.pi / np.sqrt(lambda0)
        self.ramp = (self.period / 4.0 if schedule.transition is None
                     else np.full(b, float(schedule.transition)))
        # ScheduleState.trigger_amplitude's w0 and lambda0 (from the period)
        self.w0 = 2.0 * np.pi / self.period
        self.lam0 = self.w0 * self.w0
        self.index = np.zeros(b, dtype=np.int64)
        self.switch = np.zeros(b)
        self.has_from = np.zeros(b, dtype=bool)
        self.xi_from = np.zeros(b)
        self._phi: dict[int, FloatArray] = {}

    def xi(self, t: float) -> tuple[FloatArray, FloatArray]:
        """Damping ratio and its rate per system at time t (formulas of ScheduleState.xi)."""
        target = self.xis[self.index]
        ramped = self.has_from & (self.ramp != 0.0) & (t < self.switch + self.ramp)
        if not ramped.any():
            return target, np.zeros_like(target)
        ramp = np.where(ramped, self.ramp, 1.0)
        s = np.clip((t - self.switch) / ramp, 0.0, 1.0)
        s2 = s * s
        val = np.where(s <= 0.0, 0.0, s2 * s * (10.0 - 15.0 * s + 6.0 * s2))
        ds = np.where(s <= 0.0, 0.0, 30.0 * s2 * (1.0 - s) ** 2)
        diff = target - self.xi_from
        return (np.where(ramped, self.xi_from + val * diff, target),
                np.where(ramped, ds / ramp * diff, 0.0))

    def _transition(self, p: int) -> FloatArray:
        """Phi (B, 2, 2) of the ramp from phase p into p + 1 (ScheduleState._ramp_transition)."""
        if p not in self._phi:
            self._phi[p] = ramp_transition(float(self.xis[p]), float(self.xis[p + 1]), self.w0,
                                           self.ramp)
        return self._phi[p]

    def step_boundary(self, t: float, e: FloatArray, de: FloatArray, alive: np.ndarray
                      ) -> tuple[np.ndarray, FloatArray]:
        """Systems whose phase may end at step boundary t, and their trigger amplitudes.

        Mirrors :meth:`ScheduleState.trigger_amplitude` (equal xi) and the end conditions of
        :meth:`ScheduleState.advance` (including the max_duration give-up), elementwise.
        ``e = q_d - q*`` and ``de`` have shape (n, B). Returns the candidate mask and the
        amplitudes (NaN where no trigger is armed).
        """
        nph = len(self.phases)
        amp = np.full(self.index.shape, np.nan)
        cand = np.zeros(self.index.shape, dtype=bool)
        elapsed = t - self.switch
        tol = 1e-9 * max(1.0, abs(t))
        for p in np.unique(self.index[alive & (self.index + 1 < nph)]).tolist():
            sel = alive & (self.index == p)
            ph = self.phases[p]
            if ph.duration is not None:
                cand |= sel & (elapsed >= ph.duration - tol)
            elif ph.periods is not None:
                cand |= sel & (elapsed >= ph.periods * self.period - tol)
            elif ph.until_amplitude is not None:
                armed = sel & (elapsed >= self.ramp - tol)
                if not armed.any():
                    continue
                idx = np.flatnonzero(armed)
                ee, dd = e[:, idx], de[:, idx]
                lam0 = self.lam0[idx]
                if self.schedule.transition == 0.0:
                    xi = self.xi(t)[0][idx]
                else:
                    Phi = self._transition(p)[idx]
                    ee, dd = (Phi[:, 0, 0] * ee + Phi[:, 0, 1] * dd,
                              Phi[:, 1, 0] * ee + Phi[:, 1, 1] * dd)
                    xi = np.full(idx.shape, float(self.xis[p + 1]))
                a = np.max(envelope_amplitude(ee, dd, 0.0, lam0, xi), axis=0)
                amp[idx] = a
                growing = float(self.xis[p]) < 0
                done = a >= ph.until_amplitude if growing else a <= ph.until_amplitude
                if ph.max_duration is not None:
                    done |= elapsed[idx] > ph.max_duration
                cand[idx[done]] = True
        return cand, amp

    def sync(self, b: int, state: ScheduleState) -> None:
        """Copy system b's phase state from its (scalar) :class:`ScheduleState` after a switch."""
        self.index[b] = state.index
        self.switch[b] = state.switch_times[-1]
        self.has_from[b] = state.xi_from is not None
        if state.xi_from is not None:
            self.xi_from[b] = float(np.asarray(state.xi_from)[0])


def _sustain_end(phase: Any, is_last: bool, t_s: float, period: float, dt: float,
                 j: int, last_index: int) -> float:
    """Time the sustain phase entered at sample j (time t_s) ends (ScheduleState.advance rule)."""
    t_end = last_index * dt
    if is_last:
        return t_end
    length = phase.duration if phase.duration is not None else phase.periods * period
    kk = max(j + 1, j + int(length / dt) - 3)
    while kk <= last_index:
        t = kk * dt
        if t - t_s >= length - 1e-9 * max(1.0, abs(t)):
            return t
        kk += 1
    return t_end


def _window(t_start: float, end: float, ramp: float, period: float, t_last: float
            ) -> tuple[float, float]:
    """metrics.sustain_window for a known sustain span (or the whole run)."""
    t1 = min(t_start + ramp, end)
    whole = np.floor((end - t1) / period + 1e-9)
    t2 = t1 + whole * period if whole >= 1 else end
    return float(t1), float(min(t2, t_last))


def run_batch(
    base: Experiment,
    stiffness_list: ArrayLike,
    *,
    robot: SeaRobot | None = None,
    keep_trajectories: bool = False,
    num_threads: int | None = None,
    dtau: str = "fd",
) -> list[dict[str, Any]]:
    """Run ``base`` at every stiffness vector of ``stiffness_list`` (m, n) together.

    Args:
        base: The experiment (equal xi, D > 0 on every joint; see :func:`batch_supported`).
        stiffness_list: One stiffness vector K [Nm/rad] per row.
        robot: The base robot (default ``base.load_robot()``).
        keep_trajectories: Also return the time series (record key "trajectory").
        num_threads: Pinocchio threads (default :data:`DEFAULT_THREADS`).
        dtau: How d tau_d/dt is evaluated (:data:`DTAU_METHODS`): "fd" (default, batched;
            alpha, beta and final states agree with the reference to ~1e-13 relative) or
            "exact" (the reference's computeRNEADerivatives, one Python call per system and
            sample).

    Returns:
        One record per row, as :func:`sea_pin.studies.sweep.run_stiffness_batch`.

    Raises:
        ConfigurationError: If the experiment is not supported (use ``engine="reference"``).
    """
    robot = robot or base.load_robot()
    reason = batch_supported(base, robot)
    if reason is not None:
        raise ConfigurationError(
            f"the batched engine does not support {reason}; use engine='reference'"
        )
    if dtau not in DTAU_METHODS:
        raise ParameterError(f"dtau={dtau!r}: expected one of {list(DTAU_METHODS)}")
    threads = DEFAULT_THREADS if num_threads is None else int(num_threads)
    if threads < 1:
        raise ParameterError(f"num_threads={num_threads!r} must be a positive integer")
    ks = np.array(stiffness_list, dtype=float)
    if ks.ndim != 2 or ks.shape[1] != robot.n:
        raise ParameterError(f"stiffness_list has shape {ks.shape}, expected (m, {robot.n})")
    from ..studies.sweep import failed_point

    records: list[dict[str, Any] | None] = [None] * len(ks)
    robots: list[SeaRobot | None] = []
    groups: dict[tuple[int, int], list[int]] = {}
    dt = robot.params.dt
    for b, k in enumerate(ks):
        try:
            rb = robot.with_stiffness(k)
            rate = float(np.max(rb.params.stiffness / rb.params.damping))
            m = max(1, math.ceil(dt * rate / 0.5 - 1e-12))
            substeps = (auto_substeps(rb, shape_robot(rb, mode=base.mode, lambda0=base.lambda0))
                        if base.substeps is None
                        else int(base.substeps))
        except SeaPinError as exc:
            records[b] = failed_point(k, exc)
            robots.append(None)
            continue
        robots.append(rb)
        groups.setdefault((m, substeps), []).append(b)
    for (m, substeps), idx in sorted(groups.items()):
        members = [rb for rb in (robots[b] for b in idx) if rb is not None]
        out = _Group(base, robot, members, m, substeps, threads, keep_trajectories, dtau).run()
        for b, rec in zip(idx, out, strict=True):
            records[b] = rec
    return records  # type: ignore[return-value]


class _Group:
    """All systems with m generator substeps and ``substeps`` plant substeps per sample."""

    def __init__(self, base: Experiment, robot: SeaRobot, robots: list[SeaRobot], m: int,
                 substeps: int, threads: int, keep: bool, dtau_method: str) -> None:
        self.base, self.robot, self.robots = base, robot, robots
        self.model = model = robot.model
        self.nb = nb = len(robots)
        # below a few dozen systems the OpenMP fork/join costs more than it saves
        self.threads = threads if nb >= SMALL_BATCH else 1
        self.pool = model_pool(model, self.threads)
        self.data = model.createData()
        self.n = n = robot.n
        self.m, self.substeps, self.keep, self.dtau_method = m, substeps, keep, dtau_method
        self.dt = dt = robot.params.dt
        self.schedule = schedule = base.resolved_schedule()
        self.records: list[dict[str, Any] | None] = [None] * nb
        # A generator (or set-up) failure ends a system at once and wins, as on the reference
        # path, which runs the whole generator before the plant. A plant divergence only stops
        # its plant: the record waits in `diverged` in case the generator fails later.
        self.gen_alive = np.ones(nb, dtype=bool)
        self.alive = np.ones(nb, dtype=bool)  # generator and plant
        self.diverged: dict[int, dict[str, Any]] = {}
        self.lam = np.ones(nb)  # placeholders stay for systems that fail in set-up
        self.states: list[ScheduleState | None] = []
        v0 = np.zeros((n, nb))
        self.K_eff = np.broadcast_to(np.eye(n), (nb, n, n)).copy()
        self.margins = np.full(nb, np.nan)
        seed = base.resolved_seed()
        setup_failures: list[tuple[int, SeaPinError, float]] = []
        for b, rb in enumerate(robots):
            lam = float("nan")
            try:
                sh = shape_robot(rb, mode=base.mode, lambda0=base.lambda0)
                lam = sh.lambda0
                state = schedule.start(n, sh.lambda0)
                v = seed.velocity(sh)
            except SeaPinError as exc:
                self.states.append(None)
                setup_failures.append((b, exc, lam))
                continue
            self.lam[b] = sh.lambda0
            self.K_eff[b] = sh.K_eff
            self.margins[b] = float(np.min(motor_loop_margin(
                rb.params.kp, rb.params.motor_inertia, float(sh.eigenvalues[-1]))))
            self.states.append(state)
            v0[:, b] = v
        for b, err, lam in setup_failures:
            self.fail(b, err, lam)

        def stack(name: str) -> FloatArray:
            return np.stack([np.asarray(getattr(rb.params, name), float) for rb in robots], axis=1)

        self.K, self.D, self.Bm = stack("stiffness"), stack("damping"), stack("motor_inertia")
        self.kp, self.kd = stack("kp"), stack("kd")
        self.defl_lim, self.torque_lim = stack("deflection_limit"), stack("torque_limit")
        self.q_star = np.array(robot.q_star)[:, None]
        self.w = np.sqrt(self.lam)
        self.sched = _Schedule(schedule, n, self.lam)
        steps = int(round(base.duration / dt))
        self.T = steps + 1
        self.t_end = steps * dt
        names = [p.name for p in schedule.phases]
        self.names = names
        self.sustain_k = names.index("sustain") if "sustain" in names else None
        self.lo = np.asarray(model.lowerPositionLimit, float)[:, None]
        self.hi = np.asarray(model.upperPositionLimit, float)[:, None]
        self.chunk = int(np.clip(CHUNK_SYSTEM_SAMPLES // max(nb, 1), 8, 1000))
        self.buf = np.empty((n, nb), order="F")
        # generator state at the latest sample
        self.q = np.repeat(self.q_star, nb, axis=1)
        self.dq = v0
        xi0, _ = self.sched.xi(0.0)
        self.delta = self.rnea(self.q, self.dq, self.accel(self.q, self.dq, xi0)) / self.K
        # accumulators
        self.win = np.full((nb, 2), np.nan)
        self.win_known = np.zeros(nb, dtype=bool)
        if self.sustain_k is None:
            for b in range(nb):
                self.win[b] = _window(0.0, self.t_end, 0.0, float(self.sched.period[b]), self.t_end)
            self.win_known[:] = True
        self.acc = {k: np.zeros(nb) for k in ("num_a", "den_a", "num_b", "energy", "energy_abs")}
        self.win_first = np.full(nb, np.nan)
        self.win_lastt = np.full(nb, np.nan)
        self.win_count = np.zeros(nb, dtype=np.int64)
        self.eig_max = np.zeros(nb)
        self.max_link = np.zeros(nb)
        self.max_motor = np.zeros(nb)
        self.max_amp = np.zeros(nb)
        self.lim_max = {k: np.full((n, nb), -np.inf)
                        for k in ("spring_deflection", "motor_torque", "joint_range")}
        self.lim_first = {k: np.full(nb, np.nan) for k in self.lim_max}
        # the last sample of the previous chunk, for the trapezoidal integrals
        self.carry: dict[str, Any] | None = None
        self.traj: dict[str, list[FloatArray]] = {k: [] for k in ("q", "dq", "theta", "dtheta",
                                                                  "tau_m")}

    # ------------------------------------------------------------------ helpers
    def fail(self, b: int, exc: SeaPinError, lam: float | None = None) -> None:
        """Mark system b failed in set-up or in its generator (the first such failure wins)."""
        if self.gen_alive[b]:
            from ..studies.sweep import failed_point

            self.records[b] = failed_point(self.robots[b].params.stiffness, exc,
                                           self.lam[b] if lam is None else lam)
            self.gen_alive[b] = self.alive[b] = False
            self.diverged.pop(b, None)

    def _state(self, b: int) -> ScheduleState:
        """System b's schedule state (every system that passed set-up has one)."""
        state = self.states[b]
        assert state is not None, b
        return state

    def plant_diverged(self, b: int, exc: SeaPinError) -> None:
        """Stop system b's plant; its record is ``exc`` unless its generator fails later."""
        if self.alive[b]:
            from ..studies.sweep import failed_point

            self.diverged[b] = failed_point(self.robots[b].params.stiffness, exc, self.lam[b])
            self.alive[b] = False

    def rnea(self, q: FloatArray, v: FloatArray, a: FloatArray) -> FloatArray:
        """RNEA over (n, ...) arrays (any trailing shape) with one ``rneaInParallel`` call."""
        q, v, a = np.broadcast_arrays(q, v, a)
        shape = q.shape
        cols = int(np.prod(shape[1:]))
        out = np.empty((self.n, cols), order="F")
        pin.rneaInParallel(self.threads, self.pool, q.reshape(self.n, cols),
                           v.reshape(self.n, cols), a.reshape(self.n, cols), out)
        return np.ascontiguousarray(out).reshape(shape)

    def mass(self, q: FloatArray) -> FloatArray:
        """M(q) for columns of q (n, N), shape (N, n, n), from M x = rnea(q, 0, x) - g(q)."""
        n, N = q.shape
        Q = np.repeat(q[:, None, :], n + 1, axis=1)
        A = np.zeros((n, n + 1, N))
        for i in range(n):
            A[i, i + 1] = 1.0
        out = self.rnea(Q, np.zeros_like(Q), A)
        M = np.transpose(out[:, 1:, :] - out[:, :1, :], (2, 0, 1))  # (N, row, column)
        return 0.5 * (M + np.swapaxes(M, 1, 2))

    def accel(self, q: FloatArray, dq: FloatArray, xi: FloatArray) -> FloatArray:
        """q_dd of eq. (16) with equal xi: -2 xi w0 dq - lambda0 (q - q*)."""
        q_star = self.q_star if q.ndim == 2 else self.q_star[:, None]
        return -2.0 * xi * self.w * dq - self.lam * (q - q_star)

    # ------------------------------------------------------------------ driver
    def run(self) -> list[dict[str, Any]]:
        """Run every chunk, then build the records."""
        T, C = self.T, self.chunk
        # desired signals of the samples k0 - 1 .. (rolling): start with sample 0
        xi0, dxi0 = self.sched.xi(0.0)
        des = self._desired_samples(self.q[:, None], self.dq[:, None], self.delta[:, None],
                                    xi0[None], dxi0[None])
        self.des = {k: np.concatenate([v[:, :1], v], axis=1) if v.ndim == 3 else
                    np.concatenate([v[:1], v]) for k, v in des.items()}
        x = np.stack([self.q, self.dq, self.des["theta_d"][:, 1], self.des["dtheta_d"][:, 1]])
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            for k0 in range(0, T, C):
                k1 = min(k0 + C, T)
                g = min(k1, T - 1) - k0
                if g > 0:
                    new = self._generate(k0, g)
                    self.des = {k: np.concatenate([v[:, -2:], new[k]], axis=1) if v.ndim == 3
                                else np.concatenate([v[-2:], new[k]]) for k, v in self.des.items()}
                else:
                    self.des = {k: v[:, -2:] if v.ndim == 3 else v[-2:] for k, v in self.des.items()}
                x = self._plant_and_metrics(k0, k1, x)
        return self._records(x)

    # ------------------------------------------------------------------ generator
    def _generate(self, k0: int, G: int) -> dict[str, FloatArray]:
        """Advance the generator by G steps from sample k0; desired signals of k0+1 .. k0+G."""
        n, nb, m, dt = self.n, self.nb, self.m, self.dt
        h = dt / m
        hs = h / 6.0
        sched, alive = self.sched, self.gen_alive
        SQ = np.empty((n, G, m, 4, nb))
        SV = np.empty_like(SQ)
        SA = np.empty_like(SQ)
        Qs = np.empty((n, G, nb))
        Vs = np.empty_like(Qs)
        XI = np.empty((G, nb))
        DXI = np.empty_like(XI)
        dead_after: dict[int, np.ndarray] = {}
        q, dq = self.q, self.dq
        for c in range(G):
            t = (k0 + c) * dt
            for s in range(m):
                ts = t + s * h
                xa = sched.xi(ts)[0]
                xb = sched.xi(ts + 0.5 * h)[0]
                xc = sched.xi(ts + h)[0]
                a1 = self.accel(q, dq, xa)
                q2 = q + 0.5 * h * dq
                v2 = dq + 0.5 * h * a1
                a2 = self.accel(q2, v2, xb)
                q3 = q + 0.5 * h * v2
                v3 = dq + 0.5 * h * a2
                a3 = self.accel(q3, v3, xb)
                q4 = q + h * v3
                v4 = dq + h * a3
                a4 = self.accel(q4, v4, xc)
                SQ[:, c, s, 0], SQ[:, c, s, 1], SQ[:, c, s, 2], SQ[:, c, s, 3] = q, q2, q3, q4
                SV[:, c, s, 0], SV[:, c, s, 1], SV[:, c, s, 2], SV[:, c, s, 3] = dq, v2, v3, v4
                SA[:, c, s, 0], SA[:, c, s, 1], SA[:, c, s, 2], SA[:, c, s, 3] = a1, a2, a3, a4
                q = q + hs * (dq + 2 * v2 + 2 * v3 + v4)
                dq = dq + hs * (a1 + 2 * a2 + 2 * a3 + a4)
            t_n = (k0 + c + 1) * dt
            bad = alive & generator_diverged(q - self.q_star, dq)
            for b in np.flatnonzero(bad).tolist():
                self.fail(b, generator_divergence(t_n, q[:, b]))
            cand, amp = sched.step_boundary(t_n, q - self.q_star, dq, alive)
            for b in np.flatnonzero(cand).tolist():
                st = self._state(b)
                try:
                    if st.advance(t_n, float(amp[b])):
                        sched.sync(b, st)
                        self._entered(b, k0 + c + 1)
                except SeaPinError as exc:
                    self.fail(b, exc)
            if not alive.all():
                # park dead systems at rest so that they stay finite (results are discarded)
                q = np.where(alive, q, self.q_star)
                dq = np.where(alive, dq, 0.0)
                dead_after[c] = ~alive.copy()
            Qs[:, c], Vs[:, c] = q, dq
            XI[c], DXI[c] = sched.xi(t_n)
        self.q, self.dq = q, dq
        # tau_d at every stage, and the extra points of the last sample, in one RNEA call
        Dl, TAU = self._filter(SQ, SV, SA, dead_after, h, hs)
        # tau_d at sample k0+c+1 is the first stage of step c+1 (same state, xi and q_dd)
        return self._desired_samples(Qs, Vs, Dl, XI, DXI, TAU[:, 1:, 0, 0])

    def _entered(self, b: int, j: int) -> None:
        """System b switched phase at sample j: fix its evaluation window on entering sustain."""
        if self.sustain_k is None or self.sched.index[b] != self.sustain_k or self.win_known[b]:
            return
        st = self._state(b)
        t_s = j * self.dt
        end = _sustain_end(self.schedule.phases[self.sustain_k],
                           self.sustain_k + 1 == len(self.names), t_s, st.period, self.dt, j,
                           self.T - 1)
        self.win[b] = _window(t_s, end, st.ramp, st.period, self.t_end)
        self.win_known[b] = True

    def _filter(self, SQ: FloatArray, SV: FloatArray, SA: FloatArray,
                dead_after: dict[int, np.ndarray], h: float, hs: float
                ) -> tuple[FloatArray, FloatArray]:
        """The filter D delta' + K delta = tau_d over the chunk: delta at its samples (n, G, B).

        Also returns tau_d at the stages (n, G, m, 4, B).

        tau_d at every RK4 stage of the link generator comes from one RNEA call; the filter
        then takes the same RK4 steps as the reference generator, on delta alone.
        """
        TAU = self.rnea(SQ, SV, SA)
        K, D = self.K, self.D
        G, m = SQ.shape[1], SQ.shape[2]
        Dl = np.empty((self.n, G, self.nb))
        d = self.delta
        for c in range(G):
            for s in range(m):
                t1, t2, t3, t4 = TAU[:, c, s, 0], TAU[:, c, s, 1], TAU[:, c, s, 2], TAU[:, c, s, 3]
                k1 = (t1 - K * d) / D
                k2 = (t2 - K * (d + 0.5 * h * k1)) / D
                k3 = (t3 - K * (d + 0.5 * h * k2)) / D
                k4 = (t4 - K * (d + h * k3)) / D
                d = d + hs * (k1 + 2 * k2 + 2 * k3 + k4)
            dead = dead_after.get(c)
            if dead is not None:
                d = np.where(dead, 0.0, d)
            Dl[:, c] = d
        self.delta = d
        return Dl, TAU

    def _desired_samples(self, q: FloatArray, dq: FloatArray, delta: FloatArray, xi: FloatArray,
                         dxi: FloatArray, tau_head: FloatArray | None = None
                         ) -> dict[str, FloatArray]:
        """theta_d, dtheta_d (eq. 17), the feed-forward (eq. 19) and the amplitude at samples.

        States are (n, G, B) arrays, xi and dxi (G, B); ``tau_head`` holds tau_d of all but the
        last sample when it is known already.
        """
        ddq = self.accel(q, dq, xi)
        dddq = -2.0 * self.w * (dxi * dq + xi * ddq) - self.lam * dq
        tau, dtau = self._torque_rate(q, dq, ddq, dddq, tau_head)
        K, D = self.K[:, None], self.D[:, None]
        ddelta = (tau - K * delta) / D
        dddelta = (dtau - K * ddelta) / D
        return {"q_d": q, "dq_d": dq, "theta_d": q + delta, "dtheta_d": dq + ddelta,
                "ff": self.Bm[:, None] * (ddq + dddelta) + tau,
                # the generator's recorded amplitude max_i a_i (envelope at the current xi)
                "amp": np.max(envelope_amplitude(q, dq, self.q_star[:, None], self.lam, xi), axis=0)}

    def _torque_rate(self, q: FloatArray, dq: FloatArray, ddq: FloatArray, dddq: FloatArray,
                     tau_head: FloatArray | None) -> tuple[FloatArray, FloatArray]:
        """tau_d and d tau_d/dt at samples, arrays (n, G, B) (see :meth:`_desired_samples`)."""
        G = q.shape[1]
        if tau_head is None or tau_head.shape[1] != G - 1:
            tau = self.rnea(q, dq, ddq)
        else:
            tau = np.concatenate([tau_head, self.rnea(q[:, -1:], dq[:, -1:], ddq[:, -1:])], axis=1)
        if self.dtau_method == "exact":
            dtau = np.zeros_like(tau)
            model, data = self.model, self.data
            for c in range(q.shape[1]):
                for b in np.flatnonzero(self.gen_alive).tolist():
                    qb, vb, ab = q[:, c, b], dq[:, c, b], ddq[:, c, b]
                    dq_, dv_, M = pin.computeRNEADerivatives(model, data, qb, vb, ab)
                    M = np.triu(M) + np.triu(M, 1).T
                    dtau[:, c, b] = dq_ @ vb + dv_ @ ab + M @ dddq[:, c, b]
            return tau, dtau
        # 6th-order central difference along the straight line; tau is quadratic in v and
        # linear in a, so only the q-dependence is truncated: (s |dq|)^6 / 140
        scale = np.maximum(np.max(np.abs(dq), axis=0), 1e-3 * self.w)
        s = FD_STEP / scale
        off = np.array(_FD_OFFSETS)[None, :, None, None] * s[None, None]
        P = self.rnea(q[:, None] + off * dq[:, None], dq[:, None] + off * ddq[:, None],
                      ddq[:, None] + off * dddq[:, None])
        f = [P[:, j] for j in range(6)]
        dtau = ((f[5] - f[0]) - 9.0 * (f[4] - f[1]) + 45.0 * (f[3] - f[2])) / (60.0 * s)
        return tau, dtau

    # ------------------------------------------------------------------ plant + metrics
    def _plant_and_metrics(self, k0: int, k1: int, x: FloatArray) -> FloatArray:
        """Controller and plant for samples k0 .. k1-1 (advancing to k1), then their metrics."""
        n, nb, dt, S, T = self.n, self.nb, self.dt, self.substeps, self.T
        C = k1 - k0
        des = self.des  # index 0 = sample k0 - 1, 1 = k0, ...
        # the feed-forward at the RK4 stage times of samples k0 .. k1-1, (C, 2S+1, n, B)
        first = 1 if k0 == 0 else 0  # des row 0 is a placeholder before the run's first sample
        ff = stage_feedforward(np.moveaxis(des["ff"][:, first:], 1, 0), self.base.feedforward, S)
        ff = ff[1 - first : 1 - first + C]
        XS = np.empty((C, 4, n, nb))
        TM = np.empty((C, n, nb))
        K, Dm, Bm, kp, kd = self.K, self.D, self.Bm, self.kp, self.kd
        h = dt / S
        buf = self.buf

        def deriv(s: FloatArray, tau_m: FloatArray) -> FloatArray:
            tau = K * (s[2] - s[0]) + Dm * (s[3] - s[1])
            pin.abaInParallel(self.threads, self.pool, s[0], s[1], tau, buf)
            k = np.empty_like(s)
            k[0] = s[1]
            k[1] = buf
            k[2] = s[3]
            np.subtract(tau_m, tau, out=k[3])
            k[3] /= Bm
            return k

        for c in range(C):
            k = k0 + c
            i = c + 1  # index of sample k in des
            stages = ff[c]
            th, dth = x[2], x[3]
            # eq. (19): PD on the state sampled at t_k (held), plus the feed-forward
            pd = Bm * 0.0 - kp * (th - des["theta_d"][:, i]) - kd * (dth - des["dtheta_d"][:, i]) + 0.0
            XS[c] = x
            TM[c] = pd + stages[0]
            if k + 1 >= T:
                break
            for s in range(S):
                t0, t1, t2 = pd + stages[2 * s], pd + stages[2 * s + 1], pd + stages[2 * s + 2]
                k1_ = deriv(x, t0)
                k2_ = deriv(x + 0.5 * h * k1_, t1)
                k3_ = deriv(x + 0.5 * h * k2_, t1)
                k4_ = deriv(x + h * k3_, t2)
                x = x + (h / 6.0) * (k1_ + 2.0 * k2_ + 2.0 * k3_ + k4_)
            flat = x.reshape(4 * n, nb)
            # NaN compares False, so this also catches non-finite states
            bad = self.alive & ~np.all(np.abs(flat) < DIVERGENCE_BOUND, axis=0)
            if bad.any():
                for b in np.flatnonzero(bad).tolist():
                    self.plant_diverged(b, _divergence(flat[:, b], (k + 1) * dt, n))
                for j in range(4):
                    x[j] = np.where(self.alive, x[j], self.q_star if j in (0, 2) else 0.0)
        self._metrics(k0, XS, TM)
        return x

    def _metrics(self, k0: int, XS: FloatArray, TM: FloatArray) -> None:
        """Accumulate the per-sample metrics of samples k0 .. k0 + C - 1."""
        C = XS.shape[0]
        n, nb, dt = self.n, self.nb, self.dt
        des = self.des
        sl = slice(1, C + 1)
        q, dq, th, dth = (np.moveaxis(XS[:, j], 0, 1) for j in range(4))  # (n, C, B)
        q_d, th_d = des["q_d"][:, sl], des["theta_d"][:, sl]
        t = (k0 + np.arange(C)) * dt
        self.max_link = np.maximum(self.max_link, np.max(np.abs(q - q_d), axis=(0, 1)))
        self.max_motor = np.maximum(self.max_motor, np.max(np.abs(th - th_d), axis=(0, 1)))
        self.max_amp = np.maximum(self.max_amp, np.max(des["amp"][sl], axis=0))
        tau_m = np.moveaxis(TM, 0, 1)
        for key, val, lim in (("spring_deflection", np.abs(th - q), self.defl_lim),
                              ("motor_torque", np.abs(tau_m), self.torque_lim),
                              ("joint_range", np.maximum(self.lo[:, None] - q, q - self.hi[:, None]),
                               np.zeros((n, 1)))):
            self.lim_max[key] = np.maximum(self.lim_max[key], np.max(val, axis=1))
            over = np.any(val > lim[:, None], axis=0)  # (C, B)
            hit = over.any(axis=0) & np.isnan(self.lim_first[key])
            self.lim_first[key][hit] = t[np.argmax(over[:, hit], axis=0)]
        pw = np.sum(tau_m * dth, axis=0)  # (C, B)
        tt = t
        if self.carry is not None:
            pw = np.concatenate([self.carry["p"][None], pw])
            tt = np.concatenate([[self.carry["t"]], t])
        d_t = np.diff(tt)[:, None]
        self._accumulate("energy", d_t * (pw[1:] + pw[:-1]) / 2.0)
        self._accumulate("energy_abs", d_t * (np.abs(pw[1:]) + np.abs(pw[:-1])) / 2.0)
        # window integrals: alpha (eq. 24), beta (eq. 23), eigenvalue variation
        in_w = (self.win_known & self.alive)[None] & (t[:, None] >= self.win[None, :, 0] - 0.5 * dt) \
            & (t[:, None] <= self.win[None, :, 1] + 0.5 * dt)
        vals = np.zeros((3, C, nb))
        if in_w.any():
            cs, bs = np.nonzero(in_w)
            vals[0][cs, bs] = np.sqrt(np.sum(dq[:, cs, bs] ** 2, axis=0))
            vals[1][cs, bs] = np.sqrt(np.sum(dth[:, cs, bs] ** 2, axis=0))
            Mall = self.mass(np.concatenate([q_d[:, cs, bs], q[:, cs, bs]], axis=1))
            N = cs.size
            Md, Mq = Mall[:N], Mall[N:]
            diffm = -self.lam[bs, None, None] * Md
            idx = np.arange(n)
            diffm[:, idx, idx] += self.K[:, bs].T
            vals[2][cs, bs] = np.sqrt(np.sum(diffm * diffm, axis=(1, 2)))
            l1 = first_eigenvalue_batch(self.K_eff[bs], Mq)
            dev = np.abs(l1 - self.lam[bs])
            np.maximum.at(self.eig_max, bs, dev)
        inn = in_w
        if self.carry is not None:
            vals = np.concatenate([self.carry["vals"][:, None], vals], axis=1)
            inn = np.concatenate([self.carry["in"][None], in_w])
        pair = inn[1:] & inn[:-1]
        tr = d_t * (vals[:, 1:] + vals[:, :-1]) / 2.0
        for j, key in enumerate(("num_a", "den_a", "num_b")):
            self._accumulate(key, np.where(pair, tr[j], 0.0))
        before = self.carry["in"] if self.carry is not None else np.zeros(nb, dtype=bool)
        started = in_w & ~np.concatenate([before[None], in_w[:-1]])
        first = started.any(axis=0)
        self.win_first[first] = t[np.argmax(started[:, first], axis=0)]
        anyw = in_w.any(axis=0)
        last_idx = C - 1 - np.argmax(in_w[::-1], axis=0)
        self.win_lastt[anyw] = t[last_idx[anyw]]
        self.win_count += in_w.sum(axis=0)
        self.carry = {"p": pw[-1], "t": float(t[-1]), "vals": vals[:, -1], "in": in_w[-1]}
        if self.keep:
            for key, val in (("q", q), ("dq", dq), ("theta", th), ("dtheta", dth),
                             ("tau_m", tau_m)):
                self.traj[key].append(np.array(val))

    def _accumulate(self, key: str, rows: FloatArray) -> None:
        """Add the rows (C, B) to accumulator ``key`` one sample after another.

        Sequential sums (cumsum) make the result independent of the chunking and of the
        batch a point runs in: a resumed or sharded sweep gives the same bits.
        """
        self.acc[key] = np.cumsum(np.concatenate([self.acc[key][None], rows]), axis=0)[-1]

    # ------------------------------------------------------------------ records
    def _records(self, x: FloatArray) -> list[dict[str, Any]]:
        from ..studies.sweep import failed_point, run_point_reference

        n, nb, T, dt = self.n, self.nb, self.T, self.dt
        final = x.reshape(4 * n, nb)
        Kfro = np.sqrt(np.sum(self.K * self.K, axis=0))
        traj = ({k: np.concatenate(v, axis=1) for k, v in self.traj.items()} if self.keep else {})
        out: list[dict[str, Any]] = []
        for b in range(nb):
            stiffness = self.robots[b].params.stiffness
            if self.records[b] is not None:
                out.append(self.records[b])  # type: ignore[arg-type]
                continue
            if b in self.diverged:
                out.append(self.diverged[b])
                continue
            if not self.win_known[b]:
                # never reached the sustain phase: the reference evaluates the whole run
                ref_rec, res = run_point_reference(self.base, stiffness, self.robot, self.keep)
                if res is not None:
                    ref_rec["trajectory"] = {k: res.arrays()[k] for k in ("t", *self.traj)}
                out.append(ref_rec)
                continue
            if self.win_count[b] < 2:
                out.append(failed_point(stiffness, ConfigurationError(
                    f"evaluation window {tuple(self.win[b])} holds fewer than two samples; "
                    "lengthen the sustain phase or the run"), self.lam[b]))
                continue
            den = self.acc["den_a"][b]
            if den <= 0:
                out.append(failed_point(stiffness, ConfigurationError(
                    "motion embodiment undefined: the motors do not move in the window"),
                    self.lam[b]))
                continue
            exceeded = [key for key in self.lim_max if np.isfinite(self.lim_first[key][b])]
            status = "limit" if exceeded else "ok"
            rec: dict[str, Any] = {
                "alpha": float(self.acc["num_a"][b] / den),
                "beta": float(self.acc["num_b"][b]
                              / (Kfro[b] * float(self.win_lastt[b] - self.win_first[b]))),
                "eigenvalue_variation": float(self.eig_max[b] / self.lam[b]),
                "lambda0": float(self.lam[b]),
                "max_link_tracking_error": float(self.max_link[b]),
                "max_motor_tracking_error": float(self.max_motor[b]),
                "motor_energy": float(self.acc["energy"][b]),
                "max_amplitude": float(self.max_amp[b]),
                "status": status,
                "reason": "" if status == "ok" else "limits exceeded: " + ", ".join(exceeded),
                "window": [float(self.win[b, 0]), float(self.win[b, 1])],
                "phases": [list(s) for s in self._state(b).phase_spans(self.t_end)],
                "motor_loop_margin": float(self.margins[b]),
                "final_state": [float(v) for v in final[:, b]],
                "motor_energy_abs": float(self.acc["energy_abs"][b]),
            }
            if self.keep:
                rec["trajectory"] = {"t": np.arange(T) * dt,
                                     **{k: np.ascontiguousarray(v[:, :, b].T) for k, v in traj.items()}}
            out.append(rec)
        return out


def _divergence(xb: FloatArray, t: float, n: int) -> SeaPinError:
    from ..dynamics.plant import check_state

    try:
        check_state(xb, t, n)
    except SeaPinError as exc:
        return exc
    raise AssertionError("unreachable")  # pragma: no cover
