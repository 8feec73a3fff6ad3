"""sea_pin: dynamic trajectory generation for series elastic actuated robots, on Pinocchio.

Implements Petit, Lakatos, Friedl, Albu-Schäffer, *Dynamic Trajectory Generation for
Serial Elastic Actuated Robots* (IFAC SYROCO 2012): one-mode eigenmode shaping,
excitation by negative modal damping, a motor filter that cancels Coriolis,
centrifugal and gravity forces, a motor PD controller, and the stiffness and motion
embodiment numbers.

The data flow is model -> shaping -> schedule -> generator -> motor_filter ->
controller -> plant -> metrics -> experiment -> sweep/batch; ``visualization`` and
``plotting`` are optional modules that ``import sea_pin`` does not load.
"""

from .dynamics.model import SeaRobot
from .dynamics.parameters import SeaParameters
from .dynamics.plant import FlexibleJointPlant
from .dynamics.robots import bundled_robot_names, load_robot
from .dynamics.schedule import DampingSchedule, Phase, desired_amplitude, envelope_amplitude
from .dynamics.shaping import (
    Shaping,
    desired_stiffness,
    first_eigenvalue,
    intrinsic_modes,
    modal_damping,
    motor_loop_margin,
    shape_robot,
)
from .engine.metrics import (
    Metrics,
    eigenvalue_variation,
    motion_embodiment,
    motor_energy,
    stiffness_embodiment,
)
from .errors import (
    ConfigurationError,
    DimensionError,
    DivergenceError,
    ParameterError,
    RobotFileError,
    RobotModelError,
    SeaPinError,
)
from .laws.generator import DesiredTrajectory, Seed, TrajectoryGenerator
from .laws.motor_filter import MotorFilter
from .studies.experiment import Experiment, ExperimentResult, run_experiment, simulate_closed_loop

__version__ = "0.1.0"

__all__ = [
    "ConfigurationError",
    "DampingSchedule",
    "DesiredTrajectory",
    "DimensionError",
    "DivergenceError",
    "Experiment",
    "ExperimentResult",
    "FlexibleJointPlant",
    "Metrics",
    "MotorFilter",
    "ParameterError",
    "Phase",
    "RobotFileError",
    "RobotModelError",
    "SeaParameters",
    "SeaPinError",
    "SeaRobot",
    "Seed",
    "Shaping",
    "TrajectoryGenerator",
    "bundled_robot_names",
    "desired_amplitude",
    "desired_stiffness",
    "eigenvalue_variation",
    "envelope_amplitude",
    "first_eigenvalue",
    "intrinsic_modes",
    "load_robot",
    "modal_damping",
    "motion_embodiment",
    "motor_energy",
    "motor_loop_margin",
    "run_experiment",
    "shape_robot",
    "simulate_closed_loop",
    "stiffness_embodiment",
]
