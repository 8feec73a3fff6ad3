"""Saving and loading every result type: the one module that turns results into files and back.

Results are data (:class:`~sea_pin.engine.results.RunResult`,
:class:`~sea_pin.studies.sweep.SweepResult`, :class:`~sea_pin.studies.compare.Comparison`,
:class:`~sea_pin.studies.design.DesignResult`): they convert themselves to plain dictionaries
and arrays and back, and this module writes and reads those. Every file is written atomically
(a temporary sibling renamed into place, :mod:`sea_pin._io`: a reader never sees half a file,
and a failure leaves the old file), in formats that cannot execute code: JSON, and ``.npz``
archives of plain arrays read with ``allow_pickle=False``. For a folder that appears all at
once or not at all, save into the temporary folder of ``sea_pin._io.atomic_output_dir``
(as the ``sea-pin`` commands do).

* :class:`~sea_pin.engine.results.RunResult`: ``summary.json`` and, if kept, ``trajectory.npz``
  (:func:`save_run`, :func:`load_run`);
* :class:`~sea_pin.studies.sweep.SweepResult`: ``sweep.npz``, ``points.jsonl`` and
  ``summary.json`` (:func:`save_sweep`, :func:`load_sweep`);
* :class:`~sea_pin.studies.compare.Comparison`: ``compare.json`` and ``runs.jsonl``
  (:func:`save_comparison`, :func:`load_comparison`);
* :class:`~sea_pin.studies.design.DesignResult`: ``design.json`` (:func:`save_design`,
  :func:`load_design`);

and :func:`save` / :func:`load` for any of them.

Figures, pages and reports of a result are drawn by :mod:`sea_pin.views`, not here.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ._io import atomic_write_text, json_text, load_npz, read_json, save_npz, write_json
from .engine.results import RunResult, Trajectory
from .errors import ConfigurationError
from .laws.base import DesiredTrajectory
from .studies.compare import Comparison
from .studies.design import DesignResult
from .studies.sweep import SweepResult

#: The file each result type is recognised by in a folder (:func:`load`).
MARKERS = {"design.json": "design", "compare.json": "comparison", "sweep.npz": "sweep",
           "summary.json": "run"}

#: The plant's time series of ``trajectory.npz`` (:meth:`Trajectory.arrays`).
SERIES_ARRAYS = ("t", "q", "dq", "theta", "dtheta", "tau_m", "lambda1")


def _folder(path: str | Path) -> Path:
    out = Path(path)
    out.mkdir(parents=True, exist_ok=True)
    return out


def _jsonl(records: Sequence[Mapping[str, Any]]) -> str:
    return "".join(json_text(r, indent=None) + "\n" for r in records)


def _read_jsonl(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines() if line.strip()]


# ------------------------------------------------------------------------ one run
def trajectory_from_arrays(a: Mapping[str, np.ndarray], summary: Mapping[str, Any]) -> Trajectory:
    """The :class:`Trajectory` of its :meth:`~Trajectory.arrays` (desired signals not stored are NaN)."""
    desired = None
    if "q_d" in a:
        nan = np.full_like(a["q"], np.nan)
        T = len(a["t"])
        desired = DesiredTrajectory(
            t=a["t"], q_d=a["q_d"], dq_d=a["dq_d"], ddq_d=a.get("ddq_d", nan), dddq_d=nan,
            tau_d=a.get("tau_d", nan), dtau_d=nan, theta_d=a["theta_d"], dtheta_d=a["dtheta_d"],
            ddtheta_d=a.get("ddtheta_d", nan), xi=a.get("xi", nan), dxi=nan,
            amplitude=a.get("amplitude", np.full(T, np.nan)),
            phase_index=a.get("phase_index", np.zeros(T)).astype(np.int64),
            phase_spans=[(str(p[0]), float(p[1]), float(p[2])) for p in summary.get("phases", [])],
            lambda0=float(summary["lambda0"]) if summary.get("lambda0") is not None else float("nan"),
        )
    return Trajectory(**{k: a[k] for k in SERIES_ARRAYS}, desired=desired)


def save_run(result: RunResult, folder: str | Path, extra: Mapping[str, Any] | None = None) -> Path:
    """Write ``summary.json`` and, if the run kept them, its time series ``trajectory.npz``.

    Args:
        result: The run.
        folder: Where (created if missing); each file is replaced atomically.
        extra: More entries for ``summary.json``.

    Returns:
        ``folder``.
    """
    out = _folder(folder)
    if result.trajectory is not None:
        save_npz(out / "trajectory.npz", result.trajectory.arrays())
    write_json(out / "summary.json", {**result.summary, **(extra or {})})
    return out


def load_run(folder: str | Path) -> RunResult:
    """Read a folder of :func:`save_run`: the summary's numbers and, if saved, the time series.

    The desired trajectory comes back with the signals ``trajectory.npz`` holds; its other
    fields are NaN.
    """
    out = Path(folder)
    summary = read_json(out / "summary.json")
    trajectory = None
    if (out / "trajectory.npz").is_file():
        trajectory = trajectory_from_arrays(load_npz(out / "trajectory.npz"), summary)
    return RunResult.from_summary(summary, trajectory)


# ------------------------------------------------------------------------ a sweep
def save_sweep(result: SweepResult, folder: str | Path) -> Path:
    """Write ``sweep.npz`` (:meth:`SweepResult.arrays`), ``points.jsonl`` and ``summary.json``.

    Returns:
        ``folder`` (created if missing). The maps of alpha and beta are drawn by
        :func:`sea_pin.views.plotting.save_sweep_maps`.
    """
    out = _folder(folder)
    save_npz(out / "sweep.npz", result.arrays())
    atomic_write_text(out / "points.jsonl", _jsonl([p.record() for p in result.points]))
    write_json(out / "summary.json", result.summary())
    return out


def load_sweep(folder: str | Path) -> SweepResult:
    """Read a folder of :func:`save_sweep` (every point's record from ``points.jsonl``)."""
    out = Path(folder)
    arrays = load_npz(out / "sweep.npz")
    summary = read_json(out / "summary.json")
    points = [RunResult.from_summary(rec) for rec in _read_jsonl(out / "points.jsonl")]
    joints = tuple(int(x) for x in arrays["joints"])
    return SweepResult(k1=arrays["k1"], k2=arrays["k2"], points=tuple(points),
                       joints=(joints[0], joints[1]), experiment=summary.get("experiment", {}))


# ------------------------------------------------------------------------ a comparison
def save_comparison(comparison: Comparison, folder: str | Path) -> list[Path]:
    """Write ``compare.json`` (:meth:`Comparison.to_dict`) and ``runs.jsonl`` (every run's record).

    ``runs.jsonl`` holds one line per run, in order (each law's nominal plant, then its draws):
    ``{"law": name, "index": i, "run": record}`` with the run's :meth:`RunResult.record`; the
    time series are not saved. The report and
    figures are :func:`sea_pin.views.compare.write_comparison`'s.

    Returns:
        The two files.
    """
    out = _folder(folder)
    records = [{"law": name, "index": i, "run": r.record()}
               for name, runs in comparison.runs.items() for i, r in enumerate(runs.results)]
    return [write_json(out / "compare.json", comparison.to_dict()),
            atomic_write_text(out / "runs.jsonl", _jsonl(records))]


def load_comparison(folder: str | Path) -> Comparison:
    """Read a folder of :func:`save_comparison` (the runs without their time series)."""
    out = Path(folder)
    data = read_json(out / "compare.json")
    results: dict[str, list[RunResult]] = {name: [] for name in data["laws"]}
    for rec in _read_jsonl(out / "runs.jsonl"):
        name, index = rec["law"], rec["index"]
        if name not in results or index != len(results[name]):
            raise ConfigurationError(f"{out / 'runs.jsonl'}: run {index} of law {name!r} is out of order or "
                                     f"unknown (laws {list(results)}); save the comparison again")
        results[name].append(RunResult.from_summary(rec["run"]))
    return Comparison.from_dict(data, results)


# ------------------------------------------------------------------------ a design
def save_design(result: DesignResult, folder: str | Path, context: Mapping[str, Any] | None = None) -> Path:
    """Write ``design.json``: ``context`` (e.g. the robot and the closed-form designs) and the optimum.

    Returns:
        The file written.
    """
    return write_json(_folder(folder) / "design.json", {**(context or {}), "optimum": result.to_dict()})


def load_design(folder: str | Path) -> DesignResult:
    """The optimum of a folder of :func:`save_design`."""
    return DesignResult.from_dict(read_json(Path(folder) / "design.json")["optimum"])


# ------------------------------------------------------------------------ any result
def save(result: RunResult | SweepResult | Comparison | DesignResult, folder: str | Path) -> Path:
    """Save any result type into ``folder`` (the function of its type above); returns ``folder``."""
    if isinstance(result, RunResult):
        save_run(result, folder)
    elif isinstance(result, SweepResult):
        save_sweep(result, folder)
    elif isinstance(result, Comparison):
        save_comparison(result, folder)
    elif isinstance(result, DesignResult):
        save_design(result, folder)
    else:
        raise ConfigurationError(f"cannot save a {type(result).__name__}: expected a RunResult, SweepResult, "
                                 "Comparison or DesignResult")
    return Path(folder)


def load(folder: str | Path) -> RunResult | SweepResult | Comparison | DesignResult:
    """Load the result a folder holds, recognised by its files (:data:`MARKERS`).

    Raises:
        ConfigurationError: A folder that holds no saved result.
    """
    out = Path(folder)
    kind = next((k for marker, k in MARKERS.items() if (out / marker).is_file()), None)
    if kind == "design":
        return load_design(out)
    if kind == "comparison":
        return load_comparison(out)
    if kind == "sweep":
        return load_sweep(out)
    if kind == "run":
        return load_run(out)
    raise ConfigurationError(f"{str(out)!r} holds no saved result (none of {list(MARKERS)}); give the folder "
                             "a sea-pin command or sea_pin.io.save wrote")


__all__ = [
    "load",
    "load_comparison",
    "load_design",
    "load_run",
    "load_sweep",
    "save",
    "save_comparison",
    "save_design",
    "save_run",
    "save_sweep",
]
