r"""The classical fourth-order Runge-Kutta step, written once.

.. math::

    y_1 = x,\quad y_2 = x + \tfrac h2 k_1,\quad y_3 = x + \tfrac h2 k_2,\quad y_4 = x + h k_3,
    \qquad k_j = f(t + c_j h, y_j),\quad x' = x + \tfrac h6 (k_1 + 2k_2 + 2k_3 + k_4)

with stage times c = (0, 1/2, 1/2, 1). The step uses only sums and scalar products, so the
same function integrates a state (any array, with a leading batch axis or not) *and* builds
the step of a linear or affine system as a matrix: given the coefficient matrix of x and a
rate that returns coefficient matrices, it returns the matrix of x' (the generator's sample
maps and the motor filter's recurrence are built this way). Its two formulas,
:func:`rk4_stage` and :func:`rk4_combine`, are also compiled into the plant's batched step
(:class:`~sea_pin.dynamics.plant.PlantRK4`), which runs the stages of thousands of systems
between batched ABA calls.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from .._jit import jitable

#: Stage times c_j of the classical Runge-Kutta step, as fractions of the step.
STAGE_TIMES = (0.0, 0.5, 0.5, 1.0)


@jitable
def rk4_stage(x: Any, h: Any, j: int, k: Any) -> Any:
    """Stage j = 1..3's argument y_j = x + c_j h k_{j-1}, with c_j the j-th of :data:`STAGE_TIMES`."""
    return x + STAGE_TIMES[j] * h * k


@jitable
def rk4_combine(x: Any, h: Any, k1: Any, k2: Any, k3: Any, k4: Any) -> Any:
    """The step's result x' = x + h/6 (k1 + 2 k2 + 2 k3 + k4)."""
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def rk4_step(x: Any, h: Any, rate: Callable[[int, Any], Any]) -> Any:
    """One classical RK4 step of length h.

    Args:
        x: State at the step's start (array, or a coefficient matrix of it).
        h: Step [s] (a float, or an array broadcasting against x: one step per system).
        rate: ``rate(j, y_j)`` -> the derivative k_j at stage j = 0..3, evaluated at the
            stage time t + STAGE_TIMES[j] h (the caller knows t).

    Returns:
        The state after the step.
    """
    k1 = rate(0, x)
    k2 = rate(1, rk4_stage(x, h, 1, k1))
    k3 = rate(2, rk4_stage(x, h, 2, k2))
    k4 = rate(3, rk4_stage(x, h, 3, k3))
    return rk4_combine(x, h, k1, k2, k3, k4)
