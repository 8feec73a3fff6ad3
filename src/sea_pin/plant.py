"""The flexible-joint plant (paper eq. 13-15) and its fixed-step integrator.

State x = (q, dq, theta, dtheta) in R^{4n}. Link accelerations come from Pinocchio's
ABA with the spring torque as joint torque; the motors are a state of their own.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ._validation import FloatArray
from .errors import DivergenceError
from .model import SeaRobot

#: A state entry larger than this (rad or rad/s) is treated as divergence.
DIVERGENCE_BOUND = 1e6


class FlexibleJointPlant:
    """Reduced flexible-joint model of one robot.

    Args:
        robot: The SEA robot.
    """

    def __init__(self, robot: SeaRobot) -> None:
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        self.n = robot.n
        self.K = np.array(robot.params.stiffness)
        self.D = np.array(robot.params.damping)
        self.B = np.array(robot.params.motor_inertia)

    def derivative(self, x: FloatArray, tau_m: FloatArray) -> FloatArray:
        """dx/dt for state x (4n,) under motor torque tau_m (n,)."""
        n = self.n
        q, dq, th, dth = x[:n], x[n : 2 * n], x[2 * n : 3 * n], x[3 * n :]
        tau = self.K * (th - q) + self.D * (dth - dq)
        ddq = pin.aba(self.model, self.data, q, dq, tau)
        return np.concatenate((dq, ddq, dth, (tau_m - tau) / self.B))

    def rk4_step(self, x: FloatArray, tau_m: FloatArray, h: float) -> FloatArray:
        """One classical Runge-Kutta step of length h [s] with tau_m held."""
        k1 = self.derivative(x, tau_m)
        k2 = self.derivative(x + 0.5 * h * k1, tau_m)
        k3 = self.derivative(x + 0.5 * h * k2, tau_m)
        k4 = self.derivative(x + h * k3, tau_m)
        return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    def advance(self, x: FloatArray, tau_m: FloatArray, dt: float, substeps: int, t: float) -> FloatArray:
        """Integrate over one sample period dt with ``substeps`` RK4 steps; check divergence.

        Raises:
            DivergenceError: If the new state is non-finite or exceeds :data:`DIVERGENCE_BOUND`.
        """
        h = dt / substeps
        for _ in range(substeps):
            x = self.rk4_step(x, tau_m, h)
        check_state(x, t + dt, self.n)
        return x

    def advance_stages(
        self, x: FloatArray, tau_stages: FloatArray, dt: float, substeps: int, t: float
    ) -> FloatArray:
        """Like :meth:`advance` with a motor torque that varies within the sample period.

        ``tau_stages`` (2 substeps + 1, n) holds tau_m at the RK4 stage times t + j dt / (2
        substeps); substep s uses rows 2s, 2s+1 (twice) and 2s+2.
        """
        h = dt / substeps
        for s in range(substeps):
            t0, t1, t2 = tau_stages[2 * s], tau_stages[2 * s + 1], tau_stages[2 * s + 2]
            k1 = self.derivative(x, t0)
            k2 = self.derivative(x + 0.5 * h * k1, t1)
            k3 = self.derivative(x + 0.5 * h * k2, t1)
            k4 = self.derivative(x + h * k3, t2)
            x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        check_state(x, t + dt, self.n)
        return x

    def simulate_passive(
        self,
        x0: FloatArray,
        duration: float,
        dt: float,
        substeps: int = 1,
        tau_m: FloatArray | None = None,
    ) -> tuple[FloatArray, FloatArray]:
        """Run from x0 with a constant motor torque tau_m [Nm] (default 0: free motors).

        Returns:
            ``(t, x)`` with shapes (T,) and (T, 4n).
        """
        steps = int(round(duration / dt))
        xs = np.empty((steps + 1, 4 * self.n))
        xs[0] = x0
        held = np.zeros(self.n) if tau_m is None else np.array(tau_m, dtype=float)
        x = np.array(x0, dtype=float)
        for k in range(steps):
            x = self.advance(x, held, dt, substeps, k * dt)
            xs[k + 1] = x
        return np.arange(steps + 1) * dt, xs

    def energy(self, x: FloatArray) -> float:
        """Total energy [J] of state x (SPEC §1)."""
        n = self.n
        return self.robot.total_energy(x[:n], x[n : 2 * n], x[2 * n : 3 * n], x[3 * n :])


def check_state(x: FloatArray, t: float, n: int) -> None:
    """Raise :class:`DivergenceError` if x is non-finite or blown up."""
    if np.all(np.isfinite(x)) and float(np.max(np.abs(x))) < DIVERGENCE_BOUND:
        return
    what = "non-finite" if not np.all(np.isfinite(x)) else f"larger than {DIVERGENCE_BOUND:g}"
    raise DivergenceError(
        f"simulation diverged at t={t:.6g} s: state {what} (q={x[:n].tolist()}, "
        f"dq={x[n : 2 * n].tolist()}, theta={x[2 * n : 3 * n].tolist()}, dtheta={x[3 * n :].tolist()}). "
        "Reduce the time step (more substeps or a higher rate), |xi| or the amplitude, or "
        "raise the motor gains.",
        time=t,
        state=np.array(x),
    )
