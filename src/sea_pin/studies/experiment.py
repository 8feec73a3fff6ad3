"""Experiments: one run described as data (a TOML file), and running it on the engine.

An experiment file::

    robot = "paper-sim"          # bundled name, or a parameter .toml / .urdf path
                                 # (relative paths are relative to this file)
    law = "paper"                # "paper" (default), "passive", or another law of
                                 # available_laws(): "threshold", "nnm", ...
    duration = 10.0              # [s]
    substeps = 4                 # RK4 plant steps per controller sample (omit: automatic)

    [sea]                        # optional overrides of the robot's SEA parameters
    stiffness = [400.0, 400.0]

    [seed]
    epsilon = 1e-3               # [rad/s]
    direction = [1.0, 1.0]       # or "mode1", "mode2", ...

    [schedule]
    transition = "quarter-period"    # or seconds, or "step"
    [[schedule.phase]]
    name = "excite"
    xi = -0.297
    until_amplitude = 0.5
    ...

``Experiment.from_toml(path)`` reads it; :func:`run_experiment` runs it and returns a
:class:`~sea_pin.engine.results.RunResult` whose ``summary`` records everything the run used,
so the written experiment file alone reproduces the run.
"""

from __future__ import annotations

import contextlib
import dataclasses
import difflib
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._io import atomic_write_text
from .._validation import as_scalar, as_vector, reject_unknown
from ..dynamics.model import RobotDefaults, SeaRobot, parse_direction
from ..dynamics.robots import BUNDLED_ROBOTS, load_robot, read_toml, robot_defaults
from ..dynamics.schedule import DampingSchedule
from ..engine.loop import auto_substeps, simulate
from ..engine.results import RunResult
from ..errors import ConfigurationError
from ..laws.base import Controller
from ..laws.generator import Seed
from ..laws.paper import PaperLaw
from ..laws.passive import Passive
from ..laws.pd import FEEDFORWARD_MODES
from .plant_error import PlantError

#: SEA parameters an experiment may override.
OVERRIDABLE = (
    "stiffness",
    "damping",
    "motor_inertia",
    "kp",
    "kd",
    "rate_hz",
    "q_star",
    "deflection_limit",
    "torque_limit",
)

#: ``[sea]`` limits that may be ``inf`` (unlimited); ``null`` entries (JSON's inf) mean the same.
UNLIMITED_AS_NULL = ("deflection_limit", "torque_limit")

#: Keys every controlled run's ``summary.json`` carries (the CLI contract), besides
#: ``parameters``, ``limits``, ``phases`` and ``status``.
SUMMARY_KEYS = (
    "lambda0",
    "f0_hz",
    "alpha",
    "beta",
    "eigenvalue_variation",
    "max_link_tracking_error",
    "max_motor_tracking_error",
    "motor_energy",
    "motor_loop_margin",
)

def available_laws() -> tuple[str, ...]:
    """Laws an experiment may name: "paper", "passive" and the laws of :mod:`sea_pin.laws`.

    A law is a module of :mod:`sea_pin.laws` with a ``from_experiment(experiment)`` function
    (e.g. "nnm", "threshold").
    """
    import importlib
    import pkgutil

    from .. import laws

    names = ["paper", "passive"]
    for info in pkgutil.iter_modules(laws.__path__):
        if info.name in names or info.name.startswith("_"):
            continue
        if hasattr(importlib.import_module(f"{laws.__name__}.{info.name}"), "from_experiment"):
            names.append(info.name)
    return tuple(names)

#: Keys of an experiment file.
EXPERIMENT_KEYS = ("robot", "law", "sea", "schedule", "seed", "duration", "substeps", "mode", "lambda0",
                   "passive", "initial_q", "initial_theta", "feedforward", "law_options", "plant_error")


@dataclass(frozen=True)
class Experiment:
    """Everything that defines one run; ``Experiment.from_toml(path)`` reproduces a run exactly.

    Attributes:
        robot: Bundled name, a parameter/URDF file path, or a :class:`SeaRobot` itself.
        law: "paper" (the paper's generator, filter and PD), "passive" (the plant alone), or
            another law of :func:`available_laws`.
        law_options: Options of that law (the experiment file's ``[law_options]`` table).
        sea: Overrides of SEA parameters (keys of :data:`OVERRIDABLE`).
        schedule: Damping schedule (``None`` = the default excite-sustain-stop).
        seed: Initial velocity seed; ``None`` = along (1, ..., 1) for the paper's robots
            (the links then coincide, SPEC §9) and along the first intrinsic mode otherwise.
        duration: Run length [s].
        substeps: RK4 plant steps per controller sample; ``None`` = :func:`auto_substeps`.
        mode: Intrinsic mode that sets lambda0.
        lambda0: Explicit lambda0 [1/s^2] (overrides ``mode``).
        passive: Shorthand for ``law = "passive"``.
        initial_q: Passive runs: initial link positions (default q*).
        initial_theta: Passive runs: initial motor positions (default 0, or theta* with gravity).
        feedforward: How the controller applies its feed-forward: "continuous", "average",
            "sample" (see :func:`~sea_pin.laws.pd.stage_feedforward`) or "quartic"
            (:func:`~sea_pin.laws.pd.quartic_feedforward`).
        plant_error: Relative errors of the plant against the robot the law uses (the file's
            ``[plant_error]`` table, :mod:`sea_pin.studies.plant_error`); ``None`` = none.
    """

    robot: str | SeaRobot = "paper-sim"
    sea: dict[str, Any] = field(default_factory=dict)
    schedule: DampingSchedule | None = None
    seed: Seed | None = None
    duration: float = 10.0
    substeps: int | None = None
    mode: int = 0
    lambda0: float | None = None
    passive: bool = False
    initial_q: tuple[float, ...] | None = None
    initial_theta: tuple[float, ...] | None = None
    feedforward: str = "continuous"
    law: str = "paper"
    law_options: dict[str, Any] = field(default_factory=dict)
    plant_error: PlantError | None = None

    def __post_init__(self) -> None:
        for key in ("sea", "law_options"):
            if not isinstance(getattr(self, key), Mapping):
                raise ConfigurationError(f"{key}={getattr(self, key)!r}: expected a table of overrides")
        reject_unknown(self.sea, OVERRIDABLE, "[sea] overrides", error=ConfigurationError)
        if not isinstance(self.robot, str | SeaRobot | Path):
            raise ConfigurationError(
                f"robot={self.robot!r}: expected a bundled name, a file path or a SeaRobot")
        if isinstance(self.robot, Path):
            object.__setattr__(self, "robot", str(self.robot))
        object.__setattr__(self, "duration", as_scalar(self.duration, "duration [s]", positive=True,
                                                       error=ConfigurationError))
        if self.substeps is not None:
            object.__setattr__(self, "substeps", as_scalar(self.substeps, "substeps", positive=True,
                                                           integer=True, error=ConfigurationError))
        object.__setattr__(self, "mode", as_scalar(self.mode, "mode (0 = the first intrinsic mode)",
                                                   integer=True, error=ConfigurationError))
        if self.mode < 0:
            raise ConfigurationError(f"mode={self.mode}: expected 0 (the first intrinsic mode), 1, ...")
        if self.lambda0 is not None:
            object.__setattr__(self, "lambda0", as_scalar(self.lambda0, "lambda0 [1/s^2]", positive=True,
                                                          error=ConfigurationError))
        if not isinstance(self.passive, bool):
            raise ConfigurationError(f"passive={self.passive!r}: expected true or false")
        for key in ("feedforward", "law"):
            if not isinstance(getattr(self, key), str):
                raise ConfigurationError(f"{key}={getattr(self, key)!r}: expected a name (a string)")
        if self.feedforward not in FEEDFORWARD_MODES:
            raise ConfigurationError(
                f"feedforward={self.feedforward!r}: expected one of {list(FEEDFORWARD_MODES)}"
            )
        if self.law not in ("paper", "passive"):
            laws = available_laws()
            if self.law not in laws:
                close = difflib.get_close_matches(str(self.law), laws, n=1)
                hint = f" (did you mean '{close[0]}'?)" if close else ""
                raise ConfigurationError(f"law={self.law!r}{hint}: expected one of {list(laws)}")
        if self.law_options and self.law in ("paper", "passive"):
            raise ConfigurationError(
                f"law_options {sorted(self.law_options)} are not used by the {self.law} law")
        if self.passive and self.law != "passive":
            object.__setattr__(self, "law", "passive")
        object.__setattr__(self, "passive", self.law == "passive")
        if self.plant_error is not None and not isinstance(self.plant_error, PlantError):
            raise ConfigurationError(f"plant_error={self.plant_error!r}: expected a PlantError (or, in a "
                                     "file, a [plant_error] table)")
        if (self.initial_q is not None or self.initial_theta is not None) and not self.passive:
            raise ConfigurationError(
                "initial_q / initial_theta only apply to passive runs; set law = \"passive\"")

    # ------------------------------------------------------------------ files
    @classmethod
    def from_toml(cls, path: str | Path) -> Experiment:
        """Read an experiment file; a relative robot path is relative to the file's folder."""
        path = Path(path)
        return cls.from_mapping(read_toml(path, "experiment file"), base=path.resolve().parent)

    @classmethod
    def from_mapping(cls, data: dict[str, Any], base: Path | None = None) -> Experiment:
        """Build from a parsed experiment file (``base``: folder that relative robot paths start from)."""
        data = dict(data)
        reject_unknown(data, EXPERIMENT_KEYS, "experiment file", error=ConfigurationError)
        robot = data.get("robot")
        if isinstance(robot, str) and robot not in BUNDLED_ROBOTS and base is not None:
            if not Path(robot).is_absolute():
                data["robot"] = str((base / robot).resolve())
        if isinstance(data.get("sea"), dict):
            # summary.json writes an unlimited deflection or torque (inf) as null
            data["sea"] = {k: [np.inf if x is None else x for x in v] if k in UNLIMITED_AS_NULL and
                           isinstance(v, list) else v for k, v in data["sea"].items()}
        if "schedule" in data:
            data["schedule"] = DampingSchedule.from_mapping(data["schedule"])
        if "seed" in data:
            data["seed"] = _seed(data["seed"])
        for key in ("initial_q", "initial_theta"):
            value = data.get(key)
            if value is not None:
                if not isinstance(value, list | tuple):
                    raise ConfigurationError(
                        f"{key}={value!r}: expected a list of angles [rad], one per joint")
                data[key] = tuple(as_scalar(x, f"{key} [rad]", error=ConfigurationError) for x in value)
        if "plant_error" in data:
            data["plant_error"] = PlantError.from_mapping(data["plant_error"])
        return cls(**data)

    def robot_reference(self) -> str:
        """How the robot is recorded: a bundled name, an absolute file path, or the robot's own source."""
        if isinstance(self.robot, SeaRobot):
            return self.robot.name if self.robot.name in BUNDLED_ROBOTS else str(
                getattr(self.robot, "source", None) or self.robot.urdf_path or self.robot.name)
        if self.robot in BUNDLED_ROBOTS:
            return self.robot
        return str(Path(self.robot).resolve())

    def to_dict(self) -> dict[str, Any]:
        """Plain representation (what ``summary.json`` records and ``to_toml`` writes).

        An experiment on a :class:`SeaRobot` object is written as :meth:`recorded`: the robot's
        reference and its SEA parameters, so that the file describes the robot that runs.
        """
        if isinstance(self.robot, SeaRobot):
            return self.recorded().to_dict()
        out: dict[str, Any] = {
            "robot": self.robot_reference(),
            "law": self.law,
            "duration": self.duration,
            **({"substeps": self.substeps} if self.substeps is not None else {}),
            "mode": self.mode,
            "feedforward": self.feedforward,
            "seed": self.resolved_seed().to_dict(),
            "sea": {k: _plain_sea(k, v) for k, v in self.sea.items()},
        }
        if isinstance(out["seed"]["direction"], int):
            out["seed"]["direction"] = f"mode{out['seed']['direction'] + 1}"
        if self.schedule is not None:
            out["schedule"] = self.schedule.to_dict()
        if self.lambda0 is not None:
            out["lambda0"] = self.lambda0
        for key in ("initial_q", "initial_theta"):
            if getattr(self, key) is not None:
                out[key] = list(getattr(self, key))
        if self.law_options:
            out["law_options"] = dict(self.law_options)
        if self.plant_error is not None:
            out["plant_error"] = self.plant_error.to_dict()
        return out

    def to_toml(self, path: str | Path) -> None:
        """Write an experiment file that reproduces this experiment, atomically.

        A robot file is written relative to the experiment file (:meth:`from_toml` reads it
        so), or absolute when the two are on different drives.
        """
        import tomli_w

        path = Path(path)
        data = self.to_dict()
        robot = data["robot"]
        if robot not in BUNDLED_ROBOTS and Path(robot).is_absolute():
            with contextlib.suppress(ValueError):  # no relative path across Windows drives
                data["robot"] = os.path.relpath(robot, path.resolve().parent)
        atomic_write_text(path, tomli_w.dumps(data))

    def recorded(self, robot: SeaRobot | None = None, substeps: int | None = None) -> Experiment:
        """This experiment as it runs on ``robot``, complete enough to replay it anywhere.

        The robot becomes its reference (:meth:`robot_reference`: a bundled name or an absolute
        path), ``sea`` every SEA parameter of :data:`OVERRIDABLE` of the robot that runs (``kd``
        as "critical" when it is; an unlimited deflection or torque is ``inf``, which JSON
        writes as ``null`` and :meth:`from_mapping` reads back), and the schedule, seed and
        substeps their resolved values.

        Args:
            robot: The robot that runs (default :meth:`load_robot`).
            substeps: The plant's RK4 substeps per sample (default this experiment's).
        """
        robot = self.load_robot() if robot is None else robot
        p = robot.params
        sea: dict[str, Any] = {}
        for key in OVERRIDABLE:
            value = getattr(p, key)
            if key == "rate_hz":
                sea[key] = float(value)
            elif key == "kd" and p.kd_is_critical:
                sea[key] = "critical"
            else:
                sea[key] = np.asarray(value, float).tolist()
        return dataclasses.replace(
            self, robot=self.robot_reference(), sea=sea, seed=self.resolved_seed(),
            schedule=None if self.passive else self.resolved_schedule(),
            substeps=self.substeps if substeps is None else substeps)

    def replace(self, **changes: Any) -> Experiment:
        """Copy with fields changed; ``sea`` entries are merged into the existing overrides."""
        if "sea" in changes:
            changes["sea"] = {**self.sea, **changes["sea"]}
        return dataclasses.replace(self, **changes)

    # ------------------------------------------------------------- resolution
    def load_robot(self) -> SeaRobot:
        """The robot with this experiment's SEA overrides applied."""
        robot = self.robot if isinstance(self.robot, SeaRobot) else load_robot(self.robot)
        if self.sea:
            changes: dict[str, Any] = {}
            for k, v in self.sea.items():
                if k == "rate_hz":
                    changes[k] = as_scalar(v, "[sea] rate_hz [Hz]", positive=True, error=ConfigurationError)
                elif k == "kd" and (v is None or v == "critical"):
                    changes[k] = None
                else:
                    changes[k] = as_vector(v, robot.n, k, allow_inf=k in UNLIMITED_AS_NULL)
            robot = robot.replace(**changes)
        return robot

    @property
    def robot_name(self) -> str:
        """The robot's short name (for defaults)."""
        return self.robot.name if isinstance(self.robot, SeaRobot) else str(self.robot)

    def robot_defaults(self) -> RobotDefaults:
        """The robot's ``[defaults]`` (read from its parameter file; the URDF is not loaded)."""
        return robot_defaults(self.robot)

    def resolved_seed(self) -> Seed:
        """The seed, or the robot's default (its ``[defaults] seed_direction``, see ``seed``)."""
        if self.seed is not None:
            return self.seed
        return Seed(direction=self.robot_defaults().seed_direction)

    def resolved_schedule(self) -> DampingSchedule:
        """The schedule, or the default excite-sustain-stop schedule to the robot's default amplitude."""
        if self.schedule is not None:
            return self.schedule
        return DampingSchedule.excite_sustain_stop(amplitude=self.robot_defaults().amplitude_or())

    def plant_robot(self, robot: SeaRobot) -> SeaRobot:
        """The plant a single run of this experiment drives: ``robot`` perturbed by ``plant_error``.

        Raises:
            ConfigurationError: A plant error with several draws (run those with
                :func:`sea_pin.studies.compare.compare_laws`, one batch over the draws).
        """
        if self.plant_error is None:
            return robot
        if self.plant_error.draws > 1:
            raise ConfigurationError(
                f"plant_error has {self.plant_error.draws} draws but a single run drives one plant; use "
                "sea-pin compare --draws N (sea_pin.studies.compare.compare_laws) or draws = 1")
        return self.plant_error.robots(robot)[0]

    def make_law(self) -> Controller:
        """The law this experiment runs (other laws: their module's ``from_experiment``)."""
        if self.passive:
            return Passive(self.initial_q, self.initial_theta)
        if self.law == "paper":
            return PaperLaw(self.resolved_schedule(), self.resolved_seed(), self.feedforward)
        import importlib

        law: Controller = importlib.import_module(f"sea_pin.laws.{self.law}").from_experiment(self)
        return law


def _seed(table: Any) -> Seed:
    """The ``[seed]`` table: ``epsilon`` [rad/s] and ``direction`` (numbers or "modeN")."""
    if not isinstance(table, Mapping):
        raise ConfigurationError(f"seed={table!r}: expected a [seed] table with epsilon and direction")
    reject_unknown(table, ("epsilon", "direction"), "[seed]", error=ConfigurationError)
    d = parse_direction(table.get("direction", "mode1"), "seed direction", error=ConfigurationError)
    return Seed(as_scalar(table.get("epsilon", 1e-3), "seed epsilon [rad/s]", positive=True,
                          error=ConfigurationError), d)


def _plain_sea(key: str, value: Any) -> Any:
    """An ``[sea]`` override as plain TOML/JSON: "critical" kd as is, rate_hz a float, else a list."""
    if isinstance(value, str):
        return value
    return float(value) if key == "rate_hz" else np.atleast_1d(value).astype(float).tolist()


def parameters_block(robot: SeaRobot, experiment: Experiment, integrator: dict[str, Any]) -> dict[str, Any]:
    """Everything a run used, for ``summary.json``."""
    return {
        "robot": robot.name,
        "urdf": robot.urdf_path,
        **robot.params.to_dict(),
        "law": experiment.law,
        "schedule": None if experiment.passive else experiment.resolved_schedule().to_dict(),
        "seed": experiment.resolved_seed().to_dict(),
        "integrator": integrator,
        "experiment": experiment.to_dict(),
    }


def run_experiment(experiment: Experiment | None = None, robot: SeaRobot | None = None, *,
                   raise_on_failure: bool = True) -> RunResult:
    """Run one experiment (a batch of one on the engine), keeping its time series.

    Args:
        experiment: What to run (default: the paper's excite-sustain-stop on paper-sim).
        robot: Run on this robot (as given: its own SEA parameters; the experiment's ``sea``
            overrides are not applied to it) instead of loading ``experiment.robot``.
        raise_on_failure: Raise the error of a run that diverged or failed instead of
            returning its record.

    Returns:
        The result; nothing is written to disk. ``parameters["experiment"]`` is the
        experiment as it ran (:meth:`Experiment.recorded`): the robot's name or absolute
        file path with its actual SEA parameters, the resolved schedule, seed and substeps,
        so ``Experiment.from_mapping`` of it replays the run from any working directory.

    Raises:
        DivergenceError: At the step where the plant or the generator blows up.
        ConfigurationError: A run that cannot be set up or exceeds the work limits.
    """
    experiment = experiment or Experiment()
    if robot is not None:
        experiment = dataclasses.replace(experiment, robot=robot, sea={})
    robot = experiment.load_robot()
    plant = experiment.plant_robot(robot)
    substeps = experiment.substeps
    if substeps is None:
        needed = auto_substeps(plant)
        substeps = int(needed) if needed <= 1e9 else None  # None: simulate names the stiff mode
    law = experiment.make_law()
    result = simulate(plant, law, experiment.duration, models=robot, substeps=substeps, mode=experiment.mode,
                      lambda0=experiment.lambda0, keep=True)
    if raise_on_failure and result.error is not None:
        raise result.error
    assert substeps is not None  # simulate refused the run otherwise
    experiment = experiment.replace(substeps=substeps)
    dt = robot.params.dt
    # what ran (the law's outcomes are the result's info, not parameters)
    integrator: dict[str, Any] = {"method": "rk4", "dt": dt, "substeps": substeps, "h": dt / substeps,
                                  "controller": "zero-order hold", "feedforward": experiment.feedforward}
    changes: dict[str, Any] = {"parameters": parameters_block(robot, experiment.recorded(robot), integrator)}
    if isinstance(law, Passive) and result.trajectory is not None:
        # a constant held torque is conservative with potential -tau . theta
        th = result.trajectory.theta
        held = law.held[0]
        if result.energy_initial is not None:
            changes["energy_initial"] = result.energy_initial - float(held @ th[0])
        if result.energy_final is not None:
            changes["energy_final"] = result.energy_final - float(held @ th[-1])
    return dataclasses.replace(result, **changes)

