"""Entry points of the views: a run, a result folder or an experiment file to one standalone page."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ...dynamics.model import SeaRobot
from ...dynamics.robots import load_robot
from ...engine.results import RunResult
from ...errors import ConfigurationError, RobotFileError
from ...io import load_run
from ...studies.experiment import Experiment, run_experiment
from .viewer import SeaViewer


def export_result_html(result: RunResult, robot: SeaRobot, path: str | Path,
                       fps: float = 30.0, **viewer_options: Any) -> Path:
    """Export a run to one standalone HTML page (starts and stops a loopback server).

    Args:
        result: The run.
        robot: The robot it ran on.
        path: Page to write.
        fps: Frames per second of the animation.
        **viewer_options: Passed to :class:`SeaViewer`.

    Returns:
        The path written.
    """
    with SeaViewer(robot, **viewer_options) as viewer:
        return viewer.export_html(result, path, fps=fps)


def load_target(target: RunResult | str | Path,
                robot: SeaRobot | str | None) -> tuple[RunResult, SeaRobot]:
    """The run and robot of a view: a run, a result folder or an experiment file (run first).

    A folder is read by :func:`sea_pin.io.load_run`. The robot is ``robot`` (a robot, or a
    bundled name or file) if given, else rebuilt from the result's recorded experiment.

    Raises:
        RobotFileError: A path that is neither a result folder nor an experiment file.
        ConfigurationError: A result that records no experiment, without ``robot``.
    """
    if isinstance(target, RunResult):
        result = target
        experiment = result.summary.get("parameters", {}).get("experiment")
    else:
        path = Path(target)
        if path.is_dir():
            if not (path / "trajectory.npz").is_file() or not (path / "summary.json").is_file():
                raise RobotFileError(
                    f"'{path}' is not a result folder: it needs trajectory.npz and summary.json "
                    "(written by 'sea-pin simulate' / sea_pin.io.save_run)")
            result = load_run(path)
            experiment = result.summary.get("parameters", {}).get("experiment")
        elif path.suffix == ".toml":
            exp = Experiment.from_toml(path)
            robot_obj = exp.load_robot() if robot is None else (
                robot if isinstance(robot, SeaRobot) else load_robot(robot))
            return run_experiment(exp, robot=robot_obj), robot_obj
        else:
            raise RobotFileError(
                f"'{path}' is neither an experiment file (.toml) nor a result folder; "
                "check the path")
    if isinstance(robot, SeaRobot):
        return result, robot
    if robot is not None:
        return result, load_robot(robot)
    if experiment is None:
        raise ConfigurationError(
            "the result does not record its experiment (summary['parameters']['experiment']); "
            "pass the robot explicitly (--robot NAME)")
    return result, Experiment.from_mapping(experiment).load_robot()


def view_result(target: RunResult | str | Path, html_path: str | Path,
                robot: SeaRobot | str | None = None, fps: float = 30.0) -> Path:
    """Export a run, a result folder or an experiment file (run first) to a standalone page.

    The robot is ``robot`` if given, else rebuilt from the result's recorded experiment.
    """
    result, robot_obj = load_target(target, robot)
    return export_result_html(result, robot_obj, html_path, fps=fps)



