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

from .errors import (
    ConfigurationError,
    DimensionError,
    DivergenceError,
    ParameterError,
    RobotFileError,
    RobotModelError,
    SeaPinError,
)
from .experiment import Experiment, ExperimentResult, run_experiment, simulate_closed_loop
from .generator import DesiredTrajectory, Seed, TrajectoryGenerator
from .metrics import (
    Metrics,
    eigenvalue_variation,
    motion_embodiment,
    motor_energy,
    stiffness_embodiment,
)
from .model import SeaRobot
from .motor_filter import MotorFilter
from .parameters import SeaParameters
from .plant import FlexibleJointPlant
from .robots import bundled_robot_names, load_robot
from .schedule import DampingSchedule, Phase, desired_amplitude, envelope_amplitude
from .shaping import (
    Shaping,
    desired_stiffness,
    first_eigenvalue,
    intrinsic_modes,
    modal_damping,
    motor_loop_margin,
    shape_robot,
)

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
