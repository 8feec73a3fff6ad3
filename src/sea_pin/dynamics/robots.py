"""Bundled robots and the loader for any URDF plus SEA parameter file.

A parameter file is TOML::

    name = "my-arm"
    urdf = "my_arm.urdf"            # relative to this file; or
    # example_robot_data = "ur5"    # a robot shipped by example-robot-data (offline)
    locked_joints = { gripper = 0.0 }   # joints removed through Pinocchio's reduced model

    [sea]      # stiffness, damping, motor_inertia, gear_ratio, deflection_limit, torque_limit
    [controller]   # kp, kd ("critical" or values), rate_hz
    [rest]     # q_star
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ..errors import ParameterError, RobotFileError, RobotModelError
from .model import SeaRobot, check_supported_joints
from .parameters import SeaParameters

#: Short names of the bundled robots and their parameter files (in :func:`urdf_dir`).
BUNDLED_ROBOTS: dict[str, str] = {
    "paper-sim": "paper_sim.toml",
    "paper-hw": "paper_hw.toml",
    "ur5": "ur5.toml",
    "panda": "panda.toml",
}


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
    """Short names accepted by :func:`load_robot` (those whose files are present)."""
    folder = urdf_dir()
    return [name for name, f in BUNDLED_ROBOTS.items() if (folder / f).is_file()]


def read_toml(path: Path, what: str) -> dict[str, Any]:
    """Read a TOML file, turning I/O and syntax errors into :class:`RobotFileError`."""
    if not path.is_file():
        raise RobotFileError(f"{what} '{path}' does not exist; check the path")
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise RobotFileError(f"{what} '{path}' is not valid TOML: {exc}") from exc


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
    raise RobotFileError(
        f"robot {text!r} is neither a bundled name {sorted(BUNDLED_ROBOTS)} nor a .urdf/.toml path"
    )


def _load_pinocchio(
    spec: Mapping[str, Any], base: Path, urdf_override: Path | None
) -> tuple[pin.Model, Any, Any, Path | None, tuple[str, ...]]:
    if urdf_override is None and "example_robot_data" in spec:
        import example_robot_data as erd

        name = spec["example_robot_data"]
        try:
            wrapper = erd.load(name)
        except Exception as exc:
            raise RobotFileError(f"example-robot-data has no robot {name!r}: {exc}") from exc
        urdf_path = Path(wrapper.urdf) if getattr(wrapper, "urdf", None) else None
        pkg: tuple[str, ...] = ()
        return wrapper.model, wrapper.visual_model, wrapper.collision_model, urdf_path, pkg
    if urdf_override is not None:
        urdf_path = urdf_override
    elif "urdf" in spec:
        urdf_path = (base / spec["urdf"]).resolve()
    else:
        raise ParameterError("parameter file needs 'urdf = \"path.urdf\"' or 'example_robot_data'")
    if not urdf_path.is_file():
        raise RobotFileError(f"URDF '{urdf_path}' does not exist; check 'urdf' in the parameter file")
    pkg = (str(urdf_path.parent),)
    try:
        model, collision, visual = pin.buildModelsFromUrdf(str(urdf_path), package_dirs=list(pkg))
    except (ValueError, RuntimeError) as exc:
        raise RobotFileError(f"URDF '{urdf_path}' could not be parsed: {exc}") from exc
    return model, visual, collision, urdf_path, pkg


def _lock_joints(model: pin.Model, visual: Any, collision: Any, locked: Mapping[str, float]) -> Any:
    if not locked:
        return model, visual, collision
    ids, q_ref = [], pin.neutral(model)
    for name, value in locked.items():
        if not model.existJointName(name):
            raise ParameterError(
                f"locked_joints names '{name}', which the robot does not have; joints: "
                f"{list(model.names)[1:]}"
            )
        jid = model.getJointId(name)
        ids.append(jid)
        joint = model.joints[jid]
        q_ref[joint.idx_q : joint.idx_q + joint.nq] = value
    geoms = [g for g in (visual, collision) if g is not None]
    if geoms:
        reduced, reduced_geoms = pin.buildReducedModel(model, geoms, ids, q_ref)
        out = list(reduced_geoms) + [None] * (2 - len(reduced_geoms))
        return reduced, out[0], out[1]
    return pin.buildReducedModel(model, ids, q_ref), None, None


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
    model, visual, collision, urdf_path, pkg = _load_pinocchio(spec, param_file.parent, urdf_override)
    model, visual, collision = _lock_joints(model, visual, collision, spec.get("locked_joints", {}))
    try:
        check_supported_joints(model)
    except RobotModelError as exc:
        raise RobotModelError(f"{param_file.name}: {exc}") from None
    if isinstance(params, SeaParameters):
        sea = params
    else:
        names = tuple(model.names)[1:]
        sea = SeaParameters.from_mapping(spec, joint_names=names, source=str(param_file))
        declared = spec.get("sea", {}).get("joints")
        if declared is not None and tuple(declared) != names:
            raise ParameterError(
                f"{param_file}: [sea] joints {list(declared)} do not match the robot's joints "
                f"{list(names)} (order matters)"
            )
    if overrides:
        # kd=None means "critically damped"; every other override is a per-joint vector
        sea = sea.replace(**{k: v if v is None else np.asarray(v, float) for k, v in overrides.items()})
    return SeaRobot(
        model,
        sea,
        name=str(spec.get("name", Path(str(robot)).stem)),
        urdf_path=urdf_path,
        visual_model=visual,
        collision_model=collision,
        package_dirs=pkg,
    )
