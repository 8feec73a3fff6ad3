"""The ramp transition matrix behind the predictive amplitude trigger."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sea_pin.dynamics.ramps import ramp_transition, smoothstep5
from sea_pin.dynamics.schedule import DampingSchedule, Phase


def _solve(xi_from, xi_to, w0, ramp):
    """Phi by an adaptive integrator at tight tolerance (an independent check)."""

    def rhs(s, y):
        xi = xi_from + (xi_to - xi_from) * smoothstep5(s / ramp)[0]
        Y = y.reshape(2, 2)
        return np.array([[0.0, 1.0], [-w0 * w0, -2.0 * xi * w0]]) @ Y

    sol = solve_ivp(lambda s, y: rhs(s, y).ravel(), (0.0, ramp), np.eye(2).ravel(),
                    method="DOP853", rtol=1e-12, atol=1e-14)
    return sol.y[:, -1].reshape(2, 2)


@pytest.mark.parametrize(("xi_from", "xi_to"), [(-0.3, 0.0), (0.0, 0.3), (-0.1, 0.5)])
def test_ramp_transition_matches_an_adaptive_solution(xi_from, xi_to):
    w0 = np.sqrt(265.8)
    ramp = 0.5 * np.pi / w0  # a quarter period
    np.testing.assert_allclose(ramp_transition(xi_from, xi_to, w0, ramp),
                               _solve(xi_from, xi_to, w0, ramp), rtol=0, atol=1e-9)


def test_ramp_transition_of_a_batch_equals_each_system_alone():
    # the batched engine's trigger uses one call for all systems; the reference one per
    # system: the same elementwise arithmetic, so the same bits
    w0 = np.sqrt(np.array([50.0, 265.8, 900.0]))
    ramp = np.array([0.2, 0.1, 0.05])
    batch = ramp_transition(-0.29, 0.0, w0, ramp)
    assert batch.shape == (3, 2, 2)
    for b in range(3):
        assert np.array_equal(batch[b], ramp_transition(-0.29, 0.0, w0[b], ramp[b]))


def test_schedule_state_uses_the_ramp_transition():
    state = DampingSchedule.excite_sustain_stop(amplitude=0.5).start(2, [265.8, 100.0])
    expected = ramp_transition(float(state.xis[0][0]), float(state.xis[1][0]),
                               2.0 * np.pi / state.period, state.ramp)
    assert np.array_equal(state._ramp_transition(0), expected)
    # the predicted amplitude is the envelope after the ramp: the undamped invariant
    e, de = np.array([[0.1, 0.1]]), np.array([[0.3, 0.3]])
    e2 = expected[0, 0, 0] * e + expected[0, 0, 1] * de
    de2 = expected[0, 1, 0] * e + expected[0, 1, 1] * de
    got = state.trigger_amplitude(e, de, 0.5, np.array([0]))
    assert got[0] == pytest.approx(float(np.max(np.sqrt(e2**2 + de2**2 / 265.8))), rel=1e-12)


def test_schedule_state_switches_each_system_on_its_own():
    sched = DampingSchedule((Phase("a", -0.1, duration=0.5), Phase("b", 0.0, periods=1.0), Phase("c", 0.3)))
    state = sched.start(2, [4 * np.pi**2, np.pi**2])  # periods 1 s and 2 s
    both = np.array([0, 1])
    assert state.pending(0.4).tolist() == [False, False]
    switched, _ = state.advance(0.5, np.full(2, np.nan), both)
    assert switched.tolist() == [0, 1] and state.index.tolist() == [1, 1]
    assert state.pending(1.5).tolist() == [True, False]
    state.advance(1.5, np.full(2, np.nan), both)
    assert state.index.tolist() == [2, 1]
    assert state.phase_spans(0, 3.0) == [("a", 0.0, 0.5), ("b", 0.5, 1.5), ("c", 1.5, 3.0)]
    xi, dxi, _ = state.xi(1.5 + 0.125)  # half way through system 0's quarter-period ramp
    assert xi[0, 0] == pytest.approx(0.15) and dxi[0, 0] > 0 and xi[1, 0] == 0.0
