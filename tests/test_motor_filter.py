"""Motor filter (eq. 17-18): the desired-torque identity and exact motor accelerations."""

import numpy as np
import pytest

from sea_pin import DampingSchedule, Phase, Seed, TrajectoryGenerator, load_robot, shape_robot
from sea_pin.laws.motor_filter import filter_substeps

IDENTITY = 1e-9  # relative to the largest desired torque


SEED = Seed(1e-3, (1.0, 1.0))


def _run(robot, duration, dt, schedule=None, seed=SEED):
    sh = shape_robot(robot)
    schedule = schedule or DampingSchedule.excite_sustain_stop(amplitude=0.2)
    return sh, TrajectoryGenerator(robot, sh, schedule, seed).run(duration, dt)


@pytest.mark.parametrize("per_mode", [False, True])
@pytest.mark.parametrize("name", ["paper-sim", "paper-hw"])
def test_desired_torque_identity_along_the_run(name, per_mode):
    robot = load_robot(name)
    sched = (
        DampingSchedule(
            (Phase("excite", (-0.3, 0.1), until_amplitude=0.1), Phase("s", (0.0, 0.1), periods=2))
        )
        if per_mode
        else None
    )
    sh, d = _run(robot, 2.0, robot.params.dt, sched)
    K, D = robot.params.stiffness, robot.params.damping
    scale = np.abs(d.tau_d).max()
    # spring side: K (theta_d - q_d) + D (dtheta_d - dq_d) = tau_d   (eq. 18)
    spring = K * (d.theta_d - d.q_d) + D * (d.dtheta_d - d.dq_d)
    np.testing.assert_allclose(spring, d.tau_d, atol=IDENTITY * scale)
    # link side: tau_d = -D_d dq_d - K_d (q_d - q*) + n(q_d, dq_d)
    for k in range(0, len(d.t), 25):
        M = robot.mass_matrix(d.q_d[k])
        Dd = sh.modal_damping(M, d.xi[k])
        rhs = (
            -Dd @ d.dq_d[k]
            - sh.desired_stiffness(M) @ (d.q_d[k] - sh.q_star)
            + robot.nonlinear_effects(d.q_d[k], d.dq_d[k])
        )
        np.testing.assert_allclose(d.tau_d[k], rhs, atol=IDENTITY * scale)


def _central(x, dt):
    return (x[2:] - x[:-2]) / (2 * dt)


@pytest.mark.parametrize("damping", [None, (8.0, 0.0), (0.0, 0.0)])
def test_motor_acceleration_matches_finite_difference(damping):
    # the central difference converges to the exact ddtheta_d at second order (a wrong
    # ddtheta_d would leave an O(1) residual); the check crosses the excite->sustain C2 ramp
    robot = load_robot("paper-sim")
    if damping is not None:
        robot = robot.replace(damping=list(damping))
    errors = []
    for dt in (4e-4, 2e-4):
        _, d = _run(robot, 2.0, dt, DampingSchedule.excite_sustain_stop(amplitude=0.02))
        assert [s[0] for s in d.phase_spans] == ["excite", "sustain"]
        fd = _central(d.dtheta_d, dt)
        err = np.abs(fd - d.ddtheta_d[1:-1]).max(axis=1) / np.abs(d.ddtheta_d).max()
        if damping is not None and 0.0 in damping:
            # With D_i = 0, d^3 theta_d/dt^3 contains the third derivative of xi, which jumps
            # where a C2 ramp starts or ends; a central difference centred on exactly that
            # sample is off by up to jump * dt / 4 (first order). The samples whose stencil
            # [t - dt, t + dt] straddles a ramp start or end are left out.
            t_mid = d.t[1:-1]
            for start in (s[1] for s in d.phase_spans[1:]):
                for kink in (start, start + d.ramp):
                    err[np.abs(t_mid - kink) < dt * (1 + 1e-9)] = 0.0
        errors.append(err.max())
        fd_v = _central(d.theta_d, dt)
        assert np.abs(fd_v - d.dtheta_d[1:-1]).max() / np.abs(d.dtheta_d).max() < 1e-4
    assert errors[1] < 1e-4, errors
    assert errors[0] / errors[1] > 3.5, errors  # O(dt^2)


def test_zero_damping_joint_is_algebraic():
    robot = load_robot("paper-sim").replace(damping=[8.0, 0.0])
    _, d = _run(robot, 1.0, 1e-3)
    K = robot.params.stiffness
    np.testing.assert_allclose(d.theta_d[:, 1], d.q_d[:, 1] + d.tau_d[:, 1] / K[1], rtol=0, atol=1e-15)
    np.testing.assert_allclose(d.dtheta_d[:, 1], d.dq_d[:, 1] + d.dtau_d[:, 1] / K[1], rtol=0, atol=1e-12)


def test_filter_substeps_follow_the_filter_pole():
    p = load_robot("paper-hw").params
    assert filter_substeps(p.stiffness, p.damping, 1e-3) == 2  # K/D = 700 1/s, h K/D <= 0.5
    fast = filter_substeps(p.stiffness, [1e-4, 1e-4], 1e-3)
    assert fast * 0.5 >= 1e-3 * 7.0 / 1e-4 * 0.5 - 1e-9
    assert filter_substeps(p.stiffness, [0.0, 0.0], 1e-3) == 1  # algebraic filter
