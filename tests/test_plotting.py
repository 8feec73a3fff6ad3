"""Figures of sea_pin.views.plotting: axes, data and files; matplotlib stays out of ``import sea_pin``."""

from __future__ import annotations

import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest
from matplotlib.figure import Figure

from sea_pin.errors import ConfigurationError, DimensionError
from sea_pin.studies.experiment import Experiment, run_experiment
from sea_pin.views import plotting


@pytest.fixture(scope="module")
def hw_result():
    return run_experiment(Experiment(robot="paper-hw", duration=1.0))


def main_axes(fig: Figure) -> list:
    """Axes that are not colour bars."""
    return [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]


def series(ax, n: int) -> list:
    """Lines of an axes that are time series of n samples (not the window markers)."""
    return [ln for ln in ax.get_lines() if len(ln.get_ydata()) == n]


def test_simulation_panels_show_links_motors_xi_and_lambda1(hw_result):
    fig = plotting.simulation_panels(hw_result)
    assert isinstance(fig, Figure)
    ax_q, ax_v, ax_xi, ax_lam = main_axes(fig)
    T = len(hw_result.t)
    assert [ax.get_ylabel() for ax in (ax_q, ax_v)] == ["position [rad]", "velocity [rad/s]"]
    assert "xi" in ax_xi.get_ylabel() and "lambda_1" in ax_lam.get_ylabel()
    assert ax_lam.get_xlabel() == "time [s]"
    # two joints x (link, motor) on the position and velocity axes
    assert len(series(ax_q, T)) == 4 and len(series(ax_v, T)) == 4
    np.testing.assert_array_equal(series(ax_q, T)[0].get_ydata(), hw_result.q[:, 0])
    np.testing.assert_array_equal(series(ax_q, T)[1].get_ydata(), hw_result.theta[:, 0])
    np.testing.assert_array_equal(series(ax_v, T)[3].get_ydata(), hw_result.dtheta[:, 1])
    np.testing.assert_array_equal(series(ax_xi, T)[0].get_ydata(), hw_result.desired.xi[:, 0])
    np.testing.assert_array_equal(series(ax_lam, T)[0].get_ydata(), hw_result.lambda1)
    # lambda0 is drawn as a horizontal reference line
    lam0 = ax_lam.get_lines()[1].get_ydata()
    np.testing.assert_allclose(lam0, hw_result.summary["lambda0"])
    # the evaluation window is marked on every axes
    window = [ln.get_xdata()[0] for ln in ax_q.get_lines() if len(ln.get_ydata()) == 2]
    np.testing.assert_allclose(window, hw_result.summary["window"])
    assert f"{hw_result.summary['alpha']:.3f}" in fig.get_suptitle()


def test_hardware_panels_show_desired_vs_simulated_and_errors(hw_result):
    fig = plotting.hardware_panels(hw_result)
    ax_q, ax_th, ax_eq, ax_eth = main_axes(fig)
    T = len(hw_result.t)
    assert ax_eq.get_ylabel() == "link error [rad]"
    assert ax_eth.get_ylabel() == "motor error [rad]"
    d = hw_result.desired
    np.testing.assert_array_equal(series(ax_q, T)[0].get_ydata(), d.q_d[:, 0])
    np.testing.assert_array_equal(series(ax_q, T)[1].get_ydata(), hw_result.q[:, 0])
    np.testing.assert_array_equal(series(ax_th, T)[2].get_ydata(), d.theta_d[:, 1])
    err = series(ax_eq, T)[1].get_ydata()
    np.testing.assert_allclose(err, hw_result.q[:, 1] - d.q_d[:, 1])
    assert np.max(np.abs(np.concatenate([ln.get_ydata() for ln in series(ax_eq, T)]))) == (
        pytest.approx(hw_result.summary["max_link_tracking_error"]))


def test_panels_need_a_controlled_run():
    passive = run_experiment(Experiment(robot="paper-hw", passive=True, duration=0.05,
                                        initial_q=(0.1, 0.0)))
    with pytest.raises(ConfigurationError, match="passive"):
        plotting.simulation_panels(passive)
    with pytest.raises(ConfigurationError, match="passive"):
        plotting.hardware_panels(passive)


def test_run_panels_of_a_law_without_desired_motion_mark_only_near_limits():
    import sea_pin

    res = sea_pin.simulate(sea_pin.load_robot("paper-hw"), sea_pin.SetpointPD([0.1, -0.05]), 0.3)
    fig = plotting.run_panels(res)
    ax_q, _, ax_d, ax_tau = main_axes(fig)
    T = len(res.t)
    assert len(series(ax_q, T)) == 4  # (link, motor) x 2 joints, no q_d
    np.testing.assert_array_equal(series(ax_tau, T)[0].get_ydata(), res.tau_m[:, 0])

    def marks(ax):
        ys = [ln.get_ydata() for ln in ax.get_lines()]
        return sorted({float(y[0]) for y in ys if len(y) == 2 and y[0] == y[1]})

    # the step saturates the 20 Nm motors (marked), the springs stay below a quarter of their
    # 0.35 rad limit (not marked)
    assert np.max(np.abs(res.tau_m)) > 20.0 and np.max(np.abs(res.theta - res.q)) < plotting.NEAR_LIMIT * 0.35
    assert marks(ax_tau) == [-20.0, 20.0] and marks(ax_d) == []
    assert "setpoint-pd law: limit" in fig.get_suptitle() and "n/a" in fig.get_suptitle()  # no beta


def test_heat_map_orientation_and_argmax_mark():
    k1 = np.array([100.0, 200.0, 300.0])
    k2 = np.array([100.0, 500.0])
    z = np.arange(6.0).reshape(3, 2)
    z[0, 1] = np.nan
    fig = plotting.heat_map(k1, k2, z, label="alpha", mark=(300.0, 500.0))
    (ax,) = main_axes(fig)
    assert len(fig.axes) == 2  # the map and its colour bar
    assert ax.get_xlabel().startswith("$k_2$") and ax.get_ylabel().startswith("$k_1$")
    mesh = ax.collections[0]
    data = mesh.get_array()
    assert data.shape == (3, 2) and bool(data.mask[0, 1])
    np.testing.assert_array_equal(data[2], [4.0, 5.0])
    (mark,) = ax.get_lines()
    assert (mark.get_xdata()[0], mark.get_ydata()[0]) == (500.0, 300.0)
    with pytest.raises(DimensionError, match=r"\(3, 2\)"):
        plotting.heat_map(k1, k2, z.T, label="alpha")


def test_sweep_maps_two_maps_with_argmax():
    k = np.array([100.0, 450.0, 800.0])
    alpha = np.array([[1.4, 1.2, 1.1], [2.6, 1.7, 1.5], [2.1, 2.0, 1.6]])
    sweep = SimpleNamespace(k1=k, k2=k, alpha=alpha, beta=1.0 / alpha,
                            argmax=lambda: {"k1": 450.0, "k2": 100.0, "i": 1, "j": 0})
    fig = plotting.sweep_maps(sweep)
    a, b = main_axes(fig)
    assert len(fig.axes) == 4
    assert "alpha" in a.get_title() and "beta" in b.get_title()
    for ax in (a, b):
        (mark,) = ax.get_lines()
        assert (mark.get_xdata()[0], mark.get_ydata()[0]) == (100.0, 450.0)
    np.testing.assert_allclose(b.collections[0].get_array(), 1.0 / alpha)


def test_alpha_vs_variation_plots_percent_and_marks():
    var = [0.6, 0.05, 2.1]
    alpha = [1.5, 2.6, 0.8]
    fig = plotting.alpha_vs_variation(var, alpha, amplitudes=[1.0, 0.5, 1.5], crossing=1.2)
    (ax,) = main_axes(fig)
    series = ax.get_lines()[0]
    np.testing.assert_allclose(series.get_xdata(), [5.0, 60.0, 210.0])
    np.testing.assert_allclose(series.get_ydata(), [2.6, 1.5, 0.8])
    verticals = sorted(ln.get_xdata()[0] for ln in ax.get_lines()[1:]
                       if len(set(ln.get_xdata())) == 1 and ln.get_xdata()[0] > 1)
    np.testing.assert_allclose(verticals, [58.3, 120.0])
    assert len(ax.texts) == 3
    with pytest.raises(DimensionError):
        plotting.alpha_vs_variation([0.1, 0.2], [1.0])


def test_save_figure_writes_png_at_the_given_dpi(tmp_path):
    fig = plotting.alpha_vs_variation([0.1, 0.5], [2.0, 1.1], paper_limit=None)
    path = plotting.save_figure(fig, tmp_path / "a.png", dpi=50)
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    width = int.from_bytes(data[16:20], "big")
    height = int.from_bytes(data[20:24], "big")
    assert (width, height) == (300, 210)  # 6.0 x 4.2 in at 50 dpi


def test_import_sea_pin_does_not_load_matplotlib():
    code = ("import sys, sea_pin, sea_pin.studies.reproduce, sea_pin.studies.sweep; "
            "sys.exit(1 if 'matplotlib' in sys.modules else 0)")
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0
