"""The result of a stiffness sweep: alpha, beta and every other per-point number over the grid."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..._io import json_safe
from ..._optional import import_optional
from ..._validation import FloatArray
from ...engine.results import STATUSES, RunResult
from ...errors import ConfigurationError, ParameterError

#: Per-point numbers kept as arrays by :class:`SweepResult` (from each point's summary).
FLOAT_KEYS = (
    "alpha",
    "beta",
    "eigenvalue_variation",
    "lambda0",
    "max_link_tracking_error",
    "max_motor_tracking_error",
    "motor_energy",
    "max_amplitude",
    "sustain_amplitude",
    "motor_loop_margin",
)


# ------------------------------------------------------------------------ result
@dataclass(frozen=True, eq=False)
class SweepResult:
    """alpha, beta and every other per-point number over a k1 x k2 grid.

    Arrays are indexed ``[i, j]`` for the point (k1[i], k2[j]).

    Attributes:
        k1, k2: Grid axes [Nm/rad] of the two swept joints.
        joints: Indices of the swept joints.
        points: One :class:`~sea_pin.engine.results.RunResult` per grid point, row-major.
        experiment: The base experiment (``Experiment.to_dict()``).
    """

    k1: FloatArray
    k2: FloatArray
    points: tuple[RunResult, ...]
    joints: tuple[int, int] = (0, 1)
    experiment: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("k1", "k2"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "points", tuple(self.points))
        if len(self.points) != self.k1.size * self.k2.size:
            raise ParameterError(
                f"SweepResult has {len(self.points)} points, expected {self.k1.size} x {self.k2.size}"
            )

    @property
    def shape(self) -> tuple[int, int]:
        """(len(k1), len(k2))."""
        return (self.k1.size, self.k2.size)

    def array(self, key: str) -> FloatArray:
        """A per-point number of the summaries as an (n1, n2) array (NaN where undefined)."""
        vals = [p.summary.get(key) for p in self.points]
        return np.array([np.nan if v is None else float(v) for v in vals]).reshape(self.shape)

    @property
    def alpha(self) -> FloatArray:
        """Motion embodiment (eq. 24), NaN where the point did not reach its window."""
        return self.array("alpha")

    @property
    def beta(self) -> FloatArray:
        """Stiffness embodiment (eq. 23)."""
        return self.array("beta")

    @property
    def eigenvalue_variation(self) -> FloatArray:
        """Max |lambda_1 - lambda0| / lambda0 in the window."""
        return self.array("eigenvalue_variation")

    @property
    def lambda0(self) -> FloatArray:
        """One-mode eigenvalue of each point [1/s^2]."""
        return self.array("lambda0")

    @property
    def status(self) -> np.ndarray:
        """Status of each point (see :data:`sea_pin.engine.results.STATUSES`)."""
        return np.array([p.status for p in self.points], dtype=object).reshape(self.shape)

    @property
    def reasons(self) -> np.ndarray:
        """Why a point is not "ok" ("" otherwise)."""
        return np.array([p.reason for p in self.points], dtype=object).reshape(self.shape)

    @property
    def valid(self) -> np.ndarray:
        """Mask of points that reached their evaluation window ("ok" or "limit") with a finite alpha."""
        return np.isin(self.status, ("ok", "limit")) & np.isfinite(self.alpha)

    def point(self, i: int, j: int) -> RunResult:
        """The result of grid point (k1[i], k2[j])."""
        return self.points[i * self.k2.size + j]

    def argmax(self) -> dict[str, Any]:
        """The grid point of largest alpha among "ok"/"limit" points.

        Raises:
            ConfigurationError: If no point ran to its window.
        """
        if not self.valid.any():
            raise ConfigurationError("no grid point reached its evaluation window; see SweepResult.reasons")
        a = np.where(self.valid, self.alpha, -np.inf)
        i, j = np.unravel_index(int(np.argmax(a)), a.shape)
        return {
            "k1": float(self.k1[i]),
            "k2": float(self.k2[j]),
            "alpha": float(self.alpha[i, j]),
            "beta": float(self.beta[i, j]),
            "i": int(i),
            "j": int(j),
        }

    def spearman(self) -> float:
        """Spearman rank correlation of alpha with beta over the valid points (NaN if < 3)."""
        m = self.valid & np.isfinite(self.beta)
        if m.sum() < 3:
            return float("nan")
        from scipy.stats import spearmanr

        return float(spearmanr(self.alpha[m], self.beta[m]).statistic)

    def summary(self) -> dict[str, Any]:
        """What ``summary.json`` holds."""
        counts = {s: int(np.sum(self.status == s)) for s in STATUSES}
        try:
            best: dict[str, Any] | None = self.argmax()
        except ConfigurationError:
            best = None
        return json_safe(
            {
                "grid": {
                    "k1": self.k1.tolist(),
                    "k2": self.k2.tolist(),
                    "joints": list(self.joints),
                    "shape": list(self.shape),
                },
                "argmax": best,
                "spearman_alpha_beta": self.spearman(),
                "status_counts": counts,
                "experiment": self.experiment,
            }
        )

    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays of ``sweep.npz``."""
        out: dict[str, np.ndarray] = {"k1": self.k1, "k2": self.k2, "joints": np.array(self.joints)}
        for key in FLOAT_KEYS:
            out[key] = self.array(key)
        n4 = max((len(p.final_state) for p in self.points), default=0)
        final = np.full(self.shape + (n4,), np.nan)
        for idx, p in enumerate(self.points):
            if len(p.final_state):
                final[np.unravel_index(idx, self.shape)] = p.final_state
        out["final_state"] = final
        out["status"] = self.status.astype(str)
        out["reasons"] = self.reasons.astype(str)
        return out

    def plot(self) -> Any:
        """Maps of alpha and beta side by side, argmax of alpha marked (a matplotlib Figure).

        The figure is built without pyplot, so the backend (e.g. a notebook's inline one) is
        left alone; it shows as the value of a notebook cell.
        """
        from ...views.plotting import sweep_maps

        return sweep_maps(self)

    def to_dataframe(self) -> Any:
        """One row per grid point as a pandas DataFrame (extra ``sea_pin[pandas]``).

        Columns: ``i``, ``j`` (grid indices), ``k1``, ``k2`` [Nm/rad] (stiffness of the two
        swept joints), ``status``, ``reason`` and the per-point numbers of :data:`FLOAT_KEYS`
        (NaN where undefined); rows in the order of :attr:`points`.

        Raises:
            MissingDependencyError: pandas is not installed.
        """
        pd = import_optional("pandas", "pandas", feature="SweepResult.to_dataframe()")
        i, j = np.unravel_index(np.arange(len(self.points)), self.shape)
        columns: dict[str, Any] = {
            "i": i,
            "j": j,
            "k1": self.k1[i],
            "k2": self.k2[j],
            "status": self.status.ravel().astype(str),
            "reason": self.reasons.ravel().astype(str),
        }
        for key in FLOAT_KEYS:
            columns[key] = self.array(key).ravel()
        return pd.DataFrame(columns)

    def __repr__(self) -> str:
        counts = ", ".join(f"{k} {v}" for k, v in self.summary()["status_counts"].items() if v)
        robot = self.points[0].robot if self.points else "?"
        duration = self.experiment.get("duration")
        length = "" if duration is None else f", duration={float(duration):.4g} s"
        try:
            b = self.argmax()
            best = f"; best alpha={b['alpha']:.4g}, beta={b['beta']:.4g} at k=({b['k1']:.4g}, {b['k2']:.4g})"
        except ConfigurationError:
            best = ""
        return (
            f"SweepResult(robot={robot!r}, {self.shape[0]} x {self.shape[1]} points over joints "
            f"{list(self.joints)}{length}, status {counts}{best})"
        )

