"""SEA parameters of a robot: springs, motors, limits and default controller gains."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validation import FloatArray, as_positive_vector, as_vector
from ..errors import ParameterError


@dataclass(frozen=True)
class SeaParameters:
    """Per-joint parameters of the reduced flexible-joint model (SPEC §1, §5, §8).

    All vectors have one entry per elastic joint, in the order of ``model.joints``.

    Attributes:
        stiffness: Spring stiffness K [Nm/rad], positive.
        damping: Spring damping D [Nms/rad], non-negative (0 makes the filter algebraic).
        motor_inertia: Motor inertia B on the link side [kg m^2] (rotor inertia x gear^2), positive.
        gear_ratio: Gear ratio [-]; only used to report rotor-side quantities.
        deflection_limit: Admissible spring deflection |theta - q| [rad].
        torque_limit: Admissible motor torque |tau_m| [Nm] (link side).
        kp: Motor PD stiffness K_P [Nm/rad].
        kd: Motor PD damping K_D [Nms/rad]; ``None`` means critically damped, 2 sqrt(K_P B).
        rate_hz: Controller sample rate [Hz] (zero-order hold).
        q_star: Rest configuration q* [rad] about which the robot oscillates.
        joint_names: Names of the elastic joints (informational).
        stiffness_range: Optional (low, high) stiffness design range [Nm/rad].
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
    _n: int = field(default=0, repr=False, compare=False)

    def __post_init__(self) -> None:
        n = int(np.size(self.stiffness))
        set_ = object.__setattr__
        set_(self, "_n", n)
        set_(self, "stiffness", as_positive_vector(self.stiffness, n, "stiffness", unit="Nm/rad"))
        set_(
            self,
            "damping",
            as_positive_vector(self.damping, n, "damping", allow_zero=True, unit="Nms/rad"),
        )
        set_(
            self,
            "motor_inertia",
            as_positive_vector(self.motor_inertia, n, "motor_inertia", unit="kg m^2"),
        )
        set_(self, "gear_ratio", as_positive_vector(self.gear_ratio, n, "gear_ratio"))
        set_(
            self,
            "deflection_limit",
            as_positive_vector(self.deflection_limit, n, "deflection_limit", allow_inf=True, unit="rad"),
        )
        set_(
            self,
            "torque_limit",
            as_positive_vector(self.torque_limit, n, "torque_limit", allow_inf=True),
        )
        set_(self, "kp", as_positive_vector(self.kp, n, "kp", unit="Nm/rad"))
        if self.kd is None:
            kd = 2.0 * np.sqrt(self.kp * self.motor_inertia)
        else:
            kd = as_positive_vector(self.kd, n, "kd", allow_zero=True, unit="Nms/rad")
        kd = np.array(kd, dtype=float)
        kd.setflags(write=False)
        set_(self, "kd", kd)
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
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise ParameterError(
                f"unknown SEA parameter(s) {sorted(unknown)}; known: "
                f"{sorted(f.name for f in dataclasses.fields(self) if not f.name.startswith('_'))}"
            )
        if "kd" not in changes and self.kd_is_critical:
            changes["kd"] = None
        return dataclasses.replace(self, **changes)

    def with_stiffness(self, stiffness: ArrayLike) -> SeaParameters:
        """Return a copy with a different stiffness K [Nm/rad]."""
        return self.replace(stiffness=as_vector(stiffness, self.n, "stiffness"))

    def to_dict(self) -> dict[str, Any]:
        """Plain-python representation (for ``summary.json`` and experiment files)."""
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
        }

    @classmethod
    def from_mapping(
        cls,
        data: Mapping[str, Any],
        *,
        joint_names: tuple[str, ...] | None = None,
        source: str = "parameters",
    ) -> SeaParameters:
        """Build from the ``[sea]``, ``[controller]`` and ``[rest]`` tables of a parameter file.

        Scalars are broadcast to every joint (uniform defaults); a ``[sea.per_joint.NAME]``
        table overrides single joints by name, which needs ``joint_names``.
        """
        sea = dict(data.get("sea", {}))
        ctrl = dict(data.get("controller", {}))
        rest = dict(data.get("rest", {}))
        if "stiffness" not in sea:
            raise ParameterError(f"{source}: [sea] table needs 'stiffness' (one value per joint)")
        n = len(joint_names) if joint_names is not None else int(np.size(sea["stiffness"]))
        per_joint = sea.pop("per_joint", {})
        names = tuple(sea.pop("joints", ())) or tuple(joint_names or ())
        for key in (
            "stiffness",
            "damping",
            "motor_inertia",
            "gear_ratio",
            "deflection_limit",
            "torque_limit",
        ):
            if key in sea and np.ndim(sea[key]) == 0:
                sea[key] = [sea[key]] * n
        for key in ("kp", "kd"):
            if key in ctrl and not isinstance(ctrl[key], str) and np.ndim(ctrl[key]) == 0:
                ctrl[key] = [ctrl[key]] * n
        for joint, overrides in per_joint.items():
            if joint not in names:
                raise ParameterError(
                    f"{source}: [sea.per_joint.{joint}] names no joint of the robot; joints: {list(names)}"
                )
            i = names.index(joint)
            for key, value in overrides.items():
                table = ctrl if key in ("kp", "kd") else sea
                if key not in table:
                    raise ParameterError(
                        f"{source}: [sea.per_joint.{joint}] sets '{key}' but no default for it "
                        "is given in [sea] / [controller]"
                    )
                table[key] = list(table[key])
                table[key][i] = value

        def get(table: dict[str, Any], key: str, default: Any) -> Any:
            value = table.pop(key, default)
            if value is None:
                raise ParameterError(f"{source}: missing '{key}' (one value per joint)")
            return value

        kd = ctrl.pop("kd", "critical")
        sr = sea.pop("stiffness_range", None)
        params = cls(
            stiffness=get(sea, "stiffness", None),
            damping=get(sea, "damping", 0.0),
            motor_inertia=get(sea, "motor_inertia", None),
            gear_ratio=get(sea, "gear_ratio", 1.0),
            deflection_limit=get(sea, "deflection_limit", np.inf * np.ones(n)),
            torque_limit=get(sea, "torque_limit", np.inf * np.ones(n)),
            kp=get(ctrl, "kp", 1000.0),
            kd=None if kd == "critical" else kd,
            rate_hz=get(ctrl, "rate_hz", 1000.0),
            q_star=rest.pop("q_star", None),
            joint_names=names,
            stiffness_range=tuple(sr) if sr is not None else None,
        )
        leftovers = {f"sea.{k}" for k in sea} | {f"controller.{k}" for k in ctrl}
        leftovers |= {f"rest.{k}" for k in rest}
        if leftovers:
            raise ParameterError(f"{source}: unknown key(s) {sorted(leftovers)}")
        return params
