"""Model error (plant_error) and ``sea-pin compare``: laws side by side, nominal and perturbed."""

import json
import tomllib

import numpy as np
import pytest

from sea_pin import Experiment, load_robot, run_experiment
from sea_pin.cli import main
from sea_pin.errors import ConfigurationError, DimensionError
from sea_pin.studies.compare import compare_laws
from sea_pin.studies.plant_error import Distribution, PlantError, perturbed_robot
from sea_pin.views.compare import write_comparison


# --------------------------------------------------------------------------- plant error
def test_plant_error_from_the_command_line_and_a_toml_table():
    pe = PlantError.parse("stiffness=+10%,mass=-5%")
    assert pe.errors == {"stiffness": 0.1, "mass": -0.05} and (pe.draws, pe.seed) == (1, 0)
    assert str(pe) == "stiffness=+10%,mass=-5%"
    pe = PlantError.parse("damping=uniform(-20%, 20%),inertia=normal(0,3%)", draws=4, seed=7)
    assert pe.errors == {"damping": Distribution("uniform", -0.2, 0.2),
                         "inertia": Distribution("normal", 0.0, 0.03)}
    table = tomllib.loads('stiffness = [0.1, -0.1]\nmotor_inertia = "uniform(-10%, 10%)"\n'
                          'draws = 3\nseed = 2\n')
    pe = PlantError.from_mapping(table)
    assert pe.errors["stiffness"] == (0.1, -0.1) and pe.draws == 3
    assert PlantError.from_mapping(pe.to_dict()) == pe
    exp = Experiment.from_mapping({"robot": "paper-hw", "plant_error": table})
    assert exp.plant_error == pe
    assert Experiment.from_mapping(exp.to_dict()).plant_error == pe


@pytest.mark.parametrize(("text", "match"), [
    ("stifness=10%", r"unknown parameter\(s\) 'stifness' \(did you mean 'stiffness'\?\)"),
    ("stiffness", r"expected NAME=VALUE"),
    ("stiffness=ten", r"stiffness='ten' is not a relative error"),
    ("mass=-100%", r"must be above -100%"),
    ("damping=uniform(0.2, -0.2)", r"uniform\(low, high\) needs -100% < low < high"),
    ("damping=gauss(0, 1)", r"expected uniform\(low, high\) or normal\(mean, std\)"),
    ("stiffness=1%,stiffness=2%", r"gives 'stiffness' twice"),
])
def test_bad_plant_errors_are_named(text, match):
    with pytest.raises(ConfigurationError, match=match):
        PlantError.parse(text)


def test_fixed_errors_need_one_draw_and_lists_one_value_per_joint():
    with pytest.raises(ConfigurationError, match="all draws would be the same plant"):
        PlantError.parse("stiffness=10%", draws=3)
    with pytest.raises(DimensionError, match="expected 2 \\(one per joint\\)"):
        PlantError({"stiffness": [0.1, 0.2, 0.3]}).robots(load_robot("paper-hw"))
    with pytest.raises(ConfigurationError, match="a single run drives one plant"):
        exp = Experiment(robot="paper-hw", plant_error=PlantError.parse("mass=uniform(-5%,5%)", draws=2))
        exp.plant_robot(load_robot("paper-hw"))


def test_perturbed_plants():
    ur5 = load_robot("ur5")
    q = ur5.q_star + 0.2
    heavy = perturbed_robot(ur5, {"mass": np.full(6, 1.05)})
    # a denser link of the same shape: M(q) and g(q) scale with the mass
    np.testing.assert_allclose(heavy.mass_matrix(q), 1.05 * ur5.mass_matrix(q), rtol=1e-12)
    np.testing.assert_allclose(heavy.gravity(q), 1.05 * ur5.gravity(q), rtol=1e-12, atol=1e-12)
    assert heavy.model is not ur5.model and ur5.model.inertias[2].mass != heavy.model.inertias[2].mass
    # the rotational inertia alone: gravity unchanged, M(q) changes
    spinny = perturbed_robot(ur5, {"inertia": np.full(6, 1.2)})
    np.testing.assert_allclose(spinny.gravity(q), ur5.gravity(q), rtol=1e-12, atol=1e-12)
    assert not np.allclose(spinny.mass_matrix(q), ur5.mass_matrix(q))
    # SEA parameters: the same Pinocchio model (batches share it)
    soft = perturbed_robot(ur5, {"stiffness": np.full(6, 0.9), "damping": np.full(6, 1.1)})
    assert soft.model is ur5.model
    np.testing.assert_allclose(soft.params.stiffness, 0.9 * ur5.params.stiffness)
    np.testing.assert_allclose(soft.params.damping, 1.1 * ur5.params.damping)
    # draws: the same seed gives the same plants, another seed others
    pe = PlantError.parse("stiffness=uniform(-10%,10%),motor_inertia=normal(0,5%)", draws=3, seed=1)
    a, b = pe.robots(ur5), pe.robots(ur5)
    assert [r.params.stiffness.tolist() for r in a] == [r.params.stiffness.tolist() for r in b]
    other = PlantError.parse("stiffness=uniform(-10%,10%),motor_inertia=normal(0,5%)", draws=3, seed=2)
    assert other.robots(ur5)[0].params.stiffness.tolist() != a[0].params.stiffness.tolist()
    errors = pe.draw_errors(6)
    assert np.all(np.abs(errors[0]["stiffness"]) <= 0.1)
    expected = ur5.params.stiffness * (1 + np.array(errors[1]["stiffness"]))
    np.testing.assert_allclose(a[1].params.stiffness, expected)


def test_a_single_run_drives_the_perturbed_plant_with_the_nominal_law():
    exp = Experiment(robot="paper-hw", duration=1.5, plant_error=PlantError.parse("stiffness=+10%"))
    res = run_experiment(exp)
    np.testing.assert_allclose(res.stiffness, [7.7, 2.64])
    assert res.summary["parameters"]["experiment"]["plant_error"] == {"stiffness": 0.1, "draws": 1, "seed": 0}
    nominal = run_experiment(exp.replace(plant_error=None))
    assert nominal.lambda0 == res.lambda0  # the law's lambda0 is the nominal model's
    # the paper's law needs the exact model: its links miss the desired motion by 1e-1 rad
    assert nominal.summary["max_link_tracking_error"] < 1e-5 < 1e-2 < res.summary["max_link_tracking_error"]


# --------------------------------------------------------------------------- compare
@pytest.fixture(scope="module")
def pm10():
    """paper, threshold and nnm on paper-hw with +10 % and with -10 % stiffness error."""
    return {sign: compare_laws("paper-hw", ("paper", "threshold", "nnm"), duration=3.5,
                               plant_error=PlantError.parse(f"stiffness={sign}10%"))
            for sign in ("+", "-")}


def test_compare_nominal_numbers(pm10):
    c = pm10["+"]
    assert c.laws == ("paper", "threshold", "nnm") and c.amplitude == 0.15
    for name in c.laws:
        m = c.runs[name].nominal
        assert m["status"] == "ok" and m["bounded"]
        assert abs(m["amplitude_error"]) < 2e-4 and m["amplitude_change"] < 1e-4
        assert 0 < m["time_to_target"] < m["window"][0] + 1e-9
        assert m["alpha"] > 5 and 0.3 < m["beta_measured"] < 0.4
        e = m["energy"]
        # the springs save work: the rigid robot moving the links alike does ~10x more
        assert e["rigid"]["positive_work_per_cycle"] > 5 * e["elastic"]["positive_work_per_cycle"] > 0
    paper = c.runs["paper"].nominal
    assert paper["beta"] == pytest.approx(paper["beta_measured"], rel=1e-3)  # the links follow q_d
    assert c.runs["threshold"].nominal["beta"] is None
    # the NNM law lands on the orbit of the target amplitude itself (measured -1.3e-7)
    assert abs(c.runs["nnm"].nominal["amplitude_error"]) < 1e-6


@pytest.mark.parametrize("sign", ["+", "-"])
def test_compare_reports_amplitude_error_and_boundedness_under_stiffness_error(pm10, sign):
    # measured: paper +1.2 % at +10 %, -5.9 % at -10 % (the model-based law follows its model, not
    # the plant); threshold below 1e-5 either way (its loop closes on the measured amplitude); nnm
    # -1.9 % at +10 %, -17 % at -10 % (its motion is the model's orbit, the plant's differs)
    c = pm10[sign]
    paper, threshold, nnm = (c.runs[name].draws[0] for name in ("paper", "threshold", "nnm"))
    assert paper["bounded"] and threshold["bounded"] and nnm["bounded"]
    assert paper["status"] == threshold["status"] == nnm["status"] == "ok"
    assert 1e-2 < abs(paper["amplitude_error"]) < 0.1
    assert abs(threshold["amplitude_error"]) < 1e-4
    assert 1e-2 < -nnm["amplitude_error"] < (0.05 if sign == "+" else 0.25)
    d = c.to_dict()
    assert d["plant_error"] == {"stiffness": 0.1 if sign == "+" else -0.1, "draws": 1, "seed": 0}
    assert d["laws"]["paper"]["spread"]["bounded"] == 1
    assert d["laws"]["threshold"]["draws"][0]["amplitude_error"] == threshold["amplitude_error"]


def test_compare_writes_its_folder(pm10, tmp_path):
    out = tmp_path / "cmp"
    out.mkdir()
    written = write_comparison(pm10["+"], out)
    names = ["amplitude.png", "compare.json", "energy.png", "report.md", "runs.jsonl", "spread.png"]
    assert sorted(p.name for p in out.iterdir()) == names == sorted(p.name for p in written)
    data = json.loads((out / "compare.json").read_text())
    assert set(data["laws"]) == {"paper", "threshold", "nnm"} and data["robot"] == "paper-hw"
    nominal = data["laws"]["threshold"]["nominal"]
    assert {"time_to_target", "amplitude_error", "alpha", "beta", "energy", "bounded"} <= set(nominal)
    assert set(nominal["energy"]) == {"elastic", "rigid", "cycles", "net_work", "damping_loss"}
    report = (out / "report.md").read_text()
    assert "| paper | ok |" in report and "| threshold | ok |" in report and "| nnm | ok |" in report
    assert "## Model error: stiffness=+10%" in report
    assert "![spread.png](spread.png)" in report


def test_compare_refuses_what_it_cannot_compare():
    with pytest.raises(ConfigurationError, match=r"\['passive'\] cannot be compared"):
        compare_laws("paper-hw", ("paper", "passive"))
    with pytest.raises(ConfigurationError, match="name a law twice"):
        compare_laws("paper-hw", ("paper", "paper"))
    with pytest.raises(ConfigurationError, match="must be a positive number of radians"):
        compare_laws("paper-hw", ("paper",), amplitude=-0.1)


def test_the_cli(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["compare", "--robot", "paper-hw", "--laws", "paper,threshold", "--duration", "3.2",
                 "--plant-error", "stiffness=uniform(-10%,10%)", "--draws", "2", "--seed", "3",
                 "--out", str(out)])
    assert code == 0
    text = capsys.readouterr().out
    assert "| threshold | ok |" in text and "bounded" in text and "wrote" in text
    data = json.loads((out / "compare.json").read_text())
    assert data["draws"] == 2 and data["plant_error"]["seed"] == 3
    assert len(data["laws"]["paper"]["draws"]) == 2
    # an existing folder is refused before anything runs; bad input is one line with exit code 2
    for argv, message in (
            (["--out", str(out)], "exists and is not empty"),
            (["--laws", "paper,bogus", "--out", str(tmp_path / "x")], "['bogus'] cannot be compared"),
            (["--draws", "3", "--out", str(tmp_path / "y")], "--draws=3 needs --plant-error"),
            (["--plant-error", "stiffness=+10%", "--draws", "3", "--out", str(tmp_path / "z")],
             "all draws would be the same plant")):
        assert main(["compare", *argv]) == 2
        err = capsys.readouterr().err
        assert err.startswith("sea-pin: error:") and message in err and "Traceback" not in err
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()
