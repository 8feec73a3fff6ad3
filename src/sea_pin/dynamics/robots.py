"""Bundled robots and the loader for any URDF plus SEA parameter file.

A parameter file is TOML; :mod:`sea_pin.dynamics.schema` lists every table and key, with its
unit, default and meaning (``sea-pin init-params ROBOT --out FILE`` writes a commented one)::

    name = "my-arm"
    urdf = "my_arm.urdf"            # relative to this file; or
    # example_robot_data = "ur5"    # a robot shipped by example-robot-data (offline)
    locked_joints = { gripper = 0.0 }   # joints removed through Pinocchio's reduced model

    [sea]          # joints, stiffness, damping, motor_inertia, gear_ratio, deflection_limit,
                   # torque_limit, joint_range, stiffness_range; [sea.per_joint.NAME] overrides
    [controller]   # kp, kd ("critical" or values), rate_hz
    [rest]         # q_star
    [motor]        # torque_constant, winding_resistance, gearbox_efficiency (energy study)
    [defaults]     # amplitude, seed_direction: what the robot's default experiment runs
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from .._validation import FloatArray, did_you_mean
from ..errors import ParameterError, RobotFileError, RobotModelError
from . import schema
from .model import RobotDefaults, SeaRobot, check_supported_joints, urdf_joint_range
from .parameters import SeaParameters


def urdf_dir() -> Path:
    """Folder holding the bundled URDFs and parameter files."""
    here = Path(__file__).resolve().parents[1]  # the sea_pin package
    for candidate in (here / "urdf", here.parents[1] / "urdf"):
        if (candidate / "paper_sim.toml").is_file():
            return candidate
    raise RobotFileError(
        f"bundled robot files not found next to {here}; reinstall sea_pin (pip install -e .)"
    )


def bundled_robot_names() -> list[str]:
    """Short names accepted by :func:`~sea_pin.load_robot`: one per bundled parameter file.

    The files are those of :func:`~sea_pin.dynamics.robots.urdf_dir`.
    """
    return list(BUNDLED_ROBOTS)


def _find_bundled() -> dict[str, str]:
    """Name -> parameter file of every robot in :func:`urdf_dir` (its ``name``, else the file's stem)."""
    try:
        folder = urdf_dir()
    except RobotFileError:
        return {}
    found = {}
    for path in sorted(folder.glob("*.toml")):
        found[str(read_toml(path, "bundled parameter file").get("name", path.stem))] = path.name
    return found


def example_robot_data_names() -> list[str]:
    """Names of the robots the installed example-robot-data package can load (offline)."""
    from example_robot_data.robots_loader import ROBOTS

    return sorted(ROBOTS)


def read_toml(path: Path, what: str) -> dict[str, Any]:
    """Read a TOML file, turning I/O and syntax errors into :class:`RobotFileError`."""
    if not path.is_file():
        raise RobotFileError(f"{what} '{path}' does not exist; check the path")
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise RobotFileError(f"{what} '{path}' is not valid TOML: {exc}") from exc


#: Short names of the bundled robots -> their parameter files in :func:`urdf_dir`: every
#: ``*.toml`` there, by its ``name`` (a new bundled robot is one parameter file and its URDF).
BUNDLED_ROBOTS: dict[str, str] = _find_bundled()


def _resolve_parameter_file(robot: str | Path) -> tuple[Path, Path | None]:
    """Return (parameter file, URDF path given directly or None)."""
    text = str(robot)
    if text in BUNDLED_ROBOTS:
        return urdf_dir() / BUNDLED_ROBOTS[text], None
    path = Path(text)
    if path.suffix == ".toml":
        return path, None
    if path.suffix == ".urdf":
        if not path.is_file():
            raise RobotFileError(f"URDF '{path}' does not exist; check the path")
        beside = path.with_suffix(".toml")
        if beside.is_file():
            return beside, path
        raise RobotFileError(
            f"no SEA parameters for '{path}': put a parameter file '{beside.name}' beside it "
            "or pass one explicitly (--params FILE / params=...)"
        )
    hint = (
        f'write a parameter file with example_robot_data = "{text}" (sea-pin init-params {text} '
        f'--out {text}.toml writes a complete one) and pass that file'
        if text in example_robot_data_names()
        else "for an example-robot-data robot write a parameter file with example_robot_data = "
        "\"NAME\" (sea-pin init-params NAME --out FILE writes one)"
    )
    raise RobotFileError(
        f"robot {text!r} is neither a bundled name {bundled_robot_names()}"
        f"{did_you_mean(text, BUNDLED_ROBOTS)} nor a .urdf/.toml path; {hint}"
    )


@dataclass(frozen=True)
class RobotDescription:
    """A robot's Pinocchio models as loaded, before any joint is locked.

    Attributes:
        model: The kinematic and inertial model.
        visual_model: Visual geometry (or ``None``).
        collision_model: Collision geometry (or ``None``).
        urdf_path: Where the URDF came from, if anywhere.
        package_dirs: Mesh search paths.
        reference: Named reference configurations (full ``model.nq`` vectors): SRDF entries
            such as "half_sitting" or "arm_up", and example-robot-data's ``q0`` as "q0".
    """

    model: pin.Model
    visual_model: Any
    collision_model: Any
    urdf_path: Path | None
    package_dirs: tuple[str, ...] = ()
    reference: dict[str, FloatArray] = field(default_factory=dict)


def _srdf_references(model: pin.Model, urdf_path: Path) -> dict[str, FloatArray]:
    """Reference configurations of an SRDF beside the URDF (``NAME.srdf`` or ``../srdf/NAME.srdf``)."""
    for srdf in (urdf_path.with_suffix(".srdf"), urdf_path.parent.parent / "srdf" / f"{urdf_path.stem}.srdf"):
        if srdf.is_file():
            try:
                pin.loadReferenceConfigurations(model, str(srdf), False)
            except (ValueError, RuntimeError):
                return {}
            return {item.key(): np.array(item.data()) for item in model.referenceConfigurations}
    return {}


def load_description(
    spec: Mapping[str, Any], base: Path, urdf_override: Path | None = None
) -> RobotDescription:
    """Load the Pinocchio models a parameter file names (``urdf`` or ``example_robot_data``).

    Args:
        spec: The parameter file (only ``urdf`` / ``example_robot_data`` are read).
        base: Folder that a relative ``urdf`` path is relative to.
        urdf_override: Use this URDF instead of the file's.

    Raises:
        RobotFileError: Unknown example-robot-data name, missing or unparsable URDF.
        ParameterError: Neither ``urdf`` nor ``example_robot_data`` given.
    """
    if urdf_override is None and "example_robot_data" in spec:
        import example_robot_data as erd

        name = spec["example_robot_data"]
        if name not in example_robot_data_names():
            raise RobotFileError(
                f"example_robot_data = {name!r} is not a robot of example-robot-data"
                f"{did_you_mean(name, example_robot_data_names())}; it has: {example_robot_data_names()}"
            )
        try:
            wrapper = erd.load(name)
        except Exception as exc:  # the loaders raise anything from missing meshes to SRDF errors
            raise RobotFileError(f"example-robot-data could not load {name!r}: {exc}") from exc
        urdf_path = Path(wrapper.urdf) if getattr(wrapper, "urdf", None) else None
        model = wrapper.model
        reference = {item.key(): np.array(item.data()) for item in model.referenceConfigurations}
        q0 = getattr(wrapper, "q0", None)
        if q0 is not None and np.shape(q0) == (model.nq,):
            reference["q0"] = np.array(q0, dtype=float)
        return RobotDescription(
            model, wrapper.visual_model, wrapper.collision_model, urdf_path, (), reference
        )
    if urdf_override is not None:
        urdf_path = urdf_override
    elif "urdf" in spec:
        urdf_path = (base / spec["urdf"]).resolve()
    else:
        raise ParameterError(
            "the parameter file needs 'urdf = \"path.urdf\"' (relative to the file) or "
            "'example_robot_data = \"NAME\"' at its top level"
        )
    if not urdf_path.is_file():
        raise RobotFileError(f"URDF '{urdf_path}' does not exist; check 'urdf' in the parameter file")
    pkg = (str(urdf_path.parent),)
    try:
        model, collision, visual = pin.buildModelsFromUrdf(str(urdf_path), package_dirs=list(pkg))
    except (ValueError, RuntimeError) as exc:
        raise RobotFileError(f"URDF '{urdf_path}' could not be parsed: {exc}") from exc
    return RobotDescription(model, visual, collision, urdf_path, pkg, _srdf_references(model, urdf_path))


def locked_configuration(model: pin.Model, name: str, value: float | list[float]) -> FloatArray:
    """Configuration values [rad or m] that hold joint ``name`` at ``value`` (``locked_joints``).

    A number is the joint's position (for a continuous joint, nq = 2, its angle: cos, sin);
    a list gives all ``nq`` configuration values (a free-flyer: x, y, z, qx, qy, qz, qw).

    Raises:
        ParameterError: Unknown joint, or a value that does not fit the joint.
    """
    joints = list(model.names)[1:]
    if not model.existJointName(name):
        raise ParameterError(
            f"locked_joints names '{name}'{did_you_mean(name, joints)}, which the robot does not have; "
            f"joints: {joints}"
        )
    joint = model.joints[model.getJointId(name)]
    values = np.atleast_1d(np.asarray(value, dtype=float))
    if values.shape == (1,) and joint.nq == 2 and joint.nv == 1:
        values = np.array([np.cos(values[0]), np.sin(values[0])])
    if values.shape == (1,) and joint.nq > 1:
        raise ParameterError(
            f"locked_joints {name} = {value!r}: joint '{name}' ({joint.shortname()}) has nq = {joint.nq} "
            f"configuration values; give a list of {joint.nq} numbers, e.g. "
            f"{np.round(pin.neutral(model)[joint.idx_q : joint.idx_q + joint.nq], 6).tolist()}"
        )
    if values.shape != (joint.nq,):
        raise ParameterError(
            f"locked_joints {name} = {value!r} has {values.size} values; joint '{name}' "
            f"({joint.shortname()}) needs {'one number' if joint.nq == 1 else f'{joint.nq} numbers'}"
        )
    return values


def lock_joints(model: pin.Model, visual: Any, collision: Any, locked: Mapping[str, Any]) -> Any:
    """Remove the ``locked_joints`` from a model (Pinocchio's reduced model) and its geometries.

    Args:
        model: The full model.
        visual: Visual geometry model or ``None``; likewise ``collision``.
        collision: Collision geometry model or ``None``.
        locked: Joint name -> position (see :func:`locked_configuration`).

    Returns:
        (model, visual, collision) without the locked joints.
    """
    if not locked:
        return model, visual, collision
    ids, q_ref = [], pin.neutral(model)
    for name, value in locked.items():
        values = locked_configuration(model, name, value)
        jid = model.getJointId(name)
        ids.append(jid)
        joint = model.joints[jid]
        q_ref[joint.idx_q : joint.idx_q + joint.nq] = values
    geoms = [g for g in (visual, collision) if g is not None]
    try:
        if geoms:
            reduced, reduced_geoms = pin.buildReducedModel(model, geoms, ids, q_ref)
            out = list(reduced_geoms) + [None] * (2 - len(reduced_geoms))
            return reduced, out[0], out[1]
        return pin.buildReducedModel(model, ids, q_ref), None, None
    except (ValueError, RuntimeError) as exc:
        raise RobotModelError(
            f"Pinocchio could not remove the locked_joints {list(locked)} from the model: {exc}. "
            "Lock fewer joints, or fix the URDF (e.g. a joint and a link with the same name)"
        ) from exc


def load_robot(
    robot: str | Path = "paper-sim",
    params: str | Path | Mapping[str, Any] | SeaParameters | None = None,
    **overrides: Any,
) -> SeaRobot:
    """Load a bundled robot by name, or any URDF with its SEA parameter file.

    Args:
        robot: ``"paper-sim"``, ``"paper-hw"``, ``"ur5"``, ``"panda"``, a parameter ``.toml``
            file, or a ``.urdf`` (whose parameters are ``params`` or the ``.toml`` beside it).
        params: Parameter file, mapping, or :class:`SeaParameters` overriding the robot's own.
        **overrides: SEA parameters to change, e.g. ``stiffness=[7.0, 2.4]``.

    Returns:
        The robot.

    Raises:
        RobotFileError: Missing or unreadable files.
        RobotModelError: Joints the flexible-joint model cannot handle.
        ParameterError: Bad parameter values.
    """
    explicit = params is not None and not isinstance(params, SeaParameters | Mapping)
    if explicit and str(robot).endswith(".urdf"):
        if not Path(str(robot)).is_file():
            raise RobotFileError(f"URDF '{robot}' does not exist; check the path")
        urdf_override: Path | None = Path(str(robot))
        param_file = Path(str(params))
    else:
        param_file, urdf_override = _resolve_parameter_file(robot)
        if explicit:
            param_file = Path(str(params))
    spec = read_toml(param_file, "parameter file")
    if isinstance(params, Mapping):
        spec = {**spec, **params}
    schema.validate(spec, str(param_file))
    desc = load_description(spec, param_file.parent, urdf_override)
    model, visual, collision = lock_joints(
        desc.model, desc.visual_model, desc.collision_model, spec.get("locked_joints", {})
    )
    try:
        check_supported_joints(model)
    except RobotModelError as exc:
        raise RobotModelError(f"{param_file.name}: {exc}") from None
    urdf_range, range_notes = urdf_joint_range(model)
    joints = list(model.names)[1:]
    notes = []
    if np.any(model.armature != 0):
        # Some loaders (example-robot-data's talos_arm) fill it in; the SEA motor is its own state.
        notes.append(
            f"the model's armature {np.asarray(model.armature).tolist()} kg m^2 is dropped: the "
            "flexible-joint model keeps the motors as their own state ([sea] motor_inertia)"
        )
        model.armature = np.zeros(model.nv)
    if isinstance(params, SeaParameters):
        sea = params
    else:
        sea = SeaParameters.from_mapping(
            spec,
            joint_names=joints,
            source=str(param_file),
            defaults={"joint_range": urdf_range},
        )
    if overrides:
        # kd=None means "critically damped"; every other override is a per-joint vector
        sea = sea.replace(**{k: v if v is None else np.asarray(v, float) for k, v in overrides.items()})
    # The model's limits become the honest ones, so every reader of them agrees with joint_range.
    joint_range = urdf_range if sea.joint_range is None else sea.joint_range
    model.lowerPositionLimit = joint_range[:, 0].copy()
    model.upperPositionLimit = joint_range[:, 1].copy()
    notes += [n for j, n in range_notes.items() if np.all(np.isinf(joint_range[joints.index(j)]))]
    return SeaRobot(
        model,
        sea,
        name=str(spec.get("name", Path(str(robot)).stem)),
        urdf_path=desc.urdf_path,
        visual_model=visual,
        collision_model=collision,
        package_dirs=desc.package_dirs,
        notes=tuple(notes),
        defaults=RobotDefaults.from_mapping(spec.get("defaults", {}), str(param_file)),
    )


def robot_defaults(robot: str | Path | SeaRobot) -> RobotDefaults:
    """A robot's ``[defaults]``: of a robot object, or read from its parameter file alone.

    Args:
        robot: A robot, a bundled name, a parameter ``.toml`` or a ``.urdf`` with its ``.toml``
            beside it (the URDF is not loaded).

    Raises:
        RobotFileError: The parameter file is missing or unreadable.
        ParameterError: A bad ``[defaults]`` table.
    """
    if isinstance(robot, SeaRobot):
        return robot.defaults
    param_file, _ = _resolve_parameter_file(robot)
    spec = read_toml(param_file, "parameter file")
    schema.validate(spec, str(param_file))
    return RobotDefaults.from_mapping(spec.get("defaults", {}), str(param_file))
