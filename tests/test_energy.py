"""Energy accounting (SPEC §10): the bookkeeping closes, the rigid baseline is RNEA + B ddq, motor model."""

import numpy as np
import pinocchio as pin
import pytest

from sea_pin import DampingSchedule, PaperLaw, Seed, load_robot, simulate
from sea_pin.engine.metrics import window_mask
from sea_pin.laws.threshold import ThresholdLaw

#: Net motor work = Delta E_total + damping loss over a whole run (issue 13 asks <= 1e-6; the
#: engine integrates the power on the plant's own RK4 stages: ~1e-9 measured).
BOOKKEEPING = 1e-6
#: The engine's rigid-baseline integrals against the plain loop below (same quadrature, other code).
SAME_RIGID = 1e-10
#: RNEA + B ddq against M(q) ddq + nle(q, dq) + B ddq (CRBA): two algorithms, rounding apart.
RNEA_VS_CRBA = 1e-10


def _runs():
    return {
        "paper-sim paper law": (load_robot("paper-sim"),
                                PaperLaw(DampingSchedule.excite_sustain_stop(amplitude=0.3), Seed()), 3.0),
        "paper-hw threshold law": (load_robot("paper-hw"), ThresholdLaw(0.15, sustain_periods=3), 3.0),
        "ur5 (gravity) paper law": (
            load_robot("ur5"), PaperLaw(DampingSchedule.excite_sustain_stop(amplitude=0.1), Seed()), 4.0),
    }


@pytest.fixture(scope="module")
def runs():
    return {name: (robot, simulate(robot, law, duration)) for name, (robot, law, duration) in _runs().items()}


@pytest.mark.parametrize("case", list(_runs()))
def test_energy_bookkeeping_closes(runs, case):
    robot, res = runs[case]
    assert res.status == "ok"
    e = res.energy
    delta = res.energy_final - res.energy_initial
    assert e.damping_loss > 0 and e.net_work > 0
    scale = max(abs(e.net_work), e.damping_loss, abs(delta))
    assert abs(e.net_work - delta - e.damping_loss) <= BOOKKEEPING * scale
    # the run's total energy is the model's, recomputed here from the final state
    n = robot.n
    x = res.final_state
    M = robot.mass_matrix(x[:n])
    kinetic = 0.5 * x[n:2 * n] @ M @ x[n:2 * n] + 0.5 * x[3 * n:] @ (robot.params.motor_inertia * x[3 * n:])
    spring = 0.5 * (x[2 * n:3 * n] - x[:n]) @ (robot.params.stiffness * (x[2 * n:3 * n] - x[:n]))
    gravity = pin.computePotentialEnergy(robot.model, robot.model.createData(), x[:n])
    assert res.energy_final == pytest.approx(kinetic + spring + gravity, rel=1e-12)


def _rigid_reference(robot, res):
    """The rigid baseline recomputed with plain per-sample Pinocchio calls and the trapezoid rule."""
    p = robot.params
    model, data = robot.model, robot.model.createData()
    t, q, dq, th, dth = res.t, res.q, res.dq, res.theta, res.dtheta
    tau = np.empty_like(q)
    via_crba = np.empty_like(q)
    for k in range(len(t)):
        spring = p.stiffness * (th[k] - q[k]) + p.damping * (dth[k] - dq[k])
        ddq = pin.aba(model, data, q[k], dq[k], spring)
        tau[k] = pin.rnea(model, data, q[k], dq[k], ddq) + p.motor_inertia * ddq
        via_crba[k] = (robot.mass_matrix(q[k]) @ ddq + robot.nonlinear_effects(q[k], dq[k])
                       + p.motor_inertia * ddq)
    inside = window_mask(t, res.metrics.window)
    power = tau * dq
    current = tau / (p.gear_ratio * p.torque_constant * p.gearbox_efficiency)

    def integral(values):
        v = np.where(inside, values, 0.0)
        pair = inside[1:] & inside[:-1]
        return float(np.sum(np.where(pair, 0.5 * np.diff(t) * (v[1:] + v[:-1]), 0.0)))

    cycles = res.energy.cycles
    return tau, via_crba, {
        "positive_work_per_cycle": integral(np.maximum(power, 0.0).sum(1)) / cycles,
        "net_work_per_cycle": integral(power.sum(1)) / cycles,
        "copper_loss_per_cycle": integral((p.winding_resistance * current**2).sum(1)) / cycles,
        "peak_power": float(np.max(power.sum(1)[inside])),
        "peak_torque": float(np.max(np.abs(tau[inside]))),
    }


@pytest.mark.parametrize("case", list(_runs()))
def test_rigid_baseline_is_rnea_plus_motor_inertia_along_the_trajectory(runs, case):
    robot, res = runs[case]
    tau, via_crba, expected = _rigid_reference(robot, res)
    np.testing.assert_allclose(tau, via_crba, rtol=0, atol=RNEA_VS_CRBA * np.max(np.abs(tau)))
    rigid = res.energy.rigid
    for key, value in expected.items():
        assert getattr(rigid, key) == pytest.approx(value, rel=SAME_RIGID, abs=1e-14), key
    # a rigid robot moving the links the same way does positive work every cycle
    assert rigid.positive_work_per_cycle > 0


@pytest.mark.parametrize("case", list(_runs()))
def test_motor_model_relations(runs, case):
    robot, res = runs[case]
    eta = robot.params.gearbox_efficiency
    assert np.all(eta == eta[0])
    for block in (res.energy.elastic, res.energy.rigid):
        # electrical = copper loss + mechanical / eta, integrand by integrand
        assert block.electrical_energy_per_cycle == pytest.approx(
            block.copper_loss_per_cycle + block.net_work_per_cycle / eta[0], rel=1e-12)
        assert block.positive_work_per_cycle >= block.net_work_per_cycle
        assert block.copper_loss_per_cycle > 0 and block.peak_torque > 0

