r"""Trajectory generator (paper §4.1, eq. 16; SPEC §4).

The desired link dynamics, linearised about the instantaneous desired position
q0 := q_d(t) (the generator never reads measured link positions):

.. math::

    M(q_d)\ddot q_d + D_d(q_d)\dot q_d + K_d(q_d)(q_d - q^*) = 0 .

Because K_d = lambda0 M, this is q_dd = -M^-1 D_d q_d' - lambda0 (q_d - q*); with
equal xi it is n identical linear oscillators (eq. 21). The motor filter (eq. 17)
runs alongside; :meth:`TrajectoryGenerator.run` integrates both with fixed-step
RK4 and returns every desired signal the controller needs on the sample grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ._validation import FloatArray, as_vector
from .errors import ConfigurationError, ParameterError
from .model import SeaRobot
from .motor_filter import MotorFilter
from .schedule import DampingSchedule, ScheduleState, envelope_amplitude
from .shaping import Shaping, intrinsic_modes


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
        """ddq_d = -M^-1 D_d(q) dq - lambda0 (q - q*) [rad/s^2] (eq. 16)."""
        if not self.per_mode:
            return -2.0 * xi[0] * self.omega0 * dq - self.lambda0 * (q - self.q_star)
        M, _, Q = self._modal(q)
        P = (Q * xi) @ (Q.T @ M)
        return -2.0 * self.omega0 * (P @ dq) - self.lambda0 * (q - self.q_star)

    def jerk(
        self, q: FloatArray, dq: FloatArray, ddq: FloatArray, xi: FloatArray, dxi: FloatArray
    ) -> FloatArray:
        """Exact third derivative of q_d [rad/s^3], from differentiating eq. (16).

        Includes the d xi/dt terms and, for per-mode xi, the motion of Q(q_d)
        (eigenvector derivatives with dM/dt = C + C^T).
        """
        w = self.omega0
        if not self.per_mode:
            return -2.0 * w * (dxi[0] * dq + xi[0] * ddq) - self.lambda0 * dq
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

    def run(self, duration: float, dt: float) -> DesiredTrajectory:
        """Integrate the generator and motor filter over [0, duration] on a grid of step dt.

        Args:
            duration: Run length [s].
            dt: Sample period [s] (the controller's).

        Returns:
            The desired trajectory at the T = round(duration/dt) + 1 sample times.
        """
        if not np.isfinite(duration) or duration <= 0:
            raise ConfigurationError(f"duration={duration!r} must be a positive number of seconds")
        steps = int(round(duration / dt))
        n = self.n
        sched = self.schedule.start(n, self.lambda0)
        m = self.substeps(dt)
        h = dt / m
        T = steps + 1
        out = {
            k: np.empty((T, n))
            for k in (
                "q_d",
                "dq_d",
                "ddq_d",
                "dddq_d",
                "tau_d",
                "dtau_d",
                "theta_d",
                "dtheta_d",
                "ddtheta_d",
                "xi",
                "dxi",
            )
        }
        amp = np.empty(T)
        trig = np.full(T, np.nan)
        phase = np.empty(T, dtype=np.int64)
        q, dq = self.initial_state()
        xi0 = sched.xi(0.0)[0]
        delta = self.filter.initial_delta(self.filter.torque(q, dq, self.acceleration(q, dq, xi0)))
        need_ddtau = not self.filter.dynamic.all()
        h_fd = 1e-3 * 2.0 * np.pi / self.omega0
        for k in range(T):
            t = k * dt
            xi, dxi, _ = sched.xi(t)
            ddq = self.acceleration(q, dq, xi)
            dddq = self.jerk(q, dq, ddq, xi, dxi)
            tau, dtau = self.filter.torque_rate(q, dq, ddq, dddq)
            ddtau = self._torque_second_derivative(sched, t, q, dq, h_fd) if need_ddtau else None
            th, dth, ddth = self.filter.motor_trajectory(q, dq, ddq, delta, tau, dtau, ddtau)
            row = (q, dq, ddq, dddq, tau, dtau, th, dth, ddth, xi, dxi)
            for key, value in zip(out, row, strict=True):
                out[key][k] = value
            amp[k] = self.amplitude(q, dq, xi)
            phase[k] = sched.index
            if k == T - 1:
                break
            for s in range(m):
                q, dq, delta = self._rk4(sched, t + s * h, h, q, dq, delta)
            if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
                raise ConfigurationError(
                    f"the trajectory generator diverged at t={t + dt:.4g} s (q_d={q.tolist()}); "
                    "reduce |xi| or the amplitude target"
                )
            trig[k + 1] = sched.trigger_amplitude(q - self.q_star, dq, (k + 1) * dt, self.per_mode)
            sched.advance((k + 1) * dt, float(trig[k + 1]))
        return DesiredTrajectory(
            t=np.arange(T) * dt,
            amplitude=amp,
            trigger_amplitude=trig,
            phase_index=phase,
            phase_spans=sched.phase_spans(steps * dt),
            lambda0=self.lambda0,
            ramp=sched.ramp,
            **out,
        )
