r"""Trajectory generator (paper §4.1, eq. 16; SPEC §4).

The desired link dynamics, linearised about the instantaneous desired position
q0 := q_d(t) (the generator never reads measured link positions):

.. math::

    M(q_d)\ddot q_d + D_d(q_d)\dot q_d + K_d(q_d)(q_d - q^*) = 0 .

Because K_d = lambda0 M, this is q_dd = -M^-1 D_d q_d' - lambda0 (q_d - q*); with
equal xi it is n identical linear oscillators (eq. 21). The motor filter (eq. 17)
runs alongside; :meth:`TrajectoryGenerator.run` integrates both with fixed-step
RK4 and returns every desired signal the controller needs on the sample grid.

With equal xi and D > 0 on every joint the same RK4 steps are taken in a faster
order: the link motion as a linear system first, then the filter and every other
signal for all samples at once (:meth:`TrajectoryGenerator._run_linear`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from .._validation import FloatArray, as_vector
from ..dynamics.model import SeaRobot
from ..dynamics.plant import DIVERGENCE_BOUND
from ..dynamics.schedule import DampingSchedule, ScheduleState, envelope_amplitude
from ..dynamics.shaping import Shaping, intrinsic_modes
from ..errors import ConfigurationError, ParameterError
from .motor_filter import MotorFilter


def generator_diverged(e: FloatArray, de: FloatArray) -> bool | np.ndarray:
    """Whether the desired motion has diverged: some |q_d - q*| or |dq_d| >= DIVERGENCE_BOUND.

    Also true for non-finite entries. Works on (n,) vectors and, per column, on (n, B)
    batches. A bound rather than overflow, so that every way of integrating the generator
    (step by step, by sample maps, batched) stops at the same step.
    """
    ok = np.all(np.abs(e) < DIVERGENCE_BOUND, axis=0) & np.all(np.abs(de) < DIVERGENCE_BOUND, axis=0)
    return ~ok


def generator_divergence(t: float, q_d: FloatArray) -> ConfigurationError:
    """The error of a generator that diverged at t (see :func:`generator_diverged`)."""
    return ConfigurationError(
        f"the trajectory generator diverged at t={t:.4g} s (|q_d - q*| or |dq_d| reached "
        f"{DIVERGENCE_BOUND:g}; q_d={np.asarray(q_d).tolist()}); reduce |xi| or the amplitude target"
    )


@dataclass(frozen=True)
class Seed:
    """Initial desired state q_d(0) = q*, dq_d(0) = epsilon e (SPEC §4).

    Attributes:
        epsilon: Seed speed [rad/s], positive.
        direction: Excitation direction e (normalised to unit length); ``None`` = the first
            intrinsic mode shape at q*; an int i = intrinsic mode i.
    """

    epsilon: float = 1e-3
    direction: tuple[float, ...] | int | None = None

    def __post_init__(self) -> None:
        if not np.isfinite(self.epsilon) or self.epsilon <= 0:
            raise ParameterError(f"seed epsilon={self.epsilon!r} must be a positive speed [rad/s]")
        if self.direction is not None and not isinstance(self.direction, int):
            object.__setattr__(self, "direction", tuple(float(x) for x in self.direction))

    def velocity(self, shaping: Shaping) -> FloatArray:
        """The seed velocity epsilon e [rad/s]."""
        n = shaping.q_star.shape[0]
        if self.direction is None or isinstance(self.direction, int):
            i = 0 if self.direction is None else self.direction
            if not 0 <= i < n:
                raise ParameterError(f"seed direction mode {i} out of range 0..{n - 1}")
            e = np.array(shaping.mode_shapes[:, i])
        else:
            e = np.array(as_vector(self.direction, n, "seed direction"))
        norm = float(np.linalg.norm(e))
        if norm == 0:
            raise ParameterError("seed direction is the zero vector; give a non-zero direction")
        return self.epsilon * e / norm

    def to_dict(self) -> dict[str, object]:
        """Plain representation."""
        d = self.direction
        return {
            "epsilon": self.epsilon,
            "direction": "mode1" if d is None else (d if isinstance(d, int) else list(d)),
        }


@dataclass
class DesiredTrajectory:
    """Desired link and motor signals on the controller's sample grid (T samples).

    Arrays have shape (T, n) unless noted; ``t``, ``amplitude`` (the envelope max_i a_i) and
    ``trigger_amplitude`` (what the amplitude trigger compared, NaN at t = 0) are (T,).
    """

    t: FloatArray
    q_d: FloatArray
    dq_d: FloatArray
    ddq_d: FloatArray
    dddq_d: FloatArray
    tau_d: FloatArray
    dtau_d: FloatArray
    theta_d: FloatArray
    dtheta_d: FloatArray
    ddtheta_d: FloatArray
    xi: FloatArray
    dxi: FloatArray
    amplitude: FloatArray
    phase_index: np.ndarray
    trigger_amplitude: FloatArray | None = None
    phase_spans: list[tuple[str, float, float]] = field(default_factory=list)
    lambda0: float = float("nan")
    ramp: float = 0.0


class TrajectoryGenerator:
    """Generates q_d(t) (eq. 16) and theta_d(t) (eq. 17) for one robot and schedule.

    Args:
        robot: The SEA robot.
        shaping: Eigenmode shaping (lambda0, K_eff) at q*.
        schedule: Damping schedule.
        seed: Initial velocity seed.
    """

    def __init__(
        self, robot: SeaRobot, shaping: Shaping, schedule: DampingSchedule, seed: Seed = Seed()
    ) -> None:
        self.robot = robot
        self.shaping = shaping
        self.schedule = schedule
        self.seed = seed
        self.filter = MotorFilter(robot)
        self.lambda0 = shaping.lambda0
        self.omega0 = math.sqrt(shaping.lambda0)
        self.q_star = np.array(shaping.q_star)
        self.per_mode = schedule.per_mode
        self.n = robot.n

    # ----------------------------------------------------------- link dynamics
    def _modal(self, q: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        M = self.robot.mass_matrix(q)
        lam, Q = intrinsic_modes(self.shaping.K_eff, M)
        return M, lam, Q

    def acceleration(self, q: FloatArray, dq: FloatArray, xi: FloatArray) -> FloatArray:
        """ddq_d = -M^-1 D_d(q) dq - lambda0 (q - q*) [rad/s^2] (eq. 16).

        With equal xi also for stacks of samples, arrays (..., n).
        """
        if not self.per_mode:
            return -2.0 * xi[..., :1] * self.omega0 * dq - self.lambda0 * (q - self.q_star)
        M, _, Q = self._modal(q)
        P = (Q * xi) @ (Q.T @ M)
        return -2.0 * self.omega0 * (P @ dq) - self.lambda0 * (q - self.q_star)

    def jerk(
        self, q: FloatArray, dq: FloatArray, ddq: FloatArray, xi: FloatArray, dxi: FloatArray
    ) -> FloatArray:
        """Exact third derivative of q_d [rad/s^3], from differentiating eq. (16).

        Includes the d xi/dt terms and, for per-mode xi, the motion of Q(q_d)
        (eigenvector derivatives with dM/dt = C + C^T). With equal xi also for stacks of
        samples, arrays (..., n).
        """
        w = self.omega0
        if not self.per_mode:
            return -2.0 * w * (dxi[..., :1] * dq + xi[..., :1] * ddq) - self.lambda0 * dq
        M, lam, Q = self._modal(q)
        C = np.array(pin.computeCoriolisMatrix(self.robot.model, self.robot.data, q, dq))
        dM = C + C.T
        G = Q.T @ dM @ Q
        S = np.empty_like(G)
        n = self.n
        for i in range(n):
            for j in range(n):
                if i == j:
                    S[i, i] = -xi[i] * G[i, i]
                elif xi[i] == xi[j]:
                    S[i, j] = -xi[i] * G[i, j]
                else:
                    gap = lam[j] - lam[i]
                    if abs(gap) < 1e-9 * max(abs(lam[i]), 1.0):
                        raise ConfigurationError(
                            f"modes {i} and {j} have equal eigenvalues {lam[i]:.6g} at "
                            f"q_d={q.tolist()} but different xi ({xi[i]}, {xi[j]}): the modal "
                            "split is undefined there. Give them the same xi."
                        )
                    S[i, j] = G[i, j] * (xi[i] * lam[i] - xi[j] * lam[j]) / gap
        QtM = Q.T @ M
        P = (Q * xi) @ QtM
        dP = Q @ (S + np.diag(dxi)) @ QtM + (Q * xi) @ (Q.T @ dM)
        return -2.0 * w * (dP @ dq + P @ ddq) - self.lambda0 * dq

    # ---------------------------------------------------------------- integration
    def _rhs(
        self, sched: ScheduleState, t: float, q: FloatArray, dq: FloatArray, delta: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        xi = sched.xi(t)[0]
        ddq = self.acceleration(q, dq, xi)
        if self.filter.dynamic.any():
            tau = self.filter.torque(q, dq, ddq)
            return dq, ddq, self.filter.delta_rate(delta, tau)
        return dq, ddq, delta

    def _rk4(
        self,
        sched: ScheduleState,
        t: float,
        h: float,
        q: FloatArray,
        dq: FloatArray,
        delta: FloatArray,
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        k1 = self._rhs(sched, t, q, dq, delta)
        k2 = self._rhs(sched, t + 0.5 * h, q + 0.5 * h * k1[0], dq + 0.5 * h * k1[1], delta + 0.5 * h * k1[2])
        k3 = self._rhs(sched, t + 0.5 * h, q + 0.5 * h * k2[0], dq + 0.5 * h * k2[1], delta + 0.5 * h * k2[2])
        k4 = self._rhs(sched, t + h, q + h * k3[0], dq + h * k3[1], delta + h * k3[2])
        s = h / 6.0
        return (
            q + s * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]),
            dq + s * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]),
            delta + s * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2]),
        )

    def _rk4_link(
        self, sched: ScheduleState, t: float, h: float, q: FloatArray, dq: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """RK4 step of the link part (q_d, dq_d) alone."""
        a1 = self.acceleration(q, dq, sched.xi(t)[0])
        v2 = dq + 0.5 * h * a1
        a2 = self.acceleration(q + 0.5 * h * dq, v2, sched.xi(t + 0.5 * h)[0])
        v3 = dq + 0.5 * h * a2
        a3 = self.acceleration(q + 0.5 * h * v2, v3, sched.xi(t + 0.5 * h)[0])
        v4 = dq + h * a3
        a4 = self.acceleration(q + h * v3, v4, sched.xi(t + h)[0])
        s = h / 6.0
        return q + s * (dq + 2 * v2 + 2 * v3 + v4), dq + s * (a1 + 2 * a2 + 2 * a3 + a4)

    def substeps(self, dt: float) -> int:
        """RK4 substeps per sample so that the filter pole K/D satisfies h K/D <= 0.5."""
        return max(1, math.ceil(dt * self.filter.rate / 0.5 - 1e-12))

    def _torque_second_derivative(
        self, sched: ScheduleState, t: float, q: FloatArray, dq: FloatArray, h: float
    ) -> FloatArray:
        """d^2 tau_d/dt^2 for the algebraic (D = 0) joints.

        Pinocchio 4.1's Python bindings expose no second-order RNEA derivatives, so this
        is a 4th-order difference of the exact d tau_d/dt along the generator's own flow
        (RK4 steps of h). The stencil is central, or one-sided where a ramp starts or ends
        within 2h (the third derivative of xi jumps there). Relative accuracy ~1e-9 for
        h ~ 1e-3 of a period.
        """

        def dtau_at(offset_steps: int) -> FloatArray:
            qq, vv = q.copy(), dq.copy()
            tt = t
            step = h if offset_steps > 0 else -h
            for _ in range(abs(offset_steps)):
                qq, vv = self._rk4_link(sched, tt, step, qq, vv)
                tt += step
            xi, dxi, _ = sched.xi(tt)
            a = self.acceleration(qq, vv, xi)
            j = self.jerk(qq, vv, a, xi, dxi)
            return self.filter.torque_rate(qq, vv, a, j)[1]

        ramps = (0.0, sched.ramp) if sched.ramp else (0.0,)
        near = [s + r for s in sched.switch_times[1:] for r in ramps if abs(t - s - r) < 2.0 * h]
        if not near:
            f = [dtau_at(k) for k in (-2, -1, 1, 2)]
            return (f[0] - 8.0 * f[1] + 8.0 * f[2] - f[3]) / (12.0 * h)
        sign = 1 if t >= near[0] - 1e-12 else -1
        f = [dtau_at(sign * k) for k in range(5)]
        return sign * (-25.0 * f[0] + 48.0 * f[1] - 36.0 * f[2] + 16.0 * f[3] - 3.0 * f[4]) / (12.0 * h)

    def amplitude(self, q: FloatArray, dq: FloatArray, xi: FloatArray) -> float:
        """Desired oscillation amplitude max_i a_i [rad].

        The envelope at the current xi for equal xi, SPEC §3's a_i for per-mode xi; see
        :func:`envelope_amplitude`.
        """
        xi_env = 0.0 if self.per_mode else float(xi[0])
        return float(np.max(envelope_amplitude(q, dq, self.q_star, self.lambda0, xi_env)))

    def initial_state(self) -> tuple[FloatArray, FloatArray]:
        """(q_d(0), dq_d(0)) = (q*, epsilon e)."""
        return self.q_star.copy(), self.seed.velocity(self.shaping)

    def run(self, duration: float, dt: float, *, general: bool = False) -> DesiredTrajectory:
        """Integrate the generator and motor filter over [0, duration] on a grid of step dt.

        With equal xi and D > 0 on every joint this takes the linear path
        (:meth:`_run_linear`), otherwise the general one; both take the same RK4 steps.

        Args:
            duration: Run length [s].
            dt: Sample period [s] (the controller's).
            general: Take the general path even where the linear one applies (it is the
                plain step-by-step form; the two agree to rounding).

        Returns:
            The desired trajectory at the T = round(duration/dt) + 1 sample times.
        """
        if not np.isfinite(duration) or duration <= 0:
            raise ConfigurationError(f"duration={duration!r} must be a positive number of seconds")
        steps = int(round(duration / dt))
        if general or self.per_mode or not self.filter.dynamic.all():
            return self._run_general(steps, dt)
        return self._run_linear(steps, dt)

    def _run_general(self, steps: int, dt: float) -> DesiredTrajectory:
        """Step-by-step RK4 of (q_d, dq_d, delta): any schedule and any filter."""
        n = self.n
        sched = self.schedule.start(n, self.lambda0)
        m = self.substeps(dt)
        h = dt / m
        T = steps + 1
        out = {k: np.empty((T, n)) for k in ("q_d", "dq_d", "ddq_d", "dddq_d", "xi", "dxi")}
        delta_k = np.empty((T, int(self.filter.dynamic.sum())))
        ddtau = np.empty((T, n)) if not self.filter.dynamic.all() else None
        trig = np.full(T, np.nan)
        phase = np.empty(T, dtype=np.int64)
        q, dq = self.initial_state()
        xi0 = sched.xi(0.0)[0]
        delta = self.filter.initial_delta(self.filter.torque(q, dq, self.acceleration(q, dq, xi0)))
        h_fd = 1e-3 * 2.0 * np.pi / self.omega0
        for k in range(T):
            t = k * dt
            xi, dxi, _ = sched.xi(t)
            ddq = self.acceleration(q, dq, xi)
            row = (q, dq, ddq, self.jerk(q, dq, ddq, xi, dxi), xi, dxi)
            for key, value in zip(out, row, strict=True):
                out[key][k] = value
            delta_k[k] = delta
            if ddtau is not None:
                ddtau[k] = self._torque_second_derivative(sched, t, q, dq, h_fd)
            phase[k] = sched.index
            if k == T - 1:
                break
            for s in range(m):
                q, dq, delta = self._rk4(sched, t + s * h, h, q, dq, delta)
            if generator_diverged(q - self.q_star, dq):
                raise generator_divergence(t + dt, q)
            trig[k + 1] = sched.trigger_amplitude(q - self.q_star, dq, (k + 1) * dt, self.per_mode)
            sched.advance((k + 1) * dt, float(trig[k + 1]))
        return self._trajectory(sched, dt, out, delta_k, ddtau, trig, phase)

    def _run_linear(self, steps: int, dt: float) -> DesiredTrajectory:
        """Equal xi, D > 0 on every joint: the link motion first, then everything else in bulk.

        With equal xi, e = q_d - q* obeys e'' = -2 xi(t) w0 e' - lambda0 e on every joint
        (eq. 21): linear, the same for all joints and free of the filter state. RK4 on a
        linear system is linear too, so one sample period of m substeps maps (e, e') at t_k
        to (e, e') at t_k+1 by a 2x2 matrix P, and (e, e', e'') at each substep's four RK4
        stages are 3x2 matrices G applied to (e, e')(t_k) (:meth:`_linear_maps`). Both
        depend only on the xi values at the 3m stage times, so constant-xi phases reuse one
        set; every sample of a ramp has its own. The loop over samples only applies P and
        runs the amplitude trigger (where a phase waits for it) and the schedule.

        Afterwards, for all samples at once: tau_d at every stage from one batched RNEA, the
        filter D delta' + K delta = tau_d by :meth:`MotorFilter.integrate` (the same RK4
        steps, solved as an affine recurrence), and the sample signals.
        """
        n = self.n
        sched = self.schedule.start(n, self.lambda0)
        m = self.substeps(dt)
        h = dt / m
        T = steps + 1
        q0, v0 = self.initial_state()
        E = np.array([q0 - self.q_star, v0])  # (e, e') of every joint, (2, n)
        states = np.empty((T, 2, n))
        xi = np.empty(T)
        dxi = np.empty(T)
        phase = np.empty(T, dtype=np.int64)
        trig = np.full(T, np.nan)
        # xi at t_k+1 of the phase that ran over [t_k, t_k+1], where the trigger is not needed
        trig_xi = np.full(T, np.nan)
        offsets = [(s * h, c) for s in range(m) for c in (0.0, 0.5 * h, h)]
        maps: dict[tuple[float, ...], int] = {}
        P: list[FloatArray] = []
        G: list[FloatArray] = []
        used = np.empty(steps, dtype=np.int64)
        for k in range(T):
            t = k * dt
            xi_t, dxi_t, _ = sched.xi(t)
            xi[k], dxi[k] = xi_t[0], dxi_t[0]
            phase[k] = sched.index
            states[k] = E
            if k == T - 1:
                break
            # the same stage times as the general path's RK4: (t + s h) + 0, h/2, h
            key = tuple([float(sched.xi(t + a + c)[0][0]) for a, c in offsets])
            j = maps.get(key)
            if j is None:
                j = maps[key] = len(P)
                Pj, Gj = self._linear_maps(key, h)
                P.append(Pj)
                G.append(Gj)
            used[k] = j
            E = P[j].dot(E)
            if generator_diverged(E[0], E[1]):
                raise generator_divergence(t + dt, self.q_star + E[0])
            t1 = (k + 1) * dt
            if sched.phase.until_amplitude is not None:
                trig[k + 1] = sched.trigger_amplitude(E[0], E[1], t1)
            else:
                trig_xi[k + 1] = sched.xi(t1)[0][0]
            sched.advance(t1, float(trig[k + 1]))
        # the trigger's value where no phase waited for it: the envelope at xi(t_k+1)
        rest = np.flatnonzero(~np.isnan(trig_xi))
        trig[rest] = np.max(envelope_amplitude(states[rest, 0], states[rest, 1], 0.0, self.lambda0,
                                                  trig_xi[rest, None]), axis=1)
        out = {
            "q_d": self.q_star + states[:, 0],
            "dq_d": states[:, 1],
            "xi": np.repeat(xi[:, None], n, axis=1),
            "dxi": np.repeat(dxi[:, None], n, axis=1),
        }
        out["ddq_d"] = self.acceleration(out["q_d"], out["dq_d"], out["xi"])
        out["dddq_d"] = self.jerk(out["q_d"], out["dq_d"], out["ddq_d"], out["xi"], out["dxi"])
        # (e, e', e'') at every RK4 stage: (steps, m, 4, 3, n)
        Z = np.einsum("ksjrc,kcn->ksjrn", np.reshape(G, (-1, m, 4, 3, 2))[used], states[:-1])
        tau_stages = self.filter.torque(self.q_star + Z[..., 0, :], Z[..., 1, :], Z[..., 2, :])
        tau0 = self.filter.torque(out["q_d"][0], out["dq_d"][0], out["ddq_d"][0])
        delta0 = self.filter.initial_delta(tau0)
        after = self.filter.integrate(delta0, tau_stages.reshape(steps * m, 4, n), h)
        delta = np.concatenate((delta0[None], after[m - 1 :: m]))
        return self._trajectory(sched, dt, out, delta, None, trig, phase)

    def _linear_maps(self, xis: tuple[float, ...], h: float) -> tuple[FloatArray, FloatArray]:
        """RK4 of e'' = -2 xi w0 e' - lambda0 e over one sample period, as linear maps.

        Args:
            xis: xi at the stage times (t + s h, t + s h + h/2, t + s h + h) of the m substeps.
            h: Substep [s].

        Returns:
            ``(P, G)``: (e, e') at the period's end = P (e, e') at its start, P (2, 2); and
            (e, e', e'') at stage j of substep s = G[s, j] (e, e') at the start, G (m, 4, 3, 2).
        """

        def rate(xi: float) -> FloatArray:
            """The matrix A(xi) of the oscillator's derivative, (e, e')' = A(xi) (e, e')."""
            return np.array([[0.0, 1.0], [-self.lambda0, -2.0 * xi * self.omega0]])

        m = len(xis) // 3
        start = np.eye(2)  # (e, e') at the current substep's start, a map of the period's start
        G = np.empty((m, 4, 3, 2))
        for s in range(m):
            x1, x2, x4 = xis[3 * s : 3 * s + 3]
            Y1 = start
            K1 = rate(x1) @ Y1
            Y2 = Y1 + 0.5 * h * K1
            K2 = rate(x2) @ Y2
            Y3 = Y1 + 0.5 * h * K2
            K3 = rate(x2) @ Y3
            Y4 = Y1 + h * K3
            K4 = rate(x4) @ Y4
            for j, (Yj, Kj) in enumerate(((Y1, K1), (Y2, K2), (Y3, K3), (Y4, K4))):
                G[s, j, :2] = Yj
                G[s, j, 2] = Kj[1]
            start = start + (h / 6.0) * (K1 + 2.0 * K2 + 2.0 * K3 + K4)
        return start, G

    def _trajectory(
        self,
        sched: ScheduleState,
        dt: float,
        out: dict[str, FloatArray],
        delta: FloatArray,
        ddtau: FloatArray | None,
        trig: FloatArray,
        phase: np.ndarray,
    ) -> DesiredTrajectory:
        """The desired trajectory from the link signals and the filter state at the samples."""
        q, dq, ddq = out["q_d"], out["dq_d"], out["ddq_d"]
        tau, dtau = self.filter.torque_rate(q, dq, ddq, out["dddq_d"])
        th, dth, ddth = self.filter.motor_trajectory(q, dq, ddq, delta, tau, dtau, ddtau)
        xi_env = np.zeros(len(q)) if self.per_mode else out["xi"][:, 0]
        T = len(q)
        return DesiredTrajectory(
            t=np.arange(T) * dt,
            amplitude=np.max(envelope_amplitude(q, dq, self.q_star, self.lambda0, xi_env[:, None]), axis=1),
            trigger_amplitude=trig,
            phase_index=phase,
            phase_spans=sched.phase_spans((T - 1) * dt),
            lambda0=self.lambda0,
            ramp=sched.ramp,
            tau_d=tau,
            dtau_d=dtau,
            theta_d=th,
            dtheta_d=dth,
            ddtheta_d=ddth,
            **out,
        )
