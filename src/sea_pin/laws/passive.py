"""Laws without a desired motion: the plant alone, and a plain motor PD to a set-point.

:class:`Passive` holds a constant motor torque (default tau_m = 0; from rest at q* the static
torque g(q*) that keeps the loaded springs from pushing the motors back). :class:`SetpointPD`
is the feedback of eq. (19) towards a given motor trajectory theta_r(t), plus the holding
torque.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validation import FloatArray, as_vector
from .base import Controller, PlantState, Systems
from .pd import pd_feedback


class Passive(Controller):
    """A constant motor torque from a given initial state (the plant's own dynamics).

    Args:
        initial_q: Initial link positions [rad] (default q*).
        initial_theta: Initial motor positions [rad] (default theta* from rest, else 0).
        torque: Motor torque held throughout [Nm] (default: g(q*) when starting at rest, so the
            arm stays at rest; else 0, free motors).
    """

    name = "passive"

    def __init__(
        self,
        initial_q: ArrayLike | None = None,
        initial_theta: ArrayLike | None = None,
        torque: ArrayLike | None = None,
    ) -> None:
        self.initial_q = None if initial_q is None else np.asarray(initial_q, float)
        self.initial_theta = None if initial_theta is None else np.asarray(initial_theta, float)
        self.torque = None if torque is None else np.asarray(torque, float)

    @property
    def at_rest(self) -> bool:
        """Whether the run starts at rest at (q*, theta*)."""
        return self.initial_q is None and self.initial_theta is None

    def start(self, systems: Systems) -> FloatArray:
        """The initial states and the held torque."""
        x0 = super().start(systems)
        nb, n = systems.nb, systems.n
        if self.initial_q is not None:
            x0[:, :n] = as_vector(self.initial_q, n, "initial_q")
            x0[:, 2 * n : 3 * n] = 0.0
        if self.initial_theta is not None:
            x0[:, 2 * n : 3 * n] = as_vector(self.initial_theta, n, "initial_theta")
        if self.torque is not None:
            self.held = np.broadcast_to(as_vector(self.torque, n, "torque"), (nb, n)).copy()
        elif self.at_rest:
            self.held = systems.holding_torque
        else:
            self.held = np.zeros((nb, n))
        return x0

    def control(self, k: int, t: float, state: PlantState) -> FloatArray:
        """The held torque."""
        return self.held

    def info(self, b: int) -> dict[str, Any]:
        """The held torque [Nm]."""
        return {"held_torque": self.held[b].tolist()}


class SetpointPD(Controller):
    """Motor PD towards a set-point trajectory theta_r(t) (the feedback of eq. 19) plus g(q*).

    Args:
        setpoint: theta_r [rad]: a function of time returning (n,) or (nb, n), or a constant.
        velocity: dtheta_r [rad/s], the same kinds; default 0.
    """

    name = "setpoint-pd"

    def __init__(
        self,
        setpoint: Callable[[float], ArrayLike] | ArrayLike,
        velocity: Callable[[float], ArrayLike] | ArrayLike = 0.0,
    ) -> None:
        self.setpoint, self.velocity = setpoint, velocity

    @staticmethod
    def _at(value: Callable[[float], ArrayLike] | ArrayLike, t: float) -> FloatArray:
        return np.asarray(value(t) if callable(value) else value, float)

    def start(self, systems: Systems) -> FloatArray:
        """Start at rest at (q*, theta*); cache the gains."""
        x0 = super().start(systems)
        self._kp, self._kd, self._hold = systems.kp, systems.kd, systems.holding_torque
        return x0

    def control(self, k: int, t: float, state: PlantState) -> FloatArray:
        """-K_P (theta - theta_r) - K_D (dtheta - dtheta_r) + g(q*)."""
        return (
            pd_feedback(
                self._kp,
                self._kd,
                state.theta,
                state.dtheta,
                self._at(self.setpoint, t),
                self._at(self.velocity, t),
            )
            + self._hold
        )
