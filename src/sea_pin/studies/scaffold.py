r"""A first parameter file for any robot (``sea-pin init-params``).

:func:`scaffold_parameters` proposes every value of a parameter file for an example-robot-data
robot or a URDF, by stated rules; :meth:`Scaffold.to_toml` writes it with the schema's
comment above every key (:mod:`sea_pin.dynamics.schema`), and :func:`write_parameter_file`
writes it and loads it back, so the file runs as written.

The rules:

* **Joints.** Every 1-DoF revolute joint is elastic, except joints named like fingers or
  grippers; everything else (a free-flyer root, prismatic and continuous joints, fingers) is
  proposed in ``locked_joints``, held at the rest configuration.
* **Rest configuration q\*.** The model's reference configuration if it has one that is not
  the zero configuration: SRDF entries, preferring :data:`REFERENCE_NAMES` in that order, then
  example-robot-data's ``q0``. Otherwise the middle of the joint ranges (0 for unlimited
  joints); if that pose is kinematically singular (a stretched-out arm), joints are bent one
  by one by :data:`BEND` rad where that lifts the singularity.
* **Stiffness.** The nearest diagonal (``nearest_diagonal_stiffness``) of the ideal one-mode
  stiffness K\* = lambda M(q\*) - dg/dq(q\*) (``ideal_stiffness``), with lambda chosen so that
  the first intrinsic frequency at q\* equals the target frequency; refused unless
  K_eff = K + dg/dq(q\*) is positive definite with the margin :data:`MIN_KEFF_RATIO`.
* **Damping** d_i = 2 zeta sqrt(k_i M_ii(q\*)); **motor inertia** B_i = r M_ii(q\*);
  **gains** K_P,i = B_i (m omega_max)^2 so every motor loop is m times faster than the fastest
  intrinsic mode omega_max, K_D critical; the **rate** 1 kHz, or more for fast loops.
* **Limits.** Torque limits from the URDF efforts (none where the URDF gives 0); joint ranges
  from the URDF, unlimited where it gives none (lower == upper); no spring-deflection limit
  (a URDF does not know the springs).
"""

from __future__ import annotations

import math
import os
import re
import textwrap
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import scipy.linalg
import scipy.optimize

from .._io import atomic_write_text
from .._validation import FloatArray, did_you_mean, frozen
from ..dynamics import schema
from ..dynamics.model import REVOLUTE_JOINTS, SeaRobot, urdf_joint_range
from ..dynamics.parameters import SeaParameters
from ..dynamics.robots import (
    RobotDescription,
    example_robot_data_names,
    load_description,
    load_robot,
    lock_joints,
)
from ..errors import ParameterError, RobotFileError, RobotModelError
from .design import ideal_stiffness, nearest_diagonal_stiffness

#: Default target frequency of the first intrinsic mode at q* [Hz]. Elastic arms have first
#: modes of a few Hz; at 4 Hz the default excitation (xi = -0.297, to a 0.2 rad amplitude)
#: reaches its sustain phase after about 1.1 s, so a 2 s run already has whole sustain periods.
DEFAULT_FREQUENCY = 4.0
#: Default damping ratio of each spring with its joint alone [-] (5 % of critical).
DEFAULT_DAMPING_RATIO = 0.05
#: Default motor inertia on the link side as a share of the joint's own inertia M_ii(q*) [-].
DEFAULT_INERTIA_RATIO = 0.1
#: Default motor-loop bandwidth as a multiple of the fastest intrinsic mode [-] (SPEC §5).
DEFAULT_LOOP_MARGIN = 5.0
#: Gear ratio proposed for every joint [-] (a harmonic drive's; motor current, rotor-side values).
GEAR_RATIO = 100.0
#: Controller rate [Hz], raised when a motor loop would get fewer than RATE_PER_LOOP samples
#: per period of its bandwidth.
RATE_HZ = 1000.0
RATE_PER_LOOP = 20.0
#: K_eff = K + dg/dq(q*) must keep this share of K: lambda_min(K^-1/2 K_eff K^-1/2) >= 0.5.
MIN_KEFF_RATIO = 0.5
#: SRDF reference configurations preferred as q*, in this order (then any other but "home").
REFERENCE_NAMES = ("half_sitting", "standing", "arm_up", "ready", "hold-up", "reference", "default")
#: Joint names that are fingers or grippers, proposed in locked_joints.
FINGER = re.compile(r"finger|gripper|hand|thumb|palm|jaw|claw", re.IGNORECASE)
#: Step [rad] by which a mid-range rest pose is moved, joint by joint, and the singularity
#: test: a pose is singular when its conditioning is below SINGULAR_SHARE of a generic pose's.
BEND = 0.5
SINGULAR_SHARE = 0.25
#: Amplitude [rad] of the first mode at which the motor torque is checked: the amplitude that
#: ``sea-pin simulate`` excites robots it does not know to (studies.experiment). A mid-range rest
#: pose is moved until that oscillation needs at most TORQUE_SHARE of the effort limits.
CHECK_AMPLITUDE = 0.2
TORQUE_SHARE = 0.5


@dataclass(frozen=True)
class Scaffold:
    """A proposed parameter file: every value, and how it was chosen.

    Attributes:
        name: Robot name.
        source: ``{"example_robot_data": NAME}`` or ``{"urdf": absolute path}``.
        locked_joints: Joint -> held position (number or list), with ``locked_reasons``.
        locked_reasons: Joint -> why it is not elastic.
        joints: The elastic joints, in model order.
        q_star: Rest configuration [rad].
        rest_rule: Which rule gave q*.
        frequency: Target first intrinsic frequency [Hz].
        damping_ratio, inertia_ratio, loop_margin: The rules' parameters [-].
        stiffness, damping, motor_inertia, torque_limit, kp: Proposed vectors (SI, link side).
        joint_range: Joint ranges [rad], shape (n, 2), -inf/inf = unlimited.
        rate_hz: Controller rate [Hz].
        frequencies_hz: Intrinsic frequencies at q* with the proposed springs [Hz].
        keff_ratio: lambda_min(K^-1/2 K_eff K^-1/2) at q* [-] (1 = no gravity).
        static_deflection: K^-1 g(q*) [rad].
        torque_share: Estimated peak motor torque of the first mode at CHECK_AMPLITUDE, as a
            share of the torque limits [-] (0 without limits).
        notes: Remarks on the robot (unlimited URDF joints, gravity beyond the effort limits).
    """

    name: str
    source: dict[str, str]
    locked_joints: dict[str, Any]
    locked_reasons: dict[str, str]
    joints: tuple[str, ...]
    q_star: FloatArray
    rest_rule: str
    frequency: float
    damping_ratio: float
    inertia_ratio: float
    loop_margin: float
    stiffness: FloatArray
    damping: FloatArray
    motor_inertia: FloatArray
    torque_limit: FloatArray
    joint_range: FloatArray
    kp: FloatArray
    rate_hz: float
    frequencies_hz: FloatArray
    keff_ratio: float
    static_deflection: FloatArray
    torque_share: float
    notes: tuple[str, ...] = field(default=())

    def to_toml(self, out: str | Path | None = None) -> str:
        """The parameter file as TOML text, every key preceded by its schema comment.

        Args:
            out: Where the file will be written; a ``urdf`` path is then written relative to
                it (absolute otherwise).
        """
        return _Writer(self, None if out is None else Path(out)).text()


def scaffold_parameters(
    robot: str | Path,
    *,
    frequency: float = DEFAULT_FREQUENCY,
    damping_ratio: float = DEFAULT_DAMPING_RATIO,
    inertia_ratio: float = DEFAULT_INERTIA_RATIO,
    loop_margin: float = DEFAULT_LOOP_MARGIN,
) -> Scaffold:
    """Propose a complete parameter file for an example-robot-data robot or a URDF.

    Args:
        robot: An example-robot-data name (e.g. ``"ur10"``) or a ``.urdf`` path.
        frequency: Target first intrinsic frequency at q* [Hz].
        damping_ratio: Spring damping ratio of each joint alone [-].
        inertia_ratio: Motor inertia B_i / M_ii(q*) [-].
        loop_margin: Motor-loop bandwidth / fastest intrinsic mode [-].

    Raises:
        RobotFileError: Unknown robot name or unreadable URDF.
        RobotModelError: No revolute joint to make elastic.
        ParameterError: Bad option values, or gravity too strong for the target frequency.
    """
    # the upper bounds keep every derived number (K, nb, K_P, K_D) far from float overflow
    for label, value, ok, expected, most in (
        ("frequency", frequency, frequency > 0, "> 0 Hz", 1e4),
        ("damping_ratio", damping_ratio, damping_ratio >= 0, ">= 0", 100.0),
        ("inertia_ratio", inertia_ratio, inertia_ratio > 0, "> 0", 1e4),
        ("loop_margin", loop_margin, loop_margin > 1, "> 1 (motor loops faster than the links)", 1e4),
    ):
        if not (math.isfinite(value) and ok):
            raise ParameterError(f"{label}={value!r}: expected a finite number {expected}; fix the option")
        if value > most:
            raise ParameterError(f"{label}={value!r}: expected at most {most:g}; fix the option")
    name, spec = _source(robot)
    desc = load_description(spec, Path.cwd())
    model = desc.model
    q_ref, rest_rule = _reference(desc)
    locked, reasons = _classify(model, q_ref)
    reduced = lock_joints(model, None, None, locked)[0]
    if reduced.nv == 0:
        raise RobotModelError(f"{name} has no revolute joint to make elastic (locked: {reasons})")
    reduced.armature = np.zeros(reduced.nv)  # the loader drops it too (motor_inertia replaces it)
    joints = tuple(reduced.names)[1:]
    q_star = np.array([q_ref[model.joints[model.getJointId(j)].idx_q] for j in joints])
    joint_range, range_notes = urdf_joint_range(reduced)
    effort = np.asarray(reduced.effortLimit, dtype=float)
    torque_limit = np.where((effort > 0) & (effort < 1e300), effort, np.inf)
    lam_target = (2.0 * math.pi * frequency) ** 2
    finite = np.isfinite(joint_range).all(axis=1)
    mid = np.zeros(len(joints))
    mid[finite] = joint_range[finite].mean(axis=1)
    notes = list(range_notes.values())
    if rest_rule == "mid-range":
        q_star, rest_rule = _fallback_rest(reduced, mid, joint_range, lam_target, torque_limit)
    else:
        q_star, moved = _into_range(q_star, joint_range, mid)
        notes += [f"the reference configuration puts '{joints[i]}' outside its URDF range: {how}"
                  for i, how in moved.items()]
    probe = SeaRobot(reduced, _provisional(len(joints), q_star), name=name)
    M, G = probe.mass_matrix(q_star), probe.gravity_jacobian(q_star)
    k = _stiffness_for_first_mode(probe, lam_target)
    K_eff = np.diag(k) + 0.5 * (G + G.T)
    keff_ratio = _keff_ratio(k, G)
    if keff_ratio < MIN_KEFF_RATIO:
        raise ParameterError(
            f"at frequency = {frequency:g} Hz gravity takes {100 * (1 - keff_ratio):.0f} % of the spring "
            f"stiffness at q* = {np.round(q_star, 3).tolist()} (K_eff keeps {keff_ratio:.2f} of K, "
            f"expected >= {MIN_KEFF_RATIO}); choose a higher --frequency"
        )
    lam = scipy.linalg.eigh(K_eff, M, eigvals_only=True)
    m_ii = np.diag(M)
    b = inertia_ratio * m_ii
    omega_loop = loop_margin * math.sqrt(lam[-1])
    kp = b * omega_loop**2
    rate = max(RATE_HZ, 100.0 * math.ceil(RATE_PER_LOOP * omega_loop / (2 * math.pi) / 100.0))
    gravity = probe.gravity(q_star)
    share = _torque_share(probe, k, torque_limit)
    if share > 1.0:
        notes.append(
            f"oscillating the first mode to {CHECK_AMPLITUDE} rad at q* needs about {share:.2g} x the "
            "URDF effort limit of some joint: runs to that amplitude will report the motor-torque "
            "limit; choose a lower --frequency, a smaller amplitude or another q*"
        )
    return Scaffold(
        name=name,
        source=spec,
        locked_joints=locked,
        locked_reasons=reasons,
        joints=joints,
        q_star=frozen(q_star),
        rest_rule=rest_rule,
        frequency=float(frequency),
        damping_ratio=float(damping_ratio),
        inertia_ratio=float(inertia_ratio),
        loop_margin=float(loop_margin),
        stiffness=frozen(_round(k)),
        damping=frozen(_round(2.0 * damping_ratio * np.sqrt(k * m_ii))),
        motor_inertia=frozen(_round(b)),
        torque_limit=frozen(torque_limit),
        joint_range=joint_range,
        kp=frozen(_round(kp)),
        rate_hz=float(rate),
        frequencies_hz=frozen(np.sqrt(lam) / (2 * math.pi)),
        keff_ratio=keff_ratio,
        static_deflection=frozen(gravity / k),
        torque_share=share,
        notes=tuple(notes),
    )


def write_parameter_file(robot: str | Path, out: str | Path, **options: Any) -> Scaffold:
    """Propose a parameter file (:func:`scaffold_parameters`), write it to ``out`` and load it back.

    Returns:
        The scaffold written. The file is removed again if it does not load.

    Raises:
        RobotFileError: ``out`` exists already.
    """
    out = Path(out)
    if out.exists():
        raise RobotFileError(f"'{out}' exists already; choose another --out or remove it first")
    scaffold = scaffold_parameters(robot, **options)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, scaffold.to_toml(out))
    try:
        load_robot(out)
    except Exception:
        out.unlink()
        raise
    return scaffold


# ------------------------------------------------------------------ rules
def _source(robot: str | Path) -> tuple[str, dict[str, str]]:
    text = str(robot)
    if text.endswith(".urdf"):
        path = Path(text).resolve()
        if not path.is_file():
            raise RobotFileError(f"URDF '{text}' does not exist; check the path")
        return path.stem, {"urdf": str(path)}
    names = example_robot_data_names()
    if text not in names:
        raise RobotFileError(
            f"robot {text!r} is neither a .urdf path nor an example-robot-data name"
            f"{did_you_mean(text, names)}; example-robot-data has: {names}"
        )
    return text, {"example_robot_data": text}


def _reference(desc: RobotDescription) -> tuple[FloatArray, str]:
    """The full configuration q* is taken from, and the rule that gave it."""
    neutral = pin.neutral(desc.model)
    named = [n for n in REFERENCE_NAMES if n in desc.reference]
    named += sorted(n for n in desc.reference if n not in REFERENCE_NAMES and n not in ("home", "q0"))
    for n in [*named, "q0"]:
        q = desc.reference.get(n)
        if q is not None and not np.allclose(q, neutral):
            what = "example-robot-data's q0" if n == "q0" else f"the SRDF reference configuration '{n}'"
            return np.array(q, dtype=float), what
    return neutral, "mid-range"


def _into_range(q: FloatArray, joint_range: FloatArray, mid: FloatArray) -> tuple[FloatArray, dict[int, str]]:
    """Put reference angles outside their joint range back into it.

    An angle is wrapped by a multiple of 2 pi (the same pose) if that lands in the range, else
    set to mid-range. Returns the angles and, per moved joint, what was done.
    """
    q = q.copy()
    moved = {}
    for i, (lo, hi) in enumerate(joint_range):
        if lo <= q[i] <= hi:
            continue
        gap = lo - q[i] if q[i] < lo else hi - q[i]
        wrapped = q[i] + 2 * math.pi * math.copysign(math.ceil(abs(gap) / (2 * math.pi)), gap)
        was = q[i]
        q[i] = wrapped if lo <= wrapped <= hi else mid[i]
        how = "wrapped by 2 pi" if lo <= wrapped <= hi else "replaced by mid-range"
        moved[i] = f"{was:.4g} rad is not in [{lo:.4g}, {hi:.4g}], {how} to {q[i]:.4g} rad"
    return q, moved


def _classify(model: pin.Model, q_ref: FloatArray) -> tuple[dict[str, Any], dict[str, str]]:
    """Locked joints (name -> held position from ``q_ref``) and why each is not elastic."""
    locked: dict[str, Any] = {}
    reasons: dict[str, str] = {}
    for jid in range(1, model.njoints):
        joint, name = model.joints[jid], model.names[jid]
        q = q_ref[joint.idx_q : joint.idx_q + joint.nq]
        kind = joint.shortname()
        if kind in REVOLUTE_JOINTS and joint.nq == joint.nv == 1:
            if not FINGER.search(name):
                continue
            reasons[name] = "a finger or gripper joint"
        elif kind == "JointModelFreeFlyer":
            reasons[name] = "the free-flyer root (the base is fixed)"
        elif joint.nq == 2 and joint.nv == 1:
            reasons[name] = "a continuous joint (nq = 2, nv = 1)"
            locked[name] = float(math.atan2(q[1], q[0]))
            continue
        elif kind.startswith("JointModelP"):
            reasons[name] = "a prismatic joint"
        else:
            reasons[name] = f"a {kind} joint (nq = {joint.nq}, nv = {joint.nv})"
        locked[name] = float(q[0]) if joint.nq == 1 else [float(x) for x in q]
    return locked, reasons


def _tip_jacobian(model: pin.Model, data: pin.Data, q: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Linear (3, n) and angular (3, n) Jacobians of the farthest point of the last body."""
    last = model.njoints - 1
    offsets = [np.asarray(model.inertias[last].lever)]
    offsets += [np.asarray(f.placement.translation) for f in model.frames if f.parentJoint == last]
    r_local = max(offsets, key=lambda v: float(np.linalg.norm(v)))
    pin.computeJointJacobians(model, data, q)
    J = pin.getJointJacobian(model, data, last, pin.LOCAL_WORLD_ALIGNED)
    r = data.oMi[last].rotation @ r_local
    skew = np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])
    return J[:3] - skew @ J[3:], J[3:]


class _Conditioning:
    """How far a pose is from a kinematic singularity, relative to generic poses of the robot.

    Two Jacobians of the tip: the linear one (3, n) and the full one with its angular rows
    scaled by the reach (6, n), each with its generic rank r (its rank at random poses).
    """

    def __init__(self, model: pin.Model, joint_range: FloatArray) -> None:
        self.model, self.data = model, model.createData()
        lo = np.where(np.isfinite(joint_range[:, 0]), joint_range[:, 0], -math.pi)
        hi = np.where(np.isfinite(joint_range[:, 1]), joint_range[:, 1], math.pi)
        samples = np.random.default_rng(0).uniform(lo, hi, (16, model.nv))
        self.reach = max(float(np.linalg.norm(_tip_point(model, self.data, q))) for q in samples) or 1.0
        self.ranks = [1, 1]
        for q in samples:
            for i, J in enumerate(self.jacobians(q)):
                rank = int(np.linalg.matrix_rank(J, tol=1e-8 * max(float(np.abs(J).max()), 1e-300)))
                self.ranks[i] = max(self.ranks[i], rank)
        self.generic = float(np.median([self.quality(q)[0] for q in samples]))

    def jacobians(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        Jv, Jw = _tip_jacobian(self.model, self.data, q)
        return Jv, np.vstack((Jv, self.reach * Jw))

    def quality(self, q: FloatArray) -> tuple[float, float]:
        """(conditioning, log-volume) of a pose [-].

        Conditioning: the smaller sigma_r / sigma_1 of the two Jacobians. Log-volume: the sum of
        log(sigma_i / sigma_1), i <= r, floored at 1e-6; it grows as each lost direction
        returns, which the conditioning alone does not show.
        """
        cond, logvol = 1.0, 0.0
        for J, r in zip(self.jacobians(q), self.ranks, strict=True):
            s = np.linalg.svd(J, compute_uv=False)[:r]
            rel = s / s[0] if s[0] > 0 else np.zeros(r)
            cond = min(cond, float(rel[-1]))
            logvol += float(np.sum(np.log(np.maximum(rel, 1e-6))))
        return cond, logvol


def _fallback_rest(
    model: pin.Model, q: FloatArray, joint_range: FloatArray, lam_target: float, torque_limit: FloatArray
) -> tuple[FloatArray, str]:
    """Move a mid-range rest pose, joint by joint in steps of BEND, to one fit for oscillating.

    First out of kinematic singularities (a stretched-out arm): a step is kept when it raises the
    log-volume of the tip Jacobians, until the conditioning reaches SINGULAR_SHARE of a generic
    pose's. Then, with torque limits, to a lighter load: a step is kept when it lowers the torque
    share (:func:`_torque_share`) and keeps the pose non-singular and CHECK_AMPLITUDE inside the
    joint ranges, until the share is at most TORQUE_SHARE (at most three passes).
    """
    measure = _Conditioning(model, joint_range)
    target = SINGULAR_SHARE * measure.generic
    cond, logvol = measure.quality(q)
    moved: dict[int, float] = {}
    singular = cond < target
    for i in range(model.nv):
        if cond >= target:
            break
        best = (cond, logvol, q)
        for sign in (1.0, -1.0):
            trial = q.copy()
            trial[i] = float(np.clip(q[i] + sign * BEND, joint_range[i, 0], joint_range[i, 1]))
            c, v = measure.quality(trial)
            if v > best[1] + 0.05:  # a real gain (5 % in volume), not round-off
                best = (c, v, trial)
        if best[2] is not q:
            cond, logvol, q = best
            moved[i] = q[i]
    load = bool(np.isfinite(torque_limit).any())

    def share(x: FloatArray) -> float:
        probe = SeaRobot(model, _provisional(model.nv, x))
        k = _stiffness_for_first_mode(probe, lam_target)
        if _keff_ratio(k, probe.gravity_jacobian(x)) < MIN_KEFF_RATIO:
            return math.inf
        return _torque_share(probe, k, torque_limit)

    current = share(q) if load else 0.0
    lightened = False
    lo, hi = joint_range[:, 0] + CHECK_AMPLITUDE, joint_range[:, 1] - CHECK_AMPLITUDE
    for _ in range(3):
        if current <= TORQUE_SHARE:
            break
        start = current
        for i in range(model.nv):
            best_share, best_q = current, q
            for sign in (1.0, -1.0):
                trial = q.copy()
                trial[i] = q[i] + sign * BEND
                if not lo[i] <= trial[i] <= hi[i] or measure.quality(trial)[0] < target:
                    continue
                s = share(trial)
                if s < 0.95 * best_share:
                    best_share, best_q = s, trial
            if best_q is not q:
                current, q = best_share, best_q
                moved[i] = q[i]
                lightened = True
        if current >= start:
            break
    rule = "mid-range of the joint ranges (0 where unlimited)"
    if not moved:
        return q, rule
    why = ["out of a kinematic singularity (a stretched-out pose)"] if singular else []
    if lightened:
        why.append(f"to a lighter load (first mode at {CHECK_AMPLITUDE} rad: {current:.2f} of the efforts)")
    steps = ", ".join(f"{model.names[i + 1]} = {v:+.2f}" for i, v in sorted(moved.items()))
    return q, f"{rule}, moved in steps of {BEND} rad " + " and ".join(why) + f": {steps}"


def _keff_ratio(k: FloatArray, G: FloatArray) -> float:
    """lambda_min(K^-1/2 K_eff K^-1/2), K_eff = diag(k) + sym(dg/dq): the share of K gravity leaves [-]."""
    K_eff = np.diag(k) + 0.5 * (G + G.T)
    return float(np.linalg.eigvalsh(K_eff / np.sqrt(np.outer(k, k)))[0])


def _torque_share(robot: SeaRobot, k: FloatArray, torque_limit: FloatArray) -> float:
    """Peak motor torque of the first intrinsic mode at CHECK_AMPLITUDE over the torque limits [-].

    Linear estimate at q*: the springs carry |g(q*)| + |K_eff v| s, v the first mode shape,
    s such that the largest joint moves CHECK_AMPLITUDE. 0 without finite limits.
    """
    finite = np.isfinite(torque_limit)
    if not finite.any():
        return 0.0
    q = robot.q_star
    G = robot.gravity_jacobian(q)
    K_eff = np.diag(k) + 0.5 * (G + G.T)
    _, V = scipy.linalg.eigh(K_eff, robot.mass_matrix(q))
    v = V[:, 0] * CHECK_AMPLITUDE / np.max(np.abs(V[:, 0]))
    tau = np.abs(robot.gravity(q)) + np.abs(K_eff @ v)
    return float(np.max(tau[finite] / torque_limit[finite]))


def _tip_point(model: pin.Model, data: pin.Data, q: FloatArray) -> FloatArray:
    pin.forwardKinematics(model, data, q)
    last = model.njoints - 1
    return np.asarray(data.oMi[last].act(np.asarray(model.inertias[last].lever)))


def _provisional(n: int, q_star: FloatArray) -> SeaParameters:
    """Unit springs and motors: only the rigid-body terms of the probe robot are used."""
    one = np.ones(n)
    return SeaParameters(one, 0 * one, one, one, one * np.inf, one * np.inf, one, q_star=q_star)


def _stiffness_for_first_mode(robot: SeaRobot, lam_target: float) -> FloatArray:
    """Nearest diagonal of K*(lambda), lambda such that the first intrinsic eigenvalue is lam_target."""
    M, G = robot.mass_matrix(robot.q_star), robot.gravity_jacobian(robot.q_star)
    sym = 0.5 * (G + G.T)

    def first(lam: float) -> float:
        k = np.diag(ideal_stiffness(robot, lam))
        return float(scipy.linalg.eigh(np.diag(k) + sym, M, eigvals_only=True)[0]) - lam_target

    lo, hi = lam_target, lam_target
    while first(lo) > 0:
        lo /= 2.0
    while first(hi) < 0:
        hi *= 2.0
    lam = lo if lo == hi else scipy.optimize.brentq(first, lo, hi, xtol=1e-12 * hi, rtol=1e-12)
    return nearest_diagonal_stiffness(ideal_stiffness(robot, lam))


def _round(x: FloatArray) -> FloatArray:
    """Four significant digits: a proposal, not a measurement."""
    return np.array([float(f"{v:.4g}") for v in np.asarray(x, dtype=float)])


# ------------------------------------------------------------------ TOML text
def _num(x: float) -> str:
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return repr(float(x))


def _vec(v: Any) -> str:
    return "[" + ", ".join(_num(x) for x in np.asarray(v, dtype=float)) + "]"


def _per_joint(v: Any, joints: tuple[str, ...]) -> str:
    """A per-joint vector on one line, or one value per line with its joint when that is long."""
    line = _vec(v)
    if len(line) <= 80:
        return line
    rows = [f"    {_num(x)},  # {j}" for x, j in zip(np.asarray(v, dtype=float), joints, strict=True)]
    return "[\n" + "\n".join(rows) + "\n]"


def _str(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


class _Writer:
    """Lays out a :class:`Scaffold` as a commented TOML file, table by table in schema order."""

    def __init__(self, sc: Scaffold, out: Path | None) -> None:
        self.sc, self.out = sc, out
        self.lines: list[str] = []

    def text(self) -> str:
        self.header()
        for table in ("", *schema.file_tables()):
            if table:
                self.lines += ["", f"[{table}]"]
            for k in schema.table_keys(table):
                self.key(k)
        return "\n".join(self.lines) + "\n"

    def header(self) -> None:
        sc = self.sc
        f = ", ".join(f"{x:.3g}" for x in sc.frequencies_hz)
        locked = "; ".join(f"{j}: {r}" for j, r in sc.locked_reasons.items()) or "none"
        lines = [
            f"SEA parameter file for {sc.name}, written by `sea-pin init-params`. Every key has its "
            "meaning, type, unit and default above it (the same text as the parameter-file "
            "reference, sea_pin.dynamics.schema). The values are proposals by the rules below, not "
            "data of a real robot: replace them by your hardware's.",
            "",
            f"Elastic joints: every 1-DoF revolute joint of the model but fingers. Locked: {locked}.",
            f"Rest configuration q*: {sc.rest_rule}.",
            f"Stiffness: the nearest diagonal of the ideal one-mode stiffness K* = lambda M(q*) - "
            f"dg/dq(q*) (sea_pin.studies.design), lambda chosen so that the first intrinsic mode at q* "
            f"has the target frequency {sc.frequency:g} Hz (--frequency). Intrinsic frequencies at q*: "
            f"{f} Hz. K_eff = K + dg/dq(q*) keeps {sc.keff_ratio:.2f} of K (required >= "
            f"{MIN_KEFF_RATIO}); static deflections K^-1 g(q*) up to "
            f"{float(np.max(np.abs(sc.static_deflection))):.3g} rad. The first mode at "
            f"{CHECK_AMPLITUDE} rad needs about {sc.torque_share:.2f} of the torque limits (linear "
            "estimate; 0 = no limits).",
            f"Damping: d = 2 zeta sqrt(k M_ii(q*)) with zeta = {sc.damping_ratio:g} (--damping-ratio). "
            f"Motor inertia: B = {sc.inertia_ratio:g} M_ii(q*) (--inertia-ratio). Gains: K_P = B "
            f"({sc.loop_margin:g} omega_max)^2, every motor loop {sc.loop_margin:g}x faster than the "
            f"fastest intrinsic mode (--loop-margin); K_D critical; rate {sc.rate_hz:g} Hz.",
            "Limits: torque from the URDF efforts (inf where it gives none), joint ranges from the "
            "URDF (unlimited where it gives none or lower == upper), no spring-deflection limit (a "
            f"URDF knows no springs). Gear ratio {GEAR_RATIO:g} and the [motor] table: assumed, see there.",
        ]
        lines += [f"Note: {n}" for n in sc.notes]
        for line in lines:
            self.lines += [f"# {w}" for w in _wrap(line)] if line else ["#"]
        self.lines.append("")

    def key(self, k: schema.Key) -> None:
        value, active, proposal = self.value(k)
        self.lines += k.comment_lines()
        wrapped = _wrap(proposal, 86) if proposal else []
        self.lines += [("# proposed: " if i == 0 else "#           ") + w for i, w in enumerate(wrapped)]
        text = value if k.kind == "overrides" else f"{k.name} = {value}"
        self.lines += [line if active else f"# {line}" for line in text.split("\n")]

    def value(self, k: schema.Key) -> tuple[str, bool, str]:
        """(TOML value, whether the key is written active or as a commented-out example, proposal)."""
        sc = self.sc
        match k.path:
            case "name":
                return _str(sc.name), True, ""
            case "urdf":
                path = sc.source.get("urdf")
                if path is not None and self.out is not None:
                    relative = os.path.relpath(path, self.out.resolve().parent)
                    path = path if relative.startswith("..") else relative  # relative only below the file
                return _str(path or "path/to/robot.urdf"), path is not None, ""
            case "example_robot_data":
                erd = sc.source.get("example_robot_data")
                return _str(erd or "NAME"), erd is not None, ""
            case "locked_joints":
                items = ", ".join(
                    f"{j} = {_num(v) if isinstance(v, float) else _vec(v)}"
                    for j, v in sc.locked_joints.items()
                )
                return ("{ " + items + " }" if items else "{}"), True, ""
            case "sea.joints":
                line = "[" + ", ".join(_str(j) for j in sc.joints) + "]"
                names = "".join(f"    {_str(j)},\n" for j in sc.joints)
                return (line if len(line) <= 90 else "[\n" + names + "]"), True, ""
            case "sea.stiffness":
                return _per_joint(sc.stiffness, sc.joints), True, f"one-mode design at {sc.frequency:g} Hz"
            case "sea.damping":
                return _per_joint(sc.damping, sc.joints), True, f"zeta = {sc.damping_ratio:g} per joint alone"
            case "sea.motor_inertia":
                return _per_joint(sc.motor_inertia, sc.joints), True, f"{sc.inertia_ratio:g} M_ii(q*)"
            case "sea.gear_ratio":
                return _num(GEAR_RATIO), True, "assumed, a harmonic drive's ratio"
            case "sea.deflection_limit":
                return _num(math.inf), True, "unknown from a URDF: give your springs' limit"
            case "sea.torque_limit":
                return _per_joint(sc.torque_limit, sc.joints), True, "the URDF effort limits"
            case "sea.joint_range":
                rows = [f"    {_vec(r)},  # {j}" for r, j in zip(sc.joint_range, sc.joints, strict=True)]
                return "[\n" + "\n".join(rows) + "\n]", True, "the URDF limits (inf = unlimited)"
            case "sea.stiffness_range":
                k_range = _round(np.array([0.5 * sc.stiffness.min(), 2.0 * sc.stiffness.max()]))
                return _vec(k_range), False, "e.g. half the softest to twice the stiffest spring"
            case "sea.per_joint":
                j = sc.joints[-1]
                return f"[sea.per_joint.{j}]\ndamping = {_num(sc.damping[-1])}", False, "e.g."
            case "controller.kp":
                return _per_joint(sc.kp, sc.joints), True, f"B ({sc.loop_margin:g} omega_max)^2"
            case "controller.kd":
                return '"critical"', True, ""
            case "controller.rate_hz":
                return _num(sc.rate_hz), True, f"{RATE_HZ:g} Hz, or {RATE_PER_LOOP:g} samples per motor loop"
            case "rest.q_star":
                return _per_joint(sc.q_star, sc.joints), True, sc.rest_rule
            case "defaults.amplitude":
                return _num(k.default), False, "the schema default: give your robot's operating amplitude"
            case "defaults.seed_direction":
                return _str(k.default), False, "the schema default"
            case _:  # [motor]: the schema's assumed defaults, written out
                return _num(k.default), True, "the schema default (an assumption)"


def _wrap(text: str, width: int = 96) -> list[str]:
    return textwrap.wrap(text, width) or [""]
