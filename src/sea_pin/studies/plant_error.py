"""Model error: a plant whose parameters differ from the model the law uses.

A law computes with the nominal robot (its K, D, B, masses and inertias); the plant it runs
on may be off by relative errors, fixed or drawn at random for a Monte-Carlo study::

    [plant_error]                        # in an experiment file
    stiffness = 0.10                     # +10 % on every joint's spring
    mass = "-5%"                         # every link 5 % lighter
    damping = [0.2, -0.2]                # one relative error per joint
    motor_inertia = "uniform(-10%, 10%)" # drawn per joint and per draw
    inertia = "normal(0, 3%)"
    draws = 16                           # perturbed plants (default 1)
    seed = 0                             # of the random draws (default 0)

On the command line: ``--plant-error stiffness=+10%,mass=-5%`` or
``--plant-error "stiffness=uniform(-10%,10%)" --draws 16 --seed 0``.

A relative error e multiplies the nominal value by (1 + e):

* ``stiffness``, ``damping``, ``motor_inertia``: the SEA parameters K, D, B of each joint;
* ``mass``: each link's mass and its rotational inertia about the centre of mass together
  (a denser link of the same shape; the centre of mass stays): M(q) and g(q) scale by (1 + e)
  when every link has the same error;
* ``inertia``: each link's rotational inertia about its centre of mass alone.

"Link i" is the body moved by joint i (with the bodies fixed to it, for models with locked
joints). Random entries are drawn independently for every joint and every draw, in the order
of :data:`PARAMETERS`, from ``numpy.random.default_rng(seed)``: the same seed gives the same
plants. Every factor 1 + e must stay positive.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin

from .._validation import FloatArray, did_you_mean
from ..dynamics.model import SeaRobot
from ..errors import ConfigurationError, DimensionError

#: The parameters a plant error may perturb, in the order random draws are taken.
PARAMETERS = ("stiffness", "damping", "motor_inertia", "mass", "inertia")
#: Random distributions of a relative error: name -> what its two arguments are.
DISTRIBUTIONS = {"uniform": ("low", "high"), "normal": ("mean", "std")}
#: Largest number of Monte-Carlo draws.
MAX_DRAWS = 10000

_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?%?"
_DIST = re.compile(rf"^\s*({'|'.join(DISTRIBUTIONS)})\s*\(\s*({_NUMBER})\s*,\s*({_NUMBER})\s*\)\s*$")


class Distribution(NamedTuple):
    """A random relative error: ``uniform(low, high)`` or ``normal(mean, std)`` (fractions)."""

    kind: str
    a: float
    b: float

    def __str__(self) -> str:
        return f"{self.kind}({self.a:g}, {self.b:g})"


def relative(text: Any, where: str) -> float:
    """A relative error from a number or a string: ``0.1``, ``"+10%"``, ``"-5 %"`` -> fraction.

    Raises:
        ConfigurationError: Not a finite number or percentage.
    """
    if isinstance(text, bool):
        raise ConfigurationError(f"{where}={text!r} is not a relative error; expected e.g. 0.1 or \"+10%\"")
    if isinstance(text, int | float):
        value = float(text)
    else:
        s = str(text).strip().replace(" ", "")
        if not re.fullmatch(_NUMBER, s):
            raise ConfigurationError(f"{where}={text!r} is not a relative error; expected a fraction such as "
                                     "0.1 or a percentage such as +10% or -5%")
        value = float(s[:-1]) / 100.0 if s.endswith("%") else float(s)
    if not np.isfinite(value):
        raise ConfigurationError(f"{where}={text!r} must be finite")
    return value


#: One entry of a plant error: a fraction (every joint), one fraction per joint, or a distribution.
ErrorValue = float | tuple[float, ...] | Distribution


def parse_value(value: Any, where: str) -> ErrorValue:
    """One entry of a plant error: a relative error, a list of them (per joint), or a distribution.

    Raises:
        ConfigurationError: Anything else, a factor 1 + e <= 0, or a distribution whose
            arguments make no sense (low >= high, std < 0, low <= -1).
    """
    if isinstance(value, str):
        m = _DIST.match(value)
        if m:
            kind, a, b = m.group(1), relative(m.group(2), where), relative(m.group(3), where)
            if kind == "uniform" and not -1.0 < a < b:
                raise ConfigurationError(f"{where}={value!r}: uniform(low, high) needs -100% < low < high")
            if kind == "normal" and b < 0:
                raise ConfigurationError(f"{where}={value!r}: normal(mean, std) needs std >= 0")
            return Distribution(kind, a, b)
        if "(" in value:
            raise ConfigurationError(f"{where}={value!r}: expected uniform(low, high) or normal(mean, std), "
                                     "e.g. \"uniform(-10%, 10%)\"")
    values: ErrorValue = (tuple(relative(v, where) for v in value) if isinstance(value, list | tuple)
                          else relative(value, where))
    if np.any(np.asarray(values) <= -1.0):
        raise ConfigurationError(f"{where}={value!r}: a relative error must be above -100% (the parameter "
                                 "stays positive)")
    return values


@dataclass(frozen=True)
class PlantError:
    """Relative errors of the plant against the nominal model (module docstring).

    Attributes:
        errors: Parameter (:data:`PARAMETERS`) -> relative error: a fraction (all joints), one
            per joint, or a :class:`Distribution`; built from numbers, lists and strings by
            :meth:`from_mapping` / :meth:`parse`.
        draws: Number of perturbed plants (> 1 needs a random entry).
        seed: Seed of the random draws.
    """

    errors: dict[str, ErrorValue] = field(default_factory=dict)
    draws: int = 1
    seed: int = 0

    def __post_init__(self) -> None:
        bad = [k for k in self.errors if k not in PARAMETERS]
        if bad:
            hint = "; ".join(f"'{k}'{did_you_mean(k, PARAMETERS)}" for k in bad)
            raise ConfigurationError(f"plant error: unknown parameter(s) {hint}; known: {list(PARAMETERS)}")
        errors = {k: v if isinstance(v, Distribution) else parse_value(v, f"plant_error.{k}")
                  for k, v in self.errors.items()}
        object.__setattr__(self, "errors", {k: errors[k] for k in PARAMETERS if k in errors})
        if isinstance(self.draws, bool) or int(self.draws) != self.draws or not 1 <= self.draws <= MAX_DRAWS:
            raise ConfigurationError(f"plant error draws={self.draws!r} must be an integer in 1..{MAX_DRAWS}")
        object.__setattr__(self, "draws", int(self.draws))
        if isinstance(self.seed, bool) or int(self.seed) != self.seed or self.seed < 0:
            raise ConfigurationError(f"plant error seed={self.seed!r} must be a non-negative integer")
        object.__setattr__(self, "seed", int(self.seed))
        if self.draws > 1 and not self.random:
            raise ConfigurationError(
                f"plant error draws={self.draws} but every error is fixed, so all draws would be the same "
                "plant; give a distribution such as stiffness = \"uniform(-10%, 10%)\", or draws = 1")

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_mapping(cls, data: Mapping[str, Any]) -> PlantError:
        """From an experiment file's ``[plant_error]`` table (parameters plus ``draws`` and ``seed``)."""
        data = dict(data)
        draws, seed = data.pop("draws", 1), data.pop("seed", 0)
        return cls({k: parse_value(v, f"plant_error.{k}") if k in PARAMETERS else v for k, v in data.items()},
                   draws, seed)

    @classmethod
    def parse(cls, text: str, draws: int = 1, seed: int = 0) -> PlantError:
        """From the command line: ``"stiffness=+10%,mass=-5%"`` or ``"damping=uniform(-20%,20%)"``.

        Raises:
            ConfigurationError: An item that is not ``name=value``, or a bad name or value.
        """
        items = [s for s in re.split(r",(?![^()]*\))", text) if s.strip()]
        if not items:
            raise ConfigurationError(f"--plant-error={text!r} is empty; expected e.g. "
                                     "stiffness=+10%,mass=-5%")
        errors: dict[str, Any] = {}
        for item in items:
            name, sep, value = item.partition("=")
            if not sep or not value.strip():
                raise ConfigurationError(f"--plant-error item {item!r}: expected NAME=VALUE, e.g. "
                                         f"stiffness=+10% (names: {', '.join(PARAMETERS)})")
            name = name.strip()
            if name in errors:
                raise ConfigurationError(f"--plant-error gives '{name}' twice")
            errors[name] = value.strip()
        unknown = [k for k in errors if k not in PARAMETERS]
        if unknown:
            hint = "; ".join(f"'{k}'{did_you_mean(k, PARAMETERS)}" for k in unknown)
            raise ConfigurationError(f"--plant-error: unknown parameter(s) {hint}; known: {list(PARAMETERS)}")
        return cls({k: parse_value(v, f"--plant-error {k}") for k, v in errors.items()}, draws, seed)

    # ------------------------------------------------------------------ properties
    @property
    def random(self) -> bool:
        """Whether some entry is drawn at random."""
        return any(isinstance(v, Distribution) for v in self.errors.values())

    def to_dict(self) -> dict[str, Any]:
        """Plain representation (experiment files, summaries); :meth:`from_mapping` reads it back."""
        out: dict[str, Any] = {}
        for k, v in self.errors.items():
            out[k] = str(v) if isinstance(v, Distribution) else (list(v) if isinstance(v, tuple) else v)
        return {**out, "draws": self.draws, "seed": self.seed}

    def __str__(self) -> str:
        parts = [f"{k}={v}" if isinstance(v, Distribution)
                 else f"{k}=" + "/".join(f"{100 * x:+g}%" for x in np.atleast_1d(v))
                 for k, v in self.errors.items()]
        extra = f" ({self.draws} draws, seed {self.seed})" if self.random else ""
        return ",".join(parts) + extra

    # ------------------------------------------------------------------ plants
    def factors(self, n: int) -> dict[str, FloatArray]:
        """Multipliers 1 + e of every perturbed parameter, shape (draws, n) each.

        Raises:
            DimensionError: A per-joint list whose length is not n.
            ConfigurationError: A normal draw with 1 + e <= 0.
        """
        rng = np.random.default_rng(self.seed)
        out: dict[str, FloatArray] = {}
        for name, v in self.errors.items():
            if isinstance(v, Distribution):
                draw = rng.uniform if v.kind == "uniform" else rng.normal
                e = draw(v.a, v.b, (self.draws, n))
                if np.any(e <= -1.0):
                    raise ConfigurationError(
                        f"plant_error.{name} = {v} drew a relative error of {float(e.min()):.3g} (seed "
                        f"{self.seed}), which makes the parameter non-positive; narrow the distribution")
            else:
                if isinstance(v, tuple) and len(v) != n:
                    raise DimensionError(f"plant_error.{name} has {len(v)} values {list(v)}, expected {n} "
                                         "(one per joint) or a single value")
                e = np.broadcast_to(np.asarray(v, float), (self.draws, n))
            out[name] = 1.0 + np.array(e, float)
        return out

    def robots(self, nominal: SeaRobot) -> list[SeaRobot]:
        """The perturbed plants, one per draw (:func:`perturbed_robot`)."""
        f = self.factors(nominal.n)
        return [perturbed_robot(nominal, {k: v[d] for k, v in f.items()}) for d in range(self.draws)]

    def draw_errors(self, n: int) -> list[dict[str, list[float]]]:
        """The relative errors of every draw, name -> per-joint list (what a study records)."""
        f = self.factors(n)
        return [{k: (v[d] - 1.0).tolist() for k, v in f.items()} for d in range(self.draws)]


def perturbed_robot(robot: SeaRobot, factors: Mapping[str, FloatArray]) -> SeaRobot:
    """The robot with its parameters multiplied by ``factors`` (name -> (n,), :data:`PARAMETERS`).

    K, D and B change in the SEA parameters; ``mass`` and ``inertia`` need a new Pinocchio
    model (a copy, whose link inertias are scaled; module docstring). Without them the robot
    keeps its model object, so that batches share it.
    """
    p = robot.params
    changes = {k: np.asarray(getattr(p, k)) * np.asarray(factors[k], float)
               for k in ("stiffness", "damping", "motor_inertia") if k in factors}
    params = p.replace(**changes) if changes else p
    model = robot.model
    if "mass" in factors or "inertia" in factors:
        model = pin.Model(robot.model)
        fm = np.asarray(factors.get("mass", np.ones(robot.n)), float)
        fi = np.asarray(factors.get("inertia", np.ones(robot.n)), float)
        for j in range(1, model.njoints):
            i = model.joints[j].idx_v
            body = model.inertias[j]
            model.inertias[j] = pin.Inertia(body.mass * fm[i], body.lever, body.inertia * (fm[i] * fi[i]))
    return SeaRobot(model, params, name=robot.name, urdf_path=robot.urdf_path,
                    visual_model=robot.visual_model, collision_model=robot.collision_model,
                    package_dirs=robot.package_dirs, notes=robot.notes)
