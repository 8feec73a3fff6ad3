"""The result of one closed-loop run: a typed record, with its time series when kept.

:class:`RunResult` is the same type for a single run (``trajectory`` set) and for a point of
a sweep (``trajectory=None``); :class:`~sea_pin.studies.sweep.SweepResult` is built from them.
``summary`` is what ``summary.json`` holds (JSON-safe: ``None`` where a number is undefined,
never NaN) and :meth:`RunResult.from_summary` reads it back; the files themselves are written
and read by :mod:`sea_pin.io` (results are data: they do no I/O and draw nothing, except the
notebook convenience :meth:`RunResult.plot`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from .._io import json_safe
from .._optional import import_optional
from .._validation import FloatArray
from ..dynamics.energy import EnergyBlock, EnergyReport
from ..dynamics.oscillator import linear_period
from ..errors import ConfigurationError, SeaPinError, describe
from ..laws.base import DesiredTrajectory
from .metrics import LimitCheck, Metrics

#: Run statuses: ran to the end within limits / beyond a limit / never reached its evaluation
#: window / the plant or the generator diverged / the law or the set-up failed.
STATUSES = ("ok", "limit", "incomplete", "diverged", "failed")


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Time series of a run at the controller samples.

    Attributes:
        t: Sample times [s], (T,).
        q, dq, theta, dtheta: Plant state [rad, rad/s], (T, n) each.
        tau_m: Motor torque at each sample (held feedback plus feed-forward at t_k) [Nm], (T, n).
        lambda1: lambda_1(K_eff, M(q(t))) [1/s^2], (T,).
        desired: The law's desired trajectory, if it has one.
    """

    t: FloatArray
    q: FloatArray
    dq: FloatArray
    theta: FloatArray
    dtheta: FloatArray
    tau_m: FloatArray
    lambda1: FloatArray
    desired: DesiredTrajectory | None = None

    def arrays(self) -> dict[str, FloatArray]:
        """The arrays written to ``trajectory.npz``."""
        out = {
            "t": self.t,
            "q": self.q,
            "dq": self.dq,
            "theta": self.theta,
            "dtheta": self.dtheta,
            "tau_m": self.tau_m,
            "lambda1": self.lambda1,
        }
        d = self.desired
        if d is not None:
            names = ("q_d", "dq_d", "ddq_d", "theta_d", "dtheta_d", "ddtheta_d", "tau_d", "xi", "amplitude")
            out.update({k: getattr(d, k) for k in names}, phase_index=d.phase_index.astype(float))
        return out


class _Series:
    """A field of the run's :class:`Trajectory`, read through :class:`RunResult` (e.g. ``result.q``)."""

    def __init__(self, doc: str) -> None:
        self.__doc__ = doc

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, obj: Any, objtype: type | None = None) -> Any:
        if obj is None:
            return self
        return getattr(obj._series(), self.name)


@dataclass(frozen=True, eq=False)
class RunResult:
    """One run of one system.

    Attributes:
        status: One of :data:`STATUSES`.
        reason: Why the status is not "ok" ("" otherwise).
        robot: Robot name.
        law: Name of the law.
        stiffness: Plant spring stiffness [Nm/rad], (n,).
        lambda0: One-mode eigenvalue [1/s^2] (NaN if shaping failed).
        motor_loop_margin: sqrt(K_P/B) / sqrt(lambda_max) per joint (SPEC §5).
        metrics: The SPEC §7 numbers over the evaluation window, or ``None``.
        limits: The SPEC §6 limit checks (empty when the run failed before it started).
        phases: (name, start, end) of the law's phases [s].
        max_amplitude: Largest desired amplitude of the run [rad], or ``None``.
        sustain_amplitude: Largest desired amplitude in the evaluation window [rad], or ``None``.
        final_state: Plant state at the last sample, (4n,) (empty if it never ran).
        energy_initial, energy_final: Total energy (SPEC §1) at the first and last sample [J].
        info: Law- and run-specific numbers for the summary (JSON-safe).
        parameters: Everything the run used (robot, SEA parameters, law, integrator), when known.
        energy: Motor energy over the window, elastic and rigid (SPEC §10), or ``None``.
        trajectory: The time series, for runs that keep them.
        error: The exception behind a "diverged" or "failed" status.
    """

    status: str
    reason: str
    robot: str
    law: str
    stiffness: FloatArray
    lambda0: float
    motor_loop_margin: FloatArray
    metrics: Metrics | None
    limits: tuple[LimitCheck, ...]
    phases: tuple[tuple[str, float, float], ...]
    max_amplitude: float | None
    sustain_amplitude: float | None
    final_state: FloatArray
    energy_initial: float | None = None
    energy_final: float | None = None
    info: dict[str, Any] = field(default_factory=dict)
    parameters: dict[str, Any] = field(default_factory=dict)
    energy: EnergyReport | None = None
    trajectory: Trajectory | None = None
    error: SeaPinError | None = field(default=None, repr=False)

    # ------------------------------------------------------------------ conveniences
    @property
    def ok(self) -> bool:
        """Whether the run ran to its evaluation window ("ok" or "limit")."""
        return self.status in ("ok", "limit")

    @property
    def alpha(self) -> float | None:
        """Motion embodiment (eq. 24)."""
        return None if self.metrics is None else self.metrics.alpha

    @property
    def beta(self) -> float | None:
        """Stiffness embodiment (eq. 23)."""
        return None if self.metrics is None else self.metrics.beta

    def _series(self) -> Trajectory:
        if self.trajectory is None:
            raise AttributeError("this result keeps no time series (a sweep point); rerun it as a single run")
        return self.trajectory

    t = _Series("Sample times [s], (T,).")
    q = _Series("Link positions [rad], (T, n).")
    dq = _Series("Link velocities [rad/s], (T, n).")
    theta = _Series("Motor positions [rad], (T, n).")
    dtheta = _Series("Motor velocities [rad/s], (T, n).")
    tau_m = _Series("Motor torques [Nm], (T, n).")
    lambda1 = _Series("lambda_1(K_eff, M(q(t))) [1/s^2], (T,).")
    desired = _Series("The law's desired trajectory (``None`` for laws without one).")

    def without_trajectory(self) -> RunResult:
        """The same record without its time series (what a sweep keeps)."""
        return replace(self, trajectory=None)

    def _duration(self) -> float | None:
        """Length of the run [s]: its last sample, else the end of its last phase (``None`` if unknown)."""
        if self.trajectory is not None and len(self.trajectory.t):
            return float(self.trajectory.t[-1])
        return max((float(end) for _, _, end in self.phases), default=None)

    # ------------------------------------------------------------------ notebooks
    def plot(self, kind: str = "overview") -> Any:
        """A matplotlib Figure of the time series (built without pyplot: the backend is left alone).

        Args:
            kind: "overview" (any law: positions, velocities, spring deflection, motor
                torque; :func:`~sea_pin.views.plotting.run_panels`), "simulation" (Fig. 6:
                links vs motors, xi, lambda_1; :func:`~sea_pin.views.plotting.simulation_panels`)
                or "hardware" (Fig. 7: desired vs simulated and the tracking errors;
                :func:`~sea_pin.views.plotting.hardware_panels`); the last two need a law
                with a desired trajectory.

        Raises:
            ConfigurationError: An unknown ``kind``, or one that needs a desired trajectory.
            AttributeError: The result keeps no time series (a sweep point).
        """
        from ..views import plotting

        panels = {
            "overview": plotting.run_panels,
            "simulation": plotting.simulation_panels,
            "hardware": plotting.hardware_panels,
        }
        if kind not in panels:
            raise ConfigurationError(f"kind={kind!r}: expected one of {list(panels)}")
        self._series()
        return panels[kind](self)

    def to_dataframe(self) -> Any:
        """The time series as a pandas DataFrame indexed by time ``t`` [s] (extra ``sea_pin[pandas]``).

        Columns, joint numbers from 1 as in the paper: ``q_i``, ``dq_i``, ``theta_i``,
        ``dtheta_i`` [rad, rad/s], ``tau_m_i`` [Nm], ``lambda1`` [1/s^2] and ``phase`` (the
        name of the law's phase at t); for laws with a desired trajectory also ``q_d_i``,
        ``dq_d_i``, ``theta_d_i``, ``dtheta_d_i`` [rad, rad/s], ``tau_d_i`` [Nm], ``xi_i`` [-]
        and ``amplitude`` [rad].

        Raises:
            MissingDependencyError: pandas is not installed.
            AttributeError: The result keeps no time series (a sweep point).
        """
        pd = import_optional("pandas", "pandas", feature="RunResult.to_dataframe()")
        tr = self._series()
        columns: dict[str, FloatArray] = {}

        def joints(name: str, x: FloatArray) -> None:
            for i in range(x.shape[1]):
                columns[f"{name}_{i + 1}"] = x[:, i]

        for name in ("q", "dq", "theta", "dtheta", "tau_m"):
            joints(name, getattr(tr, name))
        if len(tr.lambda1) == len(tr.t):
            columns["lambda1"] = tr.lambda1
        d = tr.desired
        if d is not None:
            for name in ("q_d", "dq_d", "theta_d", "dtheta_d", "tau_d", "xi"):
                joints(name, getattr(d, name))
            columns["amplitude"] = d.amplitude
        frame = pd.DataFrame(columns, index=pd.Index(tr.t, name="t"))
        if self.phases:
            starts = np.array([start for _, start, _ in self.phases])
            names = np.array([name for name, _, _ in self.phases], dtype=object)
            frame["phase"] = names[np.clip(np.searchsorted(starts, tr.t, side="right") - 1, 0, None)]
        return frame

    # ------------------------------------------------------------------ summary
    @property
    def summary(self) -> dict[str, Any]:
        """What ``summary.json`` holds (JSON-safe; ``None`` for undefined numbers)."""
        m = self.metrics
        metrics: dict[str, Any] = m.to_dict() if m is not None else {f.name: None for f in fields(Metrics)}
        limits: dict[str, Any] = {c.name: c.to_dict() for c in self.limits}
        limits["exceeded"] = [c.name for c in self.limits if c.exceeded]
        lam = self.lambda0
        margin = [float(x) for x in self.motor_loop_margin]
        return json_safe(
            {
                "robot": self.robot,
                "law": self.law,
                "status": self.status,
                "reason": self.reason,
                "lambda0": lam,
                "f0_hz": np.sqrt(lam) / (2 * np.pi) if np.isfinite(lam) else None,
                "period": linear_period(lam) if np.isfinite(lam) else None,
                **metrics,
                "motor_loop_margin": min(margin) if margin else None,
                "motor_loop_margin_per_joint": margin,
                "limits": limits,
                "phases": [list(p) for p in self.phases],
                "max_amplitude": self.max_amplitude,
                "sustain_amplitude": self.sustain_amplitude,
                "energy_initial": self.energy_initial,
                "energy_final": self.energy_final,
                "stiffness": [float(x) for x in self.stiffness],
                "energy": None if self.energy is None else self.energy.to_dict(),
                **self.info,
                **({"parameters": self.parameters} if self.parameters else {}),
            }
        )

    def record(self) -> dict[str, Any]:
        """The summary plus the final plant state (one line of ``points.jsonl``; :meth:`from_summary`)."""
        return json_safe({**self.summary, "final_state": self.final_state})

    def __repr__(self) -> str:
        def num(x: float | None) -> str:
            return "None" if x is None else f"{x:.4g}"

        series = "" if self.trajectory is None else f", {len(self.trajectory.t)} samples"
        length = self._duration()
        duration = "" if length is None else f", duration={length:.4g} s"
        return (
            f"RunResult(robot={self.robot!r}, law={self.law!r}{duration}, status={self.status!r}, "
            f"alpha={num(self.alpha)}, beta={num(self.beta)}{series})"
        )

    @classmethod
    def of_error(cls, status: str, error: SeaPinError, **common: Any) -> RunResult:
        """The record of a run that an error stopped ("diverged" or "failed"): no metrics.

        Args:
            status: The status to record.
            error: What stopped the run (its text becomes the ``reason``).
            common: ``robot``, ``law``, ``stiffness``, ``lambda0`` and ``motor_loop_margin``.
        """
        return cls(status=status, reason=describe(error), metrics=None, limits=(),
                   phases=(), max_amplitude=None, sustain_amplitude=None, final_state=np.array([]),
                   error=error, **common)

    @classmethod
    def from_summary(cls, s: dict[str, Any], trajectory: Trajectory | None = None) -> RunResult:
        """Rebuild a result from its :attr:`summary` (plus ``final_state`` if recorded).

        The numbers round-trip exactly through JSON; the error object of a failed run does not
        (its text is the ``reason``).
        """
        metrics = None
        if s.get("window") is not None:
            values = {f.name: s[f.name] for f in fields(Metrics) if f.name != "window"}
            metrics = Metrics(**values, window=(float(s["window"][0]), float(s["window"][1])))
        limits = tuple(
            LimitCheck(
                name,
                tuple(v["min"]) if "min" in v else None,
                tuple(v["max"]),
                tuple(tuple(x) if isinstance(x, list) else x for x in v["limit"]),
                v["first_time"],
                tuple(v["joints"]),
            )
            for name, v in s.get("limits", {}).items()
            if name != "exceeded"
        )
        info = {k: v for k, v in s.items() if k not in SUMMARY_FIELDS}
        e = s.get("energy")
        energy = (
            None
            if e is None
            else EnergyReport(
                EnergyBlock(**e["elastic"]),
                EnergyBlock(**e["rigid"]),
                e["cycles"],
                e["net_work"],
                e["damping_loss"],
            )
        )
        return cls(
            status=s["status"],
            reason=s.get("reason", ""),
            robot=s["robot"],
            law=s.get("law", ""),
            stiffness=np.array(s.get("stiffness", []), float),
            lambda0=float("nan") if s.get("lambda0") is None else float(s["lambda0"]),
            motor_loop_margin=np.array(s.get("motor_loop_margin_per_joint", []), float),
            metrics=metrics,
            limits=limits,
            phases=tuple((str(p[0]), float(p[1]), float(p[2])) for p in s.get("phases", [])),
            max_amplitude=s.get("max_amplitude"),
            sustain_amplitude=s.get("sustain_amplitude"),
            final_state=np.array(s.get("final_state", []), float),
            energy_initial=s.get("energy_initial"),
            energy_final=s.get("energy_final"),
            info=info,
            parameters=s.get("parameters", {}),
            energy=energy,
            trajectory=trajectory,
        )


#: Summary keys that are fields of :class:`RunResult` or its metrics (the rest come back as ``info``).
SUMMARY_FIELDS = frozenset({f.name for f in fields(Metrics)}) | {
    "robot",
    "law",
    "status",
    "reason",
    "lambda0",
    "f0_hz",
    "period",
    "motor_loop_margin",
    "motor_loop_margin_per_joint",
    "limits",
    "phases",
    "max_amplitude",
    "sustain_amplitude",
    "energy_initial",
    "energy_final",
    "stiffness",
    "parameters",
    "final_state",
    "energy",
}

