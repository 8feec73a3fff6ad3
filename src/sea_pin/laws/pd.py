r"""Motor PD controller with feed-forward (paper eq. 19-20, SPEC §5).

.. math::

    \tau_m = B\ddot\theta_d - K_P(\theta - \theta_d) - K_D(\dot\theta - \dot\theta_d) + \tau_v,
    \qquad \tau_v = M(q_d)\ddot q_d + n(q_d, \dot q_d) = \tau_d .

The controller is sampled at ``rate_hz`` and its output held (zero-order hold).
"""

from __future__ import annotations

from .._validation import FloatArray
from ..dynamics.parameters import SeaParameters


def motor_torque(
    params: SeaParameters,
    theta: FloatArray,
    dtheta: FloatArray,
    theta_d: FloatArray,
    dtheta_d: FloatArray,
    ddtheta_d: FloatArray,
    tau_v: FloatArray,
) -> FloatArray:
    """Motor torque tau_m [Nm] of eq. (19); works on (n,) or (..., n) arrays."""
    assert params.kd is not None
    return (
        params.motor_inertia * ddtheta_d
        - params.kp * (theta - theta_d)
        - params.kd * (dtheta - dtheta_d)
        + tau_v
    )
