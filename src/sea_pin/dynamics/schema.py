"""The parameter-file schema: every table and key, with its type, unit, default and meaning.

This module is the one description of the robot parameter file (``robot.toml``). It

* checks the structure of a parsed file (:func:`validate`): unknown tables and keys anywhere are
  errors with a "did you mean", and every value must have its key's type;
* checks per-joint values (:meth:`Key.vector`, used by :class:`~sea_pin.dynamics.parameters.SeaParameters`);
* gives the comments that ``sea-pin init-params`` writes above every key (:meth:`Key.comment_lines`);
* renders the "Parameter file reference" page of the documentation (:func:`reference_markdown`).

A test keeps the page and the ``init-params`` comments equal key by key.
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validation import FloatArray, as_positive_vector, as_vector, reject_unknown
from ..errors import ParameterError

#: Tables of a parameter file ("" is the top level) and what each holds.
TABLES: dict[str, str] = {
    "": "Which robot model to load and which of its joints to remove.",
    "sea": "The series elastic actuators: springs, motor inertias and limits, one entry per joint.",
    "sea.per_joint.NAME": (
        "Overrides for single joints by name. Every per-joint key of [sea], [controller], [rest] "
        "and [motor] may appear, with one value for that joint, e.g. [sea.per_joint.elbow_joint] "
        "with stiffness = 150.0. Keys not given in their own table take their default first."
    ),
    "controller": "The motor PD controller (paper eq. 19-20).",
    "rest": "The rest configuration the robot oscillates about.",
    "motor": (
        "The electrical motor model of the energy study (SPEC section 10): current "
        "i = tau_m / (G k_t eta) with G = [sea] gear_ratio, copper loss R i^2. The defaults are "
        "one maxon EC 45 flat 70 W motor (24 V winding: k_t = 40.4 mNm/A, R = 0.573 Ohm, "
        "catalogue values) behind a harmonic drive of efficiency 0.8 (catalogue curves give 70-85 % "
        "near rated load): assumptions, replace them by your actuator's data."
    ),
    "defaults": (
        "What the robot's default experiment runs when a command or an experiment file gives no "
        "value (sea-pin simulate, sweep, compare and design): the excitation's amplitude target and "
        "the direction of the initial velocity seed."
    ),
}

#: How each kind of value is written, for messages and the reference.
KIND_TEXT: dict[str, str] = {
    "string": "string",
    "path": "path (string)",
    "joint-map": "table {joint = number or list}",
    "names": "list of joint names",
    "per-joint": "number or list (one per joint)",
    "per-joint-range": "[lo, hi] or list of [lo, hi] (one per joint)",
    "gains": '"critical", number or list (one per joint)',
    "range": "[low, high]",
    "number": "number",
    "overrides": "tables [sea.per_joint.NAME]",
    "direction": '"modeN" or list of numbers (one per joint)',
}

#: Value checks: name -> (allow_zero, allow_inf, at most one).
_CHECKS: dict[str, tuple[bool, bool, bool]] = {
    "positive": (False, False, False),
    "non-negative": (True, False, False),
    "positive, inf = no limit": (False, True, False),
    "in (0, 1]": (False, False, True),
}


@dataclass(frozen=True)
class Key:
    """One key of the parameter file.

    Attributes:
        table: Table holding it ("" = top level, "sea", "controller", "rest", "motor").
        name: Key name.
        kind: Kind of value (a key of :data:`KIND_TEXT`).
        unit: Unit ("-" for a ratio, "" where none applies).
        default: Value used when the key is absent (``None`` if required or without value).
        default_text: The default as the reference states it.
        meaning: What the value means.
        check: Admissible values ("" = any finite; else a key of :data:`_CHECKS`, or
            "lo < hi" for ranges).
        required: Whether a file must give it.
    """

    table: str
    name: str
    kind: str
    unit: str
    default: Any
    default_text: str
    meaning: str
    check: str = ""
    required: bool = False

    @property
    def path(self) -> str:
        """Dotted path, e.g. ``"sea.stiffness"`` (top-level keys: just the name)."""
        return f"{self.table}.{self.name}" if self.table else self.name

    @property
    def type_text(self) -> str:
        """The kind of value and its admissible values, e.g. "number or list (...), positive"."""
        return KIND_TEXT[self.kind] + (f", {self.check}" if self.check else "")

    @property
    def per_joint(self) -> bool:
        """Whether the key holds one value per joint (and may appear in [sea.per_joint.NAME])."""
        return self.kind in ("per-joint", "per-joint-range", "gains")

    def comment_lines(self, width: int = 98) -> list[str]:
        """The TOML comment ``sea-pin init-params`` writes above the key.

        First the meaning (wrapped), then ``type: ...; unit: ...; default: ...`` on one line.
        """
        head = textwrap.wrap(f"{self.name}: {self.meaning}", width - 2, subsequent_indent="  ")
        return [f"# {line}" for line in head] + [
            f"#   type: {self.type_text}; unit: {self.unit or '-'}; default: {self.default_text}"
        ]

    def vector(self, value: ArrayLike, n: int) -> FloatArray:
        """``value`` as a checked read-only per-joint vector of length ``n`` (scalars broadcast).

        Raises:
            DimensionError: Wrong length.
            ParameterError: A value outside :attr:`check`.
        """
        if self.check not in _CHECKS:
            return as_vector(value, n, self.name)
        allow_zero, allow_inf, at_most_one = _CHECKS[self.check]
        arr = as_positive_vector(
            value, n, self.name, allow_zero=allow_zero, allow_inf=allow_inf, unit=self.unit
        )
        if at_most_one and np.any(arr > 1.0):
            raise ParameterError(
                f"{self.name}={arr.tolist()}: entries {np.flatnonzero(arr > 1.0).tolist()} exceed 1; "
                f"expected values {self.check} [{self.unit}] (1 = lossless); fix the parameter file"
            )
        return arr


#: Every key of a parameter file, table by table, in the order ``init-params`` writes them.
KEYS: tuple[Key, ...] = (
    Key("", "name", "string", "", None, "the file name without .toml",
        "Short robot name used in reports, summary.json and the viewer."),
    Key("", "urdf", "path", "", None, "none: give urdf or example_robot_data",
        "URDF of the robot, relative to this file; meshes are searched beside it. Give exactly one "
        "of urdf and example_robot_data."),
    Key("", "example_robot_data", "string", "", None, "none: give urdf or example_robot_data",
        'Name of a robot of the example-robot-data package (loaded offline), e.g. "ur10".'),
    Key("", "locked_joints", "joint-map", "rad (m for prismatic)", {}, "{} (no joint locked)",
        "Joints removed through Pinocchio's reduced model and held at the given position: a number, "
        "or a list of the joint's configuration values (a free-flyer: x, y, z, qx, qy, qz, qw; a "
        "continuous joint: an angle or cos, sin). Every joint that is left must be a 1-DoF "
        "revolute joint, and every one of them is elastic."),
    Key("sea", "joints", "names", "", None, "the robot's joints after locked_joints",
        "Names of the elastic joints in model order; a check: it must list exactly the joints "
        "left after locked_joints."),
    Key("sea", "stiffness", "per-joint", "Nm/rad", None, "required",
        "Spring stiffness K of each SEA (paper eq. 15).", "positive", required=True),
    Key("sea", "damping", "per-joint", "Nms/rad", 0.0, "0 (undamped springs)",
        "Spring damping D (eq. 15); 0 makes the motor filter algebraic.", "non-negative"),
    Key("sea", "motor_inertia", "per-joint", "kg m^2", None, "required",
        "Motor inertia B on the link side: rotor inertia x gear_ratio^2 (eq. 14). It is the "
        "motor's own state, never added to the link inertia.", "positive", required=True),
    Key("sea", "gear_ratio", "per-joint", "-", 1.0, "1",
        "Gear ratio G: motor angle / link angle. Used for rotor-side quantities and the motor "
        "current of the energy study.", "positive"),
    Key("sea", "deflection_limit", "per-joint", "rad", math.inf, "inf (no limit)",
        "Admissible spring deflection |theta - q|; a run exceeding it reports status \"limit\".",
        "positive, inf = no limit"),
    Key("sea", "torque_limit", "per-joint", "Nm", math.inf, "inf (no limit)",
        "Admissible motor torque |tau_m| on the link side, e.g. the URDF effort limit; a run "
        "exceeding it reports status \"limit\".", "positive, inf = no limit"),
    Key("sea", "joint_range", "per-joint-range", "rad", None,
        "the URDF limits; unlimited where the URDF gives none or lower == upper",
        "Admissible joint range [lo, hi] (one pair for every joint, or one pair per joint; "
        "-inf/inf = unbounded). Overrides URDF limits that are missing or meaningless; a run "
        "leaving the range reports status \"limit\".", "lo < hi"),
    Key("sea", "stiffness_range", "range", "Nm/rad", None, "none",
        "Design range (low, high) of the stiffness, used by sweeps and the design study.",
        "0 < low < high"),
    Key("sea", "per_joint", "overrides", "", {}, "none",
        "Per-joint overrides, see [sea.per_joint.NAME]."),
    Key("controller", "kp", "per-joint", "Nm/rad", 1000.0, "1000",
        "Motor PD stiffness K_P (eq. 19).", "positive"),
    Key("controller", "kd", "gains", "Nms/rad", "critical", '"critical"',
        'Motor PD damping K_D (eq. 19); "critical" = 2 sqrt(K_P B), a critically damped motor loop.',
        "non-negative"),
    Key("controller", "rate_hz", "number", "Hz", 1000.0, "1000",
        "Controller sample rate (zero-order hold between samples).", "positive"),
    Key("rest", "q_star", "per-joint", "rad", 0.0, "0 (the URDF zero configuration)",
        "Rest configuration q* the robot oscillates about; the motors hold it at "
        "theta* = q* + K^-1 g(q*)."),
    Key("motor", "torque_constant", "per-joint", "Nm/A", 0.0404, "0.0404 (maxon EC 45 flat 70 W, 24 V)",
        "Motor torque constant k_t on the motor side.", "positive"),
    Key("motor", "winding_resistance", "per-joint", "Ohm", 0.573, "0.573 (maxon EC 45 flat 70 W, 24 V)",
        "Winding resistance R (terminal, phase to phase); copper loss R i^2.", "positive"),
    Key("motor", "gearbox_efficiency", "per-joint", "-", 0.8, "0.8 (harmonic drive near rated load)",
        "Gearbox efficiency eta in i = tau_m / (G k_t eta) (1 = lossless).", "in (0, 1]"),
    Key("defaults", "amplitude", "number", "rad", 0.2, "0.2 (sea-pin design: 0.1)",
        "Amplitude target of the default excitation: the excite phase ends when the desired "
        "amplitude (the largest joint excursion from q*) reaches it.", "positive"),
    Key("defaults", "seed_direction", "direction", "-", "mode1", '"mode1" (the first intrinsic mode)',
        'Direction e of the initial velocity seed dq_d(0) = epsilon e: an intrinsic mode ("mode1", '
        '"mode2", ...) or one number per joint, e.g. [1.0, 1.0] moves the links in lockstep (the '
        "paper's robots, SPEC section 9)."),
)

_BY_PATH = {k.path: k for k in KEYS}
#: Keys that a [sea.per_joint.NAME] table may set, by name.
PER_JOINT_KEYS: dict[str, Key] = {k.name: k for k in KEYS if k.per_joint}


def key(path: str) -> Key:
    """The key at a dotted path, e.g. ``key("sea.stiffness")``.

    Raises:
        ParameterError: Unknown path (with a suggestion).
    """
    if path not in _BY_PATH:
        reject_unknown([path], _BY_PATH, "parameter-file schema")
    return _BY_PATH[path]


def table_keys(table: str) -> tuple[Key, ...]:
    """Keys of one table ("" = top level), in schema order."""
    return tuple(k for k in KEYS if k.table == table)


def file_tables() -> tuple[str, ...]:
    """Names of the tables a file may hold at its top level: sea, controller, rest, motor, defaults."""
    return tuple(dict.fromkeys(k.table for k in KEYS if k.table))


# ------------------------------------------------------------------ structure and types
def _is_number(x: object) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def _is_numbers(x: object) -> bool:
    return isinstance(x, list) and len(x) > 0 and all(_is_number(v) for v in x)


def _is_pair(x: object) -> bool:
    return isinstance(x, list) and len(x) == 2 and all(_is_number(v) for v in x)


def _type_ok(kind: str, value: object, single: bool = False) -> bool:
    """Whether ``value`` has the kind's type (``single``: one joint's value, in per_joint)."""
    if kind in ("string", "path"):
        return isinstance(value, str)
    if kind == "number":
        return _is_number(value)
    if kind == "direction":
        return _is_numbers(value) or (isinstance(value, str) and value.startswith("mode"))
    if kind == "names":
        return isinstance(value, list) and all(isinstance(v, str) for v in value)
    if kind == "range":
        return _is_pair(value)
    if kind == "per-joint":
        return _is_number(value) or (not single and _is_numbers(value))
    if kind == "gains":
        return _is_number(value) or (not single and (value == "critical" or _is_numbers(value)))
    if kind == "per-joint-range":
        return _is_pair(value) or (
            not single and isinstance(value, list) and len(value) > 0 and all(_is_pair(v) for v in value)
        )
    if kind == "joint-map":
        return isinstance(value, Mapping) and all(
            _is_number(v) or _is_numbers(v) for v in value.values()
        )
    return isinstance(value, Mapping)  # "overrides", checked by _validate_per_joint


def _check_type(k: Key, value: object, where: str, single: bool = False) -> None:
    if not _type_ok(k.kind, value, single):
        expected = "a number" if single and k.kind != "per-joint-range" else KIND_TEXT[k.kind]
        if single and k.kind == "per-joint-range":
            expected = "[lo, hi]"
        raise ParameterError(
            f"{where}: {k.name} = {value!r} has the wrong type; expected {expected} "
            f"[{k.unit or '-'}]; fix the parameter file"
        )


def validate(data: Mapping[str, Any], source: str = "parameter file") -> None:
    """Check the structure of a parsed parameter file against the schema.

    Unknown tables and keys (at the top level, in every table and in every
    ``[sea.per_joint.NAME]``) are errors with a "did you mean"; every value must have its
    key's type. Value ranges and lengths are checked where the values are used
    (:class:`~sea_pin.dynamics.parameters.SeaParameters`, the loader).

    Args:
        data: The parsed file (``tomllib.load``).
        source: The file's name, which starts every message.

    Raises:
        ParameterError: An unknown table or key, or a value of the wrong type.
    """
    tables = file_tables()
    top = {k.name: k for k in table_keys("")}
    for name, value in data.items():
        if name in tables:
            if not isinstance(value, Mapping):
                raise ParameterError(
                    f"{source}: '{name}' must be a table [{name}], got {value!r}; write [{name}] "
                    "on its own line followed by its keys"
                )
        elif name in top:
            _check_type(top[name], value, source)
        elif isinstance(value, Mapping):
            reject_unknown([name], tables, f"{source}: top level", what="table")
        else:
            reject_unknown([name], [*top, *tables], f"{source}: top level")
    if "urdf" in data and "example_robot_data" in data:
        raise ParameterError(
            f"{source}: gives both urdf = {data['urdf']!r} and example_robot_data = "
            f"{data['example_robot_data']!r}; keep exactly one of them"
        )
    for table in tables:
        if table not in data:
            continue
        keys = {k.name: k for k in table_keys(table)}
        reject_unknown(data[table], keys, f"{source}: [{table}]")
        for name, value in data[table].items():
            _check_type(keys[name], value, f"{source}: [{table}]")
    per_joint = data.get("sea", {}).get("per_joint", {})
    for joint, overrides in per_joint.items():
        where = f"{source}: [sea.per_joint.{joint}]"
        if not isinstance(overrides, Mapping):
            raise ParameterError(
                f"{where} must be a table of per-joint keys, got {overrides!r}; e.g. "
                f"[sea.per_joint.{joint}] then stiffness = 150.0"
            )
        reject_unknown(overrides, PER_JOINT_KEYS, where)
        for name, value in overrides.items():
            _check_type(PER_JOINT_KEYS[name], value, where, single=True)


# ------------------------------------------------------------------ reference page
def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _rows(keys: tuple[Key, ...]) -> list[str]:
    out = ["| Key | Type | Unit | Default | Meaning |", "|---|---|---|---|---|"]
    for k in keys:
        cells = (f"`{k.name}`", k.type_text, k.unit or "-", k.default_text, k.meaning)
        out.append("| " + " | ".join(_cell(c) for c in cells) + " |")
    return out


def reference_markdown() -> str:
    """The "Parameter file reference" documentation page, in Markdown, from :data:`KEYS`.

    One section per table, one table row per key: type, unit, default and meaning.
    """
    lines = [
        "# Parameter file reference",
        "",
        "A robot is a URDF (or an example-robot-data name) plus a TOML parameter file with one "
        "series elastic actuator per revolute joint. `sea-pin init-params ROBOT --out FILE` writes "
        "a complete, commented file to start from; `--robot FILE` (or `load_robot(FILE)`) uses it.",
        "",
        "Rules: SI units throughout, angles in rad, torques on the link side. A per-joint key takes "
        "a number (every joint) or a list with one value per joint, in the order of `[sea] joints`. "
        "Unknown tables and keys are errors, with a suggestion for misspellings.",
    ]
    for table, text in TABLES.items():
        lines += ["", f"## {'Top level' if not table else f'[{table}]'}", "", text]
        keys = table_keys(table)
        if table == "sea.per_joint.NAME":
            lines += ["", "Keys: " + ", ".join(f"`{name}`" for name in PER_JOINT_KEYS) + "."]
        if keys:
            lines += ["", *_rows(keys)]
    return "\n".join(lines) + "\n"
