"""The closed-loop engine: one loop for single runs and batches (see :mod:`sea_pin.engine.loop`)."""

from .backend import Backend
from .checkpoint import Checkpoint
from .loop import Engine, auto_substeps, make_systems, simulate
from .results import RunResult, Trajectory

__all__ = [
    "Backend",
    "Checkpoint",
    "Engine",
    "RunResult",
    "Trajectory",
    "auto_substeps",
    "make_systems",
    "simulate",
]
