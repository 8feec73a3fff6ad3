r"""Motion on the Eigenmanifold: the robot's nonlinear normal mode as the desired link motion (SPEC §10).

The paper's generator (eq. 16) makes the links a *linear* one-mode oscillator, which the
springs embody only while M(q) stays close to M(q*): its motion embodiment alpha falls with
the amplitude. This law takes the desired link motion from the robot's own nonlinear normal
mode instead (:mod:`sea_pin.dynamics.nnm`), the family of brake orbits of the held-motor
dynamics :math:`M(q)\ddot q + c(q,\dot q) + g(q) + K(q - \theta^*) = 0`. From rest the energy is
raised along the family to a target orbit (given by its amplitude [rad] or its energy [J]),
held there for whole periods, and lowered back to rest. The paper's motor filter and PD
(eq. 17-20, :class:`~sea_pin.laws.tracking.FilteredTracking`) then turn it into theta_d and
track it. On the target orbit the motor filter returns theta_d = theta* when D = 0: the motors
stand still; with D > 0 they move just enough to put back what the spring damping takes.

**The chart** (:class:`NnmChart`). Every orbit is a cosine series from its turning point,
:math:`q(\varphi) = \sum_k c_k \cos k\varphi`. Along the family the coefficients are
functions of :math:`x = \sqrt{E / E_T}` (E_T the target's energy, so x = 0 is rest and
x = 1 the target). Negative x is the same orbit seen from its other turning point, half a
period later, so :math:`c_k(-x) = (-1)^k c_k(x)`: near rest the harmonic k grows like
:math:`x^k`, and the family is smooth in x through rest (in E it is not: c_1 ~ sqrt(E)). The
chart interpolates the coefficients of the family's orbits (mirrored to negative x, with the
rest configuration at x = 0) by a quintic spline in x, which is C^4, passes through every
orbit exactly and, unlike one polynomial through all orbits, does not oscillate where the
orbits change quickly (paper-sim at (700, 200) Nm/rad: the second linear mode is 6.96 times
faster than the first, and the orbits' 7th harmonic grows to 0.3 rad at 2 rad amplitude).
The frequency of the family is a smooth backbone; it is an even polynomial in x, exact at rest
(the linear frequency) and at the target, least squares through the other orbits.

**Time law** (:class:`NnmMotion`). x(t) rises from 0 to 1 over the excitation, stays 1 for
whole periods of the target orbit (the sustain phase), and falls back to 0, each ramp the
degree-9 polynomial S(u) whose first four derivatives vanish at both ends (:func:`ramp`). The
phase advances at the chart's frequency, :math:`\dot\varphi = \omega(x(t))`; its integral is
exact (the integrand is a polynomial in t over each ramp). The desired motion
:math:`q_d(t) = \sum_k c_k(x(t)) \cos k\varphi(t)` is therefore C^4 in time, and its
derivatives up to the fourth follow by the chain rule (:func:`chain_rule`) exactly, at the
samples and at the RK4 stage times between them, as the motor filter needs (SPEC §4). At the
junctions with the sustain phase all derivatives of x up to the fourth vanish, so the sustain
motion is the target orbit itself.

The evaluation window is whole periods of the target orbit in the sustain phase, and the run's
energy report (:class:`~sea_pin.dynamics.energy.EnergyReport`) counts cycles of that period
(:meth:`NnmLaw.cycle_period`; ``nnm_period`` in the summary).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.polynomial import Chebyshev
from numpy.polynomial import polynomial as P
from scipy.interpolate import BSpline, make_interp_spline

from .._validation import FloatArray, frozen, reject_unknown
from ..dynamics.nnm import HeldMotorSystem, NnmFamily, NnmOrbit, NnmSettings, brake_orbit, nnm_family
from ..dynamics.rk4 import STAGE_TIMES
from ..errors import ConfigurationError, ParameterError, SeaPinError
from .base import DesiredTrajectory, LawSettings, Systems
from .generator import LinkChunk
from .paper import evaluation_window
from .tracking import FilteredTracking

if TYPE_CHECKING:
    from ..dynamics.model import SeaRobot

#: Continuation settings of the law's families: the default accuracy, twice the default largest
#: step. The chart needs a few orbits, not a finely resolved curve. Measured on paper-sim at
#: (700, 200) Nm/rad to 2.15 rad with 1, 2, 3 and 6 landing energies: 14-17 steps instead of
#: 28-32, and the same orbits as the default steps; steps of 0.4 jumped to another branch of
#: brake orbits at the family's branch point near 1000 J when the landing energies were sparse.
LAW_SETTINGS = NnmSettings(max_step=0.2)

#: Orbits the chart passes through by default (the target included).
DEFAULT_NODES = 8

#: Default lengths of the phases, in periods of the target orbit.
DEFAULT_EXCITE_PERIODS = 5.0
DEFAULT_SUSTAIN_PERIODS = 4.0
DEFAULT_STOP_PERIODS = 5.0

#: Options of the law in an experiment file's ``[law_options]`` table.
OPTIONS = ("amplitude", "energy", "excite_periods", "sustain_periods", "stop_periods", "nodes")

#: A family orbit within this relative distance of the target (energy or amplitude) is the target.
_SAME = 1e-9

#: An amplitude target is solved from a family orbit within this relative energy of it
#: (:func:`orbit_with_amplitude`; else the continuation lands there first).
_BRACKET = 0.02

#: Orbits closer than this to the target or to rest in x = sqrt(E / E_T) are not chart nodes.
_NODE_GAP = 0.02

#: Margin on the linear estimate of the energy at which the family reaches an amplitude.
_ENERGY_MARGIN = 1.3

#: Times evaluated at once by :meth:`NnmMotion.evaluate` (memory: a few (block, harmonics) arrays).
_BLOCK = 1024

# The C^4 ramp S(u) = 126 u^5 - 420 u^6 + 540 u^7 - 315 u^8 + 70 u^9 (power coefficients).
_RAMP = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 126.0, -420.0, 540.0, -315.0, 70.0])

#: Phase names of the law, in order (their index is the phase index of the desired signals).
PHASES = ("excite", "sustain", "stop")


# ----------------------------------------------------------------------------- pure functions
def ramp(u: FloatArray, order: int = 4) -> FloatArray:
    r"""The C^4 ramp :math:`S(u) = u^5 (126 - 420u + 540u^2 - 315u^3 + 70u^4)` and its derivatives.

    S rises from S(0) = 0 to S(1) = 1 with its first four derivatives zero at both ends; it is 0
    before u = 0 and 1 after u = 1.

    Args:
        u: Normalised time [-], any shape.
        order: Highest derivative.

    Returns:
        Shape ``(order + 1, *u.shape)``: :math:`d^j S/du^j`, j = 0 .. order.
    """
    u = np.asarray(u, float)
    inside = (u > 0.0) & (u < 1.0)
    uc = np.clip(u, 0.0, 1.0)
    out = np.empty((order + 1, *u.shape))
    c = _RAMP
    for j in range(order + 1):
        value = P.polyval(uc, c)
        out[j] = value if j == 0 else np.where(inside, value, 0.0)
        c = P.polyder(c)
    return out


def chain_rule(f: Sequence[FloatArray], inner: Sequence[FloatArray]) -> list[FloatArray]:
    r"""Time derivatives of :math:`f(y(t))` from those of f with respect to y and of y (Faà di Bruno).

    .. math::

        \dot f = f' y_1,\quad \ddot f = f'' y_1^2 + f' y_2,\quad
        f^{(3)} = f''' y_1^3 + 3 f'' y_1 y_2 + f' y_3,

        f^{(4)} = f'''' y_1^4 + 6 f''' y_1^2 y_2 + f'' (3 y_2^2 + 4 y_1 y_3) + f' y_4 .

    Args:
        f: :math:`f, f', \ldots, f^{(m)}` at y(t), m <= 4 (broadcastable arrays).
        inner: :math:`y_1, \ldots, y_m`, the time derivatives of y (at least m of them).

    Returns:
        :math:`f, \dot f, \ldots, f^{(m)}`.
    """
    m = len(f) - 1
    if m > 4:
        raise ParameterError(f"chain_rule handles derivatives up to the fourth, got {m}")
    y = list(inner)
    out = [f[0]]
    if m >= 1:
        out.append(f[1] * y[0])
    if m >= 2:
        out.append(f[2] * y[0] ** 2 + f[1] * y[1])
    if m >= 3:
        out.append(f[3] * y[0] ** 3 + 3.0 * f[2] * y[0] * y[1] + f[1] * y[2])
    if m >= 4:
        out.append(f[4] * y[0] ** 4 + 6.0 * f[3] * y[0] ** 2 * y[1]
                   + f[2] * (3.0 * y[1] ** 2 + 4.0 * y[0] * y[2]) + f[1] * y[3])
    return out


# ----------------------------------------------------------------------------- the chart
@dataclass(frozen=True, eq=False)
class NnmChart:
    r"""One NNM family as a smooth function of x = sqrt(E / E_T) in [0, 1] (module docstring).

    Build it with :meth:`from_orbits` (or :func:`nnm_chart`).

    Attributes:
        target: The orbit at x = 1 (the sustain phase's motion).
        orbits: The orbits the chart passes through, ascending in energy, the target last.
        nodes: Their x = sqrt(E / E_T), shape (N,).
        q_star: Rest configuration [rad], shape (n,).
        linear_omega: Angular frequency of the linear mode sqrt(lambda_i) [rad/s] (x = 0).
        knots: Knot vector of the coefficient spline (on the mirrored nodes).
        degree: Spline degree (5; a single polynomial of degree 2N below three orbits).
        coefficients: B-spline coefficients of the cosine series c_k(x), shape (Nb, H, n) [rad].
        omega: Power coefficients of omega(x) [rad/s] in x (even), shape (deg + 1,).
        frequency_residual: Largest |omega(x_j) - omega_j| / omega_j over the orbits [-].
    """

    target: NnmOrbit = field(repr=False)
    orbits: tuple[NnmOrbit, ...] = field(repr=False)
    nodes: FloatArray
    q_star: FloatArray
    linear_omega: float
    knots: FloatArray = field(repr=False)
    degree: int
    coefficients: FloatArray = field(repr=False)
    omega: FloatArray = field(repr=False)
    frequency_residual: float

    @classmethod
    def from_orbits(cls, orbits: Sequence[NnmOrbit], linear_omega: float) -> NnmChart:
        """The chart through ``orbits`` (same family, ascending energy; the last is the target).

        Args:
            orbits: The orbits, at least one (the target).
            linear_omega: sqrt(lambda_i) of the family's linear mode [rad/s].

        Raises:
            ParameterError: No orbit, energies not ascending, or orbits of different systems.
        """
        orbits = tuple(orbits)
        if not orbits:
            raise ParameterError("an NNM chart needs at least one orbit (the target)")
        E = np.array([o.energy for o in orbits])
        if np.any(np.diff(E) <= 0) or E[0] <= 0:
            raise ParameterError(
                f"the chart's orbits must have positive, ascending energies; got {E.tolist()} J")
        q_star = np.asarray(orbits[-1].q_star, float)
        if any(not np.array_equal(o.q_star, q_star) or o.mode != orbits[-1].mode for o in orbits):
            raise ParameterError("the chart's orbits must come from one family (same q* and mode)")
        n, N = q_star.shape[0], len(orbits)
        x = np.sqrt(E / E[-1])
        x[-1] = 1.0
        H = max(len(o.fourier) for o in orbits)
        c = np.zeros((N, H, n))
        for j, o in enumerate(orbits):
            c[j, : len(o.fourier)] = o.fourier
        sign = (-1.0) ** np.arange(H)
        rest = np.zeros((1, H, n))
        rest[0, 0] = q_star
        X = np.concatenate((-x[::-1], [0.0], x))
        Y = np.concatenate((c[::-1] * sign[None, :, None], rest, c))
        degree = min(5, 2 * N)
        spline = make_interp_spline(X, Y.reshape(2 * N + 1, -1), k=degree)
        coef = np.asarray(spline.c).reshape(-1, H, n)
        omegas = np.array([o.omega for o in orbits])
        omega = _frequency_polynomial(x, omegas, float(linear_omega))
        residual = float(np.max(np.abs(P.polyval(x, omega) - omegas) / omegas))
        return cls(target=orbits[-1], orbits=orbits, nodes=frozen(x), q_star=frozen(q_star),
                   linear_omega=float(linear_omega), knots=frozen(spline.t), degree=int(degree),
                   coefficients=frozen(coef), omega=frozen(omega), frequency_residual=residual)

    @property
    def n(self) -> int:
        """Joints."""
        return int(self.q_star.shape[0])

    @property
    def harmonics(self) -> int:
        """Cosine terms H of the series (the constant included)."""
        return int(self.coefficients.shape[1])

    @cached_property
    def _spline(self) -> BSpline:
        """The coefficient spline's basis functions (identity coefficients)."""
        return BSpline(self.knots, np.eye(self.coefficients.shape[0]), self.degree)

    @cached_property
    def turning_coefficients(self) -> FloatArray:
        """Per basis function, q(phi = 0) and q(phi = pi) of the series, shape (2, Nb, n) [rad]."""
        sign = (-1.0) ** np.arange(self.harmonics)
        c = self.coefficients
        return np.stack((c.sum(axis=1), np.einsum("k,bkn->bn", sign, c)))

    def basis(self, x: FloatArray, order: int) -> FloatArray:
        """The spline's basis functions and their x-derivatives at x, ``(order + 1, *x.shape, Nb)``."""
        x = np.asarray(x, float)
        zero = np.zeros((*x.shape, self.coefficients.shape[0]))
        return np.stack([self._spline(x, nu=j) if j <= self.degree else zero for j in range(order + 1)])

    def frequency(self, x: FloatArray, order: int = 0) -> FloatArray:
        """omega(x) [rad/s] and its x-derivatives, shape ``(order + 1, *x.shape)``."""
        x = np.asarray(x, float)
        out = np.empty((order + 1, *x.shape))
        c = np.asarray(self.omega)
        for j in range(order + 1):
            out[j] = P.polyval(x, c)
            c = P.polyder(c)
        return out

    def series(self, x: FloatArray) -> FloatArray:
        """The cosine-series coefficients c_k(x) [rad], shape ``(*x.shape, H, n)``."""
        return np.einsum("...b,bkn->...kn", self.basis(x, 0)[0], self.coefficients)

    def amplitude(self, x: FloatArray) -> FloatArray:
        """Largest joint excursion from q* at the turning points of the chart's orbit at x [rad], x.shape."""
        return self._amplitude(self.basis(x, 0)[0])

    @cached_property
    def _harmonic_major(self) -> FloatArray:
        """The coefficients as a contiguous (Nb n, H) matrix (for the sums over harmonics)."""
        Nb, H, n = self.coefficients.shape
        return np.ascontiguousarray(np.moveaxis(self.coefficients, 1, 2).reshape(Nb * n, H))

    def _amplitude(self, B: FloatArray) -> FloatArray:
        ends = np.einsum("...b,ebn->...en", B, self.turning_coefficients)
        return np.max(np.abs(ends - self.q_star), axis=(-2, -1))


def _frequency_polynomial(x: FloatArray, omegas: FloatArray, omega0: float) -> FloatArray:
    r"""Even polynomial omega(x) = w0 + (w_T - w0) x^2 + x^2 (1 - x^2) p(x^2), power coefficients.

    Exact at x = 0 (the linear frequency) and x = 1 (the target), p of degree <= 2 in x^2 fitted
    by least squares to the other orbits' frequencies.
    """
    base = np.zeros(3)
    base[0], base[2] = omega0, omegas[-1] - omega0
    inner = x[:-1]
    terms = min(3, len(inner))
    if terms == 0:
        return base
    # the basis of the correction: x^2 (1 - x^2) x^(2j), j = 0 .. terms - 1
    cols = [P.polymul([0.0, 0.0, 1.0, 0.0, -1.0], np.eye(2 * j + 1)[-1]) for j in range(terms)]
    A = np.column_stack([P.polyval(inner, col) for col in cols])
    rhs = omegas[:-1] - P.polyval(inner, base)
    w, *_ = np.linalg.lstsq(A, rhs, rcond=None)
    out = base
    for wj, col in zip(w, cols, strict=True):
        out = P.polyadd(out, wj * col)
    return out


def _orbit_index(values: FloatArray, value: float) -> int | None:
    hit = np.flatnonzero(np.abs(values - value) <= _SAME * abs(value))
    return int(hit[0]) if hit.size else None


def linear_energy(system: HeldMotorSystem, amplitude: float, mode: int = 0) -> float:
    """Energy [J] of the linear mode i with the given amplitude max_j |q_j - q*_j| [rad].

    The linear mode q* + s phi_i (M(q*)-normalised phi_i) has energy s^2 lambda_i / 2.
    """
    lam, shapes = system.linear_modes()
    s = amplitude / float(np.max(np.abs(shapes[:, mode])))
    return 0.5 * float(lam[mode]) * s * s


def family_for(system: HeldMotorSystem, *, mode: int = 0, amplitude: float | None = None,
               energy: float | None = None, nodes: int = DEFAULT_NODES,
               settings: NnmSettings | None = None) -> NnmFamily:
    """The NNM family of mode i, continued far enough for a target amplitude or energy.

    Its orbits lie at ``nodes`` energies equally spaced in sqrt(E): up to the target energy, or
    for an amplitude target up to a margin beyond the linear estimate of its energy
    (:func:`linear_energy`, extended until the amplitude is reached), with one more orbit at
    that estimate, near which :func:`orbit_with_amplitude` then finds the target.

    Raises:
        ParameterError: Neither or both targets, or a non-positive one.
        ConfigurationError: The family ends (fold, limit, no convergence) below the target.
    """
    target = _target_value(amplitude, energy)
    s = settings or LAW_SETTINGS
    steps = (np.arange(1, int(nodes) + 1) / int(nodes)) ** 2
    if energy is not None:
        family = nnm_family(system, mode=mode, energies=target * steps, settings=s)
        if family.stop_reason == "energy reached":
            return family
        raise _short(family, f"an energy of {family.energy[-1]:.6g} J", f"{target:g} J")
    guess = linear_energy(system, target, mode)
    for _ in range(4):
        family = nnm_family(system, mode=mode, energies=with_energy(_ENERGY_MARGIN * guess * steps, guess),
                            settings=s)
        reached = float(family.amplitude[-1])
        if reached >= target:
            return family
        if family.stop_reason != "energy reached":
            break
        guess *= (target / reached) ** 2
    raise _short(family, f"an amplitude of {reached:.4g} rad", f"{target:g} rad")


def with_energy(energies: FloatArray, extra: float) -> FloatArray:
    """Ascending ``energies`` [J] with ``extra`` added unless one of them is within 1e-6 of it."""
    energies = np.asarray(energies, float)
    if np.any(np.abs(energies - extra) <= 1e-6 * extra):
        return energies
    return np.sort(np.append(energies, extra))


def _short(family: NnmFamily, reached: str, target: str) -> ConfigurationError:
    return ConfigurationError(
        f"the NNM of mode {family.mode} of '{family.system.name}' reaches {reached} only (stop: "
        f"{family.stop_reason}: {family.stop_message}), short of the target {target}; lower the target")


def _target_value(amplitude: float | None, energy: float | None) -> float:
    if (amplitude is None) == (energy is None):
        raise ParameterError(f"give exactly one target, amplitude [rad] or energy [J]; got amplitude="
                             f"{amplitude!r}, energy={energy!r}")
    value = float(amplitude if amplitude is not None else energy)  # type: ignore[arg-type]
    if not math.isfinite(value) or value <= 0:
        what = "amplitude [rad]" if amplitude is not None else "energy [J]"
        raise ParameterError(f"the target {what} must be a positive number, got {value!r}")
    return value


def orbit_with_amplitude(family: NnmFamily, amplitude: float, *, rtol: float = _SAME) -> NnmOrbit:
    """The family's orbit with a given amplitude [rad], by the secant method in sqrt(E).

    The amplitude grows smoothly with sqrt(E) along a family, so interpolating it between the
    two orbits around the target estimates the target's energy closely (paper-sim at 1.7 rad:
    0.03 %). If no orbit of the family lies within 2 % of that estimate, the continuation is
    run again with one more landing energy there (:func:`~sea_pin.dynamics.nnm.nnm_family`):
    a Newton solve started far from the target can converge onto another branch of brake
    orbits with the same amplitude where one crosses the family (paper-sim has two branch
    points), while the continuation follows the family through them. The secant then starts
    from the two orbits around the target and stays between them, every new orbit shot from
    the nearest one found so far (:func:`~sea_pin.dynamics.nnm.brake_orbit` with a guess).

    Args:
        family: The family (amplitude increasing along it).
        amplitude: Target amplitude [rad] within the family's range.
        rtol: Relative tolerance on the amplitude.

    Raises:
        ParameterError: The amplitude is outside the family's range.
        ConfigurationError: The family's amplitude does not increase, or the secant stalls.
    """
    amps = family.amplitude
    if np.any(np.diff(amps) <= 0):
        raise ConfigurationError(f"the amplitude of this family is not increasing ({amps.tolist()} rad); "
                                 "give the target by its energy instead")
    if not amps[0] <= amplitude <= amps[-1]:
        raise ParameterError(f"amplitude={amplitude!r} rad is outside this family's range [{amps[0]:.6g}, "
                             f"{amps[-1]:.6g}] rad; continue the family further or ask for a value inside it")
    k = int(np.clip(np.searchsorted(amps, amplitude), 1, len(amps) - 1))
    s_lo, s_hi = np.sqrt(family.energy[k - 1 : k + 1])
    estimate = float(s_lo + (amplitude - amps[k - 1]) / (amps[k] - amps[k - 1]) * (s_hi - s_lo)) ** 2
    if np.min(np.abs(family.energy - estimate)) > _BRACKET * estimate:
        landings = with_energy(family.energy[1:], estimate)
        family = nnm_family(family.system, mode=family.mode, energies=landings,
                            start_energy=float(family.energy[0]), settings=family.settings)
        amps = family.amplitude
        k = int(np.clip(np.searchsorted(amps, amplitude), 1, len(amps) - 1))
    E = family.energy
    lo, hi = math.sqrt(E[k - 1]), math.sqrt(E[k])
    points = [(lo, family.orbits[k - 1]), (hi, family.orbits[k])]
    points.sort(key=lambda p: -abs(p[1].amplitude - amplitude))  # the nearer one last
    for _ in range(20):
        (s0, o0), (s1, o1) = points[-2], points[-1]
        g0, g1 = o0.amplitude - amplitude, o1.amplitude - amplitude
        if abs(g1) <= rtol * amplitude:
            return o1
        s = s1 - g1 * (s1 - s0) / (g1 - g0)
        if not lo < s < hi:  # keep within the bracket of the family's orbits
            s = 0.5 * (lo + hi)
        near = min(points, key=lambda p: abs(p[0] - s))[1]
        points.append((s, brake_orbit(family.system, s * s, mode=family.mode, guess=near,
                                      settings=family.settings)))
    raise ConfigurationError(f"the secant for amplitude {amplitude!r} rad stalled at "
                             f"{points[-1][1].amplitude!r} rad; give the target by its energy instead")


def nnm_chart(family: NnmFamily, *, amplitude: float | None = None, energy: float | None = None,
              nodes: int = DEFAULT_NODES) -> NnmChart:
    """The chart of a family from rest up to a target orbit (given by amplitude or energy).

    The target is the family's orbit at that amplitude or energy if it has one, else it is
    solved (:func:`orbit_with_amplitude`, :meth:`~sea_pin.dynamics.nnm.NnmFamily.orbit_at`). The
    chart passes through up to ``nodes - 1`` of the family's orbits below it (above 2 % of the
    target in x = sqrt(E / E_T)), spread evenly.

    Raises:
        ParameterError: Neither or both targets; a target outside the family's range.
    """
    value = _target_value(amplitude, energy)
    if int(nodes) != nodes or nodes < 1:
        raise ParameterError(f"nodes={nodes!r} must be a positive integer (orbits of the chart)")
    values = family.amplitude if amplitude is not None else family.energy
    k = _orbit_index(values, value)
    if k is not None:
        target = family.orbits[k]
    elif amplitude is not None:
        target = orbit_with_amplitude(family, value)
    else:
        target = family.orbit_at(energy=value)
    # the family's nearly linear start orbit adds nothing to the rest configuration at x = 0
    below = [o for o in family.orbits
             if _NODE_GAP**2 * target.energy < o.energy < (1.0 - _NODE_GAP) ** 2 * target.energy]
    if len(below) > nodes - 1:
        pick = np.linspace(0, len(below) - 1, int(nodes) - 1) if nodes > 1 else np.zeros(0)
        below = [below[i] for i in sorted({int(round(j)) for j in pick})]
    return NnmChart.from_orbits([*below, target], math.sqrt(family.eigenvalue))


# ----------------------------------------------------------------------------- the time law
@dataclass(frozen=True, eq=False)
class NnmMotion:
    """The desired link motion of the NNM law for one system: rest -> target orbit -> rest.

    Attributes:
        chart: The family's chart.
        excite: Length of the excitation ramp T_e [s] (the sustain phase starts at T_e).
        sustain: Length of the sustain phase [s] (whole periods of the target orbit).
        stop: Length of the ramp back to rest T_s [s].
    """

    chart: NnmChart
    excite: float
    sustain: float
    stop: float
    _phase: tuple[Chebyshev, Chebyshev] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        for name in ("excite", "sustain", "stop"):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0:
                raise ParameterError(f"NnmMotion.{name}={value!r} must be a positive duration [s]")
        deg = 9 * (len(self.chart.omega) - 1)
        w = self.chart.omega
        # omega(x(t)) is a polynomial in the ramp's time u: interpolated exactly, then integrated
        up = Chebyshev.interpolate(lambda u: P.polyval(ramp(u, 0)[0], w), deg, domain=[0.0, 1.0])
        down = Chebyshev.interpolate(lambda u: P.polyval(1.0 - ramp(u, 0)[0], w), deg, domain=[0.0, 1.0])
        object.__setattr__(self, "_phase", (up.integ(lbnd=0.0), down.integ(lbnd=0.0)))

    @property
    def sustain_start(self) -> float:
        """Start of the sustain phase [s]."""
        return self.excite

    @property
    def stop_start(self) -> float:
        """Start of the ramp back to rest [s]."""
        return self.excite + self.sustain

    @property
    def rest_start(self) -> float:
        """Time from which the desired motion is at rest again [s]."""
        return self.excite + self.sustain + self.stop

    def schedule(self, t: FloatArray) -> tuple[FloatArray, FloatArray]:
        """x(t) and the phase phi(t) with their time derivatives up to the fourth, ``(5, *t.shape)`` each.

        x = S(t / T_e) - S((t - t_stop) / T_s); phi = int_0^t omega(x) dt [rad].
        """
        t = np.asarray(t, float)
        up_u, down_u = t / self.excite, (t - self.stop_start) / self.stop
        up, down = ramp(up_u), ramp(down_u)
        scale_up = self.excite ** -np.arange(5.0)
        scale_down = self.stop ** -np.arange(5.0)
        x = up * scale_up.reshape(-1, *([1] * t.ndim)) - down * scale_down.reshape(-1, *([1] * t.ndim))
        w = self.chart.frequency(x[0], 3)
        rate = chain_rule(list(w), list(x[1:]))  # phi', phi'', phi''', phi''''
        Pu, Pd = self._phase
        omega_T, omega_0 = float(P.polyval(1.0, self.chart.omega)), self.chart.linear_omega
        phi = (self.excite * Pu(np.clip(up_u, 0.0, 1.0))
               + omega_T * (np.clip(t, self.sustain_start, self.stop_start) - self.sustain_start)
               + self.stop * Pd(np.clip(down_u, 0.0, 1.0)) + omega_0 * np.maximum(t - self.rest_start, 0.0))
        return x, np.stack([phi, *rate])

    def phase_index(self, t: FloatArray) -> np.ndarray:
        """0 excite, 1 sustain, 2 stop (and at rest after it) at times t."""
        t = np.asarray(t, float)
        return (t >= self.sustain_start).astype(np.int64) + (t >= self.stop_start).astype(np.int64)

    def evaluate(self, t: FloatArray, order: int = 4) -> tuple[FloatArray, FloatArray]:
        r"""q_d and its time derivatives at times t, and the chart's amplitude there.

        :math:`q_d = \sum_k c_k(x) \cos k\varphi`; the product rule over k and the chain rule
        for :math:`c_k(x(t))` and :math:`\cos k\varphi(t)` give every derivative exactly.

        Args:
            t: Times [s], any shape S.
            order: Highest time derivative (<= 4).

        Returns:
            ``(q, amplitude)``: shape ``(order + 1, *S, n)`` [rad/s^j] and S [rad].
        """
        if not 0 <= order <= 4:
            raise ParameterError(f"order={order!r} must be 0 .. 4")
        t = np.asarray(t, float)
        tf = t.reshape(-1)
        out = np.empty((order + 1, len(tf), self.chart.n))
        amplitude = np.empty(len(tf))
        for i in range(0, len(tf), _BLOCK):  # bounded memory: (block, harmonics) arrays
            out[:, i : i + _BLOCK], amplitude[i : i + _BLOCK] = self._evaluate(tf[i : i + _BLOCK], order)
        return out.reshape(order + 1, *t.shape, self.chart.n), amplitude.reshape(t.shape)

    def _evaluate(self, t: FloatArray, order: int) -> tuple[FloatArray, FloatArray]:
        x, phi = self.schedule(t)
        chart = self.chart
        B = chart.basis(x[0], order)  # (order + 1, T, Nb)
        weights = chain_rule(list(B), [d[:, None] for d in x[1:]])  # time derivatives of the basis weights
        k = np.arange(chart.harmonics, dtype=float)
        psi = phi[0][:, None] * k
        cos, sin = np.cos(psi), np.sin(psi)
        trig = chain_rule([cos, -sin, -cos, sin, cos][: order + 1], [d[:, None] * k for d in phi[1:]])
        Nb, H, n = chart.coefficients.shape
        # the sums over harmonics, per basis function; einsum (not BLAS) adds every sample's terms
        # in the same order whatever the number of samples, so chunking does not change a bit
        flat = chart._harmonic_major
        Y = [np.einsum("pk,ck->pc", T, flat).reshape(-1, Nb, n) for T in trig]
        out = np.zeros((order + 1, len(t), n))
        for j in range(order + 1):
            for m in range(j + 1):
                out[j] += math.comb(j, m) * np.einsum("pb,pbn->pn", weights[m], Y[j - m])
        return out, chart._amplitude(B[0])


def nnm_motion(chart: NnmChart, dt: float, *, excite_periods: float = DEFAULT_EXCITE_PERIODS,
               sustain_periods: float = DEFAULT_SUSTAIN_PERIODS,
               stop_periods: float = DEFAULT_STOP_PERIODS) -> NnmMotion:
    """The NNM law's time law for a chart, with phase lengths in periods of the target orbit.

    The excitation is rounded to whole samples of ``dt`` [s] (the sustain phase starts at a
    sample).
    """
    for name, value in (("excite_periods", excite_periods), ("sustain_periods", sustain_periods),
                        ("stop_periods", stop_periods)):
        if not math.isfinite(value) or value <= 0:
            raise ParameterError(f"{name}={value!r} must be a positive number of periods")
    T = chart.target.period
    excite = max(1, round(excite_periods * T / dt)) * dt
    return NnmMotion(chart, excite=excite, sustain=sustain_periods * T, stop=stop_periods * T)


# ----------------------------------------------------------------------------- the law
class NnmLaw(FilteredTracking):
    """Motion on the robot's nonlinear normal mode, tracked by the paper's filter and PD (SPEC §10).

    Args:
        amplitude: Target amplitude [rad]: the largest joint excursion from q* of the target orbit
            (:attr:`~sea_pin.dynamics.nnm.NnmOrbit.amplitude`).
        energy: Target energy [J] above the rest configuration (instead of ``amplitude``).
        mode: Intrinsic mode whose NNM is followed (0 = the first).
        excite_periods, sustain_periods, stop_periods: Lengths of the phases in periods of the
            target orbit (the excitation rounded to whole samples).
        nodes: Orbits the chart passes through (the target included).
        family: Precomputed NNM families, one per system of the batch (or one for all of them),
            computed for the law's model of each system with its stiffness and q*; default:
            computed at start (:func:`family_for`).
        settings: Numerical settings of the families computed here (default :data:`LAW_SETTINGS`).
        feedforward: "continuous" (default), "average", "sample"
            (:func:`~sea_pin.laws.pd.stage_feedforward`) or "quartic", whose O(dt^5) error lets
            the motors stand still on an undamped orbit to ~1e-9 rad at 1 kHz
            (:func:`~sea_pin.laws.pd.quartic_feedforward`).

    Raises:
        ParameterError: Neither or both targets, or non-positive phase lengths or nodes.
    """

    name = "nnm"

    def __init__(self, amplitude: float | None = None, *, energy: float | None = None, mode: int = 0,
                 excite_periods: float = DEFAULT_EXCITE_PERIODS,
                 sustain_periods: float = DEFAULT_SUSTAIN_PERIODS,
                 stop_periods: float = DEFAULT_STOP_PERIODS, nodes: int = DEFAULT_NODES,
                 family: NnmFamily | Sequence[NnmFamily] | None = None,
                 settings: NnmSettings | None = None, feedforward: str = "continuous") -> None:
        super().__init__(feedforward)
        _target_value(amplitude, energy)
        if int(nodes) != nodes or nodes < 1:
            raise ParameterError(f"nodes={nodes!r} must be a positive integer (orbits of the chart)")
        for name, value in (("excite_periods", excite_periods), ("sustain_periods", sustain_periods),
                            ("stop_periods", stop_periods)):
            if not math.isfinite(value) or value <= 0:
                raise ParameterError(f"{name}={value!r} must be a positive number of periods")
        self.amplitude, self.energy, self.mode, self.nodes = amplitude, energy, int(mode), int(nodes)
        self.periods = (float(excite_periods), float(sustain_periods), float(stop_periods))
        self.family = family
        self.settings = settings or LAW_SETTINGS

    # ------------------------------------------------------------------ set-up
    def _families(self, nb: int) -> list[NnmFamily | None]:
        if self.family is None:
            return [None] * nb
        if isinstance(self.family, NnmFamily):
            return [self.family] * nb
        fams: list[NnmFamily | None] = list(self.family)
        if len(fams) != nb:
            raise ConfigurationError(
                f"{len(fams)} NNM families for a batch of {nb} systems; give one per system")
        return fams

    def _plan(self, systems: Systems) -> tuple[list[NnmMotion | None], dict[int, SeaPinError]]:
        """Each system's motion (None where it failed), and the failures."""
        motions: list[NnmMotion | None] = []
        errors: dict[int, SeaPinError] = {}
        cache: dict[tuple[int, int, bytes, bytes], NnmMotion] = {}
        for b, (robot, family) in enumerate(zip(systems.models, self._families(systems.nb), strict=True)):
            if b in systems.setup_errors:
                motions.append(None)
                continue
            key = (id(robot.model), id(family), np.asarray(robot.params.stiffness).tobytes(),
                   np.asarray(robot.q_star).tobytes())
            try:
                if key not in cache:
                    cache[key] = self._motion(robot, family, systems.dt)
                motions.append(cache[key])
            except SeaPinError as exc:
                motions.append(None)
                errors[b] = exc
        return motions, errors

    def _motion(self, robot: SeaRobot, family: NnmFamily | None, dt: float) -> NnmMotion:
        system = HeldMotorSystem(robot.model, robot.params.stiffness, robot.q_star, np.full(robot.n, np.inf),
                                 name=robot.name)
        if family is None:
            family = family_for(system, mode=self.mode, amplitude=self.amplitude, energy=self.energy,
                                nodes=self.nodes, settings=self.settings)
        else:
            fs = family.system
            if (fs.n != system.n or not np.array_equal(fs.stiffness, system.stiffness)
                    or not np.array_equal(fs.q_star, system.q_star) or family.mode != self.mode):
                raise ConfigurationError(
                    f"the given NNM family (mode {family.mode}, K = {fs.stiffness.tolist()} Nm/rad, q* = "
                    f"{fs.q_star.tolist()} rad) is not the one of '{robot.name}' (mode {self.mode}, K = "
                    f"{system.stiffness.tolist()} Nm/rad, q* = {system.q_star.tolist()} rad); compute it "
                    "for this robot or leave family unset")
        chart = nnm_chart(family, amplitude=self.amplitude, energy=self.energy, nodes=self.nodes)
        e, s, p = self.periods
        return nnm_motion(chart, dt, excite_periods=e, sustain_periods=s, stop_periods=p)

    def start(self, systems: Systems) -> FloatArray:
        """Compute each system's chart, then start as every filtered law: at rest at (q*, theta*)."""
        self.motions, errors = self._plan(systems)
        x0 = super().start(systems)
        self.failures.update(errors)
        self.window[:] = np.nan
        t_end = systems.t_end
        for b, motion in enumerate(self.motions):
            if motion is None or b in self.failures or motion.sustain_start > t_end:
                continue
            self.window[b] = evaluation_window(motion.sustain_start, min(motion.stop_start, t_end), 0.0,
                                               motion.chart.target.period, t_end)
        return x0

    # ------------------------------------------------------------------ the desired motion
    def _chunk(self, t: FloatArray, stage_t: FloatArray | None) -> LinkChunk:
        s = self.systems
        G, nb, n = len(t), s.nb, s.n
        order = 4 if self.filter.needs_snap else 3
        q = np.zeros((order + 1, G, nb, n))
        q[0] = s.q_star[None]
        amplitude = np.zeros((G, nb))
        phase = np.zeros((G, nb), dtype=np.int64)
        stages = np.zeros((3, *(stage_t.shape if stage_t is not None else (G, self.m, 4)), nb, n))
        stages[0] = s.q_star
        for b, motion in enumerate(self.motions):
            if motion is None or b in self.failures:
                continue
            q[:, :, b], amplitude[:, b] = motion.evaluate(t, order)
            phase[:, b] = motion.phase_index(t)
            if stage_t is not None:
                stages[..., b, :] = motion.evaluate(stage_t, 2)[0]
        nan = np.full((G, nb, n), np.nan)
        return LinkChunk(q=q[0], dq=q[1], ddq=q[2], dddq=q[3], ddddq=q[4] if order == 4 else None,
                         stage_q=stages[0], stage_dq=stages[1], stage_ddq=stages[2], xi=nan, dxi=nan.copy(),
                         amplitude=amplitude, trigger=np.full((G, nb), np.nan), phase=phase)

    def motion_start(self) -> LinkChunk:
        """The desired motion at t = 0: at rest at q*."""
        return self._chunk(np.zeros(1), None)

    def motion(self, k0: int, G: int) -> LinkChunk:
        """q_d at samples k0+1 .. k0+G and at the RK4 stages of the steps into them."""
        dt = self.systems.dt
        h = dt / self.m
        t = (k0 + 1 + np.arange(G)) * dt
        offsets = (np.arange(self.m)[:, None] + np.asarray(STAGE_TIMES)[None]) * h  # (m, 4)
        stage_t = (k0 + np.arange(G))[:, None, None] * dt + offsets[None]
        return self._chunk(t, stage_t)

    # ------------------------------------------------------------------ reporting
    def target(self, b: int) -> NnmOrbit:
        """The orbit system b sustains (after :meth:`start`).

        Raises:
            ConfigurationError: System b has no motion (its set-up or its NNM failed).
        """
        motion = self.motions[b]
        if motion is None:
            reason = self.failures.get(b)
            raise ConfigurationError(f"system {b} has no NNM motion: {reason}")
        return motion.chart.target

    def phases(self, b: int) -> list[tuple[str, float, float]]:
        """excite, sustain and stop of system b, as far as the run went."""
        t_end = self.systems.t_end
        motion = self.motions[b]
        if motion is None:
            return [("excite", 0.0, t_end)]
        bounds = (0.0, motion.sustain_start, motion.stop_start, t_end)
        return [(name, bounds[i], min(bounds[i + 1], t_end)) for i, name in enumerate(PHASES)
                if bounds[i] < t_end or i == 0]

    def unfinished(self, b: int) -> str:
        """Why system b never reached its evaluation window."""
        motion = self.motions[b]
        start = float("nan") if motion is None else motion.sustain_start
        return (f"the run ended at t={self.systems.t_end:.4g} s, before the sustain phase on the NNM starts "
                f"(t={start:.4g} s); lengthen the run (--duration) or shorten the excitation "
                "(law_options excite_periods)")

    def info(self, b: int) -> dict[str, Any]:
        """The target orbit, the chart and the phase lengths of system b."""
        motion = self.motions[b]
        if motion is None:
            return {}
        chart, orbit = motion.chart, motion.chart.target
        return {"generator_substeps": self.m, "nnm_mode": self.mode, "nnm_energy": orbit.energy,
                "nnm_amplitude": orbit.amplitude, "nnm_period": orbit.period,
                "nnm_frequency_hz": orbit.frequency, "nnm_linear_period": 2.0 * math.pi / chart.linear_omega,
                "nnm_stable": orbit.stable, "nnm_harmonics": chart.harmonics,
                "nnm_chart_energies": [o.energy for o in chart.orbits],
                "nnm_frequency_residual": chart.frequency_residual,
                "nnm_excite_end": motion.sustain_start, "nnm_sustain_end": motion.stop_start,
                "nnm_rest_start": motion.rest_start}

    def cycle_period(self, b: int) -> float | None:
        """The target orbit's period [s]: the energy report counts its cycles."""
        motion = self.motions[b]
        return None if motion is None else float(motion.chart.target.period)

    def desired_trajectory(self, b: int) -> DesiredTrajectory:
        """System b's desired trajectory over the whole run (runs that keep time series)."""
        d = self.desired(b)
        T = len(d["q_d"])
        return DesiredTrajectory(
            t=np.arange(T) * self.systems.dt, q_d=d["q_d"], dq_d=d["dq_d"], ddq_d=d["ddq_d"],
            dddq_d=d["dddq_d"], tau_d=d["tau_d"], dtau_d=d["dtau_d"], theta_d=d["theta_d"],
            dtheta_d=d["dtheta_d"], ddtheta_d=d["ddtheta_d"], xi=d["xi"], dxi=d["dxi"],
            amplitude=d["amplitude"], phase_index=d["phase_index"], trigger_amplitude=None,
            phase_spans=self.phases(b), lambda0=float(self.systems.lambda0[b]))


# ----------------------------------------------------------------------------- experiments
def from_experiment(experiment: LawSettings) -> NnmLaw:
    """The NNM law of an experiment (``law = "nnm"``).

    The target is ``law_options.amplitude`` [rad] or ``law_options.energy`` [J] if given, else
    the ``until_amplitude`` of the schedule's excite phase (the one ``sea-pin simulate
    --amplitude`` sets; the robot's default amplitude otherwise). The sustain phase lasts
    ``law_options.sustain_periods``, else the schedule's sustain ``periods``, else 4 periods of
    the target orbit; ``excite_periods``, ``stop_periods`` and ``nodes`` come from
    ``law_options`` (defaults 5, 5 and 8). The mode is the experiment's ``mode``.

    Raises:
        ConfigurationError: Unknown options, both targets, or no target at all.
    """
    opts = dict(experiment.law_options)
    reject_unknown(opts, OPTIONS, "[law_options] of the nnm law", what="option", error=ConfigurationError)
    if "amplitude" in opts and "energy" in opts:
        raise ConfigurationError("[law_options] of the nnm law: give amplitude [rad] or energy [J], not both")
    schedule = experiment.resolved_schedule()
    amplitude = opts.get("amplitude")
    energy = opts.get("energy")
    if amplitude is None and energy is None:
        amplitude = next((p.until_amplitude for p in schedule.phases if p.until_amplitude is not None), None)
        if amplitude is None:
            raise ConfigurationError(
                "the nnm law needs a target: set [law_options] amplitude (rad) or energy (J), or give the "
                "schedule's excite phase an until_amplitude (sea-pin simulate --amplitude A)")
    sustain = opts.get("sustain_periods")
    if sustain is None:
        phase = schedule.phase("sustain")
        given = None if phase is None else phase.periods
        sustain = DEFAULT_SUSTAIN_PERIODS if given is None else given
    try:
        return NnmLaw(None if amplitude is None else float(amplitude),
                      energy=None if energy is None else float(energy), mode=experiment.mode,
                      excite_periods=float(opts.get("excite_periods", DEFAULT_EXCITE_PERIODS)),
                      sustain_periods=float(sustain),
                      stop_periods=float(opts.get("stop_periods", DEFAULT_STOP_PERIODS)),
                      nodes=int(opts.get("nodes", DEFAULT_NODES)), feedforward=experiment.feedforward)
    except (TypeError, ValueError) as exc:
        if isinstance(exc, SeaPinError):
            raise
        raise ConfigurationError(f"[law_options] of the nnm law {opts}: {exc}; give numbers") from exc
