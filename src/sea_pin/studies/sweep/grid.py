"""The grid of a stiffness sweep: which experiments can be swept, the axes, the joints, one plant step.

A sweep runs the base experiment at every (k1[i], k2[j]) of two joints (the others keep their
file values); :func:`check_sweep_experiment` refuses experiments whose points would not be
comparable (a timed excitation, a fixed lambda0), :func:`grid_substeps` picks one plant step for
the whole grid and :func:`balanced_batch_size` cuts it into equal shards for the workers.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from ..._validation import FloatArray
from ...budget import limits
from ...dynamics.model import SeaRobot
from ...dynamics.schedule import DampingSchedule
from ...engine.loop import auto_substeps
from ...errors import ConfigurationError, ParameterError, SeaPinError
from ..experiment import Experiment


# --------------------------------------------------------------------- validation
def check_sweep_experiment(base: Experiment) -> DampingSchedule:
    """Check that ``base`` can be swept and return its schedule.

    Raises:
        ConfigurationError: Passive runs, an explicit lambda0, or a timed excitation.
    """
    if base.passive:
        raise ConfigurationError('a sweep needs a controlled run; set law = "paper"')
    if base.lambda0 is not None:
        raise ConfigurationError(
            f"lambda0={base.lambda0} is fixed in the experiment, but a sweep recomputes lambda0 "
            "for every stiffness (eq. 22); remove lambda0"
        )
    schedule = base.resolved_schedule()
    k = schedule.excite_index()
    excite = None if k is None else schedule.phases[k]
    if excite is None or excite.until_amplitude is None:
        what = (
            "no excite phase"
            if excite is None
            else (
                f"excite phase '{excite.name}' is timed (duration={excite.duration}, "
                f"periods={excite.periods})"
            )
        )
        raise ConfigurationError(
            f"a sweep must use the amplitude-triggered schedule, but the schedule has {what}; "
            "give the excite phase until_amplitude = A [rad] (CLI: --amplitude A)"
        )
    return schedule


def parse_grid(text: str, name: str = "k") -> FloatArray:
    """Parse ``START:STOP:COUNT`` into ``numpy.linspace(START, STOP, COUNT)`` [Nm/rad].

    Raises:
        ParameterError: Naming the value and the expected form.
    """
    parts = str(text).split(":")
    hint = (
        f"--{name}={text!r}: expected START:STOP:COUNT with positive stiffness values "
        "[Nm/rad] and a positive integer COUNT, e.g. 100:800:36"
    )
    if len(parts) != 3:
        raise ParameterError(hint)
    try:
        start, stop = float(parts[0]), float(parts[1])
        count = int(parts[2])
    except ValueError as exc:
        raise ParameterError(hint) from exc
    if not (np.isfinite(start) and np.isfinite(stop)) or start <= 0 or stop <= 0 or count < 1:
        raise ParameterError(hint)
    if count == 1 and start != stop:
        raise ParameterError(f"{hint} (COUNT=1 needs START == STOP)")
    if count > limits().work:
        raise ParameterError(f"{hint} (COUNT={count} is beyond any affordable sweep)")
    return np.linspace(start, stop, count)


def grid_axis(values: ArrayLike, name: str) -> FloatArray:
    """One axis of the grid: a non-empty vector of positive stiffness values [Nm/rad] (``name`` in errors)."""
    arr = np.array(values, dtype=float).ravel()
    if arr.size == 0 or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ParameterError(
            f"{name}={arr.tolist()} must be a non-empty list of positive stiffness values [Nm/rad]"
        )
    return arr


def resolve_joints(robot: SeaRobot, joints: Sequence[int | str]) -> tuple[int, ...]:
    """Joint indices from indices or names; two distinct joints of the robot.

    Raises:
        ParameterError: Unknown names, indices out of range, or not two distinct joints.
    """
    out = []
    for j in joints:
        if isinstance(j, str) and not j.lstrip("-").isdigit():
            if j not in robot.joint_names:
                raise ParameterError(
                    f"joint {j!r} is not a joint of '{robot.name}'; joints: {robot.joint_names}")
            out.append(robot.joint_names.index(j))
        else:
            i = int(j)
            if not 0 <= i < robot.n:
                raise ParameterError(
                    f"joint index {i} is out of range 0..{robot.n - 1} for '{robot.name}' "
                    f"(joints: {robot.joint_names})"
                )
            out.append(i)
    if len(out) != 2 or out[0] == out[1]:
        raise ParameterError(f"a k1 x k2 sweep needs two distinct joints, got {list(joints)}")
    return tuple(out)


def stiffness_vectors(robot: SeaRobot, joints: tuple[int, ...], pairs: FloatArray) -> FloatArray:
    """Full stiffness vectors (m, n): the robot's own, with ``joints`` set to each row of pairs."""
    ks = np.tile(np.asarray(robot.params.stiffness, float), (len(pairs), 1))
    ks[:, list(joints)] = pairs
    return ks


def grid_substeps(base: Experiment, stiffness_list: ArrayLike) -> int:
    """One plant step for a whole sweep: the finest :func:`auto_substeps` over its stiffness vectors.

    Every grid point is then integrated with the same step (comparable numerics), so that a
    point's numbers do not depend on the batch it runs in. Points whose stiffness cannot be
    used are skipped here (they fail in the run).
    """
    robot = base.load_robot()
    best = 1.0
    for k in np.atleast_2d(np.asarray(stiffness_list, dtype=float)):
        try:
            best = max(best, auto_substeps(robot.with_stiffness(k)))
        except SeaPinError:
            continue
    if not best <= 1e9:
        raise ConfigurationError(
            f"the stiffest grid point needs {best:.3g} RK4 substeps per sample; "
            "lower the stiffness range or give substeps explicitly"
        )
    return int(best)



def balanced_batch_size(points: int, workers: int, largest: int = 512) -> int:
    """Batch size that splits ``points`` into a multiple of ``workers`` equal batches.

    Every worker then gets the same share, and no batch exceeds ``largest`` points.
    """
    rounds = -(-points // (workers * largest))
    return max(1, -(-points // (workers * rounds)))

