"""The ``sea-pin`` command line: the contract docs, notebooks and checks rely on."""

import json
import subprocess
import sys

import numpy as np
import pytest

from sea_pin.cli import main
from sea_pin.studies.experiment import SUMMARY_KEYS as EXPERIMENT_SUMMARY_KEYS

SUMMARY_KEYS = (*EXPERIMENT_SUMMARY_KEYS, "parameters")
CONTROLLED_ARRAYS = (
    "t",
    "q",
    "dq",
    "theta",
    "dtheta",
    "q_d",
    "dq_d",
    "theta_d",
    "dtheta_d",
    "tau_m",
    "xi",
)


def test_simulate_paper_sim_writes_trajectory_and_summary(tmp_path, capsys):
    assert main(["simulate", "--robot", "paper-sim", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "alpha = " in out and "beta = " in out
    summary = json.loads((tmp_path / "summary.json").read_text())
    for key in SUMMARY_KEYS:
        assert key in summary
    assert summary["alpha"] > 1.0
    assert [p[0] for p in summary["phases"]] == ["excite", "sustain", "stop"]
    with np.load(tmp_path / "trajectory.npz") as z:
        for key in CONTROLLED_ARRAYS:
            assert key in z.files
        assert z["q"].shape == (10001, 2)
    params = summary["parameters"]
    assert params["urdf"].endswith("paper_sim.urdf")
    assert params["stiffness"] == [400.0, 400.0]
    assert params["schedule"]["phase"][0]["until_amplitude"] == 0.5


def test_flags_override_and_experiment_file_reproduces(tmp_path, capsys):
    a = tmp_path / "a"
    args = [
        "simulate",
        "--robot",
        "paper-hw",
        "--stiffness",
        "6.5,2.4",
        "--xi",
        "-0.2",
        "--duration",
        "1.5",
        "--out",
        str(a),
    ]
    assert main(args) == 0
    summary = json.loads((a / "summary.json").read_text())
    assert summary["parameters"]["stiffness"] == [6.5, 2.4]
    assert summary["parameters"]["schedule"]["phase"][0]["xi"] == -0.2
    b = tmp_path / "b"
    assert main(["simulate", str(a / "experiment.toml"), "--out", str(b)]) == 0
    with np.load(a / "trajectory.npz") as za, np.load(b / "trajectory.npz") as zb:
        for key in za.files:
            np.testing.assert_array_equal(za[key], zb[key])
    # a flag overrides the file
    c = tmp_path / "c"
    assert main(["simulate", str(a / "experiment.toml"), "--duration", "0.5", "--out", str(c)]) == 0
    with np.load(c / "trajectory.npz") as z:
        assert z["t"][-1] == pytest.approx(0.5)


def test_passive_run_from_deflected_springs(tmp_path):
    assert (
        main(
            [
                "simulate",
                "--robot",
                "paper-hw",
                "--passive",
                "--initial-q",
                "0.1,-0.05",
                "--duration",
                "0.5",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    with np.load(tmp_path / "trajectory.npz") as z:
        np.testing.assert_allclose(z["q"][0], [0.1, -0.05])
        np.testing.assert_allclose(z["theta"][0], [0.0, 0.0])
        assert "q_d" not in z.files
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["energy_final"] < s["energy_initial"]


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["simulate", "--robot", "paper-sim", "--stiffness", "1,2,3"], "expected (2,)"),
        (["simulate", "--robot", "paper-sim", "--stiffness", "100,-4"], "must be positive"),
        (["simulate", "--robot", "paper-sim", "--stiffness", "a,b"], "comma-separated"),
        (["simulate", "--robot", "nope"], "neither a bundled name"),
        (["simulate", "/no/such/experiment.toml"], "does not exist"),
        (["simulate", "--robot", "paper-sim", "--xi", "0.3"], "must be negative"),
        (["simulate", "--robot", "paper-sim", "--initial-q", "0,0"], "add --passive"),
        (["simulate", "--robot", "paper-sim", "--duration", "-2"], "duration"),
        (["modes", "--robot", "paper-sim", "--stiffness", "0,100"], "must be positive"),
    ],
)
def test_bad_input_is_one_line_and_nonzero(argv, fragment, tmp_path, capsys):
    code = main([*argv, "--out", str(tmp_path / "o")] if argv[0] == "simulate" else argv)
    err = capsys.readouterr().err
    assert code != 0
    assert fragment in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_divergence_is_an_error_not_a_result(tmp_path, capsys):
    code = main(
        [
            "simulate",
            "--robot",
            "paper-hw",
            "--kp",
            "1e7,1e7",
            "--duration",
            "1",
            "--out",
            str(tmp_path / "o"),
        ]
    )
    err = capsys.readouterr().err
    assert code == 3 and "diverged at t=" in err
    assert not (tmp_path / "o" / "trajectory.npz").exists()


def test_console_script_error_has_no_traceback():
    proc = subprocess.run(
        [sys.executable, "-m", "sea_pin.cli", "simulate", "--robot", "nope", "--out", "x"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    assert proc.stderr.startswith("sea-pin: error:") and "Traceback" not in proc.stderr


def test_modes_prints_every_eigenvalue(capsys):
    assert main(["modes", "--robot", "paper-hw", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert len(rep["eigenvalues"]) == 2 and rep["lambda0"] == rep["eigenvalues"][0]
    assert rep["f0_hz"] == pytest.approx(np.sqrt(rep["lambda0"]) / (2 * np.pi))
    assert len(rep["mode_shapes"]) == 2
    assert main(["modes", "--robot", "paper-sim", "--stiffness", "100,800"]) == 0
    text = capsys.readouterr().out
    assert "lambda0" in text and "Hz" in text
