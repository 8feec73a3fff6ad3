"""The paper law's desired trajectory of one robot and schedule (eq. 16-18), from one engine run.

:func:`desired_trajectory` runs :class:`~sea_pin.laws.paper.PaperLaw` through
:func:`~sea_pin.engine.loop.simulate` like any other run (the engine is assembled in one
place) and returns the law's record of its desired motion: q_d and its derivatives from the
generator (eq. 16), theta_d from the motor filter (eq. 17-18), the damping schedule's xi and
the desired amplitude. The generator never reads the plant, so the desired trajectory is the
same whatever the plant does; the plant's time series come with it in the run's result.
"""

from __future__ import annotations

from ..dynamics.model import SeaRobot
from ..dynamics.schedule import DampingSchedule
from ..dynamics.shaping import Shaping
from ..laws.base import DesiredTrajectory
from ..laws.generator import Seed
from ..laws.paper import PaperLaw
from .loop import simulate


def desired_trajectory(
    robot: SeaRobot,
    schedule: DampingSchedule,
    seed: Seed,
    duration: float,
    *,
    shaping: Shaping | None = None,
    dt: float | None = None,
    feedforward: str = "continuous",
    plain: bool = False,
) -> DesiredTrajectory:
    """The paper law's desired trajectory over ``duration`` (T = round(duration / dt) + 1 samples).

    Args:
        robot: The robot (its parameters are the law's model and the plant).
        schedule: Damping schedule.
        seed: Initial velocity seed.
        duration: Run length [s].
        shaping: Eigenmode shaping whose lambda0 the generator uses (default
            ``shape_robot(robot)``: the first intrinsic mode).
        dt: Sample period [s] (default the robot's controller period).
        feedforward: As :class:`~sea_pin.laws.paper.PaperLaw`.
        plain: As :class:`~sea_pin.laws.paper.PaperLaw`.

    Raises:
        GeneratorDivergenceError: The desired motion blows up.
        ConfigurationError: An amplitude trigger that is never reached, or a run beyond the
            work limits.
        DivergenceError: The plant diverged (the run's error).
    """
    if dt is not None and float(dt) != robot.params.dt:
        robot = robot.replace(rate_hz=1.0 / float(dt))
    law = PaperLaw(schedule, seed, feedforward, plain)
    result = simulate(robot, law, duration, lambda0=None if shaping is None else shaping.lambda0,
                      keep=True, energy=False)
    if result.error is not None:
        raise result.error
    return result.desired


class TrajectoryGenerator:
    """The paper's desired trajectory for one robot and schedule (eq. 16-18).

    Args:
        robot: The SEA robot.
        shaping: Eigenmode shaping (lambda0, K_eff) at q*.
        schedule: Damping schedule.
        seed: Initial velocity seed.
    """

    def __init__(
        self, robot: SeaRobot, shaping: Shaping, schedule: DampingSchedule, seed: Seed | None = None
    ) -> None:
        self.robot, self.shaping, self.schedule, self.seed = robot, shaping, schedule, seed or Seed()

    def run(self, duration: float, dt: float, *, plain: bool = False) -> DesiredTrajectory:
        """The desired trajectory at the T = round(duration/dt) + 1 sample times (``plain``: see PaperLaw)."""
        return desired_trajectory(
            self.robot, self.schedule, self.seed, duration, shaping=self.shaping, dt=dt, plain=plain
        )
