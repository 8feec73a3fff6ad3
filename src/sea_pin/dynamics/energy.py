r"""What a motion costs: the electrical motor model and the rigid-robot baseline (SPEC §10).

Per joint, with the link-side motor torque tau_m, gear ratio G, torque constant k_t, gearbox
efficiency eta and winding resistance R (parameter file table ``[motor]``):

.. math::

    i = \frac{\tau_m}{G k_t \eta}, \qquad P_{cu} = R i^2, \qquad
    P_{el} = R i^2 + \frac{\tau_m \dot\theta}{\eta}, \qquad P_{mech} = \tau_m \dot\theta

(the back-EMF power k_t (G dtheta) i is tau_m dtheta / eta; regeneration is counted with the same
eta). Positive mechanical work sums max(0, tau_m,i dtheta_i) per joint; net work is the
integral of tau_m^T dtheta.

Rigid baseline: the same link trajectory on the rigid robot (theta = q, the motor inertia B as
armature), driven by tau = RNEA(q, dq, ddq) + B ddq, with the same motor model.

Bookkeeping of the elastic robot (a check of the integration, SPEC §10):
net motor work = Delta(kinetic + spring + gravity energy) + int (dtheta - dq)^T D (dtheta - dq) dt.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from .._jit import jitable
from .._validation import FloatArray


@jitable
def motor_current(
    tau_m: FloatArray, gear_ratio: FloatArray, torque_constant: FloatArray, efficiency: FloatArray
) -> FloatArray:
    """Winding current i = tau_m / (G k_t eta) [A] for link-side torques tau_m [Nm]."""
    return tau_m / (gear_ratio * torque_constant * efficiency)


@jitable
def copper_loss(current: FloatArray, resistance: FloatArray) -> FloatArray:
    """Copper loss R i^2 [W] per joint."""
    return resistance * current * current


@jitable
def mechanical_power(tau_m: FloatArray, dtheta: FloatArray) -> FloatArray:
    """Mechanical power tau_m dtheta [W] per joint (link side = motor side)."""
    return tau_m * dtheta


@jitable
def electrical_power(
    tau_m: FloatArray, dtheta: FloatArray, current: FloatArray, resistance: FloatArray, efficiency: FloatArray
) -> FloatArray:
    """Electrical power R i^2 + tau_m dtheta / eta [W] per joint."""
    return copper_loss(current, resistance) + mechanical_power(tau_m, dtheta) / efficiency


@jitable
def damping_power(dq: FloatArray, dtheta: FloatArray, damping: FloatArray) -> FloatArray:
    """Power the spring damping dissipates, D (dtheta - dq)^2 [W] per joint."""
    rel = dtheta - dq
    return damping * rel * rel


def rigid_torque(
    rnea: Any, q: FloatArray, dq: FloatArray, ddq: FloatArray, motor_inertia: FloatArray
) -> FloatArray:
    """Motor torque of the rigid robot along a link trajectory, RNEA(q, dq, ddq) + B ddq [Nm]."""
    return rnea(q, dq, ddq) + motor_inertia * ddq


@dataclass(frozen=True)
class EnergyBlock:
    """What the motors spend over the evaluation window, per oscillation cycle.

    Attributes:
        positive_work_per_cycle: sum_i int max(0, tau_m,i dtheta_i) dt per cycle [J].
        net_work_per_cycle: int tau_m^T dtheta dt per cycle [J].
        copper_loss_per_cycle: sum_i int R_i i_i^2 dt per cycle [J].
        electrical_energy_per_cycle: sum_i int (R i^2 + tau_m dtheta / eta) dt per cycle [J].
        peak_power: Largest total mechanical power tau_m^T dtheta in the window [W].
        peak_torque: Largest |tau_m,i| in the window [Nm].
    """

    positive_work_per_cycle: float
    net_work_per_cycle: float
    copper_loss_per_cycle: float
    electrical_energy_per_cycle: float
    peak_power: float
    peak_torque: float

    def to_dict(self) -> dict[str, float]:
        """Plain dict (for JSON)."""
        return asdict(self)


@dataclass(frozen=True)
class EnergyReport:
    """The elastic robot's motor energy and the rigid baseline's, and the run's bookkeeping.

    Attributes:
        elastic: The SEA robot (the run itself).
        rigid: The same link trajectory on the rigid robot.
        cycles: Oscillation periods in the evaluation window [-].
        net_work: Net motor work over the whole run [J].
        damping_loss: Energy the spring damping dissipated over the whole run [J].
    """

    elastic: EnergyBlock
    rigid: EnergyBlock
    cycles: float
    net_work: float
    damping_loss: float

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (for JSON): ``{"elastic": {...}, "rigid": {...}, ...}``."""
        return {
            "elastic": self.elastic.to_dict(),
            "rigid": self.rigid.to_dict(),
            "cycles": self.cycles,
            "net_work": self.net_work,
            "damping_loss": self.damping_loss,
        }


def energy_block(
    integrals: Sequence[float], peak_power: float, peak_torque: float, cycles: float
) -> EnergyBlock:
    """An :class:`EnergyBlock` from the window integrals [J] and the peaks.

    Args:
        integrals: (positive work, net work, copper loss, electrical energy) over the window [J].
        peak_power: Largest total mechanical power [W].
        peak_torque: Largest |tau_m,i| [Nm].
        cycles: Oscillation periods in the window.
    """
    c = cycles if cycles > 0 else float("nan")
    positive, net, copper, electrical = (float(x) / c for x in integrals)
    return EnergyBlock(positive, net, copper, electrical, float(peak_power), float(peak_torque))


def stage_weights(h: float) -> FloatArray:
    """RK4 quadrature weights h/6 (1, 2, 2, 1) of a step's four stages [s]."""
    return np.array([1.0, 2.0, 2.0, 1.0]) * (h / 6.0)
