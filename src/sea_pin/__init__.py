"""sea_pin: dynamic trajectory generation for series elastic actuated robots, on Pinocchio.

Implements Petit, Lakatos, Friedl, Albu-Schäffer, *Dynamic Trajectory Generation for
Serial Elastic Actuated Robots* (IFAC SYROCO 2012): one-mode eigenmode shaping,
excitation by negative modal damping, a motor filter that cancels Coriolis,
centrifugal and gravity forces, a motor PD controller, and the stiffness and motion
embodiment numbers — on one closed-loop engine that any law can plug into.

Subpackages, in the order of the data flow:

* :mod:`sea_pin.dynamics` — the robot (URDF + SEA parameters), eigenmode shaping, damping
  schedules and the flexible-joint plant (eq. 5-15);
* :mod:`sea_pin.laws` — closed-loop laws: the paper's generator, motor filter and PD
  (eq. 16-20), torque-threshold switching, passive and set-point laws, and the interface a
  new law implements;
* :mod:`sea_pin.engine` — the one closed loop for single runs and batches, its Pinocchio
  backend, metrics (eq. 23-24), results and checkpoints;
* :mod:`sea_pin.studies` — experiments, stiffness sweeps, design, the paper reproduction,
  model error and the comparison of laws;
* :mod:`sea_pin.io` — saving and loading every result type (atomic files, no pickles);
* :mod:`sea_pin.views` — meshcat views, matplotlib figures and reports (not loaded by
  ``import sea_pin``);
* ``sea_pin.cli`` — the ``sea-pin`` command.

Each layer imports only the layers before it (helpers such as :mod:`sea_pin.errors` and
:mod:`sea_pin.budget` come first); this module, the facade, re-exports the public names.
"""

from . import io as io
from ._version import __version__ as __version__
from .dynamics.envelope import desired_amplitude, envelope_amplitude
from .dynamics.model import SeaRobot
from .dynamics.nnm import HeldMotorSystem, NnmFamily, NnmOrbit, brake_orbit, nnm_family
from .dynamics.parameters import SeaParameters
from .dynamics.plant import FlexibleJointPlant
from .dynamics.robots import bundled_robot_names, load_robot
from .dynamics.schedule import DampingSchedule, Phase
from .dynamics.shaping import (
    Shaping,
    desired_stiffness,
    first_eigenvalue,
    intrinsic_modes,
    modal_damping,
    motor_loop_margin,
    shape_robot,
)
from .engine.checkpoint import Checkpoint
from .engine.desired import TrajectoryGenerator
from .engine.loop import simulate
from .engine.metrics import (
    Metrics,
    eigenvalue_variation,
    motion_embodiment,
    motor_energy,
    stiffness_embodiment,
)
from .engine.results import RunResult, Trajectory
from .errors import (
    ConfigurationError,
    DimensionError,
    DivergenceError,
    ParameterError,
    RobotFileError,
    RobotModelError,
    SeaPinError,
)
from .laws.base import Command, Controller, DesiredTrajectory, PlantState, Reference, Systems
from .laws.generator import Seed
from .laws.motor_filter import MotorFilter
from .laws.nnm import NnmLaw
from .laws.paper import PaperLaw
from .laws.passive import Passive, SetpointPD
from .laws.threshold import ThresholdLaw
from .laws.tracking import FilteredTracking
from .studies.compare import Comparison, compare_laws
from .studies.experiment import Experiment, run_experiment
from .studies.plant_error import PlantError
from .studies.sweep import SweepResult, run_sweep

__all__ = [
    "Checkpoint",
    "Command",
    "Comparison",
    "ConfigurationError",
    "Controller",
    "DampingSchedule",
    "DesiredTrajectory",
    "DimensionError",
    "DivergenceError",
    "Experiment",
    "FilteredTracking",
    "FlexibleJointPlant",
    "HeldMotorSystem",
    "Metrics",
    "MotorFilter",
    "NnmFamily",
    "NnmLaw",
    "NnmOrbit",
    "PaperLaw",
    "ParameterError",
    "Passive",
    "Phase",
    "PlantError",
    "PlantState",
    "Reference",
    "RobotFileError",
    "RobotModelError",
    "RunResult",
    "SeaParameters",
    "SeaPinError",
    "SeaRobot",
    "Seed",
    "SetpointPD",
    "Shaping",
    "SweepResult",
    "Systems",
    "ThresholdLaw",
    "Trajectory",
    "TrajectoryGenerator",
    "brake_orbit",
    "bundled_robot_names",
    "compare_laws",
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
    "nnm_family",
    "run_experiment",
    "run_sweep",
    "shape_robot",
    "simulate",
    "stiffness_embodiment",
]
