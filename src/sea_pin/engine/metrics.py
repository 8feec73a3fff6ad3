r"""Evaluation criteria (paper §4.3, eq. 23-24; SPEC §7), pure and accumulated.

.. math::

    \beta = \frac{\int \lVert K - K_d(t)\rVert_F\,dt}{\int \lVert K\rVert_F\,dt}, \qquad
    \alpha = \frac{\int \lVert\dot q(t)\rVert\,dt}{\int \lVert\dot\theta(t)\rVert\,dt}

over an evaluation window, plus the eigenvalue variation max_t |lambda_1(K_eff, M(q(t))) -
lambda0| / lambda0, tracking errors, motor energy and the limits of SPEC §6. Integrals use
the trapezoidal rule on the sample grid.

Each integrand is one function (:func:`speed`, :func:`stiffness_gap`, :func:`motor_power`),
and one running integral (:class:`Trapezoid`) integrates it, whether over whole arrays (the
pure functions :func:`motion_embodiment`, ...) or chunk by chunk inside the engine
(:class:`Accumulator`). The running sums add sample after sample, so a run's numbers do not
depend on how it is cut into chunks or on the batch it runs in.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, no_type_check

import numpy as np
from numpy.typing import ArrayLike

from .._jit import jit
from .._validation import FloatArray, finite_or_none
from ..dynamics import energy as en
from ..dynamics.plant import A_AT, U_AT, U_OF_STAGE, WORK, Z_AT
from ..dynamics.shaping import first_eigenvalue_batch
from ..errors import ConfigurationError


# --------------------------------------------------------------------------- integrands
def speed(v: FloatArray) -> FloatArray:
    """Euclidean norm of joint velocities (..., n) -> (...) [rad/s] (the integrand of eq. 24)."""
    return np.sqrt(np.sum(v * v, axis=-1))


def stiffness_gap(K: FloatArray, K_d: FloatArray) -> FloatArray:
    """||K - K_d||_F for stiffness matrices (..., n, n) -> (...) [Nm/rad] (eq. 23's integrand)."""
    diff = np.asarray(K, float) - np.asarray(K_d, float)
    return np.sqrt(np.sum(diff * diff, axis=(-2, -1)))


def motor_power(tau_m: FloatArray, dtheta: FloatArray) -> FloatArray:
    """Motor power tau_m . dtheta (..., n) -> (...) [W]."""
    return np.sum(tau_m * dtheta, axis=-1)


class Trapezoid:
    """Running trapezoidal integrals of per-sample values over a masked set of samples.

    Only intervals whose two end samples are both inside the mask count. The sums add one
    interval after another, so splitting the samples into chunks does not change a bit.

    Args:
        shape: Shape of the values of one sample (e.g. (B,) for one number per system).
    """

    def __init__(self, shape: tuple[int, ...] = ()) -> None:
        self.total = np.zeros(shape)
        self._t: float | None = None
        self._v = np.zeros(shape)
        self._in = np.zeros(shape, dtype=bool)

    def add(self, t: FloatArray, values: FloatArray, inside: np.ndarray | None = None) -> None:
        """Add consecutive samples t (C,) with values (C,) + shape and mask (C,) + shape."""
        inside = np.ones(values.shape, dtype=bool) if inside is None else inside
        vals = np.where(inside, values, 0.0)
        if self._t is not None:
            t = np.concatenate(([self._t], t))
            vals = np.concatenate((self._v[None], vals))
            inside = np.concatenate((self._in[None], inside))
        if len(t) >= 2:
            dt = np.diff(t).reshape((-1,) + (1,) * (vals.ndim - 1))
            pair = inside[1:] & inside[:-1]
            rows = np.where(pair, dt * (vals[1:] + vals[:-1]) / 2.0, 0.0)
            self.total = np.cumsum(np.concatenate((self.total[None], rows)), axis=0)[-1]
        self._t, self._v, self._in = float(t[-1]), vals[-1].copy(), inside[-1].copy()


# --------------------------------------------------------------------------- pure functions
def _integral(t: ArrayLike, values: FloatArray) -> float:
    acc = Trapezoid()
    acc.add(np.asarray(t, float), values)
    return float(acc.total)


def motion_embodiment(t: ArrayLike, dq: ArrayLike, dtheta: ArrayLike) -> float:
    """Motion embodiment alpha = int ||dq|| dt / int ||dtheta|| dt (eq. 24).

    Larger is better: alpha > 1 means the links move faster than the motors.

    Args:
        t: Sample times [s], shape (T,).
        dq: Link velocities [rad/s], shape (T, n).
        dtheta: Motor velocities [rad/s], shape (T, n).
    """
    den = _integral(t, speed(np.asarray(dtheta, float)))
    if den <= 0:
        raise ConfigurationError("motion embodiment undefined: the motors do not move in the window")
    return _integral(t, speed(np.asarray(dq, float))) / den


def stiffness_embodiment(t: ArrayLike, K: ArrayLike, K_d: ArrayLike) -> float:
    """Stiffness embodiment beta = int ||K - K_d(t)||_F dt / int ||K||_F dt (eq. 23).

    Smaller is better: 0 means the springs alone realise the desired stiffness.

    Args:
        t: Sample times [s], shape (T,).
        K: Joint stiffness [Nm/rad], diagonal (n,) or matrix (n, n).
        K_d: Desired stiffness lambda0 M(q_d(t)) [Nm/rad], shape (T, n, n).
    """
    t = np.asarray(t, float)
    K = np.asarray(K, float)
    K = np.diag(K) if K.ndim == 1 else K
    norm = float(np.linalg.norm(K))
    return _integral(t, stiffness_gap(K, np.asarray(K_d, float))) / (norm * float(t[-1] - t[0]))


def eigenvalue_variation(lambda1: ArrayLike, lambda0: float) -> float:
    """max_t |lambda_1(K_eff, M(q(t))) - lambda0| / lambda0 (SPEC §7; paper: 58.3 % limit)."""
    return float(np.max(np.abs(np.asarray(lambda1, float) - lambda0)) / lambda0)


def motor_energy(t: ArrayLike, tau_m: ArrayLike, dtheta: ArrayLike) -> tuple[float, float]:
    """Net int tau_m . dtheta dt and gross int |tau_m . dtheta| dt [J]."""
    p = motor_power(np.asarray(tau_m, float), np.asarray(dtheta, float))
    return _integral(t, p), _integral(t, np.abs(p))


def window_mask(t: FloatArray, window: tuple[float, float]) -> np.ndarray:
    """Boolean mask of samples inside [t1, t2] (with half-sample tolerance)."""
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.0
    return (t >= window[0] - 0.5 * dt) & (t <= window[1] + 0.5 * dt)


# --------------------------------------------------------------------------- results
@dataclass(frozen=True)
class Metrics:
    """Summary numbers of one run over its evaluation window (SPEC §7). Angles [rad], energies [J].

    ``alpha`` is ``None`` when the motors do not move in the window; ``beta`` and the tracking
    errors are ``None`` for laws without a reference motion.
    """

    alpha: float | None
    beta: float | None
    eigenvalue_variation: float
    max_link_tracking_error: float | None
    max_motor_tracking_error: float | None
    motor_energy: float
    motor_energy_abs: float
    window: tuple[float, float]

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (for JSON)."""
        return {
            "alpha": self.alpha,
            "beta": self.beta,
            "eigenvalue_variation": self.eigenvalue_variation,
            "max_link_tracking_error": self.max_link_tracking_error,
            "max_motor_tracking_error": self.max_motor_tracking_error,
            "motor_energy": self.motor_energy,
            "motor_energy_abs": self.motor_energy_abs,
            "window": list(self.window),
        }


@dataclass(frozen=True)
class LimitCheck:
    """One of the limits of SPEC §6 over a run, per joint.

    Attributes:
        name: "spring_deflection" [rad], "motor_torque" [Nm] or "joint_range" [rad].
        low: Smallest value reached per joint (joint range only; else ``None``).
        high: Largest value reached per joint (|value| for deflection and torque).
        limit: The limit per joint (``None`` entries: no limit); (lo, hi) pairs for the range.
        first_time: Time of the first sample beyond a limit [s], or ``None``.
        joints: Indices of the joints that went beyond their limit.
    """

    name: str
    low: tuple[float, ...] | None
    high: tuple[float, ...]
    limit: tuple[Any, ...]
    first_time: float | None
    joints: tuple[int, ...]

    @property
    def exceeded(self) -> bool:
        """Whether the limit was exceeded at some sample."""
        return self.first_time is not None

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (for JSON)."""
        out: dict[str, Any] = {
            "max": list(self.high),
            "limit": list(self.limit),
            "exceeded": self.exceeded,
            "first_time": self.first_time,
            "joints": list(self.joints),
        }
        if self.low is not None:
            out["min"] = list(self.low)
        return out


# --------------------------------------------------------------------------- accumulation
class Accumulator:
    """Every per-run number of a batch, accumulated chunk by chunk (the engine's metrics).

    Args:
        n: Joints per system.
        K: Plant spring stiffness [Nm/rad], (B, n) (beta).
        K_eff: Effective stiffness of the shaping [Nm/rad], (B, n, n) (eigenvalue variation).
        lambda0: One-mode eigenvalue [1/s^2], (B,).
        deflection_limit, torque_limit: Per joint [rad], [Nm], (B, n); inf = none.
        joint_range: (n, 2) [rad]; +-inf = none.
        mass: ``mass(q, systems)`` -> M(q) for samples q (N, n) of the given systems (N,).
        keep: Also keep the lambda_1(q(t)) series.
    """

    def __init__(
        self,
        n: int,
        K: FloatArray,
        K_eff: FloatArray,
        lambda0: FloatArray,
        deflection_limit: FloatArray,
        torque_limit: FloatArray,
        joint_range: FloatArray,
        mass: Any,
        keep: bool,
    ) -> None:
        nb = len(lambda0)
        self.n, self.nb = n, nb
        self.K, self.K_eff, self.lambda0 = K, K_eff, lambda0
        self.limits = (deflection_limit, torque_limit)
        self.joint_range = joint_range
        self.mass, self.keep = mass, keep
        self.alpha_num, self.alpha_den, self.beta_num = Trapezoid((nb,)), Trapezoid((nb,)), Trapezoid((nb,))
        self.energy, self.energy_abs = Trapezoid((nb,)), Trapezoid((nb,))
        self.win_first = np.full(nb, np.nan)
        self.win_last = np.full(nb, np.nan)
        self.win_count = np.zeros(nb, dtype=np.int64)
        self.eig_max = np.zeros(nb)
        self.max_link = np.zeros(nb)
        self.max_motor = np.zeros(nb)
        self.has_reference = False
        self.max_amp = np.full(nb, -np.inf)
        self.sustain_amp = np.full(nb, -np.inf)
        self.high = {k: np.full((nb, n), -np.inf) for k in ("spring_deflection", "motor_torque", "q")}
        self.q_low = np.full((nb, n), np.inf)
        self.first = {k: np.full(nb, np.nan) for k in ("spring_deflection", "motor_torque", "joint_range")}
        self.over = {k: np.zeros((nb, n), dtype=bool) for k in self.first}
        self.lambda1: list[FloatArray] = []

    def update(
        self,
        t: FloatArray,
        dt: float,
        q: FloatArray,
        dq: FloatArray,
        theta: FloatArray,
        dtheta: FloatArray,
        tau_m: FloatArray,
        window: FloatArray,
        reference: Any,
    ) -> None:
        """Add the samples t (C,) of a chunk (sample period dt [s]): states, torques (C, B, n).

        ``window`` (B, 2) is each system's evaluation window (NaN while unknown); samples within
        half a period of it count (:func:`window_mask`).
        """
        C = len(t)
        tt = t[:, None]
        in_w = (
            np.isfinite(window[:, 0])[None]
            & (tt >= window[None, :, 0] - 0.5 * dt)
            & (tt <= window[None, :, 1] + 0.5 * dt)
        )
        self.alpha_num.add(t, speed(dq), in_w)
        self.alpha_den.add(t, speed(dtheta), in_w)
        p = motor_power(tau_m, dtheta)
        self.energy.add(t, p)
        self.energy_abs.add(t, np.abs(p))
        # eigenvalue variation (measured q) and beta (reference q_d, else measured q)
        if self.keep:
            M_all = self.mass(q.reshape(-1, self.n), np.tile(np.arange(self.nb), C)).reshape(
                C, self.nb, self.n, self.n
            )
            l1 = first_eigenvalue_batch(self.K_eff[None], M_all)
            self.lambda1.append(l1)
        cs, bs = np.nonzero(in_w)
        if cs.size:
            if self.keep:
                l1w = l1[cs, bs]
            else:
                l1w = first_eigenvalue_batch(self.K_eff[bs], self.mass(q[cs, bs], bs))
            np.maximum.at(self.eig_max, bs, np.abs(l1w - self.lambda0[bs]))
            first = in_w & ~np.isfinite(self.win_first)[None]
            started = first.any(axis=0)
            self.win_first[started] = t[np.argmax(first[:, started], axis=0)]
            anyw = in_w.any(axis=0)
            self.win_last[anyw] = t[C - 1 - np.argmax(in_w[::-1, anyw], axis=0)]
            self.win_count += in_w.sum(axis=0)
        gap = np.zeros((C, self.nb))
        if reference is not None:
            self.has_reference = True
            if cs.size:
                Md = self.mass(reference.q[cs, bs], bs)
                K = np.zeros(Md.shape)
                idx = np.arange(self.n)
                K[:, idx, idx] = self.K[bs]
                gap[cs, bs] = stiffness_gap(K, self.lambda0[bs, None, None] * Md)
            self.max_link = np.maximum(self.max_link, np.max(np.abs(q - reference.q), axis=(0, 2)))
            if reference.theta is not None:
                self.max_motor = np.maximum(
                    self.max_motor, np.max(np.abs(theta - reference.theta), axis=(0, 2))
                )
            if reference.amplitude is not None:
                self.max_amp = np.maximum(self.max_amp, np.max(reference.amplitude, axis=0))
                self.sustain_amp = np.maximum(
                    self.sustain_amp, np.max(np.where(in_w, reference.amplitude, -np.inf), axis=0)
                )
        self.beta_num.add(t, gap, in_w)
        # limits
        lo, hi = self.joint_range[:, 0], self.joint_range[:, 1]
        checks = (
            ("spring_deflection", np.abs(theta - q), self.limits[0]),
            ("motor_torque", np.abs(tau_m), self.limits[1]),
        )
        for key, value, limit in checks:
            self.high[key] = np.maximum(self.high[key], np.max(value, axis=0))
            self._mark(key, t, value > limit[None])
        self.high["q"] = np.maximum(self.high["q"], np.max(q, axis=0))
        self.q_low = np.minimum(self.q_low, np.min(q, axis=0))
        self._mark("joint_range", t, (q < lo) | (q > hi))

    def _mark(self, key: str, t: FloatArray, over: np.ndarray) -> None:
        self.over[key] |= over.any(axis=0)
        hit: np.ndarray = np.any(over, axis=2)  # (C, B)
        new = hit.any(axis=0) & np.isnan(self.first[key])
        self.first[key][new] = t[np.argmax(hit[:, new], axis=0)]

    # ------------------------------------------------------------------ per-system results
    def metrics(self, b: int, window: tuple[float, float]) -> Metrics | None:
        """System b's metrics over its ``window``, or ``None`` if it held fewer than two samples."""
        if self.win_count[b] < 2:
            return None
        den = float(self.alpha_den.total[b])
        norm = float(np.linalg.norm(self.K[b]))
        ref = self.has_reference
        return Metrics(
            alpha=float(self.alpha_num.total[b]) / den if den > 0 else None,
            beta=float(self.beta_num.total[b]) / (norm * float(self.win_last[b] - self.win_first[b]))
            if ref
            else None,
            eigenvalue_variation=float(self.eig_max[b] / self.lambda0[b]),
            max_link_tracking_error=float(self.max_link[b]) if ref else None,
            max_motor_tracking_error=float(self.max_motor[b]) if ref else None,
            motor_energy=float(self.energy.total[b]),
            motor_energy_abs=float(self.energy_abs.total[b]),
            window=(float(window[0]), float(window[1])),
        )

    def limit_checks(self, b: int) -> tuple[LimitCheck, ...]:
        """System b's limit checks (SPEC §6)."""
        out = []
        for key, limit in zip(("spring_deflection", "motor_torque"), self.limits, strict=True):
            out.append(
                LimitCheck(
                    key,
                    None,
                    tuple(self.high[key][b].tolist()),
                    tuple(finite_or_none(x) for x in limit[b]),
                    finite_or_none(self.first[key][b]),
                    tuple(np.flatnonzero(self.over[key][b]).tolist()),
                )
            )
        rng = tuple(
            None if not (np.isfinite(lo) or np.isfinite(hi)) else (finite_or_none(lo), finite_or_none(hi))
            for lo, hi in self.joint_range
        )
        out.append(
            LimitCheck(
                "joint_range",
                tuple(self.q_low[b].tolist()),
                tuple(self.high["q"][b].tolist()),
                rng,
                finite_or_none(self.first["joint_range"][b]),
                tuple(np.flatnonzero(self.over["joint_range"][b]).tolist()),
            )
        )
        return tuple(out)

    def amplitudes(self, b: int) -> tuple[float | None, float | None]:
        """(largest desired amplitude of the run, largest in the window) [rad], or None."""
        return finite_or_none(self.max_amp[b]), finite_or_none(self.sustain_amp[b])

    def series(self) -> FloatArray | None:
        """lambda_1(K_eff, M(q(t))) at every sample, (T, B), when kept."""
        return np.concatenate(self.lambda1) if self.keep and self.lambda1 else None

    def state_dict(self) -> dict[str, Any]:
        """Everything accumulated so far (for checkpoints)."""
        return {k: v for k, v in vars(self).items() if k not in ("mass",)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`."""
        vars(self).update(state)


class EnergyAccumulator:
    """Motor energy of a batch, elastic and rigid, over the evaluation window (SPEC §10).

    The elastic robot's integrals use the plant's own RK4 stages (its states and torques at
    every stage, weights h/6 (1, 2, 2, 1)): the quadrature of the augmented ODE, exact to the
    integrator's order, so the bookkeeping closes. An interval [t_k, t_k+1] counts for the
    window when both ends lie in it. The rigid baseline is evaluated on the samples (its
    accelerations are the plant's) and integrated with the trapezoidal rule.

    Args:
        params: Stacked plant parameters (B, n): ``gear_ratio``, ``torque_constant``,
            ``gearbox_efficiency``, ``winding_resistance``, ``damping``, ``motor_inertia``.
        period: Linear oscillation period of each system [s] (B,): cycles in the window unless the
            law gives its own (:meth:`~sea_pin.laws.base.Controller.cycle_period`).
        rnea: The plant's batched inverse dynamics (rigid baseline).
        h: The plant's RK4 step [s] (the weights of its stage quadratures).
    """

    def __init__(self, params: dict[str, FloatArray], period: FloatArray, rnea: Any, h: float) -> None:
        self.p = params
        #: RK4 weights of a step's four stages (:func:`~sea_pin.dynamics.energy.stage_weights`).
        self.weights = en.stage_weights(h)
        #: The interval kernel's parameters (5, B, n).
        keys = ("gear_ratio", "torque_constant", "gearbox_efficiency", "winding_resistance", "damping")
        self.params = np.ascontiguousarray(np.stack([params[k] for k in keys]), dtype=float)
        nb = len(period)
        self.period, self.rnea = period, rnea
        self.window = {k: np.zeros(nb) for k in ("positive", "net", "copper", "electrical")}
        self.peaks = {"power": np.full(nb, -np.inf), "torque": np.zeros(nb)}
        self.run = {"net": np.zeros(nb), "damping": np.zeros(nb)}
        self.rigid = {k: Trapezoid((nb,)) for k in ("positive", "net", "copper", "electrical")}
        self.rigid_peaks = {"power": np.full(nb, -np.inf), "torque": np.zeros(nb)}

    def _motor(self, tau: FloatArray, speed: FloatArray, systems: Any) -> dict[str, FloatArray]:
        """Per-joint integrands of the motor model at torques tau and speeds (N, ..., n) of ``systems``."""
        p = {k: v[systems] for k, v in self.p.items()}
        i = en.motor_current(tau, p["gear_ratio"], p["torque_constant"], p["gearbox_efficiency"])
        mech = en.mechanical_power(tau, speed)
        return {
            "net": mech,
            "positive": np.maximum(mech, 0.0),
            "copper": en.copper_loss(i, p["winding_resistance"]),
            "electrical": en.electrical_power(
                tau, speed, i, p["winding_resistance"], p["gearbox_efficiency"]
            ),
        }

    def interval(self, step: int, work: FloatArray, out: FloatArray) -> None:
        """Add plant step ``step`` of a sample interval (its work row) to the interval's numbers.

        ``out`` (B, fields + n); step 0 starts them, and the steps of an interval come in order.
        (The signature of :meth:`~sea_pin.dynamics.plant.PlantRK4.advance`'s ``each``, with ``out`` bound.)
        """
        interval_energy(work, step, self.weights, self.params, out)

    def update(self, t: FloatArray, dt: float, q: FloatArray, dq: FloatArray, intervals: FloatArray,
               stepped: int, window: FloatArray, last_ddq: FloatArray | None) -> None:
        """Add a chunk of C samples.

        Args:
            t: Sample times [s], (C,).
            dt: Sample period [s].
            q: Link positions at the samples [rad], (C, B, n).
            dq: Link velocities at the samples [rad/s], (C, B, n).
            intervals: :meth:`interval` of each sample's interval, (C, B, fields + n).
            stepped: The first ``stepped`` samples were integrated over.
            window: Evaluation windows (B, 2) [s], NaN while unknown.
            last_ddq: The link acceleration at the run's last sample if this chunk holds it.
        """
        known = np.isfinite(window[:, 0])
        lo, hi = window[:, 0] - 0.5 * dt, window[:, 1] + 0.5 * dt
        if stepped:
            win, peaks = self.window, self.peaks
            _accumulate(
                intervals, stepped, np.ascontiguousarray(t, dtype=float), float(dt), lo, hi, known,
                self.run["net"], self.run["damping"], win["positive"], win["net"], win["copper"],
                win["electrical"], peaks["power"], peaks["torque"],
            )
        # rigid baseline on the samples of the window
        in_w = known[None] & (t[:, None] >= lo[None]) & (t[:, None] <= hi[None])
        values = {key: np.zeros(in_w.shape) for key in self.rigid}
        cs, bs = np.nonzero(in_w)
        if cs.size:
            ddq = intervals[cs, bs, len(INTERVAL_FIELDS) :]
            if last_ddq is not None:
                at_end = cs == len(t) - 1
                ddq[at_end] = last_ddq[bs[at_end]]
            tau = en.rigid_torque(
                lambda *a: self.rnea(*a, systems=bs), q[cs, bs], dq[cs, bs], ddq, self.p["motor_inertia"][bs]
            )
            g = self._motor(tau, dq[cs, bs], bs)
            for key in values:
                values[key][cs, bs] = g[key].sum(-1)
            np.maximum.at(self.rigid_peaks["power"], bs, g["net"].sum(-1))
            np.maximum.at(self.rigid_peaks["torque"], bs, np.max(np.abs(tau), axis=-1))
        for key, acc in self.rigid.items():
            acc.add(t, values[key], in_w)

    def report(self, b: int, window: tuple[float, float], period: float | None = None) -> en.EnergyReport:
        """System b's energy over its window, per cycle of ``period`` [s] (default the linear one)."""
        cycles = (window[1] - window[0]) / float(self.period[b] if period is None else period)
        keys = ("positive", "net", "copper", "electrical")
        e_int = [float(self.window[k][b]) for k in keys]
        r_int = [float(self.rigid[k].total[b]) for k in keys]
        elastic = en.energy_block(
            e_int, float(self.peaks["power"][b]), float(self.peaks["torque"][b]), cycles
        )
        rigid = en.energy_block(
            r_int, float(self.rigid_peaks["power"][b]), float(self.rigid_peaks["torque"][b]), cycles
        )
        return en.EnergyReport(
            elastic, rigid, cycles, float(self.run["net"][b]), float(self.run["damping"][b])
        )

    def state_dict(self) -> dict[str, Any]:
        """Everything accumulated so far (for checkpoints)."""
        return {k: v for k, v in vars(self).items() if k != "rnea"}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`."""
        vars(self).update(state)


#: Per-interval energy numbers (:func:`interval_energy`), then the link acceleration at its start (n).
INTERVAL_FIELDS = ("net", "damping", "positive", "copper", "electrical", "peak_power", "peak_torque")


@jit
@no_type_check
def interval_energy(work, step, w, params, out):  # pragma: no cover (compiled)
    """The RK4-stage quadratures of a sample interval, one plant step at a time, system by system.

    From the plant's work row (B, WORK n) of the interval's step ``step``, added to ``out``
    (B, len(INTERVAL_FIELDS) + n), which step 0 starts: the sums over steps and stages (weights
    w) of the joint sums of the mechanical power, the damping power, max(0, mechanical power)
    per joint, the copper loss and the electrical power; the largest total mechanical power
    and |tau_m| at a stage; and the link acceleration at the interval's start. ``params``
    (5, B, n): gear ratio, torque constant, gearbox efficiency, winding resistance, spring
    damping.
    """
    nb, width = work.shape
    n = width // WORK
    for b in range(nb):
        if step == 0:
            e_net = e_damp = e_pos = e_cu = e_el = 0.0
            peak_p = -np.inf
            peak_t = 0.0
            for k in range(n):
                out[b, len(INTERVAL_FIELDS) + k] = work[b, A_AT * n + k]
        else:
            e_net, e_damp, e_pos, e_cu, e_el = out[b, 0], out[b, 1], out[b, 2], out[b, 3], out[b, 4]
            peak_p, peak_t = out[b, 5], out[b, 6]
        for i in range(4):
            u_col = (U_AT + U_OF_STAGE[i]) * n
            z_col = (Z_AT + 4 * i) * n
            s_net = s_damp = s_pos = s_cu = s_el = 0.0
            for k in range(n):
                tau = work[b, u_col + k]
                dq = work[b, z_col + n + k]
                dth = work[b, z_col + 3 * n + k]
                pm = en.mechanical_power(tau, dth)
                cur = en.motor_current(tau, params[0, b, k], params[1, b, k], params[2, b, k])
                s_net += pm
                s_damp += en.damping_power(dq, dth, params[4, b, k])
                s_pos += max(pm, 0.0)
                s_cu += en.copper_loss(cur, params[3, b, k])
                s_el += en.electrical_power(tau, dth, cur, params[3, b, k], params[2, b, k])
                peak_t = max(peak_t, abs(tau))
            e_net += w[i] * s_net
            e_damp += w[i] * s_damp
            e_pos += w[i] * s_pos
            e_cu += w[i] * s_cu
            e_el += w[i] * s_el
            peak_p = max(peak_p, s_net)
        out[b, 0] = e_net
        out[b, 1] = e_damp
        out[b, 2] = e_pos
        out[b, 3] = e_cu
        out[b, 4] = e_el
        out[b, 5] = peak_p
        out[b, 6] = peak_t


@jit
@no_type_check
def _accumulate(  # pragma: no cover (compiled)
    intervals, stepped, t, dt, lo, hi, known, run_net, run_damping, positive, net, copper, electrical,
    peak_power, peak_torque,
):
    """Add the intervals of a chunk (C, B, fields) sample after sample.

    The whole run's net work and damping loss, and the window's integrals and peaks for
    intervals inside [lo, hi]. The bits depend neither on the chunking nor on the batch.
    """
    nb = intervals.shape[1]
    for c in range(stepped):
        for b in range(nb):
            v = intervals[c, b]
            run_net[b] += v[0]
            run_damping[b] += v[1]
            if known[b] and t[c] >= lo[b] and t[c] + dt <= hi[b]:
                positive[b] += v[2]
                net[b] += v[0]
                copper[b] += v[3]
                electrical[b] += v[4]
                peak_power[b] = max(peak_power[b], v[5])
                peak_torque[b] = max(peak_torque[b], v[6])
