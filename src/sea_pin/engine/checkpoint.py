"""Checkpoints of a run: the engine's state at a chunk boundary, saved to resume a killed run."""

from __future__ import annotations

import pickle
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .._io import atomic_write


@dataclass(frozen=True)
class Checkpoint:
    """Where and how often the engine saves its state, to resume a killed run.

    Attributes:
        path: The checkpoint file (written atomically; read back if it exists).
        every: Least wall-clock time between two saves [s] (default 30).
        key: Anything that identifies the run (a checkpoint with another key is ignored).
    """

    path: Path
    every: float = 30.0
    key: str = ""

    def load(self) -> dict[str, Any] | None:
        """The saved state, or ``None`` if there is none for this key."""
        if not self.path.is_file():
            return None
        with self.path.open("rb") as fh:
            state = pickle.load(fh)
        return state if state.get("key") == self.key else None

    def save(self, state: dict[str, Any]) -> None:
        """Write ``state`` atomically (a private temporary name: two writers cannot mix their bytes)."""
        atomic_write(
            self.path,
            lambda fh: pickle.dump({**state, "key": self.key}, fh, protocol=pickle.HIGHEST_PROTOCOL),
        )
