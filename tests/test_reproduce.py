"""sea-pin reproduce: the report's table, determinism, and the Fig. 6 / Fig. 7 checks.

One quick reproduction (3 x 3 grid, short amplitude series) is shared by the module; the
determinism check runs a second one and is marked slow.
"""

from __future__ import annotations

import json
import math
import os
import re
import stat
from pathlib import Path

import numpy as np
import pytest

from fixtures import TABLE1, planar_two_link_mass_matrix
from sea_pin.cli import main
from sea_pin.errors import ParameterError
from sea_pin.studies import reproduce as rp
from sea_pin.views import report

#: Values in report.md are printed with 4 significant decimals; compare at that precision.
PRINT_RTOL = 1e-3


@pytest.fixture(scope="module")
def quick(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("reproduce_quick")
    numbers = report.reproduce(out, grid=3, quick=True)
    return out, numbers


def table(report: str) -> dict[str, tuple[str, str]]:
    """Rows of the 'Paper vs sea_pin' table: quantity -> (paper, sea_pin)."""
    rows = {}
    for line in report.splitlines():
        if line.startswith("| ") and not line.startswith("| quantity") and line.count(" | ") >= 3:
            # a cell's '|' is escaped as '\|' (as in max |q1 - q2|); the separators are ' | '
            parts = [p.replace("\\|", "|") for p in line.strip("| ").rsplit(" | ", 3)]
            rows[parts[0]] = (parts[1], parts[2])
    return rows


def floats(text: str) -> list[float]:
    return [float(x) for x in re.findall(r"-?\d+(?:\.\d+)?(?:e[-+]?\d+)?", text)]


def row(rows: dict[str, tuple[str, str]], start: str) -> tuple[str, str]:
    hits = [v for k, v in rows.items() if k.startswith(start)]
    assert len(hits) == 1, f"expected one table row starting with {start!r}, got {len(hits)}"
    return hits[0]


# --------------------------------------------------------------------- report table
def test_report_table_rows_hold_paper_and_our_numbers(quick):
    out, _ = quick
    data = json.loads((out / "reproduce.json").read_text())
    rows = table((out / "report.md").read_text())
    f6, f7, sw = data["fig6"], data["fig7"], data["sweep"]

    paper, ours = row(rows, "alpha at the Fig. 6 operating point")
    assert floats(paper) == [1.50]
    assert floats(ours)[0] == pytest.approx(f6["alpha"], rel=PRINT_RTOL)
    paper, ours = row(rows, "beta at the Fig. 6 operating point")
    assert floats(paper) == [0.47]
    assert floats(ours)[0] == pytest.approx(f6["beta"], rel=PRINT_RTOL)
    paper, ours = row(rows, "eigenvalue variation at the Fig. 6")
    assert floats(paper) == [58.3]
    assert floats(ours)[0] == pytest.approx(100 * f6["eigenvalue_variation"], abs=0.051)
    paper, ours = row(rows, "optimal stiffness, hardware")
    assert floats(paper) == [7.0, 2.4]
    assert floats(ours) == pytest.approx(f7["stiffness"])
    _, ours = row(rows, "optimal stiffness, simulation")
    assert floats(ours) == pytest.approx([sw["argmax"]["k1"], sw["argmax"]["k2"]])
    _, ours = row(rows, "alpha at 58.3 %")
    assert floats(ours)[0] == pytest.approx(f6["amplitude_series"]["alpha_at_paper_variation"],
                                            rel=PRINT_RTOL)
    _, ours = row(rows, "eigenvalue variation where alpha crosses 1")
    assert floats(ours)[0] == pytest.approx(100 * f6["amplitude_series"]["crossing_variation"],
                                            abs=0.051)
    _, ours = row(rows, "Spearman")
    assert floats(ours)[0] == pytest.approx(sw["spearman_alpha_beta"], abs=1e-4)
    _, ours = row(rows, "max |q1 - q2|, Fig. 6")
    assert floats(ours) == pytest.approx([f6["max_link_difference"]], rel=PRINT_RTOL)
    _, ours = row(rows, "max link tracking error, Fig. 6")
    assert floats(ours) == pytest.approx([f6["max_link_tracking_error"]], rel=PRINT_RTOL)
    _, ours = row(rows, "max link tracking error, Fig. 7")
    assert floats(ours)[0] == pytest.approx(f7["max_link_tracking_error"], rel=PRINT_RTOL)
    _, ours = row(rows, "motor/link amplitude ratio, Fig. 7")
    assert floats(ours)[-2:] == pytest.approx(f7["amplitude_ratio"], rel=PRINT_RTOL)
    _, ours = row(rows, "phase of theta_i relative to q_i")
    assert floats(ours)[-2:] == pytest.approx(f7["phase_motor_vs_link_deg"], rel=PRINT_RTOL)


def test_reproduce_json_is_what_reproduce_returns(quick):
    out, numbers = quick
    assert json.loads((out / "reproduce.json").read_text()) == json.loads(json.dumps(numbers))
    for name in ("fig4_5_sweep.png", "fig6_simulation.png", "fig6_amplitude_series.png",
                 "fig7_hardware.png", "sweep/sweep.npz"):
        assert (out / name).stat().st_size > 1000, name
    saved = json.loads((out / "sweep" / "summary.json").read_text())
    assert saved["argmax"] == numbers["sweep"]["argmax"]


def test_outputs_have_the_permissions_of_open(quick):
    """report.md and reproduce.json were 0600 (written through mkstemp) before sea_pin._io."""
    out, _ = quick
    umask = os.umask(0)
    os.umask(umask)
    for name in ("report.md", "reproduce.json", "fig7_hardware.png", "fig7_animation.html"):
        assert stat.S_IMODE((out / name).stat().st_mode) == 0o666 & ~umask, name


def test_sweep_outputs_have_the_permissions_of_open(quick):
    out, _ = quick
    umask = os.umask(0)
    os.umask(umask)
    for name in ("sweep/summary.json", "sweep/sweep.npz"):
        assert stat.S_IMODE((out / name).stat().st_mode) == 0o666 & ~umask, name


def test_fig7_animation_is_part_of_the_run(quick):
    out, numbers = quick
    assert numbers["problems"] == []
    assert numbers["fig7"]["animation_error"] is None
    page = out / numbers["fig7"]["animation"]
    assert page.stat().st_size > 10_000
    assert "<html" in page.read_text()[:2000].lower()


# -------------------------------------------------------------------------- sweep
def test_sweep_argmax_and_reciprocity(quick):
    _, numbers = quick
    sw = numbers["sweep"]
    alpha = np.array(sw["alpha"])
    beta = np.array(sw["beta"])
    assert alpha.shape == (3, 3)
    i, j = sw["argmax"]["i"], sw["argmax"]["j"]
    assert alpha[i, j] == np.nanmax(alpha)
    assert sw["argmax"]["alpha"] > 1.0
    assert (sw["argmax"]["k1"], sw["argmax"]["k2"]) == (sw["k1"][i], sw["k2"][j])
    # alpha and beta are reciprocal (paper §4.3): clearly negative rank correlation
    assert sw["spearman_alpha_beta"] < -0.5
    assert beta[i, j] == pytest.approx(np.nanmin(beta), abs=0.1)
    on_edge = i in (0, 2) or j in (0, 2)
    assert sw["argmax_on_edge"] is on_edge
    assert ("grid boundary" in sw["edge_note"]) is on_edge


# -------------------------------------------------------------------------- Fig. 6
def test_fig6_links_coincide_and_alpha_above_one(quick):
    _, numbers = quick
    f6 = numbers["fig6"]
    assert f6["stiffness"] == [numbers["sweep"]["argmax"]["k1"], numbers["sweep"]["argmax"]["k2"]]
    assert f6["max_desired_link_difference"] == 0.0
    # PD sampled at 1 kHz, continuous feed-forward: the links coincide at the default rate
    assert (f6["rate_hz"], f6["feedforward"]) == (1000.0, "continuous")
    assert 0.0 < f6["max_link_difference"] <= rp.COINCIDENCE_TOL
    assert f6["links_coincide"] is True
    assert f6["max_link_tracking_error"] <= rp.COINCIDENCE_TOL
    # a held feed-forward breaks the coincidence; the plain hold is worse than the mean
    holds = f6["holds"]
    assert list(holds) == list(rp.HOLDS)
    assert (100 * f6["max_link_difference"] < holds["average"]["max_link_difference"]
            < holds["sample"]["max_link_difference"])
    for h in holds.values():
        assert h["alpha"] == pytest.approx(f6["alpha"], rel=3e-3)  # alpha hardly depends on it
    assert f6["alpha"] > 1.0
    assert f6["max_velocity_ratio"] > 1.0  # link velocities larger than motor velocities


def test_amplitude_series_crosses_one(quick):
    _, numbers = quick
    ser = numbers["fig6"]["amplitude_series"]
    runs = ser["runs"]
    assert [r["amplitude"] for r in runs] == list(rp.QUICK_AMPLITUDES)
    alphas = [r["alpha"] for r in runs]
    variations = [r["eigenvalue_variation"] for r in runs]
    assert alphas[0] > 1.0 > alphas[-1]
    assert np.all(np.diff(variations) > 0)
    # the crossing lies between the variations of the runs that bracket alpha = 1
    k = next(i for i in range(len(runs) - 1) if alphas[i] >= 1.0 > alphas[i + 1])
    assert variations[k] < ser["crossing_variation"] < variations[k + 1]
    assert runs[k]["amplitude"] < ser["crossing_amplitude"] < runs[k + 1]["amplitude"]
    assert runs[0]["alpha"] == numbers["fig6"]["alpha"]  # the 0.5 rad run is the Fig. 6 run


def test_sustain_amplitude_is_the_target(quick):
    """The trigger predicts the post-ramp amplitude: the sustain phase runs at the target."""
    _, numbers = quick
    f6, f7 = numbers["fig6"], numbers["fig7"]
    ser = f6["amplitude_series"]
    excess = [r["sustain_amplitude"] / r["amplitude"] - 1.0 for r in ser["runs"]]
    # the trigger fires once the prediction reaches the target, checked once per sample
    assert min(excess) >= -1e-9
    assert max(excess) == pytest.approx(ser["max_sustain_excess"], abs=1e-15)
    assert max(excess) < 2.0 * (f6["step_growth"] - 1.0)
    assert f6["sustain_amplitude"] == ser["runs"][0]["sustain_amplitude"]
    # the sine fit of the simulated links over the sustain window sees the same amplitude
    np.testing.assert_allclose(f7["link_amplitude"], f7["sustain_amplitude"], rtol=1e-4)
    assert 0.0 <= f7["sustain_amplitude"] / f7["amplitude"] - 1.0 < 2.0 * (f7["step_growth"] - 1)


# -------------------------------------------------------------------------- Fig. 7
def test_fig7_tracking_amplitude_ratio_and_phase(quick):
    _, numbers = quick
    f7 = numbers["fig7"]
    assert f7["stiffness"] == [7.0, 2.4]
    assert f7["kp"] == [1000.0, 1000.0]
    assert f7["kd_is_critical"] is True
    assert 0.0 < f7["max_link_tracking_error"] < 1e-3
    assert f7["max_link_tracking_error"] < 1e-3 * max(f7["link_amplitude"])
    ratio = np.array(f7["amplitude_ratio"])
    phase = np.array(f7["phase_motor_vs_link_deg"])
    assert np.all(np.abs(ratio - 1.0) > 0.1)
    assert np.all(np.abs(phase) > 1.0)
    # the PD tracks theta_d: simulated and desired motor/link relations agree
    np.testing.assert_allclose(ratio, f7["desired_amplitude_ratio"], rtol=1e-3)
    np.testing.assert_allclose(phase, f7["desired_phase_motor_vs_link_deg"], atol=0.1)
    # both links oscillate with the amplitude the generator sustains
    np.testing.assert_allclose(f7["link_amplitude"], f7["sustain_amplitude"], rtol=1e-3)


def test_fig7_ratio_and_phase_follow_the_linear_filter(quick):
    """theta_i / q_i = 1 - lambda0 (M e)_i / (k_i + j omega0 d_i) from the filter (17)."""
    _, numbers = quick
    f7 = numbers["fig7"]
    t1 = TABLE1["paper-hw"]
    M = planar_two_link_mass_matrix(np.zeros(2), t1["m"], t1["c"], t1["J"], t1["l1"])
    lam = f7["lambda0"]
    k = np.array(f7["stiffness"])
    d = np.array([0.01, 0.01])
    h = 1.0 - lam * (M @ np.ones(2)) / (k + 1j * math.sqrt(lam) * d)
    # small differences come from M(q) varying over the 0.24 rad swing and from c(q, dq)
    np.testing.assert_allclose(f7["amplitude_ratio"], np.abs(h), rtol=0.03)
    np.testing.assert_allclose(f7["phase_motor_vs_link_deg"], np.degrees(np.angle(h)), atol=3.0)


# ---------------------------------------------------------------------- determinism
@pytest.mark.slow
def test_second_run_gives_identical_numbers(quick, tmp_path):
    out, numbers = quick
    again = report.reproduce(tmp_path, grid=3, quick=True)
    assert json.loads(json.dumps(again)) == json.loads(json.dumps(numbers))

    def stable(path: Path) -> list[str]:
        return [ln for ln in path.read_text().splitlines() if not ln.startswith("Runtime:")]

    assert stable(tmp_path / "report.md") == stable(out / "report.md")


# ---------------------------------------------------------------------- helpers
def test_fit_oscillation_recovers_amplitude_and_phase():
    t = np.arange(0.0, 2.0, 1e-3)
    w = 7.3
    x = np.column_stack((0.1 + 0.4 * np.cos(w * t + 0.7), -0.2 * np.cos(w * t - 2.5)))
    fit = rp.fit_oscillation(t, x, w)
    np.testing.assert_allclose(fit.amplitude, [0.4, 0.2], rtol=1e-9)
    np.testing.assert_allclose(fit.phase, [0.7, rp.wrap_angle(-2.5 + np.pi)], atol=1e-9)
    np.testing.assert_allclose(fit.offset, [0.1, 0.0], atol=1e-9)
    with pytest.raises(ParameterError, match="omega"):
        rp.fit_oscillation(t, x, 0.0)


def test_wrap_angle_range():
    np.testing.assert_allclose(rp.wrap_angle([3 * np.pi, -np.pi, 0.5, -4.0]),
                               [np.pi, np.pi, 0.5, -4.0 + 2 * np.pi])


def test_crossing_interpolation():
    variation = [0.9, 0.1, 0.5, np.nan]
    alpha = [0.8, 2.0, 1.2, 5.0]
    # sorted: (0.1, 2.0), (0.5, 1.2), (0.9, 0.8): crosses 1 half way between 0.5 and 0.9
    assert rp.alpha_crossing(variation, alpha) == pytest.approx(0.7)
    assert rp.alpha_crossing([0.1, 0.2], [2.0, 1.5]) is None
    assert rp.interpolate_at(variation, alpha, 0.3) == pytest.approx(1.6)
    assert rp.interpolate_at(variation, alpha, 1.5) is None


def test_run_length_covers_the_excitation(quick):
    _, numbers = quick
    f7 = numbers["fig7"]
    excite_end = f7["phases"][0][2]
    sustain_end = f7["phases"][1][2]
    predicted = math.log(f7["amplitude"] * math.sqrt(f7["lambda0"]) / 1e-3) / (
        abs(rp.XI_EXCITE) * math.sqrt(f7["lambda0"]))
    assert predicted == pytest.approx(excite_end, rel=0.1)
    assert f7["duration"] == rp.run_length(f7["lambda0"], f7["amplitude"])
    assert f7["duration"] > sustain_end + 2 * 2 * math.pi / math.sqrt(f7["lambda0"])


def test_grid_and_cli_errors(capsys):
    np.testing.assert_allclose(rp.stiffness_grid(8), np.arange(100.0, 801.0, 100.0))
    with pytest.raises(ParameterError, match="grid"):
        rp.stiffness_grid(1)
    assert main(["reproduce", "--out", "unused", "--grid", "1"]) == 2
    assert "--grid 1" in capsys.readouterr().err


@pytest.mark.slow
def test_full_reproduction_numbers_unchanged_by_the_engine(tmp_path):
    # every number of `sea-pin reproduce` (grid 8, the whole amplitude series) as before the
    # one-engine refactor: 1e-12 relative, tracking errors and link differences 1e-6
    before = json.loads((Path(__file__).parent / "data" / "before_engine.json").read_text())["reproduce"]
    now = report.reproduce(tmp_path)
    compared = []

    def walk(old, new, path):
        if isinstance(old, dict):
            for key, value in old.items():
                if key == "engine":  # the sweep engine's name: there is one engine now
                    continue
                walk(value, new[key], f"{path}/{key}")
        elif isinstance(old, list):
            assert len(old) == len(new), path
            for i, (a, b) in enumerate(zip(old, new, strict=True)):
                walk(a, b, f"{path}[{i}]")
        elif isinstance(old, float):
            loose = "tracking_error" in path or "link_difference" in path
            assert new == pytest.approx(old, rel=1e-6 if loose else 1e-12, abs=0), path
            compared.append(path)
        else:
            assert new == old, path

    walk(before, json.loads(json.dumps(now)), "")
    assert len(compared) > 300
    assert now["sweep"]["status_counts"]["incomplete"] == 0
