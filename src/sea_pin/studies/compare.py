r"""Which excitation law, at what energy cost, how robust: laws side by side on one robot.

:func:`compare_laws` drives every law to the same target amplitude on the same robot, each
law as one engine batch whose systems are the nominal plant (system 0) and the plants of a
:class:`~sea_pin.studies.plant_error.PlantError` (its draws, systems 1 ..), all controlled
with the nominal model. Every law gets the same experiment: the excite-sustain-stop schedule
with the target as the excite phase's ``until_amplitude`` and ``sustain_periods`` periods of
sustain (the paper's law uses it as it is; the other laws read their target from it, see
their ``from_experiment``), the seed along the first intrinsic mode, one plant step for all.

Every run is then measured the same way, from its link motion (:func:`measure`): the turning
points of the motion along the first intrinsic mode
(:func:`sea_pin.laws.threshold.turning_points`) give the amplitude of every period (the
largest joint excursion from q*, :func:`~sea_pin.laws.threshold.period_amplitude`), hence

* ``time_to_target``: the first turning point whose period amplitude is within
  :data:`~sea_pin.laws.threshold.REACH_TOLERANCE` of the target [s];
* ``amplitude``, ``amplitude_error``: the mean period amplitude over the law's evaluation
  window [rad] and its relative error against the target; ``amplitude_change``: the largest
  change between turning points a period apart in the window, relative to the target;
* ``bounded``: the plant did not diverge and no link strayed beyond :data:`BOUND_FACTOR` times
  the target from q*;
* ``beta_measured``: the stiffness embodiment (eq. 23) along the measured link motion,
  :math:`K_d(t) = \lambda_0 M(q(t))`, defined for every law (``beta`` is the engine's, along
  the law's desired motion, and ``None`` for a law without one);

beside the engine's alpha and energy block (elastic and rigid, per period 2 pi / sqrt(lambda0)).
:func:`nnm_distance` measures how far a sustained oscillation is from the nonlinear normal mode
of the same energy.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._io import json_safe
from .._validation import FloatArray
from ..dynamics.model import SeaRobot
from ..dynamics.oscillator import linear_period
from ..dynamics.schedule import DampingSchedule
from ..dynamics.shaping import shape_robot
from ..engine.loop import auto_substeps, simulate
from ..engine.metrics import stiffness_embodiment
from ..engine.results import RunResult
from ..errors import ConfigurationError, SeaPinError, describe
from ..laws.generator import Seed
from ..laws.threshold import REACH_TOLERANCE, mode_direction, period_amplitude, turning_points
from .experiment import Experiment, available_laws
from .plant_error import PlantError

#: A run is unbounded when a link strays beyond this many times the target from q*.
BOUND_FACTOR = 2.0
#: Default run length, in linear periods 2 pi / sqrt(lambda0).
DEFAULT_PERIODS = 60.0
#: Default sustain length [periods].
SUSTAIN_PERIODS = 4.0
#: The numbers of one run that compare.json and the report give (besides status and energy).
MEASURES = ("time_to_target", "amplitude", "amplitude_error", "amplitude_change", "alpha", "beta",
            "beta_measured", "max_amplitude", "measured_period", "bounded")
#: Energy numbers summarised over the draws: (block, key).
ENERGY_KEYS = (("elastic", "positive_work_per_cycle"), ("elastic", "net_work_per_cycle"),
               ("elastic", "copper_loss_per_cycle"), ("elastic", "peak_torque"),
               ("rigid", "positive_work_per_cycle"), ("rigid", "copper_loss_per_cycle"),
               ("rigid", "peak_torque"))


# --------------------------------------------------------------------------- measuring a run
def period_amplitudes(t: FloatArray, q: FloatArray, dq: FloatArray, q_star: FloatArray, w: FloatArray,
                      min_gap: float) -> tuple[FloatArray, FloatArray]:
    """(times [s], amplitudes [rad]) of every period, at each turning point from the second on.

    The :func:`~sea_pin.laws.threshold.period_amplitude` of the turning point and the one
    before (:func:`~sea_pin.laws.threshold.turning_points` of the motion, arguments as there).
    """
    times, amps, _ = turning_points(t, q, dq, q_star, w, min_gap)
    if len(amps) < 2:
        return np.array([]), np.array([])
    return times[1:], np.array([period_amplitude(amps[j - 1 : j + 1]) for j in range(1, len(amps))])


def measure(result: RunResult, model: SeaRobot, amplitude: float, w: FloatArray) -> dict[str, Any]:
    """The numbers of one run (module docstring) from its kept time series.

    Args:
        result: A run that kept its trajectory.
        model: The nominal robot (q*, M(q) for beta_measured).
        amplitude: The target [rad].
        w: Direction whose velocity's sign changes mark the turning points.
    """
    out: dict[str, Any] = {
        "status": result.status, "reason": result.reason, "alpha": result.alpha, "beta": result.beta,
        "energy": None if result.energy is None else result.energy.to_dict(),
        "window": None if result.metrics is None else list(result.metrics.window)}
    out.update({k: None for k in MEASURES if k not in out})
    out["bounded"] = result.status != "diverged"
    tr = result.trajectory
    if tr is None or len(tr.t) < 3:
        return out
    finite = np.all(np.isfinite(tr.q), axis=1)
    excursion = float(np.max(np.abs(tr.q[finite] - model.q_star))) if finite.any() else float("inf")
    period0 = linear_period(result.lambda0) if np.isfinite(result.lambda0) else 0.0
    times, amps = period_amplitudes(tr.t, tr.q, tr.dq, model.q_star, w, 0.25 * period0)
    reached = np.flatnonzero(amps >= (1.0 - REACH_TOLERANCE) * amplitude)
    out.update(time_to_target=float(times[reached[0]]) if len(reached) else None, max_amplitude=excursion,
               bounded=bool(out["bounded"] and excursion <= BOUND_FACTOR * amplitude))
    if result.metrics is None:
        return out
    t1, t2 = result.metrics.window
    dt = float(tr.t[1] - tr.t[0])
    inside = (times >= t1 - 0.5 * dt) & (times <= t2 + 0.5 * dt)
    win = amps[inside]
    if len(win):
        out.update(amplitude=float(np.mean(win)), amplitude_error=float(np.mean(win)) / amplitude - 1.0)
    if len(win) > 2:
        tw = times[inside]
        out.update(amplitude_change=float(np.max(np.abs(win[2:] - win[:-2])) / amplitude),
                   measured_period=float(np.mean(tw[2:] - tw[:-2])))
    samples = (tr.t >= t1 - 0.5 * dt) & (tr.t <= t2 + 0.5 * dt)
    if samples.sum() >= 2 and np.all(np.isfinite(tr.q[samples])):
        M = np.stack([model.mass_matrix(q) for q in tr.q[samples]])
        out["beta_measured"] = stiffness_embodiment(tr.t[samples], result.stiffness, result.lambda0 * M)
    return out


def nnm_distance(result: RunResult, robot: SeaRobot, *, mode: int = 0, points: int = 8) -> dict[str, float]:
    """How far the last whole period of a run's evaluation window is from the NNM of the same energy.

    The energy is that of the held-motor link dynamics (SPEC §10,
    :meth:`sea_pin.dynamics.nnm.HeldMotorSystem.energy`) averaged over the period; the NNM
    orbit at that energy comes from a family continued to 1.2 times it
    (:func:`~sea_pin.dynamics.nnm.nnm_family`, :meth:`~sea_pin.dynamics.nnm.NnmFamily.orbit_at`).

    Args:
        result: A run that kept its trajectory and reached its evaluation window.
        robot: The robot (the held-motor system of its stiffness and q*).
        mode: The intrinsic mode the run excites.
        points: Orbits of the family.

    Returns:
        ``energy`` [J] and ``energy_spread`` ((max - min) / mean over the period);
        ``period``, ``nnm_period`` [s] and ``period_error`` (relative); ``amplitude``,
        ``nnm_amplitude`` [rad]; ``distance``: the largest distance of a measured
        configuration q(t) over the period from the NNM's closed curve in configuration space,
        relative to the NNM's amplitude.

    Raises:
        ConfigurationError: A run without a kept trajectory or window, or a window shorter
            than a period.
    """
    from ..dynamics.nnm import HeldMotorSystem, nnm_family

    tr = result.trajectory
    if tr is None or result.metrics is None:
        raise ConfigurationError("nnm_distance needs a run that kept its trajectory and reached its window")
    w = mode_direction(shape_robot(robot, mode=mode))
    t1, t2 = result.metrics.window
    period0 = linear_period(result.lambda0)
    times, _, _ = turning_points(tr.t, tr.q, tr.dq, robot.q_star, w, 0.25 * period0)
    inside = times[(times >= t1) & (times <= t2)]
    if len(inside) < 3:
        raise ConfigurationError(f"the window ({t1:.4g}, {t2:.4g}) s holds {len(inside)} turning points; "
                                 "nnm_distance needs a whole period (three)")
    a, b = inside[-3], inside[-1]
    sel = (tr.t >= a) & (tr.t <= b)
    q, dq = tr.q[sel], tr.dq[sel]
    system = HeldMotorSystem.from_robot(robot)
    energy = np.array([system.energy(qi, vi) for qi, vi in zip(q, dq, strict=True)])
    E = float(np.mean(energy))
    orbit = nnm_family(system, mode=mode, max_energy=1.2 * E, points=points).orbit_at(E)
    curve = orbit.derivatives(np.linspace(0.0, orbit.period, 2001), order=0)[0]
    gaps = np.min(np.linalg.norm(q[:, None, :] - curve[None, :, :], axis=-1), axis=1)
    return {"energy": E, "energy_spread": float(np.ptp(energy) / E), "period": float(b - a),
            "nnm_period": orbit.period, "period_error": float((b - a) / orbit.period - 1.0),
            "amplitude": float(np.max(np.abs(q - robot.q_star))), "nnm_amplitude": orbit.amplitude,
            "distance": float(np.max(gaps) / orbit.amplitude)}


# --------------------------------------------------------------------------- the study
def _stats(x: FloatArray) -> dict[str, float] | None:
    x = x[np.isfinite(x)]
    if not len(x):
        return None
    return {"mean": float(np.mean(x)), "std": float(np.std(x)), "min": float(np.min(x)),
            "max": float(np.max(x)), "count": len(x)}


@dataclass(frozen=True, eq=False)
class LawRuns:
    """One law's runs: the nominal plant first, then the plant-error draws.

    Attributes:
        law: The law's name.
        results: Engine records (with their time series), nominal first.
        measures: :func:`measure` of each.
    """

    law: str
    results: tuple[RunResult, ...] = field(repr=False)
    measures: tuple[dict[str, Any], ...] = field(repr=False)

    @property
    def nominal(self) -> dict[str, Any]:
        """The nominal plant's numbers."""
        return self.measures[0]

    @property
    def draws(self) -> tuple[dict[str, Any], ...]:
        """The numbers of the perturbed plants."""
        return self.measures[1:]

    def values(self, key: str, block: str | None = None) -> FloatArray:
        """One number over the draws (NaN where undefined); ``block`` picks an energy block."""
        out = []
        for m in self.draws:
            v = (m["energy"] or {}).get(block, {}).get(key) if block is not None else m.get(key)
            out.append(np.nan if v is None else float(v))
        return np.array(out)

    def spread(self) -> dict[str, Any]:
        """Mean, std, min and max over the draws of the numbers and of the energy block.

        Also the counts of bounded runs and of runs that reached their window (``ok``).
        """
        keys = ("time_to_target", "amplitude_error", "amplitude_change", "alpha", "beta_measured")
        out: dict[str, Any] = {k: _stats(self.values(k)) for k in keys}
        out["energy"] = {f"{blk}.{key}": _stats(self.values(key, blk)) for blk, key in ENERGY_KEYS}
        out["bounded"] = int(sum(bool(m["bounded"]) for m in self.draws))
        out["ok"] = int(sum(m["status"] in ("ok", "limit") for m in self.draws))
        out["draws"] = len(self.draws)
        return out


@dataclass(frozen=True, eq=False)
class Comparison:
    """The result of :func:`compare_laws`.

    Attributes:
        robot: The nominal robot.
        amplitude: Target amplitude [rad].
        runs: Law name -> its runs, in the order asked.
        plant_error: The model error of the draws, or ``None``.
        draw_errors: The relative errors of every draw (name -> per joint).
        duration: Run length [s].
        substeps: Plant RK4 steps per sample (all laws and draws).
        sustain_periods: Sustain length [periods].
        nnm: Law -> :func:`nnm_distance` of its nominal run, or the error that stopped it
            (``{"error": ...}``), when asked for.
    """

    robot: SeaRobot = field(repr=False)
    amplitude: float
    runs: dict[str, LawRuns]
    plant_error: PlantError | None
    draw_errors: tuple[dict[str, list[float]], ...]
    duration: float
    substeps: int
    sustain_periods: float
    nnm: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def laws(self) -> tuple[str, ...]:
        """The laws compared, in order."""
        return tuple(self.runs)

    def to_dict(self) -> dict[str, Any]:
        """What ``compare.json`` holds (JSON-safe)."""
        lam = self.runs[self.laws[0]].results[0].lambda0
        laws = {}
        for name, lr in self.runs.items():
            entry: dict[str, Any] = {"nominal": lr.nominal}
            if lr.draws:
                entry["draws"] = list(lr.draws)
                entry["spread"] = lr.spread()
            if name in self.nnm:
                entry["nnm_distance"] = self.nnm[name]
            laws[name] = entry
        return json_safe({
            "robot": self.robot.name, "target_amplitude": self.amplitude, "duration": self.duration,
            "substeps": self.substeps, "sustain_periods": self.sustain_periods, "lambda0": lam,
            "period": linear_period(lam) if np.isfinite(lam) else None,
            "plant_error": None if self.plant_error is None else self.plant_error.to_dict(),
            "experiment": {k: v for k, v in Experiment(robot=self.robot).to_dict().items()
                           if k in ("robot", "sea")},  # the robot, for from_dict
            "draws": len(self.draw_errors), "draw_errors": list(self.draw_errors),
            "reach_tolerance": REACH_TOLERANCE, "bound_factor": BOUND_FACTOR, "laws": laws})

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], results: Mapping[str, Sequence[RunResult]]) -> Comparison:
        """Rebuild a comparison from :meth:`to_dict` and every run's record (nominal first, per law).

        The robot comes back from the recorded ``experiment`` (its reference and SEA parameters).
        """
        robot = Experiment.from_mapping(data["experiment"]).load_robot()
        runs = {}
        for name, entry in data["laws"].items():
            measures = (entry["nominal"], *entry.get("draws", ()))
            runs[name] = LawRuns(name, tuple(results[name]), tuple(measures))
        plant_error = None if data["plant_error"] is None else PlantError.from_mapping(data["plant_error"])
        return cls(robot=robot, amplitude=float(data["target_amplitude"]), runs=runs, plant_error=plant_error,
                   draw_errors=tuple(data["draw_errors"]), duration=float(data["duration"]),
                   substeps=int(data["substeps"]), sustain_periods=float(data["sustain_periods"]),
                   nnm={name: entry["nnm_distance"] for name, entry in data["laws"].items()
                        if "nnm_distance" in entry})


def compare_laws(robot: str | SeaRobot, laws: Sequence[str] = ("paper", "threshold"), *,
                 amplitude: float | None = None, plant_error: PlantError | None = None,
                 duration: float | None = None, sustain_periods: float = SUSTAIN_PERIODS,
                 substeps: int | None = None, nnm: bool = False,
                 progress: Callable[[str], None] | None = None) -> Comparison:
    """Run every law to the same target amplitude on the nominal robot and on the plant-error draws.

    Args:
        robot: Bundled name, parameter file, or robot.
        laws: Laws of :func:`~sea_pin.studies.experiment.available_laws` ("passive" has no target).
        amplitude: Target amplitude [rad]; default the robot's default (paper-hw 0.15, ...).
        plant_error: Model error of the draws (systems 1 .. of every batch); ``None``: nominal only.
        duration: Run length [s]; default :data:`DEFAULT_PERIODS` linear periods.
        sustain_periods: Length of the sustain phase [periods].
        substeps: Plant RK4 steps per sample; default the finest :func:`auto_substeps` over the plants.
        nnm: Also measure :func:`nnm_distance` for every law's nominal run.
        progress: Called with each law's name before its batch runs.

    Raises:
        ConfigurationError: Unknown or passive laws, or a run beyond the work or memory limits.
    """
    names = tuple(laws)
    known = available_laws()
    bad = [n for n in names if n not in known or n == "passive"]
    if not names or bad:
        raise ConfigurationError(f"laws {list(names)}: {bad or 'none given'} cannot be compared; choose from "
                                 f"{[k for k in known if k != 'passive']}")
    if len(set(names)) != len(names):
        raise ConfigurationError(f"laws {list(names)} name a law twice")
    base = Experiment(robot=robot)
    nominal = base.load_robot()
    target = base.robot_defaults().amplitude_or() if amplitude is None else float(amplitude)
    if not np.isfinite(target) or target <= 0:
        raise ConfigurationError(f"amplitude={amplitude!r} must be a positive number of radians")
    plants = [nominal] + ([] if plant_error is None else plant_error.robots(nominal))
    shaping = shape_robot(nominal)
    if duration is None:
        duration = DEFAULT_PERIODS * shaping.period
    if substeps is None:
        substeps = int(max(auto_substeps(p) for p in plants))
    schedule = DampingSchedule.excite_sustain_stop(amplitude=target, sustain_periods=sustain_periods)
    w = mode_direction(shaping)
    runs: dict[str, LawRuns] = {}
    nnm_out: dict[str, dict[str, Any]] = {}
    for name in names:
        if progress is not None:
            progress(name)
        exp = Experiment(robot=nominal, law=name, schedule=schedule, seed=Seed(), duration=float(duration),
                         substeps=substeps)
        results = simulate(plants, exp.make_law(), float(duration), models=[nominal] * len(plants),
                           substeps=substeps, keep=True)
        runs[name] = LawRuns(name, tuple(results), tuple(measure(r, nominal, target, w) for r in results))
        if nnm:
            try:
                nnm_out[name] = nnm_distance(results[0], nominal)
            except SeaPinError as exc:
                nnm_out[name] = {"error": describe(exc)}
    errors = tuple(plant_error.draw_errors(nominal.n)) if plant_error is not None else ()
    return Comparison(robot=nominal, amplitude=target, runs=runs, plant_error=plant_error,
                      draw_errors=errors, duration=float(duration), substeps=substeps,
                      sustain_periods=sustain_periods, nnm=nnm_out)
