r"""Trajectory generator (paper §4.1, eq. 16; SPEC §4), for a batch of systems.

The desired link dynamics, linearised about the instantaneous desired position
q0 := q_d(t) (the generator never reads measured link positions):

.. math::

    M(q_d)\ddot q_d + D_d(q_d)\dot q_d + K_d(q_d)(q_d - q^*) = 0 .

Because K_d = lambda0 M (eq. 8) and D_d = 2 Q^-T diag(xi_i sqrt(lambda0)) Q^-1 (eq. 12), this
is :math:`\ddot q_d = -2\sqrt{\lambda_0}\,Q\,\mathrm{diag}(\xi)\,Q^T M\,\dot q_d - \lambda_0 (q_d - q^*)`
(:func:`per_mode_acceleration`); with equal xi it is n identical linear oscillators,
:math:`\ddot e = -2\xi\sqrt{\lambda_0}\,\dot e - \lambda_0 e` with e = q_d - q* (eq. 21,
:func:`~sea_pin.dynamics.oscillator.acceleration`), whose derivatives are
:func:`~sea_pin.dynamics.oscillator.jerk` and :func:`~sea_pin.dynamics.oscillator.snap`.

:class:`LinkGenerator` integrates it with fixed-step RK4 (m substeps per controller sample)
for a batch of systems, a chunk of samples at a time, together with the damping schedule
and its amplitude trigger. With equal xi every RK4 step is linear in (e, e'), so one sample
period maps (e, e') by a 2x2 matrix that depends only on the xi values at the stage times:
the maps are built once per distinct set of xi values (constant phases reuse one) by the
same :func:`~sea_pin.dynamics.rk4.rk4_step`, and every stage value comes from them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple, no_type_check

import numpy as np
import pinocchio as pin

from .._jit import jit
from .._validation import FloatArray, as_vector
from ..dynamics.envelope import envelope_amplitude
from ..dynamics.model import SeaRobot
from ..dynamics.oscillator import acceleration, jerk, snap
from ..dynamics.plant import DIVERGENCE_BOUND
from ..dynamics.rk4 import STAGE_TIMES, rk4_step
from ..dynamics.schedule import DampingSchedule, ScheduleState
from ..dynamics.shaping import Shaping, intrinsic_modes
from ..errors import ConfigurationError, GeneratorDivergenceError, ParameterError, SeaPinError
from .base import Systems


def _modal(robot: SeaRobot, K_eff: FloatArray, q: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    M = robot.mass_matrix(q)
    lam, Q = intrinsic_modes(K_eff, M)
    return M, lam, Q


def per_mode_acceleration(
    robot: SeaRobot,
    K_eff: FloatArray,
    q: FloatArray,
    dq: FloatArray,
    xi: FloatArray,
    omega0: float,
    lambda0: float,
    q_star: FloatArray,
) -> FloatArray:
    """ddq_d = -M^-1 D_d(q) dq - lambda0 (q - q*) for per-mode xi [rad/s^2] (eq. 16), one system.

    M^-1 D_d = 2 sqrt(lambda0) Q diag(xi) Q^T M with Q the M(q)-normalised modes of
    (K_eff, M(q)) (eq. 10, 12).
    """
    M, _, Q = _modal(robot, K_eff, q)
    P = (Q * xi) @ (Q.T @ M)
    return -2.0 * omega0 * (P @ dq) - lambda0 * (q - q_star)


def per_mode_jerk(
    robot: SeaRobot,
    K_eff: FloatArray,
    q: FloatArray,
    dq: FloatArray,
    ddq: FloatArray,
    xi: FloatArray,
    dxi: FloatArray,
    omega0: float,
    lambda0: float,
) -> FloatArray:
    """Exact third derivative of q_d for per-mode xi [rad/s^3], one system.

    Differentiates :func:`per_mode_acceleration`, including the motion of Q(q_d): the
    eigenvector derivatives with dM/dt = C + C^T.
    """
    M, lam, Q = _modal(robot, K_eff, q)
    C = np.array(pin.computeCoriolisMatrix(robot.model, robot.data, q, dq))
    dM = C + C.T
    G = Q.T @ dM @ Q
    n = len(q)
    S = np.empty_like(G)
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
    return -2.0 * omega0 * (dP @ dq + P @ ddq) - lambda0 * dq


# ----------------------------------------------------------------------------- seeds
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


# ----------------------------------------------------------------------------- divergence
def generator_diverged(e: FloatArray, de: FloatArray) -> np.ndarray:
    """Per system of (nb, n) arrays: some |q_d - q*| or |dq_d| >= DIVERGENCE_BOUND, or non-finite.

    A bound rather than overflow, so that every way of integrating the generator stops at
    the same step.
    """
    return ~(np.all(np.abs(e) < DIVERGENCE_BOUND, axis=-1) & np.all(np.abs(de) < DIVERGENCE_BOUND, axis=-1))


def generator_divergence(t: float, q_d: FloatArray) -> GeneratorDivergenceError:
    """The error of a generator that diverged at t [s] (see :func:`generator_diverged`)."""
    return GeneratorDivergenceError(
        f"the trajectory generator diverged at t={t:.4g} s (|q_d - q*| or |dq_d| reached "
        f"{DIVERGENCE_BOUND:g}; q_d={np.asarray(q_d).tolist()}); reduce |xi| or the amplitude target",
        time=t,
        state=np.array(q_d),
    )


# ----------------------------------------------------------------------------- the generator
class LinkChunk(NamedTuple):
    """Desired link motion over a chunk of G samples of a batch, (G, nb, n) unless noted."""

    #: q_d at the samples [rad].
    q: FloatArray
    #: Its first derivative [rad/s].
    dq: FloatArray
    #: Second derivative [rad/s^2].
    ddq: FloatArray
    #: Third derivative [rad/s^3].
    dddq: FloatArray
    #: Fourth derivative [rad/s^4] (only where the filter needs d^2 tau_d/dt^2), or ``None``.
    ddddq: FloatArray | None
    #: The desired motion at the RK4 stages of the steps *into* each sample, (G, m, 4, nb, n).
    stage_q: FloatArray
    #: Its velocity at those stages.
    stage_dq: FloatArray
    #: Its acceleration at those stages.
    stage_ddq: FloatArray
    #: Damping ratio at the samples.
    xi: FloatArray
    #: Its rate [1/s].
    dxi: FloatArray
    #: Envelope amplitude max_i a_i at the samples [rad], (G, nb).
    amplitude: FloatArray
    #: What the amplitude trigger compared (NaN where nothing), (G, nb).
    trigger: FloatArray
    #: Phase index at the samples, (G, nb).
    phase: np.ndarray


class LinkGenerator:
    """The desired link motion (eq. 16) and damping schedule of a batch of systems.

    Args:
        systems: The batch: its (nominal) models, their eigenmode shaping (lambda0, K_eff, modes
            at q*; systems whose shaping failed are parked at rest) and the sample period.
        schedule: The damping schedule.
        seed: Initial velocity seed.
        m: RK4 substeps per sample.
        snap: Also give the fourth derivative (for filters with D = 0 joints).
        plain: Integrate step by step with the per-mode dynamics even for equal xi (the plain
            form of the sample maps; equal to rounding, for tests).
    """

    def __init__(
        self,
        systems: Systems,
        schedule: DampingSchedule,
        seed: Seed,
        m: int,
        *,
        snap: bool = False,
        plain: bool = False,
    ) -> None:
        self.models, self.shapings, self.dt = systems.models, systems.shapings, systems.dt
        self.schedule, self.seed, self.m, self.snap, self.plain = schedule, seed, m, snap, plain
        self.failures: dict[int, SeaPinError] = {}
        nb, n = len(self.models), self.models[0].n
        self.nb, self.n = nb, n
        self.per_mode = self.schedule.per_mode
        #: Whether the dynamics are integrated stage by stage (per-mode xi, or ``plain``).
        self.general = self.per_mode or self.plain
        if self.general and self.snap:
            raise ConfigurationError(
                "per-mode xi with joints whose damping D = 0 is not supported: their motor "
                "acceleration needs the fourth derivative of q_d, which is available for equal xi "
                "only. Give those joints a damping D > 0 or every mode the same xi."
            )
        ok = [s is not None for s in self.shapings]
        self.lambda0 = np.array([s.lambda0 if s is not None else 1.0 for s in self.shapings])
        self.omega0 = np.sqrt(self.lambda0)
        self.q_star = np.stack([r.q_star for r in self.models])
        self.K_eff = np.stack([s.K_eff if s is not None else np.eye(n) for s in self.shapings])
        #: (q_d - q*, dq_d) of every system, (nb, 2, n).
        self.E = np.zeros((nb, 2, n))
        for b, s in enumerate(self.shapings):
            if s is None:
                continue
            try:
                err = self.schedule.check(s.lambda0)
                if err is not None:
                    raise err
                self.E[b, 1] = self.seed.velocity(s)
            except SeaPinError as exc:
                self.failures[b] = exc
                ok[b] = False
        self.alive = np.array(ok)
        self.sched: ScheduleState = ScheduleState(self.schedule, n, self.lambda0)
        self._key = np.full((nb, 3 * self.m), np.nan)
        self._steady_switches = -1
        self._waiting_key: tuple[int, int] = (-1, -1)
        self._waiting = np.zeros(0, dtype=np.int64)
        self._target_key = -1
        self._target = np.zeros((nb, n))
        self._P = np.zeros((nb, 2, 2))
        self._G = np.zeros((nb, self.m, 4, 3, 2))

    # ------------------------------------------------------------------ sample signals
    def derivatives(
        self, e: FloatArray, de: FloatArray, xi: FloatArray, dxi: FloatArray, ddxi: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray | None]:
        """(ddq_d, dddq_d, ddddq_d or None) at samples (..., nb, n) from (e, de) and xi(t)."""
        lam, w = self.lambda0[:, None], self.omega0[:, None]
        if not self.general:
            dde = acceleration(e, de, xi, w, lam)
            ddde = jerk(de, dde, xi, dxi, w, lam)
            return dde, ddde, snap(de, dde, ddde, xi, dxi, ddxi, w, lam) if self.snap else None
        dde = np.empty(e.shape)
        ddde = np.empty(e.shape)
        for idx in np.ndindex(e.shape[:-2]):
            for b in range(self.nb):
                i = (*idx, b)
                q = self.q_star[b] + e[i]
                args = (self.models[b], self.K_eff[b], q, de[i])
                dde[i] = per_mode_acceleration(*args, xi[i], self.omega0[b], self.lambda0[b], self.q_star[b])
                ddde[i] = per_mode_jerk(*args, dde[i], xi[i], dxi[i], self.omega0[b], self.lambda0[b])
        return dde, ddde, None

    def amplitude(self, e: FloatArray, de: FloatArray, xi: FloatArray) -> FloatArray:
        """Envelope amplitude max_i a_i [rad] at samples (..., nb) (:func:`envelope_amplitude`).

        At the current xi for equal xi; SPEC §3's a_i (xi = 0) for per-mode xi.
        """
        xi_env = 0.0 if self.per_mode else xi[..., :1]
        return np.max(envelope_amplitude(e, de, 0.0, self.lambda0[:, None], xi_env), axis=-1)

    # ------------------------------------------------------------------ linear maps
    def _maps(self, rows: np.ndarray, key: FloatArray) -> None:
        """Sample maps of the systems ``rows`` for their stage xi values ``key`` (rows, 3m).

        One RK4 step of e'' = acceleration(e, e', xi) over a substep h is linear in (e, e'),
        so running :func:`rk4_step` on the coefficient matrix of (e, e') gives its matrix;
        stage j's (e, e', e'') coefficients are recorded on the way.
        """
        h = self.dt / self.m
        w = self.omega0[rows, None]
        lam = self.lambda0[rows, None]
        Y = np.broadcast_to(np.eye(2), (len(rows), 2, 2))
        G = np.empty((len(rows), self.m, 4, 3, 2))
        for s in range(self.m):
            xs = key[:, 3 * s : 3 * s + 3]

            def rate(j: int, Yj: FloatArray, s: int = s, xs: FloatArray = xs) -> FloatArray:
                xi = xs[:, (0, 1, 1, 2)[j], None]
                a = acceleration(Yj[:, 0], Yj[:, 1], xi, w, lam)
                G[:, s, j, :2] = Yj
                G[:, s, j, 2] = a
                return np.stack((Yj[:, 1], a), axis=1)

            Y = rk4_step(Y, h, rate)
        self._P = self._P.copy()
        self._G = self._G.copy()
        self._P[rows] = Y
        self._G[rows] = G
        self._key[rows] = key

    def _step_linear(self, t: float) -> FloatArray:
        """Advance (e, e') of every system over [t, t + dt]; returns the stage maps used.

        Outside ramps the xi values at the stage times are the phases' own, so the maps of the
        last sample serve again unless a system changed phase; within a ramp the stage values
        are looked up and only systems whose values changed get new maps.
        """
        sched = self.sched
        if not (t >= sched.steady_after and sched.switches == self._steady_switches):
            h = self.dt / self.m
            times = np.array([t + s * h + c * h for s in range(self.m) for c in (0.0, 0.5, 1.0)])
            key = np.ascontiguousarray(sched.xi(times)[0][..., 0].T)  # (nb, 3m)
            changed = np.flatnonzero(np.any(key != self._key, axis=1))
            if changed.size:
                self._maps(changed, key[changed])
            self._steady_switches = sched.switches if t >= sched.steady_after else -1
        self.E = _apply_maps(self._P, self.E)
        return self._G

    def _step_general(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Advance (e, e') by m RK4 substeps of the per-mode dynamics; stage values (m, 4, nb, n)."""
        h = self.dt / self.m
        sq = np.empty((self.m, 4, self.nb, self.n))
        sv = np.empty_like(sq)
        sa = np.empty_like(sq)
        x = self.E
        for s in range(self.m):
            t0 = t + s * h

            def rate(j: int, y: FloatArray, s: int = s, t0: float = t0) -> FloatArray:
                xi = self.sched.xi(t0 + STAGE_TIMES[j] * h)[0]
                a = np.stack(
                    [
                        per_mode_acceleration(
                            self.models[b],
                            self.K_eff[b],
                            self.q_star[b] + y[b, 0],
                            y[b, 1],
                            xi[b],
                            self.omega0[b],
                            self.lambda0[b],
                            self.q_star[b],
                        )
                        for b in range(self.nb)
                    ]
                )
                sq[s, j], sv[s, j], sa[s, j] = y[:, 0], y[:, 1], a
                return np.stack((y[:, 1], a), axis=1)

            x = rk4_step(x, h, rate)
        self.E = x
        return sq, sv, sa

    # ------------------------------------------------------------------ chunks
    def initial(self) -> tuple[FloatArray, FloatArray]:
        """(e, de) at t = 0, (nb, n) each."""
        return self.E[:, 0].copy(), self.E[:, 1].copy()

    def advance(self, k0: int, G: int) -> LinkChunk:
        """Integrate from sample k0 over G samples; the desired motion at samples k0+1 .. k0+G."""
        nb, n, m, dt = self.nb, self.n, self.m, self.dt
        sched = self.sched
        states = np.empty((G, nb, 2, n))
        starts = np.empty((G, nb, 2, n))
        if self.general:
            sq = np.empty((G, m, 4, nb, n))
            sv = np.empty_like(sq)
            sa = np.empty_like(sq)
        trig = np.full((G, nb), np.nan)
        phase = np.empty((G, nb), dtype=np.int64)
        XI = np.empty((G, nb, n))
        DXI = np.zeros((G, nb, n))
        DDXI = np.zeros((G, nb, n))
        maps = np.empty((G, nb, m, 4, 3, 2)) if not self.general else None
        bound2 = DIVERGENCE_BOUND * DIVERGENCE_BOUND
        for c in range(G):
            t = (k0 + c) * dt
            starts[c] = self.E
            if self.general:
                sq[c], sv[c], sa[c] = self._step_general(t)
            else:
                maps[c] = self._step_linear(t)  # type: ignore[index]
            t1 = (k0 + c + 1) * dt
            E = self.E
            flat = E.reshape(-1)
            if not flat.dot(flat) < bound2:  # screens NaN and the bound at once
                bad = np.flatnonzero(self.alive & generator_diverged(E[:, 0], E[:, 1]))
                for b in bad.tolist():
                    self._fail(b, generator_divergence(t1, self.q_star[b] + E[b, 0]))
            if self._waiting_key != (sched.switches, len(self.failures)):
                self._waiting = np.flatnonzero(self.alive & sched.waits[sched.index])
                self._waiting_key = (sched.switches, len(self.failures))
            waiting = self._waiting
            if waiting.size:
                trig[c, waiting] = sched.trigger_amplitude(
                    E[waiting, 0], E[waiting, 1], t1, waiting, self.per_mode
                )
            if sched.first_check <= t1:
                pending = np.flatnonzero(self.alive & sched.pending(t1))
                if pending.size:
                    _, failures = sched.advance(t1, trig[c, pending], pending)
                    for b, exc in failures.items():
                        self._fail(b, exc)
            if self.failures:
                # park dead systems at rest so that they stay finite (their results are discarded)
                self.E[~self.alive] = 0.0
            states[c] = self.E
            phase[c] = sched.index
            if t1 >= sched.steady_after:
                if self._target_key != sched.switches:
                    self._target, self._target_key = sched.target(), sched.switches
                XI[c] = self._target
            else:
                XI[c], DXI[c], DDXI[c] = sched.xi(t1)
        qs = self.q_star
        if maps is not None:  # the stage values through the sample maps, (G, m, 4, nb, n) each
            stage = np.empty((3, G, m, 4, nb, n))
            _stage_values(maps, starts, qs, stage)
            sq, sv, sa = stage
        else:
            sq = qs + sq
        e, de = states[:, :, 0], states[:, :, 1]
        dde, ddde, dddde = self.derivatives(e, de, XI, DXI, DDXI)
        amplitude = self.amplitude(e, de, XI)
        rest = np.isnan(trig)
        if rest.any():  # the trigger's amplitude where none was compared: the envelope (xi = 0 per mode)
            trig[rest] = amplitude[rest]
        return LinkChunk(
            q=qs + e,
            dq=de,
            ddq=dde,
            dddq=ddde,
            ddddq=dddde,
            stage_q=sq,
            stage_dq=sv,
            stage_ddq=sa,
            xi=XI,
            dxi=DXI,
            amplitude=amplitude,
            trigger=trig,
            phase=phase,
        )

    def _fail(self, b: int, exc: SeaPinError) -> None:
        if self.alive[b]:
            self.failures[b] = exc
            self.alive[b] = False

    def state_dict(self) -> dict[str, Any]:
        """Everything that evolves (for checkpoints)."""
        return {
            "E": self.E.copy(),
            "alive": self.alive.copy(),
            "failures": dict(self.failures),
            "sched": self.sched.state_dict(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`."""
        self.E, self.alive = state["E"].copy(), state["alive"].copy()
        self.failures = dict(state["failures"])
        self.sched.load_state_dict(state["sched"])


@jit
@no_type_check
def _stage_values(maps, starts, q_star, out):  # pragma: no cover (compiled)
    """(q_d, dq_d, ddq_d) at the RK4 stages of a chunk from the sample maps and the start states.

    out[f, c, s, j, b] = maps[c, b, s, j, f, 0] e_c + maps[c, b, s, j, f, 1] de_c (plus q* for
    f = 0: positions), with (e_c, de_c) = starts[c, b]; maps (G, nb, m, 4, 3, 2), starts
    (G, nb, 2, n), out (3, G, m, 4, nb, n).
    """
    G, nb, m = maps.shape[0], maps.shape[1], maps.shape[2]
    n = starts.shape[3]
    for c in range(G):
        for b in range(nb):
            for s in range(m):
                for j in range(4):
                    for f in range(3):
                        g0 = maps[c, b, s, j, f, 0]
                        g1 = maps[c, b, s, j, f, 1]
                        for k in range(n):
                            v = g0 * starts[c, b, 0, k] + g1 * starts[c, b, 1, k]
                            out[f, c, s, j, b, k] = q_star[b, k] + v if f == 0 else v


@jit
@no_type_check
def _apply_maps(P, E):  # pragma: no cover (compiled)
    """(e, de) after one sample, P[b] @ E[b] per system: P (nb, 2, 2), E (nb, 2, n); a new array."""
    nb, _, n = E.shape
    out = np.empty((nb, 2, n))
    for b in range(nb):
        for k in range(n):
            e, de = E[b, 0, k], E[b, 1, k]
            out[b, 0, k] = P[b, 0, 0] * e + P[b, 0, 1] * de
            out[b, 1, k] = P[b, 1, 0] * e + P[b, 1, 1] * de
    return out
