r"""Torque-threshold switching: a model-free limit-cycle law (Lakatos, Petit, Albu-Schäffer 2014; SPEC §10).

The motor set-point sits at one of two positions along the mode direction :math:`\hat w`,

.. math::

    \theta_\mathrm{ref} = \theta^* + \sigma\, a\, \hat w, \qquad \sigma \in \{-1, +1\},

and :math:`\sigma` flips to :math:`-\sigma` when the elastic torque along :math:`\hat w`,
measured from rest,

.. math::

    \tau_w = \hat w^\top K\big((\theta - \theta^*) - (q - q^*)\big),

passes the threshold :math:`-\sigma\tau_\mathrm{th}` (:func:`switch_due`): the spring is
stretched against the motor's side, the link has swung past the motor's position. The two
thresholds :math:`\mp\tau_\mathrm{th}` are a hysteresis band, and each switch moves the torque
away from the next one, so there is no chattering. A switch moves the set-point along the
quintic ramp (C², :func:`~sea_pin.dynamics.ramps.smoothstep5`) over a switching time
:math:`T_s` (default a quarter of the linear period), starting at the crossing time
interpolated between the samples (so that the switch does not jitter with the sample grid),
and the motor PD of eq. (19) tracks it with the holding torque :math:`g(q^*)`
(:func:`set_point`, :func:`~sea_pin.laws.pd.pd_feedback`).
From rest the first push is a switch at t = 0 from :math:`\theta^*` to :math:`\theta^* + a\hat w`;
if the link turns back before it reaches the threshold (too little amplitude, at the start or
after a disturbance), the switch happens at that turning point.

The outer loop sets a cycle by cycle. At every turning point j of the link (a sign change
of the modal velocity :math:`\hat w^\top\dot q`, :func:`turning_points`) it measures the
amplitude :math:`A_j`, the largest joint excursion :math:`\max_i |q_i - q^*_i|` there
(:func:`turning_amplitude`: a polynomial fitted to the samples around the turn), scales it
to the larger side of the last period, :math:`\hat A_j = A_j \max(A_{j-1}, A_{j-2}) / A_{j-2}`
(:func:`controlled_amplitude`; 1 for a symmetric oscillation, so gravity's asymmetry is
controlled on the larger side), and runs a PI controller on the error along :math:`\hat w`:

.. math::

    e_j = \frac{A^* - \hat A_j}{\|\hat w\|_\infty}, \qquad z_{j+1} = z_j + k_i e_j, \qquad
    a_{j+1} = \min\big(\max(k_p e_j + z_{j+1}, 0), a_\mathrm{max}\big),

the integral frozen while a is saturated. A switch by 2a moves the largest joint's motor by
:math:`2a\|\hat w\|_\infty`, which is why the error is divided by :math:`\|\hat w\|_\infty`. The
integral settles on what the damping takes per half cycle, so the amplitude settles on the
target whatever the damping. The gains are small (default :data:`GAINS`) because a larger a
first *shortens* the swing it is switched in (the set-point moves away from the link) and
lengthens only the next ones: the loop has a delay of about one half cycle. The law uses
only the nominal K, g(q*) and the mode direction at q*, never M(q) along the motion or
c(q, dq).

Phases: "excite" until the measured amplitude is within ``settle_tolerance`` of the target
at ``settle_turns`` consecutive turning points, or at the latest ``settle_periods`` measured
periods after it first came within :data:`REACH_TOLERANCE` of it (a plant unlike the model
may keep a beat of another mode that no amplitude loop removes); "sustain" (the outer loop
keeps running) for ``sustain_periods`` measured periods, the evaluation window being those
whole periods;
"stop": the set-point returns to :math:`\theta^*` over :math:`T_s` and stays (the oscillation
decays through the damping).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validation import FloatArray, as_scalar, as_vector, finite_or_none, reject_unknown
from ..dynamics.oscillator import linear_period
from ..dynamics.ramps import smoothstep5
from ..dynamics.shaping import Shaping
from ..errors import ConfigurationError, ParameterError
from .base import Controller, LawSettings, PlantState, Systems
from .pd import pd_feedback

#: Default threshold tau_th as a fraction of the spring torque k_w s* at the target's modal
#: amplitude s* = A* / ||w||_inf.
THRESHOLD_FRACTION = 0.1
#: Default PI gains (k_p, k_i) of the outer loop, per turning point (half cycle) [-].
GAINS = (0.2, 0.05)
#: Default relative amplitude error that counts as settled.
SETTLE_TOLERANCE = 1e-4
#: Default consecutive turning points within the tolerance that end the excitation.
SETTLE_TURNS = 4
#: The amplitude has reached the target when it is within this of it (relative).
REACH_TOLERANCE = 0.01
#: Default longest excitation after the target was reached, in measured periods.
SETTLE_PERIODS = 30.0
#: Turning points closer than this fraction of the linear period to the last one are ignored
#: (a wiggle of a faster mode in the modal velocity is no turning point of the oscillation).
MIN_HALF_PERIOD = 0.25
#: Samples on either side of a turning point whose polynomial gives its amplitude, and its degree.
PEAK_SAMPLES = 5
PEAK_DEGREE = 6
#: Phases of the law, in order.
PHASES = ("excite", "sustain", "stop")
#: Keys of an experiment's ``[law_options]`` table the law reads.
OPTIONS = ("amplitude", "threshold", "switch_time", "gains", "settle_tolerance", "settle_turns",
           "settle_periods", "direction", "max_switch_amplitude")


# --------------------------------------------------------------------------- pure functions
def mode_direction(shaping: Shaping) -> FloatArray:
    """The direction w of the intrinsic mode whose eigenvalue is lambda0: unit length, largest entry > 0."""
    mode = int(np.argmin(np.abs(shaping.eigenvalues - shaping.lambda0)))
    w = np.array(shaping.mode_shapes[:, mode])
    w *= np.sign(w[np.argmax(np.abs(w))])
    return w / np.linalg.norm(w)


def modal_velocity(dq: FloatArray, w: FloatArray) -> FloatArray:
    r"""Link velocity along the mode direction, :math:`\hat w^\top \dot q` [rad/s]; (..., n) -> (...)."""
    return np.sum(dq * w, axis=-1)


def elastic_torque(q: FloatArray, theta: FloatArray, q_star: FloatArray, theta_star: FloatArray,
                   K: FloatArray, w: FloatArray) -> FloatArray:
    r"""Elastic torque along the mode direction, from rest [Nm].

    :math:`\tau_w = \hat w^\top K((\theta - \theta^*) - (q - q^*))`. Without gravity
    :math:`\theta^* = q^*` and this is SPEC §10's :math:`\hat w^\top K(\theta - q)`; with gravity
    the static torque holding q* is taken off. Arrays (..., n) -> (...).
    """
    return np.sum(w * K * ((theta - theta_star) - (q - q_star)), axis=-1)


def switch_due(sigma: FloatArray, torque: FloatArray, threshold: FloatArray) -> np.ndarray:
    r"""Whether the torque along the mode passed the current side's threshold.

    :math:`\sigma\tau_w \le -\tau_\mathrm{th}`, elementwise.
    """
    return sigma * torque <= -threshold


def period_amplitude(amplitudes: ArrayLike) -> float:
    """Amplitude of a period from its turning points' amplitudes [rad]: the largest.

    As :attr:`sea_pin.dynamics.nnm.NnmOrbit.amplitude` and the paper's desired amplitude.
    """
    return float(np.max(np.asarray(amplitudes, float)))


def controlled_amplitude(amplitudes: ArrayLike) -> float:
    """The period amplitude the outer loop sees at the last of up to three turning points [rad].

    The last turning point's amplitude, scaled by the previous period's ratio of its
    :func:`period_amplitude` to the amplitude on the same side: an oscillation that is
    asymmetric about q* (gravity) is controlled on its larger side, with no delay.

    Args:
        amplitudes: Amplitudes of the last turning points, oldest first (sides alternate).
    """
    amps = np.asarray(amplitudes, float)
    if len(amps) < 3 or amps[-3] <= 0:
        return float(amps[-1])
    return float(amps[-1] * period_amplitude(amps[-3:-1]) / amps[-3])


def peak_weights(dt: float, samples: int = PEAK_SAMPLES, degree: int = PEAK_DEGREE,
                 grid: int = 401) -> FloatArray:
    """Linear map from ``2 samples`` consecutive values to a least-squares polynomial on a fine grid.

    The polynomial of ``degree`` fitted to samples -samples .. samples - 1 (times in units of
    dt), evaluated at ``grid`` points between samples -2 and +1 around the turning point
    (which lies between samples -1 and 0). Shape (grid, 2 samples).
    """
    u = np.arange(-samples, samples, dtype=float)
    fine = np.linspace(-2.0, 1.0, grid)
    fit = np.linalg.pinv(np.vander(u, degree + 1))
    return np.vander(fine, degree + 1) @ fit


def turning_amplitude(window: FloatArray, weights: FloatArray) -> FloatArray:
    """Amplitude at a turning point: max_i |peak of joint i's excursion| [rad].

    The peak of each joint is that of a polynomial fitted to the samples around the turn
    (:func:`peak_weights`): unlike a parabola through three samples, it follows the ripple of
    a faster mode, so the amplitude does not depend on where the samples fall.

    Args:
        window: Link excursions q - q* [rad] at the samples of :func:`peak_weights`,
            shape (2 samples, ..., n), oldest first.
        weights: :func:`peak_weights` of the sample period.
    """
    curve = np.tensordot(weights, window, axes=(1, 0))
    return np.max(np.abs(curve), axis=(0, -1))


def crossing_time(t0: ArrayLike, dt: float, v0: ArrayLike, v1: ArrayLike) -> FloatArray:
    """Time [s] at which a velocity going from v0 (at t0) to v1 (at t0 + dt) is zero (linear)."""
    v0, v1 = np.asarray(v0, float), np.asarray(v1, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(v0 != v1, v0 / (v0 - v1), 0.0)
    return np.asarray(t0, float) + dt * np.clip(frac, 0.0, 1.0)


def turning_points(t: ArrayLike, q: ArrayLike, dq: ArrayLike, q_star: ArrayLike, w: ArrayLike,
                   min_gap: float = 0.0) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Turning points of a sampled link motion, as the law detects them online.

    A turning point is a sign change of the modal velocity (:func:`modal_velocity`) between
    two samples, at least ``min_gap`` seconds after the previous one; its time is the
    linear zero crossing (:func:`crossing_time`), its amplitude :func:`turning_amplitude` of
    the :data:`PEAK_SAMPLES` samples on either side.

    Args:
        t: Sample times [s], (T,), equally spaced.
        q: Link positions [rad], (T, n).
        dq: Link velocities [rad/s], (T, n).
        q_star: Rest configuration [rad], (n,).
        w: Mode direction, (n,).
        min_gap: Least time between two turning points [s].

    Returns:
        (times [s], amplitudes [rad], signs): the sign is that of the modal velocity before
        the turn (+1: a turning point on the +w side).
    """
    t = np.asarray(t, float)
    x = np.asarray(q, float) - np.asarray(q_star, float)
    v = modal_velocity(np.asarray(dq, float), np.asarray(w, float))
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.0
    cand = np.flatnonzero(((v[:-1] > 0) & (v[1:] <= 0)) | ((v[:-1] < 0) & (v[1:] >= 0))) + 1
    weights = peak_weights(dt)
    times, amps, signs = [], [], []
    last = -np.inf
    for k in cand.tolist():
        if k < PEAK_SAMPLES or k + PEAK_SAMPLES > len(t):
            continue
        tk = float(crossing_time(t[k - 1], dt, v[k - 1], v[k]))
        if tk - last < min_gap:
            continue
        last = tk
        times.append(tk)
        amps.append(float(turning_amplitude(x[k - PEAK_SAMPLES : k + PEAK_SAMPLES], weights)))
        signs.append(1.0 if v[k - 1] > 0 else -1.0)
    return np.array(times), np.array(amps), np.array(signs)


def set_point(level_from: FloatArray, level_to: FloatArray, t_switch: FloatArray, switch_time: FloatArray,
              t: float) -> tuple[FloatArray, FloatArray]:
    """Position along the mode [rad] and its rate [rad/s] of a set-point moving from one level to another.

    The quintic ramp (:func:`~sea_pin.dynamics.ramps.smoothstep5`) over ``switch_time``
    from ``t_switch``; arrays (nb,).
    """
    s, ds, _ = smoothstep5((t - t_switch) / switch_time)
    span = level_to - level_from
    return level_from + span * s, span * ds / switch_time


# --------------------------------------------------------------------------- the law
class ThresholdLaw(Controller):
    """Torque-threshold switching with an outer loop on the amplitude (module docstring).

    Args:
        amplitude: Target amplitude A* [rad]: the largest joint excursion from q* at the
            link's turning points, over a period.
        sustain_periods: Length of the sustain phase in measured periods; ``None`` = until
            the run ends (then there is no stop phase).
        stop: Whether a stop phase follows the sustain phase.
        threshold: tau_th [Nm]; default :data:`THRESHOLD_FRACTION` k_w s*, per system.
        switch_time: T_s [s]; default a quarter of the linear period 2 pi / sqrt(lambda0).
        gains: PI gains (k_p, k_i) of the outer loop [-].
        settle_tolerance: Relative amplitude error that counts as settled.
        settle_turns: Consecutive settled turning points that end the excitation.
        settle_periods: Longest excitation after the target was first reached [measured periods].
        direction: Mode direction w (normalised to unit length); default the intrinsic mode
            that sets lambda0 (its shape scaled to unit length, largest entry positive).
        max_switch_amplitude: Upper bound a_max of a [rad]; default s*.
        max_excite: Give up if the amplitude has not settled after this long [s] (error).
    """

    name = "threshold"

    def __init__(self, amplitude: float, *, sustain_periods: float | None = 4.0, stop: bool = True,
                 threshold: float | None = None, switch_time: float | None = None,
                 gains: Sequence[float] = GAINS, settle_tolerance: float = SETTLE_TOLERANCE,
                 settle_turns: int = SETTLE_TURNS, settle_periods: float = SETTLE_PERIODS,
                 direction: ArrayLike | None = None,
                 max_switch_amplitude: float | None = None, max_excite: float | None = None) -> None:
        self.amplitude = _positive(amplitude, "amplitude", "rad")
        self.sustain_periods = (None if sustain_periods is None
                                else _positive(sustain_periods, "sustain_periods", "periods"))
        self.stop = bool(stop) and self.sustain_periods is not None
        self.threshold = None if threshold is None else _positive(threshold, "threshold", "Nm", zero=True)
        self.switch_time = None if switch_time is None else _positive(switch_time, "switch_time", "s")
        g = np.asarray(gains, float)
        if g.shape != (2,) or not np.all(np.isfinite(g)) or g[0] <= 0 or g[1] < 0:
            raise ConfigurationError(f"gains={gains!r}: expected [k_p, k_i] with k_p > 0 and k_i >= 0 "
                                     f"(default {list(GAINS)})")
        self.gains = (float(g[0]), float(g[1]))
        self.settle_tolerance = _positive(settle_tolerance, "settle_tolerance", "")
        if isinstance(settle_turns, bool) or int(settle_turns) != settle_turns or settle_turns < 1:
            raise ConfigurationError(f"settle_turns={settle_turns!r} must be a positive integer")
        self.settle_turns = int(settle_turns)
        self.settle_periods = _positive(settle_periods, "settle_periods", "periods")
        self.direction = None if direction is None else np.asarray(direction, float)
        self.max_switch_amplitude = (None if max_switch_amplitude is None
                                     else _positive(max_switch_amplitude, "max_switch_amplitude", "rad"))
        self.max_excite = None if max_excite is None else _positive(max_excite, "max_excite", "s")

    # ------------------------------------------------------------------ set-up
    def _direction(self, systems: Systems, b: int) -> FloatArray:
        shaping = systems.shapings[b]
        assert shaping is not None
        if self.direction is None:
            return mode_direction(shaping)
        w = np.array(as_vector(self.direction, systems.n, "threshold direction"))
        norm = float(np.linalg.norm(w))
        if norm == 0:
            raise ParameterError("threshold direction is the zero vector; give a non-zero direction")
        return w / norm

    def start(self, systems: Systems) -> FloatArray:
        """Start at rest at (q*, theta*); the first switch, to theta* + a w, happens at t = 0."""
        x0 = super().start(systems)
        nb, n = systems.nb, systems.n
        self.window[:] = np.nan
        self.w = np.zeros((nb, n))
        self.w[:, 0] = 1.0
        for b, shaping in enumerate(systems.shapings):
            if shaping is not None:
                self.w[b] = self._direction(systems, b)
        K = systems.K
        self.k_w = np.sum(self.w * K * self.w, axis=1)
        self.w_inf = np.max(np.abs(self.w), axis=1)
        s_target = self.amplitude / self.w_inf
        self.tau_th = (np.full(nb, self.threshold) if self.threshold is not None
                       else THRESHOLD_FRACTION * self.k_w * s_target)
        self.a_max = (np.full(nb, self.max_switch_amplitude) if self.max_switch_amplitude is not None
                      else s_target)
        lam = np.where(np.isfinite(systems.lambda0), systems.lambda0, 1.0)
        self.period0 = linear_period(lam)
        self.T_s = np.full(nb, self.switch_time) if self.switch_time is not None else 0.25 * self.period0
        self._q_star, self._theta_star = systems.q_star, systems.theta_star
        self._kp, self._kd, self._hold, self._K = systems.kp, systems.kd, systems.holding_torque, K
        # outer loop: the first switch (at t = 0) is the PI's output for a zero amplitude
        self.z = np.zeros(nb)
        self.a = np.minimum(self.gains[0] * s_target, self.a_max)
        # switching state: the set-point moves from level_from to level_to [rad along w]
        self.sigma = np.ones(nb)
        self.level_from = np.zeros(nb)
        self.level_to = self.a.copy()
        self.t_switch = np.zeros(nb)
        self.switch_times: list[list[float]] = [[0.0] for _ in range(nb)]
        # turning-point detection
        self.v_prev = np.zeros(nb)
        self.tau_prev = np.zeros(nb)
        self.x_buf = np.zeros((2 * PEAK_SAMPLES, nb, n))  # ring buffer of the last samples
        self.peak_w = peak_weights(systems.dt)
        self.pending = np.full(nb, -1, dtype=np.int64)  # sample of a turning point awaiting its amplitude
        self.pending_t = np.zeros(nb)
        self.pending_sign = np.zeros(nb)
        self.t_turn = np.full(nb, -np.inf)
        self.turns: list[list[tuple[float, float, float]]] = [[] for _ in range(nb)]
        self.settled = np.zeros(nb, dtype=np.int64)
        self.t_reached = np.full(nb, np.nan)
        # phases: 0 excite, 1 sustain, 2 stop, and their start times
        self.phase = np.zeros(nb, dtype=np.int64)
        self.t_sustain = np.full(nb, np.nan)
        self.t_stop = np.full(nb, np.nan)
        self.measured_period = np.full(nb, np.nan)
        self.window_period = np.full(nb, np.nan)  # the measured period the window is made of
        return x0

    # ------------------------------------------------------------------ the loop
    def control(self, k: int, t: float, state: PlantState) -> FloatArray:
        """Turning points and the outer loop, the switching rule, then the motor PD to theta_ref."""
        s = self.systems
        x = state.q - self._q_star
        v = modal_velocity(state.dq, self.w)
        P = PEAK_SAMPLES
        self.x_buf[k % (2 * P)] = x
        turned = np.zeros(s.nb, dtype=bool)
        t_turn = np.full(s.nb, t)
        if k >= P:
            turned = ((self.v_prev > 0) & (v <= 0)) | ((self.v_prev < 0) & (v >= 0))
            if turned.any():
                t_turn = crossing_time((k - 1) * s.dt, s.dt, self.v_prev, v)
                turned &= t_turn - self.t_turn >= MIN_HALF_PERIOD * self.period0
                self.t_turn = np.where(turned, t_turn, self.t_turn)
                self.pending = np.where(turned, k, self.pending)
                self.pending_t = np.where(turned, t_turn, self.pending_t)
                self.pending_sign = np.where(turned, np.sign(self.v_prev), self.pending_sign)
        ready = self.pending == k - P + 1  # the samples after the turn are in: measure it
        if ready.any():
            window = self.x_buf[(np.arange(k - 2 * P + 1, k + 1)) % (2 * P)]
            amp = turning_amplitude(window, self.peak_w)
            for b in np.flatnonzero(ready).tolist():
                self._turning(b, float(self.pending_t[b]), float(amp[b]), float(self.pending_sign[b]))
            self.pending = np.where(ready, -1, self.pending)
        # the switching rule (excite and sustain, once the last transition is done); a switch
        # starts at the interpolated crossing time, not at the sample after it, so that its
        # timing does not jitter with the sample grid
        tau_w = elastic_torque(state.q, state.theta, self._q_star, self._theta_star, self._K, self.w)
        active = (self.phase < 2) & (t - self.t_switch >= self.T_s)
        if active.any():
            late = turned & (np.sign(self.v_prev) == self.sigma)  # turned back short of the threshold
            due = switch_due(self.sigma, tau_w, self.tau_th)
            flip = active & (due | late)
            if flip.any():
                margin_prev = self.sigma * self.tau_prev + self.tau_th
                crossed = due & (k >= 1) & np.isfinite(margin_prev) & (margin_prev > 0)
                t_cross = crossing_time(t - s.dt, s.dt, np.where(crossed, margin_prev, 1.0),
                                        np.where(crossed, self.sigma * tau_w + self.tau_th, 0.0))
                start = np.where(late, t_turn, np.where(crossed, t_cross, t))
                self.level_from = np.where(flip, self.level_to, self.level_from)
                self.sigma = np.where(flip, -self.sigma, self.sigma)
                self.level_to = np.where(flip, self.sigma * self.a, self.level_to)
                self.t_switch = np.where(flip, start, self.t_switch)
                for b in np.flatnonzero(flip).tolist():
                    self.switch_times[b].append(float(start[b]))
        self.tau_prev = tau_w
        ending = (self.phase == 1) & (t >= self.t_stop)
        if ending.any():
            level, _ = set_point(self.level_from, self.level_to, self.t_switch, self.T_s, t)
            self.level_from = np.where(ending, level, self.level_from)
            self.level_to = np.where(ending, 0.0, self.level_to)
            self.t_switch = np.where(ending, t, self.t_switch)
            self.phase = np.where(ending, 2, self.phase)
        if self.max_excite is not None and t >= self.max_excite:
            for b in np.flatnonzero(self.phase == 0).tolist():
                self.failures.setdefault(b, self._give_up(b))
        self.v_prev = v
        level, rate = set_point(self.level_from, self.level_to, self.t_switch, self.T_s, t)
        theta_ref = self._theta_star + level[:, None] * self.w
        return (pd_feedback(self._kp, self._kd, state.theta, state.dtheta, theta_ref, rate[:, None] * self.w)
                + self._hold)

    def _turning(self, b: int, tb: float, amp: float, sign: float) -> None:
        """Record a turning point of system b; the outer loop and the phase changes."""
        kp, ki = self.gains
        turns = self.turns[b]
        turns.append((tb, amp, sign))
        if len(turns) >= 3:
            self.measured_period[b] = tb - turns[-3][0]
        if self.phase[b] == 2:
            return
        A = controlled_amplitude([p[1] for p in turns[-3:]])
        e = float(self.amplitude - A) / float(self.w_inf[b])  # along w [rad]
        z = self.z[b] + ki * e
        a = kp * e + z
        if (a <= 0.0 and e < 0) or (a >= self.a_max[b] and e > 0):  # saturated: do not integrate
            z = self.z[b]
            a = kp * e + z
        self.z[b], self.a[b] = z, min(max(a, 0.0), float(self.a_max[b]))
        if self.phase[b] == 0:
            error = abs(A - self.amplitude) / self.amplitude
            self.settled[b] = self.settled[b] + 1 if error <= self.settle_tolerance else 0
            if error <= REACH_TOLERANCE and not np.isfinite(self.t_reached[b]):
                self.t_reached[b] = tb
            late = tb - self.t_reached[b] >= self.settle_periods * self.measured_period[b]
            if self.settled[b] >= self.settle_turns or late:
                self._enter_sustain(b, tb)

    def _enter_sustain(self, b: int, t1: float) -> None:
        """Sustain from turning point time t1: a window of whole measured periods, then stop."""
        s = self.systems
        self.phase[b] = 1
        self.t_sustain[b] = t1
        period = float(self.measured_period[b])
        self.window_period[b] = period
        end = s.t_end if self.sustain_periods is None else t1 + self.sustain_periods * period
        whole = np.floor((min(end, s.t_end) - t1) / period + 1e-9)
        t2 = t1 + whole * period if whole >= 1 else min(end, s.t_end)
        self.window[b] = (t1, min(t2, s.t_end))
        self.t_stop[b] = end if self.stop else np.inf

    def _give_up(self, b: int) -> ConfigurationError:
        last = self.turns[b][-1][1] if self.turns[b] else 0.0
        return ConfigurationError(
            f"the threshold law did not settle within max_excite={self.max_excite:g} s: last measured "
            f"amplitude {last:.4g} rad for a target of {self.amplitude:g} rad (switching amplitude "
            f"a = {self.a[b]:.3g} rad, limit {self.a_max[b]:.3g} rad); raise max_switch_amplitude or "
            "max_excite, or lower the target")

    # ------------------------------------------------------------------ records
    def phases(self, b: int) -> list[tuple[str, float, float]]:
        """excite, sustain and stop, as far as system b got."""
        t_end = self.systems.t_end
        starts = [0.0, float(self.t_sustain[b]), float(self.t_stop[b])]
        out = []
        for i, name in enumerate(PHASES):
            if not np.isfinite(starts[i]) or starts[i] > t_end:
                break
            nxt = starts[i + 1] if i + 1 < len(starts) and np.isfinite(starts[i + 1]) else t_end
            out.append((name, starts[i], min(nxt, t_end)))
        return out

    def unfinished(self, b: int) -> str:
        """Why system b never reached its evaluation window."""
        last = period_amplitude([p[1] for p in self.turns[b][-2:]]) if self.turns[b] else 0.0
        return (f"the run ended at t={self.systems.t_end:.4g} s in phase 'excite', before the measured "
                f"amplitude settled within {self.settle_tolerance:g} of the {self.amplitude:g} rad target "
                f"(last period's amplitude {last:.4g} rad, {len(self.turns[b])} turning points); lengthen "
                "the run (--duration), or loosen settle_tolerance")

    def turning_history(self, b: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        """System b's turning points so far: (times [s], amplitudes [rad], signs)."""
        rows = np.array(self.turns[b], float).reshape(-1, 3)
        return rows[:, 0], rows[:, 1], rows[:, 2]

    def cycle_period(self, b: int) -> float | None:
        """The measured period the evaluation window is made of [s] (the energy report's cycle)."""
        period = float(self.window_period[b])
        return finite_or_none(period)

    def info(self, b: int) -> dict[str, Any]:
        """The law's settings and what its outer loop measured for system b."""
        t, amp, _ = self.turning_history(b)
        w0, w1 = self.window[b]
        inside = (t >= w0) & (t <= w1) if np.isfinite(w0) else np.zeros(len(t), dtype=bool)
        per = amp[inside]
        change = np.abs(per[2:] - per[:-2]) / self.amplitude
        return {
            "target_amplitude": self.amplitude,
            "direction": self.w[b].tolist(),
            "threshold": float(self.tau_th[b]),
            "switch_time": float(self.T_s[b]),
            "switch_amplitude": float(self.a[b]),
            "max_switch_amplitude": float(self.a_max[b]),
            "gains": list(self.gains),
            "switches": len(self.switch_times[b]),
            "turning_points": len(t),
            "reach_time": finite_or_none(self.t_reached[b]),
            "settle_time": finite_or_none(self.t_sustain[b]),
            "measured_period": finite_or_none(self.measured_period[b]),
            "window_amplitude_error": (float(period_amplitude(per) / self.amplitude - 1.0) if inside.any()
                                       else None),
            "window_amplitude_change": float(np.max(change)) if len(change) else None,
        }

    def state_dict(self) -> dict[str, Any]:
        """Every evolving array and the turning-point lists (copies)."""
        out = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in super().state_dict().items()}
        out["turns"] = [list(x) for x in self.turns]
        out["switch_times"] = [list(x) for x in self.switch_times]
        out["failures"] = dict(self.failures)
        return out


def _positive(value: Any, name: str, unit: str, zero: bool = False) -> float:
    return as_scalar(value, f"threshold law: {name}", positive=True, allow_zero=zero, unit=unit,
                     error=ConfigurationError)


def from_experiment(experiment: LawSettings) -> ThresholdLaw:
    """The threshold law of an experiment.

    The target amplitude is ``law_options.amplitude``, else the ``until_amplitude`` of the
    schedule's excite phase (default schedule: the robot's default amplitude). The sustain
    length is the schedule's sustain phase ``periods`` (measured periods; a ``duration`` is
    refused), a stop phase follows if the schedule has a phase after the sustain phase, and the
    excite phase's ``max_duration`` becomes ``max_excite``. The other ``[law_options]`` are
    keyword arguments of :class:`ThresholdLaw` (:data:`OPTIONS`); ``direction`` may also be
    ``"modeN"``, which must be the experiment's ``mode`` (the default).

    Raises:
        ConfigurationError: Unknown options, or a schedule without the amplitude.
    """
    opts = dict(experiment.law_options)
    reject_unknown(opts, OPTIONS, "[law_options] of the threshold law", what="option",
                   error=ConfigurationError)
    schedule = experiment.resolved_schedule()
    excite = schedule.phases[schedule.excite_index() or 0]
    amplitude = opts.pop("amplitude", excite.until_amplitude)
    if amplitude is None:
        raise ConfigurationError(
            "the threshold law needs a target amplitude: give [law_options] amplitude = A [rad] or the "
            "excite phase's until_amplitude (CLI: --amplitude A)")
    sustain_periods: float | None = None
    stop = False
    k = schedule.index("sustain")
    if k is not None:
        p = schedule.phases[k]
        if p.duration is not None:
            raise ConfigurationError(
                f"the threshold law measures its period, so its sustain phase is given in periods; got "
                f"duration={p.duration} s: write periods = N instead")
        sustain_periods = p.periods
        stop = k + 1 < len(schedule.phases) and sustain_periods is not None
    direction = opts.pop("direction", None)
    if isinstance(direction, str):
        if not direction.startswith("mode") or not direction[4:].isdigit():
            raise ConfigurationError(f"threshold direction {direction!r}: use a list of numbers or 'mode1'")
        if int(direction[4:]) - 1 != experiment.mode:
            raise ConfigurationError(
                f"threshold direction {direction!r} differs from the experiment's mode "
                f"{experiment.mode + 1}: set the experiment's mode instead (the law switches along the mode "
                "that sets lambda0)")
        direction = None
    return ThresholdLaw(float(amplitude), sustain_periods=sustain_periods, stop=stop, direction=direction,
                        max_excite=excite.max_duration, **opts)
