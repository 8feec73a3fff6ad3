"""Notebook-friendly results: ``plot()``, ``to_dataframe()`` and short reprs of RunResult and
SweepResult, and a notebook kernel whose inline backend survives ``SweepResult.plot()``."""

from __future__ import annotations

import sys

import matplotlib
import numpy as np
import pytest
from matplotlib.figure import Figure

import sea_pin
from sea_pin.errors import ConfigurationError, MissingDependencyError

pd = pytest.importorskip("pandas")

#: The bundled paper-hw run (excite -> sustain -> stop) of these tests [s].
DURATION = 1.0
#: A repr is "short": one line of at most this many characters.
SHORT_REPR = 200


@pytest.fixture(scope="module")
def run() -> sea_pin.RunResult:
    return sea_pin.run_experiment(sea_pin.Experiment(robot="paper-hw", duration=DURATION))


@pytest.fixture(scope="module")
def sweep() -> sea_pin.SweepResult:
    base = sea_pin.Experiment(robot="paper-hw", duration=DURATION)
    return sea_pin.run_sweep(base, [6.0, 7.0], [2.4], progress=False)


# ------------------------------------------------------------------------------ RunResult
def test_run_repr_is_one_short_line_with_robot_duration_status_alpha_beta(run):
    text = repr(run)
    assert "\n" not in text and len(text) <= SHORT_REPR
    assert text == (f"RunResult(robot='paper-hw', law='paper', duration=1 s, status='ok', "
                    f"alpha={run.alpha:.4g}, beta={run.beta:.4g}, 1001 samples)")
    point = run.without_trajectory()
    assert repr(point) == text.replace(", 1001 samples", "")  # duration from the phases


def test_run_dataframe_holds_the_time_series_by_joint(run):
    df = run.to_dataframe()
    assert df.index.name == "t" and len(df) == len(run.t) == 1001
    np.testing.assert_array_equal(df.index.to_numpy(), run.t)
    for name, series in (("q", run.q), ("dtheta", run.dtheta), ("tau_m", run.tau_m),
                         ("q_d", run.desired.q_d), ("theta_d", run.desired.theta_d)):
        for i in range(2):
            np.testing.assert_array_equal(df[f"{name}_{i + 1}"].to_numpy(), series[:, i])
    np.testing.assert_array_equal(df["lambda1"].to_numpy(), run.lambda1)
    np.testing.assert_array_equal(df["amplitude"].to_numpy(), run.desired.amplitude)
    # the phase column follows the law's phase spans
    (_, _, excite_end), (_, sustain_start, sustain_end), _ = run.phases
    assert df["phase"].iloc[0] == "excite" and df["phase"].iloc[-1] == "stop"
    assert set(df.loc[(df.index > sustain_start) & (df.index < sustain_end), "phase"]) == {"sustain"}
    assert list(df["phase"].unique()) == ["excite", "sustain", "stop"]


def test_run_dataframe_of_a_law_without_desired_motion():
    res = sea_pin.simulate(sea_pin.load_robot("paper-hw"), sea_pin.SetpointPD([0.1, -0.05]), 0.2)
    df = res.to_dataframe()
    assert not any(c.startswith(("q_d", "xi")) for c in df.columns)
    assert set(df["phase"]) == {"run"}
    np.testing.assert_array_equal(df["theta_2"].to_numpy(), res.theta[:, 1])


def test_to_dataframe_without_pandas_is_a_one_line_error(run, sweep, monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)
    for obj, feature in ((run, "RunResult.to_dataframe()"), (sweep, "SweepResult.to_dataframe()")):
        with pytest.raises(MissingDependencyError) as info:
            obj.to_dataframe()
        message = str(info.value)
        assert "\n" not in message
        assert message.startswith(f"{feature} needs the optional module 'pandas'")
        assert message.endswith("install it with: pip install 'sea_pin[pandas]'")


def test_run_plot_returns_figures_of_each_kind(run):
    backend = matplotlib.get_backend()
    fig = run.plot()
    assert isinstance(fig, Figure)
    axes = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
    assert [ax.get_ylabel() for ax in axes] == ["position [rad]", "velocity [rad/s]", "deflection [rad]",
                                                "motor torque [Nm]"]
    T = len(run.t)
    lines = [ln for ln in axes[2].get_lines() if len(ln.get_ydata()) == T]
    np.testing.assert_array_equal(lines[1].get_ydata(), run.theta[:, 1] - run.q[:, 1])
    # the deflection comes within a quarter of its 0.35 rad limit: dotted lines at +-0.35
    ys = [ln.get_ydata() for ln in axes[2].get_lines()]
    marks = sorted({float(y[0]) for y in ys if len(y) == 2 and y[0] == y[1]})
    assert marks == [-0.35, 0.35]
    assert f"{run.alpha:.3f}" in fig.get_suptitle() and "paper-hw" in fig.get_suptitle()
    assert isinstance(run.plot("simulation"), Figure) and isinstance(run.plot("hardware"), Figure)
    assert matplotlib.get_backend() == backend
    with pytest.raises(ConfigurationError, match=r"kind='fig6': expected one of \['overview'"):
        run.plot("fig6")
    with pytest.raises(AttributeError, match="keeps no time series"):
        run.without_trajectory().plot()


# ---------------------------------------------------------------------------- SweepResult
def test_sweep_repr_is_one_short_line(sweep):
    text = repr(sweep)
    best = sweep.argmax()
    assert "\n" not in text and len(text) <= SHORT_REPR
    assert text == ("SweepResult(robot='paper-hw', 2 x 1 points over joints [0, 1], duration=1 s, "
                    f"status ok 2; best alpha={best['alpha']:.4g}, beta={best['beta']:.4g} "
                    f"at k=({best['k1']:.4g}, 2.4))")


def test_sweep_dataframe_has_one_row_per_point(sweep):
    df = sweep.to_dataframe()
    assert len(df) == 2 and list(df[["i", "j"]].itertuples(index=False, name=None)) == [(0, 0), (1, 0)]
    np.testing.assert_array_equal(df["k1"], [6.0, 7.0])
    np.testing.assert_array_equal(df["k2"], [2.4, 2.4])
    assert list(df["status"]) == ["ok", "ok"] and list(df["reason"]) == ["", ""]
    np.testing.assert_array_equal(df["alpha"], sweep.alpha.ravel())
    np.testing.assert_array_equal(df["beta"], sweep.beta.ravel())
    np.testing.assert_array_equal(df["lambda0"], [p.lambda0 for p in sweep.points])


def test_sweep_plot_returns_a_figure_even_without_a_valid_point(sweep):
    fig = sweep.plot()
    assert isinstance(fig, Figure) and len(fig.axes) == 4  # two maps, two colour bars
    short = sea_pin.run_sweep(sea_pin.Experiment(robot="paper-hw", duration=0.05), [7.0], [2.4],
                              progress=False)
    assert short.status.tolist() == [["incomplete"]]
    fig = short.plot()
    assert all(not ax.get_lines() for ax in fig.axes)  # no argmax to mark
    assert "best" not in repr(short)


# ---------------------------------------------------------------- a notebook kernel (inline)
@pytest.mark.notebook
def test_inline_backend_survives_sweep_plot_in_a_notebook_kernel(tmp_path):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    cells = [
        "%matplotlib inline\nimport matplotlib\nbefore = matplotlib.get_backend()\nprint(before)",
        "import sea_pin\n"
        "sweep = sea_pin.run_sweep(sea_pin.Experiment(robot='paper-hw', duration=1.0), [6.0, 7.0], [2.4],\n"
        "                          progress=False)\n"
        "fig = sweep.plot()\nfig",
        "run = sea_pin.run_experiment(sea_pin.Experiment(robot='paper-hw', duration=0.5))\nrun.plot()",
        "after = matplotlib.get_backend()\n"
        "assert type(fig).__name__ == 'Figure' and after == before, (before, after)\nprint(after)",
    ]
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(c) for c in cells])
    client = nbclient.NotebookClient(nb, timeout=120, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path)}})
    client.execute()
    printed = [o["text"].strip() for c in nb.cells for o in c.outputs if o.get("name") == "stdout"]
    assert printed[0] == printed[-1] and "inline" in printed[0], printed
    # both figures were shown inline, as PNG
    for cell in (nb.cells[1], nb.cells[2]):
        assert any("image/png" in o.get("data", {}) for o in cell.outputs), cell.outputs
