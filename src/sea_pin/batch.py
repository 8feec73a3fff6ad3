"""Batched engine: many independent runs (grid points) advanced together.

Same numerics as the reference path (:func:`sea_pin.experiment.run_experiment`):
generator RK4 with the same substeps rule (h K/D <= 0.5), amplitude trigger at step
boundaries, the PD controller with zero-order hold plus the feed-forward ("continuous",
"average" or "sample") at the RK4 stage times as in
:func:`sea_pin.experiment.feedforward_stages`, and the RK4 plant with the same substeps.
The systems share one Pinocchio model (only K differs); K, D, B, lambda0 and the schedule state are
per-system arrays of shape (B,) or (n, B). Pinocchio's ``abaInParallel`` and
``rneaInParallel`` evaluate the rigid-body terms for the whole batch
(M(q) x = rnea(q, 0, x) - g(q)); the rest is numpy vectorised over the batch.

Only per-point summaries are kept (memory grows with the batch, not with
batch x steps); time series only with ``keep_trajectories=True``.

Supported: equal xi over modes and D > 0 on every joint. Per-mode xi and D = 0
joints need the reference engine (``engine="reference"``; :func:`sea_pin.sweep.run_sweep`
falls back automatically).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from ._validation import FloatArray
from .errors import ConfigurationError, ParameterError, SeaPinError
from .experiment import Experiment, auto_substeps
from .model import SeaRobot
from .plant import DIVERGENCE_BOUND
from .schedule import DampingSchedule, ScheduleState
from .shaping import first_eigenvalue_batch, motor_loop_margin, shape_robot

#: Pinocchio threads used by default. One: on the 2-core target machine two OpenMP threads
#: made W2 slower, 52.5 vs 30.1 us per system-step with OMP_WAIT_POLICY=passive (and ~10x
#: slower ABA with the default spin-waiting while other jobs ran), because one
#: abaInParallel call covers only ~30-70 systems (~30 us of work) per fork/join. Use both
#: cores through processes instead: ``run_sweep(..., executor=ProcessPoolExecutor(2))``
#: (CLI ``--workers 2``).
DEFAULT_THREADS = 1

#: Step of the "fd" d tau_d/dt along the line, as the largest joint motion s |dq| [rad].
FD_STEP = 3e-3

#: Batches smaller than this run Pinocchio on one thread.
SMALL_BATCH = 32

#: How d tau_d/dt is evaluated: "exact" = computeRNEADerivatives per system (the reference
#: formula); "fd" = 6th-order central difference of batched RNEA along the line
#: (q + s dq, dq + s ddq, ddq + s dddq) with s |dq| = FD_STEP; agrees with "exact" to ~1e-13.
DTAU_METHODS = ("exact", "fd")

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
    """xi(t) of many equal-xi :class:`sea_pin.schedule.ScheduleState` objects at once.

    The phase logic (amplitude trigger, switches, errors) stays in one ScheduleState per
    system, called at step boundaries; this class evaluates xi and dxi/dt for the whole batch
    at the integration stages, with the same formulas, and is synced after each switch.
    """

    def __init__(self, schedule: DampingSchedule, n: int, lambda0: FloatArray) -> None:
        self.schedule = schedule
        self.phases = schedule.phases
        self.xis = np.array([p.xi_vector(n)[0] for p in self.phases])
        b = lambda0.shape[0]
        self.period = 2.0 * np.pi / np.sqrt(lambda0)
        self.ramp = (self.period / 4.0 if schedule.transition is None
                     else np.full(b, float(schedule.transition)))
        self.index = np.zeros(b, dtype=np.int64)
        self.switch = np.zeros(b)
        self.has_from = np.zeros(b, dtype=bool)
        self.xi_from = np.zeros(b)

    def xi(self, t: float) -> tuple[FloatArray, FloatArray]:
        """Damping ratio and its rate per system at time t (formulas of ScheduleState.xi)."""
        target = self.xis[self.index]
        ramped = self.has_from & (self.ramp != 0.0)
        if not ramped.any():
            return target, np.zeros_like(target)
        ramp = np.where(ramped, self.ramp, 1.0)
        s = (t - self.switch) / ramp
        s2 = s * s
        val = s2 * s * (10.0 - 15.0 * s + 6.0 * s2)
        ds = 30.0 * s2 * (1.0 - s) ** 2
        val = np.where(s <= 0.0, 0.0, np.where(s >= 1.0, 1.0, val))
        ds = np.where((s <= 0.0) | (s >= 1.0), 0.0, ds)
        diff = target - self.xi_from
        xi = np.where(ramped, self.xi_from + val * diff, target)
        dxi = np.where(ramped, ds / ramp * diff, 0.0)
        return xi, dxi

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
            sample: about 2x slower on W2).

    Returns:
        One record per row, as :func:`sea_pin.sweep.run_stiffness_batch`.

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
    records: list[dict[str, Any] | None] = [None] * len(ks)
    robots: list[SeaRobot | None] = []
    groups: dict[tuple[int, int], list[int]] = {}
    dt = robot.params.dt
    for b, k in enumerate(ks):
        try:
            rb = robot.with_stiffness(k)
        except SeaPinError as exc:
            from .sweep import failed_point

            records[b] = failed_point(k, exc)
            robots.append(None)
            continue
        robots.append(rb)
        rate = float(np.max(rb.params.stiffness / rb.params.damping))
        m = max(1, math.ceil(dt * rate / 0.5 - 1e-12))
        if base.substeps is None:
            try:
                substeps = auto_substeps(rb, shape_robot(rb, mode=base.mode))
            except SeaPinError as exc:
                from .sweep import failed_point

                records[b] = failed_point(k, exc)
                robots[b] = None
                continue
        else:
            substeps = int(base.substeps)
        groups.setdefault((m, substeps), []).append(b)
    for (m, substeps), idx in sorted(groups.items()):
        members = [rb for rb in (robots[b] for b in idx) if rb is not None]
        out = _run_group(base, robot, members, m, substeps, threads, keep_trajectories, dtau)
        for b, rec in zip(idx, out, strict=True):
            records[b] = rec
    return records  # type: ignore[return-value]


def _run_group(base: Experiment, robot: SeaRobot, robots: list[SeaRobot], m: int,
               substeps: int, threads: int, keep: bool, dtau_method: str) -> list[dict[str, Any]]:
    """All systems with m generator substeps and ``substeps`` plant substeps per sample."""
    from .sweep import failed_point

    model = robot.model
    nb = len(robots)
    # below a few dozen systems the OpenMP fork/join costs more than it saves (W1: a batch
    # of one ran 2x slower on two threads)
    threads = threads if nb >= SMALL_BATCH else 1
    pool = model_pool(model, threads)
    data = model.createData()
    n = robot.n
    p0 = robot.params
    dt = p0.dt
    schedule = base.resolved_schedule()
    records: list[dict[str, Any] | None] = [None] * nb
    alive = np.ones(nb, dtype=bool)

    def fail(b: int, exc: SeaPinError) -> None:
        if alive[b]:
            records[b] = failed_point(robots[b].params.stiffness, exc, lam[b])
            alive[b] = False

    # ---------------------------------------------------------------- per-system setup
    lam = np.empty(nb)
    states: list[ScheduleState] = []
    v0 = np.empty((n, nb))
    K_eff = np.empty((nb, n, n))
    margins = np.empty(nb)
    for b, rb in enumerate(robots):
        sh = shape_robot(rb, mode=base.mode)
        lam[b] = sh.lambda0
        K_eff[b] = sh.K_eff
        margins[b] = float(np.min(motor_loop_margin(rb.params.kp, rb.params.motor_inertia,
                                                    float(sh.eigenvalues[-1]))))
        states.append(schedule.start(n, sh.lambda0))
        try:
            v0[:, b] = base.resolved_seed().velocity(sh)
        except SeaPinError as exc:
            v0[:, b] = 0.0
            fail(b, exc)
    K = np.stack([rb.params.stiffness for rb in robots], axis=1)
    D = np.stack([rb.params.damping for rb in robots], axis=1)
    Bm = np.stack([rb.params.motor_inertia for rb in robots], axis=1)
    kp = np.stack([rb.params.kp for rb in robots], axis=1)
    kd = np.stack([np.asarray(rb.params.kd) for rb in robots], axis=1)
    q_star = np.array(robot.q_star)[:, None]
    w = np.sqrt(lam)
    sched = _Schedule(schedule, n, lam)
    steps = int(round(base.duration / dt))
    T = steps + 1
    t_end = steps * dt
    t_last = (T - 1) * dt
    h_gen = dt / m
    h_pl = dt / substeps
    names = [p.name for p in schedule.phases]
    sustain_k = names.index("sustain") if "sustain" in names else None
    Kfro = np.sqrt(np.sum(K * K, axis=0))
    lo = np.asarray(model.lowerPositionLimit, float)[:, None]
    hi = np.asarray(model.upperPositionLimit, float)[:, None]
    defl_lim = np.stack([rb.params.deflection_limit for rb in robots], axis=1)
    torque_lim = np.stack([rb.params.torque_limit for rb in robots], axis=1)
    buf = np.empty((n, nb), order="F")

    def rnea(q: FloatArray, v: FloatArray, a: FloatArray) -> FloatArray:
        pin.rneaInParallel(threads, pool, q, v, a, buf)
        return buf.copy()

    def aba(q: FloatArray, v: FloatArray, tau: FloatArray) -> FloatArray:
        pin.abaInParallel(threads, pool, q, v, tau, buf)
        return buf.copy()

    def mass(q: FloatArray) -> FloatArray:
        """M(q) per system, (B', n, n), from M x = rnea(q, 0, x) - g(q)."""
        nq = q.shape[1]
        z = np.zeros((n, nq))
        out = np.empty((n, nq), order="F")
        pin.rneaInParallel(threads, pool, q, z, z, out)
        g = out.copy()
        M = np.empty((nq, n, n))
        for i in range(n):
            e = np.zeros((n, nq))
            e[i] = 1.0
            pin.rneaInParallel(threads, pool, q, z, e, out)
            M[:, :, i] = (out - g).T
        return 0.5 * (M + np.swapaxes(M, 1, 2))

    # ---------------------------------------------------------------- generator
    def accel(q: FloatArray, dq: FloatArray, xi: FloatArray) -> FloatArray:
        return -2.0 * xi * w * dq - lam * (q - q_star)

    def rhs(t: float, q: FloatArray, dq: FloatArray, delta: FloatArray
            ) -> tuple[FloatArray, FloatArray, FloatArray]:
        xi, _ = sched.xi(t)
        ddq = accel(q, dq, xi)
        tau = rnea(q, dq, ddq)
        return dq, ddq, (tau - K * delta) / D

    def gen_step(t: float, h: float, q: FloatArray, dq: FloatArray, delta: FloatArray
                 ) -> tuple[FloatArray, FloatArray, FloatArray]:
        k1 = rhs(t, q, dq, delta)
        k2 = rhs(t + 0.5 * h, q + 0.5 * h * k1[0], dq + 0.5 * h * k1[1], delta + 0.5 * h * k1[2])
        k3 = rhs(t + 0.5 * h, q + 0.5 * h * k2[0], dq + 0.5 * h * k2[1], delta + 0.5 * h * k2[2])
        k4 = rhs(t + h, q + h * k3[0], dq + h * k3[1], delta + h * k3[2])
        s = h / 6.0
        return (q + s * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]),
                dq + s * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]),
                delta + s * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2]))

    def torque_rate(q: FloatArray, dq: FloatArray, ddq: FloatArray, dddq: FloatArray
                    ) -> tuple[FloatArray, FloatArray]:
        tau = rnea(q, dq, ddq)
        dtau = np.empty((n, nb))
        if dtau_method == "exact":
            for b in range(nb):
                if not alive[b]:
                    dtau[:, b] = 0.0
                    continue
                qb, vb, ab = q[:, b], dq[:, b], ddq[:, b]
                dq_, dv_, M = pin.computeRNEADerivatives(model, data, qb, vb, ab)
                M = np.triu(M) + np.triu(M, 1).T
                dtau[:, b] = dq_ @ vb + dv_ @ ab + M @ dddq[:, b]
        else:
            # 6th-order central difference along the straight line; tau is quadratic in v
            # and linear in a, so only the q-dependence is truncated: (s |dq|)^6 / 140
            scale = np.maximum(np.max(np.abs(dq), axis=0), 1e-3 * w)
            s = FD_STEP / scale
            f = [rnea(q + c * s * dq, dq + c * s * ddq, ddq + c * s * dddq)
                 for c in (-3.0, -2.0, -1.0, 1.0, 2.0, 3.0)]
            dtau = ((f[5] - f[0]) - 9.0 * (f[4] - f[1]) + 45.0 * (f[3] - f[2])) / (60.0 * s)
        return tau, dtau

    def sample(q: FloatArray, dq: FloatArray, delta: FloatArray, t: float
               ) -> dict[str, FloatArray]:
        xi, dxi = sched.xi(t)
        ddq = accel(q, dq, xi)
        dddq = -2.0 * w * (dxi * dq + xi * ddq) - lam * dq
        tau, dtau = torque_rate(q, dq, ddq, dddq)
        ddelta = (tau - K * delta) / D
        dddelta = (dtau - K * ddelta) / D
        amp = _amplitude(q - q_star, dq, lam, w, xi)
        return {"q_d": q, "dq_d": dq, "theta_d": q + delta, "dtheta_d": dq + ddelta,
                "ff": Bm * (ddq + dddelta) + tau, "amp": amp}

    # ---------------------------------------------------------------- initial state
    qg = np.repeat(q_star, nb, axis=1)
    dqg = v0.copy()
    xi0, _ = sched.xi(0.0)
    delta = rnea(qg, dqg, accel(qg, dqg, xi0)) / K
    cur = sample(qg, dqg, delta, 0.0)
    x = np.stack([cur["q_d"], cur["dq_d"], cur["theta_d"], cur["dtheta_d"]])

    # ---------------------------------------------------------------- accumulators
    win = np.full((nb, 2), np.nan)
    win_known = np.zeros(nb, dtype=bool)
    if sustain_k is None:
        for b in range(nb):
            win[b] = _window(0.0, t_end, 0.0, states[b].period, t_last)
        win_known[:] = True
    acc = {k: np.zeros(nb) for k in ("num_a", "den_a", "num_b", "energy", "energy_abs")}
    win_first = np.full(nb, np.nan)
    win_lastt = np.full(nb, np.nan)
    win_count = np.zeros(nb, dtype=np.int64)
    eig_max = np.zeros(nb)
    prev_in = np.zeros(nb, dtype=bool)
    prev = {k: np.zeros(nb) for k in ("a", "b", "c", "t", "p")}
    max_link = np.zeros(nb)
    max_motor = np.zeros(nb)
    max_amp = np.zeros(nb)
    lim_max = {k: np.full((n, nb), -np.inf) for k in ("spring_deflection", "motor_torque", "joint_range")}
    lim_first = {k: np.full(nb, np.nan) for k in lim_max}
    traj: dict[str, list[FloatArray]] = {k: [] for k in ("q", "dq", "theta", "dtheta", "tau_m")}

    # ---------------------------------------------------------------- main loop
    ff_mode = base.feedforward
    u_stage = [j / (2.0 * substeps) for j in range(2 * substeps + 1)]
    ff_prev = cur["ff"]
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(T):
            t = k * dt
            nxt = None
            if k + 1 < T:
                qn, dqn, dn = qg, dqg, delta
                for s in range(m):
                    qn, dqn, dn = gen_step(t + s * h_gen, h_gen, qn, dqn, dn)
                bad = alive & ~(np.all(np.isfinite(qn), axis=0) & np.all(np.isfinite(dqn), axis=0))
                for b in map(int, np.flatnonzero(bad)):
                    fail(b, ConfigurationError(
                        f"the trajectory generator diverged at t={t + dt:.4g} s (q_d="
                        f"{qn[:, b].tolist()}); reduce |xi| or the amplitude target"))
                qn, dqn, dn = _reset(qn, dqn, dn, alive, q_star)
                t_n = (k + 1) * dt
                switched = np.zeros(nb, dtype=bool)
                for b in map(int, np.flatnonzero(alive & (sched.index + 1 < len(names)))):
                    st = states[b]
                    try:
                        amp_b = st.trigger_amplitude(qn[:, b] - q_star[:, 0], dqn[:, b], t_n)
                        if st.advance(t_n, amp_b):
                            sched.sync(b, st)
                            switched[b] = True
                    except SeaPinError as exc:
                        fail(b, exc)
                if sustain_k is not None:
                    entered = switched & (sched.index == sustain_k) & ~win_known
                    for b in map(int, np.flatnonzero(entered)):
                        t_s = (k + 1) * dt
                        end = _sustain_end(schedule.phases[sustain_k],
                                           sustain_k + 1 == len(names), t_s,
                                           states[b].period, dt, k + 1, T - 1)
                        win[b] = _window(t_s, end, states[b].ramp, states[b].period, t_last)
                        win_known[b] = True
                qg, dqg, delta = qn, dqn, dn
                nxt = sample(qg, dqg, delta, (k + 1) * dt)
            # controller: eq. (19) with the held feed-forward
            stages = _feedforward_stages(ff_mode, u_stage, k, ff_prev, cur["ff"],
                                         None if nxt is None else nxt["ff"])
            th, dth = x[2], x[3]
            # eq. (19): PD on the state sampled at t_k (held), plus the feed-forward
            pd = Bm * 0.0 - kp * (th - cur["theta_d"]) - kd * (dth - cur["dtheta_d"]) + 0.0
            tau_m = pd + stages[0]
            # ---- per-sample metrics (sample k)
            q, dq = x[0], x[1]
            max_link = np.maximum(max_link, np.max(np.abs(q - cur["q_d"]), axis=0))
            max_motor = np.maximum(max_motor, np.max(np.abs(th - cur["theta_d"]), axis=0))
            max_amp = np.maximum(max_amp, cur["amp"])
            pw = np.sum(tau_m * dth, axis=0)
            for key, val, lim in (("spring_deflection", np.abs(th - q), defl_lim),
                                  ("motor_torque", np.abs(tau_m), torque_lim),
                                  ("joint_range", np.maximum(lo - q, q - hi), np.zeros((n, 1)))):
                lim_max[key] = np.maximum(lim_max[key], val)
                over = np.any(val > lim, axis=0) & np.isnan(lim_first[key])
                lim_first[key][over] = t
            if k > 0:
                d_t = t - prev["t"][0]
                acc["energy"] += d_t * (pw + prev["p"]) / 2.0
                acc["energy_abs"] += d_t * (np.abs(pw) + np.abs(prev["p"])) / 2.0
            prev["p"] = pw
            in_w = win_known & (t >= win[:, 0] - 0.5 * dt) & (t <= win[:, 1] + 0.5 * dt) & alive
            if in_w.any():
                idx = np.flatnonzero(in_w)
                na = np.sqrt(np.sum(dq[:, idx] ** 2, axis=0))
                nd = np.sqrt(np.sum(dth[:, idx] ** 2, axis=0))
                Md = mass(np.asfortranarray(cur["q_d"][:, idx]))
                Kd = lam[idx, None, None] * Md
                diffm = -Kd
                for i in range(n):
                    diffm[:, i, i] += K[i, idx]
                nb_ = np.sqrt(np.sum(diffm * diffm, axis=(1, 2)))
                Mq = mass(np.asfortranarray(q[:, idx]))
                l1 = first_eigenvalue_batch(K_eff[idx], Mq)
                eig_max[idx] = np.maximum(eig_max[idx], np.abs(l1 - lam[idx]))
                pi = prev_in[idx]
                j = idx[pi]
                step = t - prev["t"][j]
                acc["num_a"][j] += step * (na[pi] + prev["a"][j]) / 2.0
                acc["den_a"][j] += step * (nd[pi] + prev["b"][j]) / 2.0
                acc["num_b"][j] += step * (nb_[pi] + prev["c"][j]) / 2.0
                prev["a"][idx], prev["b"][idx], prev["c"][idx] = na, nd, nb_
                first = idx[~pi]
                win_first[first] = t
                win_lastt[idx] = t
                win_count[idx] += 1
            prev_in = in_w
            prev["t"] = np.full(nb, t)
            if keep:
                for key, val in (("q", q), ("dq", dq), ("theta", th), ("dtheta", dth),
                                 ("tau_m", tau_m)):
                    traj[key].append(val.copy())
            if nxt is None:
                break
            # plant: RK4 substeps with tau_m held
            x = _plant_advance(x, [pd + f for f in stages], h_pl, substeps, K, D, Bm, aba)
            flat = x.reshape(4 * n, nb)
            # NaN compares False, so this also catches non-finite states
            bad = alive & ~np.all(np.abs(flat) < DIVERGENCE_BOUND, axis=0)
            for b in map(int, np.flatnonzero(bad)):
                fail(b, _divergence(flat[:, b], t + dt, n))
            if bad.any():
                for i in range(4):
                    x[i] = np.where(alive, x[i], q_star if i in (0, 2) else 0.0)
            ff_prev = cur["ff"]
            cur = nxt

    # ---------------------------------------------------------------- summaries
    final = x.reshape(4 * n, nb)
    out: list[dict[str, Any]] = []
    for b in range(nb):
        if records[b] is not None:
            out.append(records[b])  # type: ignore[arg-type]
            continue
        if not win_known[b]:
            # never reached the sustain phase: the reference evaluates the whole run
            from .sweep import run_point_reference

            ref_rec, res = run_point_reference(base, robots[b].params.stiffness, robot, keep)
            if res is not None:
                ref_rec["trajectory"] = {k: res.arrays()[k] for k in traj}
            out.append(ref_rec)
            continue
        if win_count[b] < 2:
            out.append(failed_point(robots[b].params.stiffness, ConfigurationError(
                f"evaluation window {tuple(win[b])} holds fewer than two samples; lengthen the "
                "sustain phase or the run"), lam[b]))
            continue
        den = acc["den_a"][b]
        if den <= 0:
            out.append(failed_point(robots[b].params.stiffness, ConfigurationError(
                "motion embodiment undefined: the motors do not move in the window"), lam[b]))
            continue
        exceeded = []
        for key in lim_max:
            if np.isfinite(lim_first[key][b]):
                exceeded.append(key)
        status = "limit" if exceeded else "ok"
        rec: dict[str, Any] = {
            "alpha": float(acc["num_a"][b] / den),
            "beta": float(acc["num_b"][b] / (Kfro[b] * float(win_lastt[b] - win_first[b]))),
            "eigenvalue_variation": float(eig_max[b] / lam[b]),
            "lambda0": float(lam[b]),
            "max_link_tracking_error": float(max_link[b]),
            "max_motor_tracking_error": float(max_motor[b]),
            "motor_energy": float(acc["energy"][b]),
            "max_amplitude": float(max_amp[b]),
            "status": status,
            "reason": "" if status == "ok" else "limits exceeded: " + ", ".join(exceeded),
            "window": [float(win[b, 0]), float(win[b, 1])],
            "phases": [list(s) for s in states[b].phase_spans(t_end)],
            "motor_loop_margin": float(margins[b]),
            "final_state": [float(v) for v in final[:, b]],
            "motor_energy_abs": float(acc["energy_abs"][b]),
        }
        if keep:
            rec["trajectory"] = {"t": np.arange(T) * dt,
                                 **{k: np.stack([v[:, b] for v in vals]) for k, vals in traj.items()}}
        out.append(rec)
    return out


def _amplitude(e: FloatArray, de: FloatArray, lam: FloatArray, w: FloatArray, xi: FloatArray
               ) -> FloatArray:
    """Per-system max_i a_i of the desired motion (the generator's recorded amplitude).

    :func:`sea_pin.schedule.envelope_amplitude` with one xi per system: the envelope
    sqrt(e^2 + ((de + xi w e) / w_d)^2) for 0 < |xi| < 1, else sqrt(e^2 + de^2 / lambda0).
    """
    plain = np.sqrt(e * e + de * de / lam)
    use = (xi != 0.0) & (np.abs(xi) < 1.0)
    x = np.where(use, xi, 0.0)
    z = (de + x * w * e) / (w * np.sqrt(1.0 - x * x))
    return np.max(np.where(use, np.sqrt(e * e + z * z), plain), axis=0)


def _reset(q: FloatArray, dq: FloatArray, d: FloatArray, alive: np.ndarray, q_star: FloatArray
           ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Park dead systems at rest so that they stay finite (their results are discarded)."""
    if alive.all():
        return q, dq, d
    return (np.where(alive, q, q_star), np.where(alive, dq, 0.0), np.where(alive, d, 0.0))


def _feedforward_stages(mode: str, u: list[float], k: int, prev: FloatArray, cur: FloatArray,
                        nxt: FloatArray | None) -> list[FloatArray]:
    """experiment.feedforward_stages for sample k: the feed-forward at the RK4 stage times."""
    if mode == "sample" or nxt is None:
        return [cur] * len(u)
    if mode == "average":
        return [0.5 * (cur + nxt)] * len(u)
    if k == 0:
        return [(1.0 - uj) * cur + uj * nxt for uj in u]
    return [0.5 * uj * (uj - 1.0) * prev + (1.0 - uj * uj) * cur + 0.5 * uj * (uj + 1.0) * nxt
            for uj in u]


def _plant_advance(x: FloatArray, tau_stages: list[FloatArray], h: float, substeps: int,
                   K: FloatArray, D: FloatArray, B: FloatArray, aba: Any) -> FloatArray:
    """FlexibleJointPlant.advance_stages for the batch: x is (4, n, B) = (q, dq, theta, dtheta).

    Same RK4 formulas element by element on the stacked state; substep s uses the motor
    torques ``tau_stages`` 2s, 2s+1 (twice) and 2s+2.
    """
    k = np.empty_like(x)

    def deriv(s: FloatArray, tau_m: FloatArray) -> FloatArray:
        tau = K * (s[2] - s[0]) + D * (s[3] - s[1])
        k[0] = s[1]
        k[1] = aba(s[0], s[1], tau)
        k[2] = s[3]
        k[3] = (tau_m - tau) / B
        return k.copy()

    for s in range(substeps):
        t0, t1, t2 = tau_stages[2 * s], tau_stages[2 * s + 1], tau_stages[2 * s + 2]
        k1 = deriv(x, t0)
        k2 = deriv(x + 0.5 * h * k1, t1)
        k3 = deriv(x + 0.5 * h * k2, t1)
        k4 = deriv(x + h * k3, t2)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


def _divergence(xb: FloatArray, t: float, n: int) -> SeaPinError:
    from .plant import check_state

    try:
        check_state(xb, t, n)
    except SeaPinError as exc:
        return exc
    raise AssertionError("unreachable")  # pragma: no cover
