r"""The SEA robot: a Pinocchio rigid-body model plus per-joint spring and motor parameters.

This is the reduced flexible-joint model of Spong (1987), paper eq. (13)-(15):

.. math::

    M(q)\ddot q + c(q,\dot q) + g(q) = \tau, \qquad
    B\ddot\theta + \tau = \tau_m, \qquad
    \tau = K(\theta - q) + D(\dot\theta - \dot q).

Pinocchio supplies M, c and g. The motor inertia B is *not* put into
``model.armature``: that would be the rigid-joint approximation. The motors are
a state of their own.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from .._validation import FloatArray, as_scalar, as_vector
from ..errors import DimensionError, ParameterError, RobotModelError, SeaPinError
from . import schema
from .parameters import SeaParameters

#: A seed direction: ``None`` = the first intrinsic mode, an int i = intrinsic mode i (0 = the
#: first), else one number per joint.
Direction = tuple[float, ...] | int | None


def parse_direction(value: Any, where: str, error: type[SeaPinError] = ParameterError) -> Direction:
    """A direction as files write it: "modeN" (N = 1, 2, ...), a list of numbers, or a mode index.

    Raises:
        ParameterError: Anything else, naming ``where`` (or the class given as ``error``).
    """
    hint = "use a list of numbers or 'mode1', 'mode2', ..."
    if isinstance(value, str):
        if not value.startswith("mode") or not value[4:].isdigit() or int(value[4:]) < 1:
            raise error(f"{where} {value!r}: {hint}")
        return None if value == "mode1" else int(value[4:]) - 1
    if isinstance(value, list | tuple):
        return tuple(as_scalar(x, where, error=error) for x in value)
    if isinstance(value, int) and not isinstance(value, bool) and value >= 0:
        return value
    raise error(f"{where} {value!r}: {hint}")


@dataclass(frozen=True)
class RobotDefaults:
    """What a robot's default experiment runs: its parameter file's ``[defaults]`` table.

    Attributes:
        amplitude: Amplitude target of the default excitation [rad], or ``None`` when the file
            gives none (the commands then use their fallback, :data:`FALLBACK_AMPLITUDE`).
        seed_direction: Direction of the initial velocity seed (:data:`Direction`).
    """

    amplitude: float | None = None
    seed_direction: Direction = None

    @classmethod
    def from_mapping(cls, table: Mapping[str, Any], source: str = "parameter file") -> RobotDefaults:
        """From a parsed ``[defaults]`` table (keys checked against the schema)."""
        amplitude = table.get("amplitude")
        if amplitude is not None:
            amplitude = as_scalar(amplitude, f"{source}: [defaults] amplitude [rad]", positive=True)
        return cls(amplitude, parse_direction(table.get("seed_direction", "mode1"),
                                              f"{source}: [defaults] seed_direction"))

    def amplitude_or(self, fallback: float | None = None) -> float:
        """The amplitude target, else ``fallback`` (default: the schema's, :data:`FALLBACK_AMPLITUDE`)."""
        if self.amplitude is not None:
            return self.amplitude
        return FALLBACK_AMPLITUDE if fallback is None else float(fallback)


#: Amplitude target [rad] of robots whose parameter file gives none (the schema's default).
FALLBACK_AMPLITUDE: float = schema.key("defaults.amplitude").default

#: Pinocchio joint types the flexible-joint model accepts (with nq == nv == 1).
REVOLUTE_JOINTS = {"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned"}


def check_supported_joints(model: pin.Model) -> None:
    """Raise :class:`RobotModelError` unless every joint is a 1-DoF revolute joint."""
    bad = []
    for jid in range(1, model.njoints):
        joint = model.joints[jid]
        if joint.shortname() not in REVOLUTE_JOINTS or joint.nq != 1 or joint.nv != 1:
            bad.append(f"'{model.names[jid]}' ({joint.shortname()}, nq={joint.nq}, nv={joint.nv})")
    if bad:
        raise RobotModelError(
            "the flexible-joint model needs 1-DoF revolute joints with nq == nv; unsupported: "
            + ", ".join(bad)
            + ". Lock them with `locked_joints` in the parameter file (prismatic joints, "
            "grippers) or load the robot without a free-flyer root joint."
        )


#: |limit| at or above this is Pinocchio's "no limit" (it fills missing limits with +-max double).
_NO_LIMIT = 1e300


def urdf_joint_range(model: pin.Model) -> tuple[FloatArray, dict[str, str]]:
    """Honest joint ranges [rad] of a model's 1-DoF joints, shape (nv, 2), and notes on them.

    A URDF gives revolute limits in ``<limit lower upper>``; some robots give none, or
    ``lower == upper`` (example-robot-data's ``double_pendulum``: 0/0), which would make every
    configuration but one "out of range". Such joints, and limits that are non-finite or
    inverted, are unlimited: (-inf, inf), with a note saying so.

    Args:
        model: Pinocchio model whose joints all have ``nq == nv == 1``.

    Returns:
        (ranges, notes): rows (lo, hi) in configuration order; joint name -> note, for each
        joint made unlimited.
    """
    lo = np.array(model.lowerPositionLimit, dtype=float)
    hi = np.array(model.upperPositionLimit, dtype=float)
    names = list(model.names)[1:]
    notes = {}
    for i in range(model.nq):
        if not (np.isfinite(lo[i]) and np.isfinite(hi[i])) or max(abs(lo[i]), abs(hi[i])) >= _NO_LIMIT:
            why = "gives no limit"
        elif lo[i] >= hi[i]:
            why = f"gives lower = {lo[i]:g}, upper = {hi[i]:g} (no range)"
        else:
            continue
        lo[i], hi[i] = -np.inf, np.inf
        notes[names[i]] = (
            f"joint '{names[i]}': the URDF {why}; treated as unlimited (bound it with "
            f"[sea.per_joint.{names[i]}] joint_range = [lo, hi])"
        )
    out = np.stack((lo, hi), axis=1)
    out.setflags(write=False)
    return out, notes


class SeaRobot:
    """A robot with one series elastic actuator per joint.

    Args:
        model: Pinocchio model whose joints are all revolute (``nq == nv == n``).
        params: SEA parameters, one entry per joint.
        name: Short name (for reports).
        urdf_path: Where the URDF came from, if anywhere.
        visual_model: Optional Pinocchio visual geometry model (for the viewer).
        collision_model: Optional collision geometry model.
        package_dirs: Mesh search paths used to build the geometry models.
        notes: What the loader adjusted or assumed (e.g. URDF limits treated as unlimited).
        defaults: What the robot's default experiment runs (its file's ``[defaults]``).

    Raises:
        RobotModelError: Unsupported joints, or a mass matrix that is not positive definite
            at the rest configuration (e.g. a massless link).
        DimensionError: Parameter vectors whose length differs from the joint count.
    """

    def __init__(
        self,
        model: pin.Model,
        params: SeaParameters,
        *,
        name: str = "robot",
        urdf_path: str | Path | None = None,
        visual_model: pin.GeometryModel | None = None,
        collision_model: pin.GeometryModel | None = None,
        package_dirs: tuple[str, ...] = (),
        notes: tuple[str, ...] = (),
        defaults: RobotDefaults | None = None,
    ) -> None:
        check_supported_joints(model)
        if params.n != model.nv:
            raise DimensionError(
                f"the SEA parameters describe {params.n} joints but the robot '{name}' has "
                f"{model.nv} revolute joints {list(model.names)[1:]}; give one value per joint"
            )
        if np.any(model.armature != 0):
            raise RobotModelError(
                f"model.armature={model.armature.tolist()} is non-zero: that is the rigid-joint "
                "approximation. Give the rotor inertia as SEA 'motor_inertia' instead."
            )
        self.model = model
        self.data = model.createData()
        self.params = params
        self.name = name
        self.urdf_path = None if urdf_path is None else str(urdf_path)
        self.visual_model = visual_model
        self.collision_model = collision_model
        self.package_dirs = package_dirs
        self.notes = tuple(notes)
        self.defaults = RobotDefaults() if defaults is None else defaults
        self._check_mass_matrix(self.q_star)

    # ------------------------------------------------------------------ basics
    @property
    def n(self) -> int:
        """Number of elastic joints (``model.nv``)."""
        return int(self.model.nv)

    @property
    def q_star(self) -> FloatArray:
        """Rest configuration q* [rad]."""
        assert self.params.q_star is not None
        return self.params.q_star

    @property
    def joint_names(self) -> list[str]:
        """Names of the joints, in configuration order."""
        return list(self.model.names)[1:]

    @property
    def joint_range(self) -> FloatArray:
        """Admissible joint ranges [rad], shape (n, 2), rows (lo, hi); -inf/inf = unbounded.

        The parameter file's ``joint_range`` where given, else the URDF limits, with joints
        whose URDF gives no range (none, or lower == upper) unlimited (:func:`urdf_joint_range`).
        """
        if self.params.joint_range is not None:
            return self.params.joint_range
        return urdf_joint_range(self.model)[0]

    @property
    def has_gravity(self) -> bool:
        """Whether gravity produces joint torques anywhere (checked at q* and two other points)."""
        rng = np.random.default_rng(0)
        for q in (self.q_star, rng.uniform(-1, 1, self.n), rng.uniform(-1, 1, self.n)):
            if np.max(np.abs(self.gravity(q))) > 1e-12:
                return True
        return False

    def replace(self, **changes: object) -> SeaRobot:
        """Return the same robot with some SEA parameters changed (see :meth:`SeaParameters.replace`)."""
        return SeaRobot(
            self.model,
            self.params.replace(**changes),
            name=self.name,
            urdf_path=self.urdf_path,
            visual_model=self.visual_model,
            collision_model=self.collision_model,
            package_dirs=self.package_dirs,
            notes=self.notes,
            defaults=self.defaults,
        )

    def with_stiffness(self, stiffness: ArrayLike) -> SeaRobot:
        """Return the same robot with a different spring stiffness K [Nm/rad]."""
        return self.replace(stiffness=as_vector(stiffness, self.n, "stiffness"))

    def _q(self, q: ArrayLike, name: str = "q") -> FloatArray:
        arr = np.asarray(q, dtype=float)
        if arr.shape != (self.n,):
            raise DimensionError(f"{name} has shape {arr.shape}, expected ({self.n},)")
        return arr

    def _check_mass_matrix(self, q: FloatArray) -> None:
        M = self.mass_matrix(q)
        w, v = np.linalg.eigh(M)
        if not np.all(np.isfinite(w)) or w[0] <= 1e-12 * max(abs(w[-1]), 1e-300):
            joints = [self.joint_names[i] for i in np.flatnonzero(np.abs(v[:, 0]) > 0.1)]
            raise RobotModelError(
                f"mass matrix M(q*) of '{self.name}' is singular or indefinite (eigenvalues "
                f"{w.tolist()}); the joints {joints} move a massless link. Give every link "
                "a positive mass and inertia in the URDF."
            )

    # ------------------------------------------------------------ rigid-body terms
    def mass_matrix(self, q: ArrayLike) -> FloatArray:
        """Link-side mass matrix M(q) [kg m^2], shape (n, n), from CRBA."""
        M = pin.crba(self.model, self.data, self._q(q))
        return np.triu(M) + np.triu(M, 1).T

    def nonlinear_effects(self, q: ArrayLike, v: ArrayLike) -> FloatArray:
        """n(q, v) = c(q, v) + g(q) [Nm]."""
        return np.array(pin.nonLinearEffects(self.model, self.data, self._q(q), self._q(v, "v")))

    def gravity(self, q: ArrayLike) -> FloatArray:
        """Generalised gravity g(q) [Nm]."""
        return np.array(pin.computeGeneralizedGravity(self.model, self.data, self._q(q)))

    def gravity_jacobian(self, q: ArrayLike) -> FloatArray:
        """dg/dq(q) [Nm/rad], shape (n, n) (Pinocchio's generalized-gravity derivatives)."""
        return np.array(pin.computeGeneralizedGravityDerivatives(self.model, self.data, self._q(q)))

    def rnea(self, q: ArrayLike, v: ArrayLike, a: ArrayLike) -> FloatArray:
        """Inverse dynamics M(q)a + n(q, v) [Nm]."""
        return np.array(pin.rnea(self.model, self.data, self._q(q), self._q(v, "v"), self._q(a, "a")))

    def coriolis_matrix(self, q: ArrayLike, v: ArrayLike) -> FloatArray:
        """Coriolis matrix C(q, v) with C v = c(q, v) and dM/dt = C + C^T."""
        return np.array(pin.computeCoriolisMatrix(self.model, self.data, self._q(q), self._q(v, "v")))

    def effective_stiffness(self, q: ArrayLike | None = None) -> FloatArray:
        """Effective stiffness K_eff = K + dg/dq(q) [Nm/rad] (SPEC §2).

        The stiffness of the linearised link dynamics with motors held; q defaults to q*.
        """
        q = self.q_star if q is None else self._q(q)
        return np.diag(self.params.stiffness) + self.gravity_jacobian(q)

    def theta_star(self) -> FloatArray:
        """Motor positions that hold q* against gravity: theta* = q* + K^-1 g(q*) [rad]."""
        return self.q_star + self.gravity(self.q_star) / self.params.stiffness

    # ------------------------------------------------------------------ energy
    def total_energy(self, q: ArrayLike, dq: ArrayLike, theta: ArrayLike, dtheta: ArrayLike) -> float:
        """Total energy [J] (SPEC §1): kinetic (links and motors) + spring + gravity potential."""
        q, dq = self._q(q), self._q(dq, "dq")
        theta, dtheta = self._q(theta, "theta"), self._q(dtheta, "dtheta")
        M = self.mass_matrix(q)
        K = self.params.stiffness
        B = self.params.motor_inertia
        delta = theta - q
        potential = float(pin.computePotentialEnergy(self.model, self.data, q))
        return float(0.5 * dq @ M @ dq + 0.5 * dtheta @ (B * dtheta) + 0.5 * delta @ (K * delta)) + potential

    def __repr__(self) -> str:
        return (
            f"SeaRobot(name={self.name!r}, n={self.n}, stiffness={self.params.stiffness.tolist()}, "
            f"motor_inertia={self.params.motor_inertia.tolist()})"
        )
