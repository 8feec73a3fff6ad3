"""The controller interface: what a closed-loop law gives the engine and what it gets.

The engine (:func:`sea_pin.engine.simulate`) integrates the plant of a batch of nb systems
(eq. 13-15) and, at every controller sample t_k = k dt, hands the law the sampled state; the
law returns the motor torque to hold until the next sample, optionally plus a feed-forward
that varies within the sample (its values at the integrator's stage times). A law also
carries its own state and events (phase switches, triggers, failures) and may tell the
engine what to measure against (a reference motion, the evaluation window, lambda0).

Arrays have a leading batch axis (nb, one row per system) and joints last (n).

The contract is :class:`Controller`, an abstract base class that lists every hook the engine
calls, in the order of a run: :meth:`~Controller.start` (bind to the batch, initial states),
then per time chunk :meth:`~Controller.prepare`, :meth:`~Controller.control` at every sample,
:meth:`~Controller.reference`, :meth:`~Controller.evaluation_windows` and
:meth:`~Controller.failed`; at the end, per system, :meth:`~Controller.phases`,
:meth:`~Controller.info`, :meth:`~Controller.cycle_period`, :meth:`~Controller.unfinished` and
:meth:`~Controller.desired_trajectory`; and :meth:`~Controller.state_dict` /
:meth:`~Controller.load_state_dict` for checkpoints. The engine reads nothing else of a law.
The types both sides see are defined here too: :class:`Systems` (the batch, with the
:class:`RigidBodyBackend` a law computes Pinocchio terms through), :class:`PlantState`,
:class:`Command`, :class:`Reference` and :class:`DesiredTrajectory`.

A new law subclasses :class:`Controller` and implements :meth:`Controller.control`; everything
else has a default (start at rest at q*, theta*; evaluate the whole run; no reference)::

    class HoldRest(Controller):
        def control(self, k, t, state):
            return self.systems.kp * (self.systems.theta_star - state.theta) - self.systems.kd * state.dtheta
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, NamedTuple, Protocol

import numpy as np

from .._validation import FloatArray
from ..dynamics.model import SeaRobot
from ..dynamics.schedule import DampingSchedule
from ..dynamics.shaping import Shaping, shape_robot
from ..errors import SeaPinError


class LawSettings(Protocol):
    """What a law module's ``from_experiment(settings)`` reads of the experiment that names it.

    :class:`sea_pin.studies.experiment.Experiment` provides it; the laws see only this
    protocol (the experiment lives in a higher layer).
    """

    @property
    def law_options(self) -> Mapping[str, Any]:
        """The law's own options (the experiment file's ``[law_options]`` table)."""

    @property
    def mode(self) -> int:
        """The intrinsic mode that sets lambda0 (0 = the first)."""

    @property
    def feedforward(self) -> str:
        """How the controller applies its feed-forward (:data:`sea_pin.laws.pd.FEEDFORWARD_MODES`)."""

    def resolved_schedule(self) -> DampingSchedule:
        """The damping schedule (the robot's default when the experiment gives none)."""


class PlantState(NamedTuple):
    """The plant state sampled at t_k; each field (nb, n) [rad, rad/s]."""

    q: FloatArray
    dq: FloatArray
    theta: FloatArray
    dtheta: FloatArray


class Command(NamedTuple):
    """A law's output for one sample."""

    #: Torque held over the sample period [Nm], (nb, n).
    held: FloatArray
    #: Feed-forward added at the plant's RK4 stage times t_k + j dt / (2 m), j = 0 .. 2m
    #: (m = substeps), shape (nb, 2m + 1, n); ``None`` = nothing added.
    stages: FloatArray | None = None


class Reference(NamedTuple):
    """What the measured motion is compared with, at the samples of a chunk; (C, nb, n) each."""

    #: Desired link positions q_d [rad] (tracking error, and K_d = lambda0 M(q_d) of beta).
    q: FloatArray
    #: Desired motor positions theta_d [rad] (tracking error), or ``None``.
    theta: FloatArray | None = None
    #: Desired oscillation amplitude [rad], (C, nb), or ``None``.
    amplitude: FloatArray | None = None


class RigidBodyBackend(Protocol):
    """The Pinocchio terms a law may evaluate for its (nominal) models, batched over the systems.

    :class:`sea_pin.engine.backend.Backend` implements it (with one ``rneaInParallel`` call per
    distinct model); arrays have the joints last and any leading shape.
    """

    def rnea(
        self, q: FloatArray, v: FloatArray, a: FloatArray, systems: np.ndarray | None = None
    ) -> FloatArray:
        """Inverse dynamics M(q) a + c(q, v) + g(q) [Nm], shape of ``q``.

        ``systems`` gives the system of each row of the axis before the joints when the
        models differ (default: that axis is the system axis, length nb).
        """

    def mass(self, q: FloatArray, systems: np.ndarray | None = None) -> FloatArray:
        """Mass matrices M(q) [kg m^2], shape ``q.shape + (n,)`` (``systems`` as :meth:`rnea`)."""


@dataclass(frozen=True)
class DesiredTrajectory:
    """Desired link and motor signals on the controller's sample grid (T samples), one system.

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


class _Stacked:
    """A per-joint SEA parameter of every nominal model, stacked (nb, n); computed once."""

    def __init__(self, parameter: str, doc: str) -> None:
        self.parameter, self.__doc__ = parameter, doc

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, obj: Any, objtype: type | None = None) -> Any:
        if obj is None:
            return self
        value = np.stack([np.asarray(getattr(r.params, self.parameter), float) for r in obj.models])
        obj.__dict__[self.name] = value  # cached like functools.cached_property
        return value


@dataclass(frozen=True, eq=False)
class Systems:
    """The batch a law controls: the plant's robots and the models the law may use.

    Attributes:
        robots: The plant of each system (its true SEA parameters and rigid-body model).
        models: The robot each system's law believes in (nominal); default ``robots``.
        shapings: Eigenmode shaping of each ``models`` robot at q* (lambda0, K_eff, modes), or
            ``None`` where it failed (then ``setup_errors`` says why).
        dt: Controller sample period [s].
        substeps: Plant RK4 steps per sample.
        steps: Samples after the first (the run has steps + 1 samples).
        backend: Pinocchio calls for the law's (nominal) models (:class:`RigidBodyBackend`).
        setup_errors: Systems that cannot run, with the reason.
        keep: Whether the run keeps its time series (laws then record theirs too).
    """

    robots: tuple[SeaRobot, ...]
    models: tuple[SeaRobot, ...]
    shapings: tuple[Shaping | None, ...]
    dt: float
    substeps: int
    steps: int
    backend: RigidBodyBackend
    setup_errors: dict[int, SeaPinError]
    keep: bool = False

    @property
    def nb(self) -> int:
        """Number of systems nb."""
        return len(self.robots)

    @property
    def n(self) -> int:
        """Joints per system."""
        return self.robots[0].n

    @property
    def t_end(self) -> float:
        """Time of the last sample [s]."""
        return self.steps * self.dt

    K = _Stacked("stiffness", "Nominal spring stiffness [Nm/rad], (nb, n).")
    D = _Stacked("damping", "Nominal spring damping [Nms/rad], (nb, n).")
    B = _Stacked("motor_inertia", "Nominal motor inertia [kg m^2], (nb, n).")
    kp = _Stacked("kp", "Motor PD stiffness K_P [Nm/rad], (nb, n).")
    kd = _Stacked("kd", "Motor PD damping K_D [Nms/rad], (nb, n).")
    q_star = _Stacked("q_star", "Rest configurations q* [rad], (nb, n).")

    @cached_property
    def theta_star(self) -> FloatArray:
        """Motor positions holding q* against gravity (nominal model) [rad], (nb, n)."""
        return np.stack([r.theta_star() for r in self.models])

    @cached_property
    def holding_torque(self) -> FloatArray:
        """Static motor torque g(q*) = K (theta* - q*) [Nm], (nb, n)."""
        return np.stack([r.gravity(r.q_star) for r in self.models])

    @cached_property
    def lambda0(self) -> FloatArray:
        """One-mode eigenvalue of each system [1/s^2] (NaN where shaping failed), (nb,)."""
        return np.array([np.nan if s is None else s.lambda0 for s in self.shapings])

    @staticmethod
    def shape(
        models: Sequence[SeaRobot], mode: int = 0, lambda0: float | None = None
    ) -> tuple[tuple[Shaping | None, ...], dict[int, SeaPinError]]:
        """Shape every model at q*; failures become per-system set-up errors."""
        out: list[Shaping | None] = []
        errors: dict[int, SeaPinError] = {}
        for b, robot in enumerate(models):
            try:
                out.append(shape_robot(robot, mode=mode, lambda0=lambda0))
            except SeaPinError as exc:
                out.append(None)
                errors[b] = exc
        return tuple(out), errors


class Controller(ABC):
    """Base class of closed-loop laws: every hook the engine calls (see the module docstring).

    Subclasses implement :meth:`control` and may override any other hook. After :meth:`start`,
    ``self.systems`` is the batch. The defaults keep the evaluation window of every system in
    ``self.window`` ((nb, 2) [s], NaN until known) and the systems the law gave up on in
    ``self.failures`` (index -> error); laws may write both, but the engine reads them only
    through :meth:`evaluation_windows` and :meth:`failed`.
    """

    #: Short name recorded in results.
    name = "controller"

    systems: Systems
    window: FloatArray
    failures: dict[int, SeaPinError]

    def start(self, systems: Systems) -> FloatArray:
        """Bind to a batch and return the plant's initial states x0 (nb, 4n).

        The default starts every system at rest at (q*, 0, theta*, 0) and evaluates the whole
        run. Overrides call ``super().start(systems)`` first.
        """
        self.systems = systems
        self.failures = dict(systems.setup_errors)
        self.window = np.tile([0.0, systems.t_end], (systems.nb, 1))
        zero = np.zeros((systems.nb, systems.n))
        return np.concatenate((systems.q_star, zero, systems.theta_star, zero), axis=1)

    def prepare(self, k0: int, k1: int) -> None:
        """Called before samples k0 .. k1 - 1 are controlled (one time chunk); default nothing."""
        return None

    @abstractmethod
    def control(self, k: int, t: float, state: PlantState) -> FloatArray | Command:
        """Motor torque for sample k at time t [s] from the sampled state.

        Returns:
            The torque to hold [Nm], (nb, n), or a :class:`Command` with a stage feed-forward.
        """

    def reference(self, k0: int, k1: int) -> Reference | None:
        """The reference motion at samples k0 .. k1 - 1, or ``None`` (default)."""
        return None

    def evaluation_windows(self) -> FloatArray:
        """The evaluation window (t1, t2) [s] of every system as known so far, (nb, 2), NaN where not yet.

        Called after every chunk (the metrics integrate over it) and at the end. The default
        returns a copy of ``self.window``.
        """
        return np.array(self.window, dtype=float)

    def failed(self) -> dict[int, SeaPinError]:
        """The systems the law gave up on so far, with the reason (the engine records the error).

        The default returns a copy of ``self.failures``.
        """
        return dict(self.failures)

    def phases(self, b: int) -> list[tuple[str, float, float]]:
        """(name, start, end) of the phases system b went through; default one "run" phase."""
        return [("run", 0.0, self.systems.t_end)]

    def info(self, b: int) -> dict[str, Any]:
        """What the law measured or chose for system b, for the run's summary (JSON-safe); default none."""
        return {}

    def cycle_period(self, b: int) -> float | None:
        """Period of the oscillation system b sustains in its window [s], or ``None`` (default).

        The energy report divides the window's work by it (``*_per_cycle``); ``None`` means the
        linear period 2 pi / sqrt(lambda0), which is the paper's generator's own.
        """
        return None

    def unfinished(self, b: int) -> str:
        """Why system b never got a complete evaluation window (its run's ``reason``)."""
        return "the run ended before its evaluation window"

    def desired_trajectory(self, b: int) -> DesiredTrajectory | None:
        """System b's desired trajectory over the whole run (runs that keep time series), or ``None``."""
        return None

    def state_dict(self) -> dict[str, Any]:
        """Everything of the law that evolves during a run (for checkpoints).

        The default returns the instance attributes other than ``systems``, which works for
        laws whose state is plain data (numbers, arrays, lists, dicts).
        """
        return {k: v for k, v in vars(self).items() if k != "systems"}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` after :meth:`start` on the same batch."""
        vars(self).update(state)
