"""The flexible-joint plant: energy conservation and dissipation, divergence detection."""

import numpy as np
import pytest

from fixtures import passive_run
from sea_pin import DivergenceError, FlexibleJointPlant, load_robot
from sea_pin._jit import sparse_apply
from sea_pin.dynamics.plant import WORK, AffineRK4, diverged
from sea_pin.engine.backend import Backend
from sea_pin.engine.loop import auto_substeps
from sea_pin.studies.experiment import Experiment, run_experiment

ENERGY_DRIFT = 1e-6  # relative, over 10 s at the default step (1 kHz, auto_substeps)
#: advance_stages (precomputed affine maps) vs the plain RK4 formulas, relative to the state.
SAME_STEPS = 1e-12


@pytest.mark.parametrize("name", ["paper-sim", "paper-hw"])
def test_passive_energy_conserved_without_damping(name):
    robot = load_robot(name).replace(damping=[0.0, 0.0])
    plant = FlexibleJointPlant(robot)
    substeps = int(auto_substeps(robot))
    assert substeps == {"paper-sim": 4, "paper-hw": 5}[name]
    x0 = np.array([0.4, -0.3, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0])  # springs deflected, at rest
    t, xs = passive_run(robot, x0, 10.0, substeps=substeps)
    E = np.array([plant.energy(x) for x in xs[::10]])
    assert E[0] > 0
    drift = np.max(np.abs(E - E[0])) / E[0]
    assert drift < ENERGY_DRIFT, drift
    # the motion is not trivial: the links swing by a good fraction of a radian
    assert np.ptp(xs[:, 0]) > 0.3


@pytest.mark.parametrize("name", ["paper-sim", "paper-hw"])
def test_passive_energy_never_increases_with_damping(name):
    robot = load_robot(name)
    plant = FlexibleJointPlant(robot)
    x0 = np.array([0.4, -0.3, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0])
    _, xs = passive_run(robot, x0, 5.0, substeps=2)
    E = np.array([plant.energy(x) for x in xs])
    steps = np.diff(E)
    assert np.all(steps <= 1e-12 * E[0]), steps.max()
    assert E[-1] < 0.5 * E[0]


def _energy_rate(robot, plant, x, tau):
    """dE/dt along the plant's own derivative, with dM/dt = C + C^T."""
    q, dq, th, dth = x[:2], x[2:4], x[4:6], x[6:]
    xd = plant.derivative(x, tau)
    C = robot.coriolis_matrix(q, dq)
    M = robot.mass_matrix(q)
    p = robot.params
    return (
        dq @ M @ xd[2:4]
        + 0.5 * dq @ (C + C.T) @ dq
        + dth @ (p.motor_inertia * xd[6:])
        + (th - q) @ (p.stiffness * (dth - dq))
    )


@pytest.mark.parametrize("tau", [np.zeros(2), np.array([0.3, -0.2])])
@pytest.mark.parametrize("name", ["paper-sim", "paper-hw"])
def test_energy_balance(name, tau):
    # dE/dt = tau_m . dtheta - (dtheta - dq)^T D (dtheta - dq)
    robot = load_robot(name)
    plant = FlexibleJointPlant(robot)
    x = np.array([0.2, -0.1, 0.05, 0.3, 0.0, 0.1, -0.2, 0.4])
    rel = x[6:] - x[2:4]
    expected = tau @ x[6:] - rel @ (robot.params.damping * rel)
    assert _energy_rate(robot, plant, x, tau) == pytest.approx(expected, rel=1e-10, abs=1e-14)


def test_divergence_is_caught_at_its_step(tmp_path):
    # a motor loop far too stiff for the 1 kHz hold is unstable: K_D h / B >> 2
    exp = Experiment(robot="paper-hw", duration=2.0, sea={"kp": [1e7, 1e7]})
    with pytest.raises(DivergenceError) as info:
        run_experiment(exp)
    err = info.value
    assert 0 < err.time < 2.0
    assert f"t={err.time:.6g} s" in str(err)
    assert err.state.shape == (8,)
    assert not np.all(np.isfinite(err.state)) or np.max(np.abs(err.state)) >= 1e6


@pytest.mark.parametrize("name", ["paper-sim", "paper-hw", "ur5"])
def test_affine_maps_take_plain_rk4_steps(name):
    robot = load_robot(name)
    plant = FlexibleJointPlant(robot)
    n, substeps, dt = robot.n, 3, 1e-3
    rng = np.random.default_rng(7)
    x = np.concatenate((robot.q_star + 0.3 * rng.normal(size=n), rng.normal(size=n),
                        robot.q_star + 0.3 * rng.normal(size=n), rng.normal(size=n)))
    p = robot.params
    h = dt / substeps
    step = AffineRK4(p.stiffness[None], p.damping[None], p.motor_inertia[None], h,
                     Backend([robot.model]).plant_aba())
    got, plain = x[None], x
    for _ in range(20):
        tau = rng.normal(size=(2 * substeps + 1, n))
        got = step.advance(got, tau[None], substeps)
        for s in range(substeps):  # the RK4 formulas, stage torques rows 2s, 2s+1 (twice), 2s+2
            k1 = plant.derivative(plain, tau[2 * s])
            k2 = plant.derivative(plain + 0.5 * h * k1, tau[2 * s + 1])
            k3 = plant.derivative(plain + 0.5 * h * k2, tau[2 * s + 1])
            k4 = plant.derivative(plain + h * k3, tau[2 * s + 2])
            plain = plain + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    assert np.max(np.abs(got[0] - plain)) <= SAME_STEPS * np.max(np.abs(plain))
    held = rng.normal(size=n)
    one = step(x[None], np.broadcast_to(held, (1, 3, n)))[0]
    np.testing.assert_allclose(one, plant.rk4_step(x, held, h), rtol=0, atol=SAME_STEPS * np.abs(x).max())


def test_divergence_check_is_exact():
    # entries below the bound whose squares sum beyond it pass; one entry at the bound fails
    big = np.full((1, 8), 0.5e6)
    assert not diverged(big)[0]
    assert diverged(np.array([[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0e6]]))[0]
    assert diverged(np.array([[np.nan, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]]))[0]
    assert diverged(np.array([[0.0] * 7 + [np.inf], [0.0] * 8])).tolist() == [True, False]


def test_sparse_maps_equal_the_dense_maps_for_any_batch():
    # the compressed maps hold every non-zero entry, and the compiled product equals the dense
    # one to rounding, with the same bits for a system alone and in batches of 2..9 (the
    # four-at-a-time loop and its remainder)
    rng = np.random.default_rng(3)
    n = 3
    K, D, B = (rng.uniform(10.0, 900.0, (9, n)) for _ in range(3))
    step = AffineRK4(K, D, B, 2e-4, None)
    for i, (values, cols, rows) in enumerate(step.sparse):
        W = [*step.stages, step.out][i]
        dense = np.zeros(W.shape)
        r = np.repeat(np.arange(W.shape[1]), np.diff(rows))
        dense[:, r, cols] = values
        np.testing.assert_array_equal(dense, W)
        assert values.shape[1] < W.shape[1] * W.shape[2] / 2  # a joint's rows see only its own entries
    src = rng.normal(size=(9, WORK * n))
    W = step.stages[3]
    values, cols, rows = step.sparse[3]
    alone = np.zeros((9, 4 * n))
    for b in range(9):
        out = np.zeros((1, 4 * n))
        sparse_apply(values[b : b + 1], cols, rows, src[b : b + 1], out, 0)
        alone[b] = out[0]
    dense = np.einsum("brk,bk->br", W, src[:, : W.shape[2]])
    np.testing.assert_allclose(alone, dense, rtol=1e-13, atol=1e-12)
    for size in range(2, 10):
        out = np.zeros((size, 4 * n))
        sparse_apply(values[:size], cols, rows, src[:size], out, 0)
        np.testing.assert_array_equal(out, alone[:size])
