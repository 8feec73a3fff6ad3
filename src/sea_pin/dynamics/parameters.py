"""SEA parameters of a robot: springs, motors, limits and default controller gains."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validation import FloatArray, as_ranges, as_vector, did_you_mean, frozen, reject_unknown
from ..errors import DimensionError, ParameterError
from . import schema

#: Per-joint fields checked by the schema key of the same name.
_CHECKED = {
    "stiffness": "sea.stiffness",
    "damping": "sea.damping",
    "motor_inertia": "sea.motor_inertia",
    "gear_ratio": "sea.gear_ratio",
    "deflection_limit": "sea.deflection_limit",
    "torque_limit": "sea.torque_limit",
    "kp": "controller.kp",
    "torque_constant": "motor.torque_constant",
    "winding_resistance": "motor.winding_resistance",
    "gearbox_efficiency": "motor.gearbox_efficiency",
}


def _motor_default(path: str) -> Any:
    """Default factory of a [motor] field: the schema's default, broadcast to every joint."""
    return lambda: frozen(np.array(schema.key(path).default))


@dataclass(frozen=True)
class SeaParameters:
    """Per-joint parameters of the reduced flexible-joint model (SPEC §1, §5, §8, §10).

    All vectors have one entry per elastic joint, in the order of ``model.joints``. The keys
    of the parameter file, their defaults and meanings are in :mod:`sea_pin.dynamics.schema`.

    Attributes:
        stiffness: Spring stiffness K [Nm/rad], positive.
        damping: Spring damping D [Nms/rad], non-negative (0 makes the filter algebraic).
        motor_inertia: Motor inertia B on the link side [kg m^2] (rotor inertia x gear^2), positive.
        gear_ratio: Gear ratio G [-]; rotor-side quantities and the motor current.
        deflection_limit: Admissible spring deflection |theta - q| [rad] (inf = none).
        torque_limit: Admissible motor torque |tau_m| [Nm] (link side; inf = none).
        kp: Motor PD stiffness K_P [Nm/rad].
        kd: Motor PD damping K_D [Nms/rad]; ``None`` means critically damped, 2 sqrt(K_P B).
        rate_hz: Controller sample rate [Hz] (zero-order hold).
        q_star: Rest configuration q* [rad] about which the robot oscillates (default 0).
        joint_names: Names of the elastic joints (informational).
        stiffness_range: Optional (low, high) stiffness design range [Nm/rad].
        joint_range: Admissible joint ranges [rad], shape (n, 2), rows (lo, hi) with lo < hi and
            -inf/inf for unbounded; ``None`` = the URDF's (see :attr:`SeaRobot.joint_range`).
        torque_constant: Motor torque constant k_t [Nm/A] (motor side), positive; default
            0.0404 (maxon EC 45 flat 70 W, 24 V; an assumption).
        winding_resistance: Winding resistance R [Ohm], positive; default 0.573 (same motor).
        gearbox_efficiency: Gearbox efficiency eta [-] in (0, 1]; default 0.8 (harmonic drive).
    """

    stiffness: FloatArray
    damping: FloatArray
    motor_inertia: FloatArray
    gear_ratio: FloatArray
    deflection_limit: FloatArray
    torque_limit: FloatArray
    kp: FloatArray
    kd: FloatArray | None = None
    rate_hz: float = 1000.0
    q_star: FloatArray | None = None
    joint_names: tuple[str, ...] = ()
    stiffness_range: tuple[float, float] | None = None
    joint_range: FloatArray | None = None
    torque_constant: FloatArray = field(default_factory=_motor_default("motor.torque_constant"))
    winding_resistance: FloatArray = field(default_factory=_motor_default("motor.winding_resistance"))
    gearbox_efficiency: FloatArray = field(default_factory=_motor_default("motor.gearbox_efficiency"))
    _n: int = field(default=0, repr=False, compare=False)

    def __post_init__(self) -> None:
        n = int(np.size(self.stiffness))
        set_ = object.__setattr__
        set_(self, "_n", n)
        for name, path in _CHECKED.items():
            set_(self, name, schema.key(path).vector(getattr(self, name), n))
        if self.kd is None:
            kd = 2.0 * np.sqrt(self.kp * self.motor_inertia)
        else:
            kd = schema.key("controller.kd").vector(self.kd, n)
        set_(self, "kd", frozen(kd))
        rate = float(self.rate_hz)
        if not np.isfinite(rate) or rate <= 0:
            raise ParameterError(f"rate_hz={self.rate_hz!r} must be a positive number of Hz")
        set_(self, "rate_hz", rate)
        q_star = np.zeros(n) if self.q_star is None else self.q_star
        set_(self, "q_star", as_vector(q_star, n, "q_star"))
        if self.joint_names and len(self.joint_names) != n:
            raise ParameterError(
                f"joint_names has {len(self.joint_names)} entries {list(self.joint_names)}, "
                f"but there are {n} stiffness values"
            )
        set_(self, "joint_names", tuple(self.joint_names))
        if self.stiffness_range is not None:
            lo, hi = (float(x) for x in self.stiffness_range)
            if not 0 < lo < hi:
                raise ParameterError(
                    f"stiffness_range={self.stiffness_range!r} must be (low, high) with 0 < low < high"
                )
            set_(self, "stiffness_range", (lo, hi))
        if self.joint_range is not None:
            set_(self, "joint_range", as_joint_range(self.joint_range, n))

    @property
    def n(self) -> int:
        """Number of elastic joints."""
        return self._n

    @property
    def kd_is_critical(self) -> bool:
        """Whether K_D equals the critically damped 2 sqrt(K_P B)."""
        assert self.kd is not None
        return bool(np.allclose(self.kd, 2.0 * np.sqrt(self.kp * self.motor_inertia)))

    @property
    def dt(self) -> float:
        """Controller sample period [s]."""
        return 1.0 / self.rate_hz

    def replace(self, **changes: Any) -> SeaParameters:
        """Return a copy with some fields changed and everything re-validated.

        Changing ``kp`` or ``motor_inertia`` keeps K_D critically damped if it was.
        """
        fields = [f.name for f in dataclasses.fields(self) if not f.name.startswith("_")]
        reject_unknown(changes, fields, "SeaParameters.replace", what="SEA parameter")
        if "kd" not in changes and self.kd_is_critical:
            changes["kd"] = None
        return dataclasses.replace(self, **changes)

    def with_stiffness(self, stiffness: ArrayLike) -> SeaParameters:
        """Return a copy with a different stiffness K [Nm/rad]."""
        return self.replace(stiffness=as_vector(stiffness, self.n, "stiffness"))

    def to_dict(self) -> dict[str, Any]:
        """Plain-python representation (for ``summary.json`` and experiment files).

        ``joint_range`` is ``None`` when not set, else a list of ``[lo, hi]`` pairs with
        ``None`` for an unbounded side.
        """
        assert self.kd is not None and self.q_star is not None
        return {
            "stiffness": self.stiffness.tolist(),
            "damping": self.damping.tolist(),
            "motor_inertia": self.motor_inertia.tolist(),
            "gear_ratio": self.gear_ratio.tolist(),
            "deflection_limit": self.deflection_limit.tolist(),
            "torque_limit": self.torque_limit.tolist(),
            "kp": self.kp.tolist(),
            "kd": self.kd.tolist(),
            "kd_is_critical": self.kd_is_critical,
            "rate_hz": self.rate_hz,
            "q_star": self.q_star.tolist(),
            "joint_names": list(self.joint_names),
            "stiffness_range": list(self.stiffness_range) if self.stiffness_range else None,
            "joint_range": None
            if self.joint_range is None
            else [[float(x) if np.isfinite(x) else None for x in row] for row in self.joint_range],
            "torque_constant": self.torque_constant.tolist(),
            "winding_resistance": self.winding_resistance.tolist(),
            "gearbox_efficiency": self.gearbox_efficiency.tolist(),
        }

    @classmethod
    def from_mapping(
        cls,
        data: Mapping[str, Any],
        *,
        joint_names: Sequence[str] | None = None,
        source: str = "parameters",
        defaults: Mapping[str, Any] | None = None,
    ) -> SeaParameters:
        """Build from the ``[sea]``, ``[controller]``, ``[rest]`` and ``[motor]`` tables of a file.

        The file is first checked against :mod:`~sea_pin.dynamics.schema` (unknown tables and
        keys are errors). Scalars are broadcast to every joint; a ``[sea.per_joint.NAME]`` table
        overrides single joints by name. Absent keys take ``defaults`` (if given there), else
        the schema's default.

        Args:
            data: The parsed parameter file.
            joint_names: The robot's elastic joints, in model order (``[sea] joints`` must match
                them); without it, ``[sea] joints`` or the length of ``stiffness`` gives n.
            source: Name of the file, for messages.
            defaults: Per-key defaults that depend on the robot, e.g. the loader's URDF
                ``joint_range``, shape (n, 2). Without one, joints not overridden in a
                ``[sea.per_joint.NAME]`` ``joint_range`` are unbounded.

        Raises:
            ParameterError: Unknown keys, wrong types, missing required keys, joint names that
                do not match the robot.
            DimensionError: A per-joint list of the wrong length.
        """
        schema.validate(data, source)
        tables = {t: dict(data.get(t, {})) for t in schema.file_tables()}
        per_joint = tables["sea"].pop("per_joint", {})
        declared = tables["sea"].pop("joints", None)
        if joint_names is not None:
            names = tuple(joint_names)
            if declared is not None:
                check_declared_joints(declared, names, source)
        elif declared is not None:
            names = tuple(declared)
        else:
            stiffness = tables["sea"].get("stiffness")
            if not isinstance(stiffness, list):
                raise ParameterError(
                    f"{source}: the number of joints is unknown: give [sea] joints = [...] or "
                    "stiffness as a list with one value per joint"
                )
            names = ()
        n = len(names) if names else len(tables["sea"]["stiffness"])
        values = _per_joint_values(tables, names, n, source, defaults or {})
        for joint, overrides in per_joint.items():
            if joint not in names:
                raise ParameterError(
                    f"{source}: [sea.per_joint.{joint}] names no joint of the robot"
                    f"{did_you_mean(joint, names)}; joints: {list(names)}"
                )
            i = names.index(joint)
            for name, value in overrides.items():
                if name == "kd" and values["kd"] == "critical":
                    kp, b = np.asarray(values["kp"], float), np.asarray(values["motor_inertia"], float)
                    values["kd"] = (2.0 * np.sqrt(kp * b)).tolist()
                if values[name] is None:  # joint_range without a base: the others are unbounded
                    values[name] = [[-np.inf, np.inf]] * n
                values[name] = list(values[name])
                values[name][i] = value
        sr = tables["sea"].get("stiffness_range")
        try:
            return cls(
                stiffness=values["stiffness"],
                damping=values["damping"],
                motor_inertia=values["motor_inertia"],
                gear_ratio=values["gear_ratio"],
                deflection_limit=values["deflection_limit"],
                torque_limit=values["torque_limit"],
                kp=values["kp"],
                kd=None if values["kd"] == "critical" else values["kd"],
                rate_hz=tables["controller"].get("rate_hz", schema.key("controller.rate_hz").default),
                q_star=values["q_star"],
                joint_names=names,
                stiffness_range=tuple(sr) if sr is not None else None,
                joint_range=values["joint_range"],
                torque_constant=values["torque_constant"],
                winding_resistance=values["winding_resistance"],
                gearbox_efficiency=values["gearbox_efficiency"],
            )
        except (ParameterError, DimensionError) as exc:
            raise type(exc)(f"{source}: {exc}") from None


def _per_joint_values(
    tables: Mapping[str, Mapping[str, Any]],
    names: tuple[str, ...],
    n: int,
    source: str,
    defaults: Mapping[str, Any],
) -> dict[str, Any]:
    """Every per-joint key's value: from its table, else ``defaults``, else the schema; broadcast."""
    joints = f"the robot has {n} joints {list(names)}" if names else f"there are {n} joints"
    values: dict[str, Any] = {}
    for k in schema.PER_JOINT_KEYS.values():
        given = tables[k.table].get(k.name)
        value = given if given is not None else defaults.get(k.name, k.default)
        if value is None and k.required:
            raise ParameterError(
                f"{source}: [{k.table}] needs '{k.name}' [{k.unit}]: {k.meaning} Give a number for "
                "every joint or a list with one value per joint"
            )
        if given is not None and isinstance(value, list):
            length = len(value) if k.kind != "per-joint-range" or isinstance(value[0], list) else None
            if length is not None and length != n:
                raise ParameterError(
                    f"{source}: [{k.table}] {k.name} has {length} values but {joints}; give one "
                    "value per joint in that order or a single value for all, or remove joints "
                    "from the model with locked_joints = { NAME = position }"
                )
        if value is None or isinstance(value, str):
            values[k.name] = value
        elif k.kind == "per-joint-range":
            arr = np.asarray(value, dtype=float)
            values[k.name] = (np.tile(arr, (n, 1)) if arr.shape == (2,) else arr).tolist()
        elif np.ndim(value) == 0:
            values[k.name] = [float(value)] * n
        else:
            values[k.name] = list(value)
    return values


def check_declared_joints(declared: Sequence[str], names: Sequence[str], source: str) -> None:
    """Raise unless ``[sea] joints`` lists exactly the robot's joints, in model order.

    The message names the missing and the unknown joints and points at ``locked_joints``.
    """
    declared, names = list(declared), list(names)
    if declared == names:
        return
    missing = [j for j in names if j not in declared]
    extra = [j for j in declared if j not in names]
    if not missing and not extra:
        raise ParameterError(
            f"{source}: [sea] joints {declared} lists the robot's joints in another order; "
            f"write them in model order {names} (per-joint values follow that order)"
        )
    parts = []
    if missing:
        parts.append(f"misses {missing}")
    if extra:
        parts.append(
            "names " + ", ".join(f"'{j}'{did_you_mean(j, names)}" for j in extra)
            + ", which the robot does not have"
        )
    lock = f"locked_joints = {{ {missing[0]} = 0.0 }}" if missing else "locked_joints"
    raise ParameterError(
        f"{source}: [sea] joints lists {len(declared)} joints but the robot has {len(names)} "
        f"{names}: it {' and '.join(parts)}. Every joint left in the model is elastic: list it "
        f"(with one value per joint in every per-joint key), or remove it from the model with {lock} "
        "at the top of the parameter file"
    )


def as_joint_range(value: ArrayLike, n: int, name: str = "joint_range") -> FloatArray:
    """Joint ranges [rad] as a read-only (n, 2) array: one pair each (or one for all), lo < hi."""
    return as_ranges(value, n, name, "rad")
