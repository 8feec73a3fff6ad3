"""Intrinsic and link+motor modes of a robot at its rest configuration (``sea-pin modes``)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..dynamics.shaping import motor_loop_margin, shape_robot, two_mass_modes
from .experiment import Experiment


def modes_report(robot_name: str, stiffness: Sequence[float] | None = None) -> dict[str, Any]:
    """Every intrinsic eigenvalue, frequency and mode shape at q*, and lambda0 (``sea-pin modes``).

    Also the linearised link+motor modes with free motors (tau_m = 0) and with motors held
    by the PD loop, and the motor-loop margin.
    """
    exp = Experiment(robot=robot_name, sea={} if stiffness is None else {"stiffness": list(stiffness)})
    robot = exp.load_robot()
    sh = shape_robot(robot)
    p = robot.params
    free, _ = two_mass_modes(sh.M_star, p.motor_inertia, p.stiffness, sh.K_eff)
    held, _ = two_mass_modes(sh.M_star, p.motor_inertia, p.stiffness, sh.K_eff, p.kp)

    def hz(lam: np.ndarray) -> list[float]:
        return (np.sqrt(np.clip(lam, 0, None)) / (2 * np.pi)).tolist()

    return {
        "robot": robot.name,
        "joints": robot.joint_names,
        "q_star": robot.q_star.tolist(),
        "stiffness": p.stiffness.tolist(),
        "lambda0": sh.lambda0,
        "f0_hz": sh.f0_hz,
        "eigenvalues": sh.eigenvalues.tolist(),
        "frequencies_hz": sh.frequencies_hz.tolist(),
        "mode_shapes": sh.mode_shapes.T.tolist(),
        "free_motor_eigenvalues": free.tolist(),
        "free_motor_frequencies_hz": hz(free),
        "pd_held_eigenvalues": held.tolist(),
        "pd_held_frequencies_hz": hz(held),
        "motor_loop_margin": motor_loop_margin(p.kp, p.motor_inertia, float(sh.eigenvalues[-1])).tolist(),
    }
