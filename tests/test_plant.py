"""The flexible-joint plant: energy conservation and dissipation, divergence detection."""

import numpy as np
import pytest

from fixtures import passive_run
from sea_pin import DivergenceError, FlexibleJointPlant, load_robot
from sea_pin.dynamics.plant import PlantRK4, diverged
from sea_pin.engine.backend import Backend
from sea_pin.engine.loop import auto_substeps
from sea_pin.studies.experiment import Experiment, run_experiment

ENERGY_DRIFT = 1e-6  # relative, over 10 s at the default step (1 kHz, auto_substeps)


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
def test_batched_steps_are_the_plain_rk4_steps(name):
    # the compiled stages take, for every system of a batch, the bits of the RK4 formulas on
    # its plain state (stage torques rows 2s, 2s+1 (twice), 2s+2), whatever the batch size
    robot = load_robot(name)
    n, substeps, dt, nb = robot.n, 3, 1e-3, 5
    rng = np.random.default_rng(7)
    scale = rng.uniform(0.5, 2.0, (3, nb, n))
    p = robot.params
    K, D, B = p.stiffness * scale[0], p.damping * scale[1], p.motor_inertia * scale[2]
    plants = [FlexibleJointPlant(robot.replace(stiffness=K[b], damping=D[b], motor_inertia=B[b]))
              for b in range(nb)]
    x = np.concatenate((robot.q_star + 0.3 * rng.normal(size=(nb, n)), rng.normal(size=(nb, n)),
                        robot.q_star + 0.3 * rng.normal(size=(nb, n)), rng.normal(size=(nb, n))), axis=1)
    h = dt / substeps
    batch = PlantRK4(K, D, B, h, Backend([robot.model] * nb).plant_aba())
    alone = [PlantRK4(K[b : b + 1], D[b : b + 1], B[b : b + 1], h, Backend([robot.model]).plant_aba())
             for b in range(nb)]
    got, single, plain = x, list(x[:, None]), list(x)
    for _ in range(20):
        tau = rng.normal(size=(nb, 2 * substeps + 1, n))
        got = batch.advance(got, tau, substeps).copy()
        single = [alone[b].advance(single[b], tau[b : b + 1], substeps).copy() for b in range(nb)]
        for b, plant in enumerate(plants):
            y = plain[b]
            for s in range(substeps):
                u = tau[b]
                k1 = plant.derivative(y, u[2 * s])
                k2 = plant.derivative(y + 0.5 * h * k1, u[2 * s + 1])
                k3 = plant.derivative(y + 0.5 * h * k2, u[2 * s + 1])
                k4 = plant.derivative(y + h * k3, u[2 * s + 2])
                y = y + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            plain[b] = y
    np.testing.assert_array_equal(got, np.array(plain))
    np.testing.assert_array_equal(np.concatenate(single), np.array(plain))
    assert np.ptp(np.array(plain)[:, 0]) > 0.1  # the systems moved apart: different parameters
    # one step with a held torque is FlexibleJointPlant.rk4_step, also to the bit
    held = rng.normal(size=n)
    one = batch(x, np.broadcast_to(held, (nb, 3, n)))
    np.testing.assert_array_equal(one, np.array([plants[b].rk4_step(x[b], held, h) for b in range(nb)]))


def test_divergence_check_is_exact():
    # entries below the bound whose squares sum beyond it pass; one entry at the bound fails
    big = np.full((1, 8), 0.5e6)
    assert not diverged(big)[0]
    assert diverged(np.array([[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0e6]]))[0]
    assert diverged(np.array([[np.nan, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]]))[0]
    assert diverged(np.array([[0.0] * 7 + [np.inf], [0.0] * 8])).tolist() == [True, False]
