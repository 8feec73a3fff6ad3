"""Stiffness sweeps: alpha and beta over a grid of spring stiffnesses (paper Fig. 4-5).

For every grid point the robot gets that stiffness on two of its joints (the others keep
their file values), lambda0 is recomputed by eigenmode shaping (eq. 22) and the base
experiment's schedule is run. Sweeps need the amplitude-triggered excitation (SPEC §3) so
that every point is compared at the same oscillation amplitude.

The grid is cut into shards (batches of points) that the engine advances together
(:mod:`sea_pin.engine`); shards may go to any :class:`concurrent.futures.Executor` (a process
pool, or dask's ``Client.get_executor()``). With ``out_dir`` every finished point is written
to ``out_dir/points/`` and every shard checkpoints its state to ``out_dir/checkpoints/`` at
most every ``checkpoint_every`` seconds, so a killed sweep resumes mid-run (``resume=True``)
and gives the same bits as an uninterrupted one.

The package: :mod:`.grid` (what can be swept, the axes, one plant step, the shards' size),
:mod:`.run` (shards on the engine, checkpoints, point files, executors: :func:`run_sweep`)
and :mod:`.result` (:class:`SweepResult`).
"""

from .grid import (
    balanced_batch_size,
    check_sweep_experiment,
    grid_substeps,
    parse_grid,
    resolve_joints,
    stiffness_vectors,
)
from .result import FLOAT_KEYS, SweepResult
from .run import ProgressArg, die_with_parent, failed_result, remove_checkpoints, run_points, run_sweep

__all__ = [
    "FLOAT_KEYS",
    "ProgressArg",
    "SweepResult",
    "balanced_batch_size",
    "check_sweep_experiment",
    "die_with_parent",
    "failed_result",
    "grid_substeps",
    "parse_grid",
    "remove_checkpoints",
    "resolve_joints",
    "run_points",
    "run_sweep",
    "stiffness_vectors",
]
