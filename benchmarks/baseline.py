"""The straightforward per-step loop that the benchmarks compare against.

Written the obvious way, one system at a time: at every 1 kHz sample the generator
asks Pinocchio for M(q_d) (crba) and solves M q_dd = -D_d q_d' - K_d (q_d - q*),
the filter takes tau_d = M q_dd + n(q_d, q_d') (nonLinearEffects) and d tau_d/dt from
computeRNEADerivatives, the PD controller runs, and the plant is integrated by RK4
with crba + nonLinearEffects + solve in every stage. The numerics follow the reference
path (same RK4 substeps, amplitude trigger, held "average" feed-forward), so the
trajectory agrees with ``run_experiment(feedforward="average")`` to a loose tolerance
(checked by ``python benchmarks/baseline.py``).
"""

from __future__ import annotations

import math
import sys

import numpy as np
import pinocchio as pin

from sea_pin.dynamics.shaping import shape_robot
from sea_pin.engine.loop import auto_substeps
from sea_pin.studies.experiment import Experiment


def run_baseline(experiment: Experiment) -> dict[str, np.ndarray]:
    """Simulate one experiment with the per-step loop; returns t and the plant states.

    The feed-forward is always held at its trapezoidal mean ("average").
    """
    robot = experiment.load_robot()
    model, data = robot.model, robot.model.createData()
    p = robot.params
    K, D, B, kp, kd = p.stiffness, p.damping, p.motor_inertia, p.kp, p.kd
    shaping = shape_robot(robot, mode=experiment.mode)
    lam, w = shaping.lambda0, math.sqrt(shaping.lambda0)
    q_star = np.array(robot.q_star)
    sched = experiment.resolved_schedule().start(robot.n, [lam])  # one system
    one = np.array([0])
    dt = p.dt
    m = max(1, math.ceil(dt * float(np.max(K / D)) / 0.5 - 1e-12))
    S = experiment.substeps or int(auto_substeps(robot))
    steps = int(round(experiment.duration / dt))

    def mass(q):
        M = pin.crba(model, data, q)
        return np.triu(M) + np.triu(M, 1).T

    def gen_accel(q, dq, xi):
        M = mass(q)
        return np.linalg.solve(M, -(2.0 * xi * w * M) @ dq - (lam * M) @ (q - q_star))

    def gen_rhs(t, s):
        q, dq, delta = s
        ddq = gen_accel(q, dq, sched.xi(t)[0][0, 0])
        tau = mass(q) @ ddq + pin.nonLinearEffects(model, data, q, dq)
        return np.array([dq, ddq, (tau - K * delta) / D])

    def desired(s, t):
        q, dq, delta = s
        xi, dxi, _ = (v[0, 0] for v in sched.xi(t))
        ddq = gen_accel(q, dq, xi)
        dddq = -2.0 * w * (dxi * dq + xi * ddq) - lam * dq
        M = mass(q)
        tau = M @ ddq + pin.nonLinearEffects(model, data, q, dq)
        dtdq, dtdv, _ = pin.computeRNEADerivatives(model, data, q, dq, ddq)
        dtau = dtdq @ dq + dtdv @ ddq + M @ dddq
        ddelta = (tau - K * delta) / D
        dddelta = (dtau - K * ddelta) / D
        return q + delta, dq + ddelta, B * (ddq + dddelta) + tau

    def plant_rhs(x, tau_m):
        q, dq, th, dth = x
        tau = K * (th - q) + D * (dth - dq)
        ddq = np.linalg.solve(mass(q), tau - pin.nonLinearEffects(model, data, q, dq))
        return np.array([dq, ddq, dth, (tau_m - tau) / B])

    def rk4(f, t, s, h, *args):
        k1 = f(t, s, *args) if args == () else f(s, *args)
        if args == ():
            k2 = f(t + 0.5 * h, s + 0.5 * h * k1)
            k3 = f(t + 0.5 * h, s + 0.5 * h * k2)
            k4 = f(t + h, s + h * k3)
        else:
            k2 = f(s + 0.5 * h * k1, *args)
            k3 = f(s + 0.5 * h * k2, *args)
            k4 = f(s + h * k3, *args)
        return s + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    v0 = experiment.resolved_seed().velocity(shaping)
    xi0 = sched.xi(0.0)[0][0, 0]
    tau0 = mass(q_star) @ gen_accel(q_star, v0, xi0) + pin.nonLinearEffects(model, data, q_star, v0)
    g = np.array([q_star, v0, tau0 / K])
    cur = desired(g, 0.0)
    x = np.array([q_star, v0, cur[0], v0 + (tau0 - K * g[2]) / D])
    xs = np.empty((steps + 1, 4, robot.n))
    for k in range(steps + 1):
        xs[k] = x
        if k == steps:
            break
        t = k * dt
        for s in range(m):
            g = rk4(gen_rhs, t + s * dt / m, g, dt / m)
        # the core's (predictive) amplitude trigger, where the phase waits for it
        t1 = (k + 1) * dt
        amp = sched.trigger_amplitude((g[0] - q_star)[None], g[1][None], t1, one)
        if sched.pending(t1)[0]:
            sched.advance(t1, amp, one)
        nxt = desired(g, (k + 1) * dt)
        ff = 0.5 * (cur[2] + nxt[2])
        tau_m = -kp * (x[2] - cur[0]) - kd * (x[3] - cur[1]) + ff
        for _ in range(S):
            x = rk4(plant_rhs, 0.0, x, dt / S, tau_m)
        cur = nxt
    return {"t": np.arange(steps + 1) * dt, "x": xs}


def check(experiment: Experiment) -> float:
    """Largest deviation of the baseline from run_experiment, relative to the state's range."""
    from sea_pin.studies.experiment import run_experiment

    ref = run_experiment(experiment)
    base = run_baseline(experiment)["x"]
    worst = 0.0
    for i, key in enumerate(("q", "dq", "theta", "dtheta")):
        r = getattr(ref, key)
        worst = max(worst, float(np.max(np.abs(base[:, i] - r)) / np.max(np.abs(r))))
    return worst


if __name__ == "__main__":
    robot = sys.argv[1] if len(sys.argv) > 1 else "paper-hw"
    dev = check(Experiment(robot=robot, duration=4.0, feedforward="average"))
    print(f"baseline vs run_experiment on {robot}, 4 s: max relative deviation {dev:.2e}")
