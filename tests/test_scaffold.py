"""``sea-pin init-params``: files for robots sea_pin does not bundle run as written."""

import json
import math

import numpy as np
import pytest
import scipy.linalg

from sea_pin import load_robot
from sea_pin.cli import build_parser, main
from sea_pin.dynamics.shaping import shape_robot
from sea_pin.studies import scaffold

FREQUENCY_RTOL = 1e-3  # the proposal is rounded to 4 significant digits
#: Three example-robot-data arms sea_pin does not bundle: a 6-DoF arm without a reference pose
#: (mid-range is stretched out), a double pendulum whose URDF limits are 0/0 (upright at q = 0,
#: so gravity destabilises it), and a Kinova arm with three continuous joints to lock.
ROBOTS = ("ur10", "double_pendulum", "kinova")


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("init-params")
    out = {}
    for name in ROBOTS:
        path = folder / f"{name}.toml"
        assert main(["init-params", name, "--out", str(path)]) == 0
        out[name] = path
    return out


@pytest.fixture(scope="module")
def robots(files):
    return {name: load_robot(path) for name, path in files.items()}


@pytest.mark.parametrize("name", ROBOTS)
def test_init_params_then_modes_simulate_and_view_run_without_editing(name, files, tmp_path, capsys):
    path = files[name]
    text = path.read_text()
    assert main(["modes", "--robot", str(path)]) == 0
    run = tmp_path / "run"
    assert main(["simulate", "--robot", str(path), "--duration", "2", "--out", str(run)]) == 0
    summary = json.loads((run / "summary.json").read_text())
    assert summary["status"] == "ok", summary["limits"]["exceeded"]
    assert math.isfinite(summary["alpha"]) and summary["alpha"] > 1.0
    assert summary["f0_hz"] == pytest.approx(scaffold.DEFAULT_FREQUENCY, rel=FREQUENCY_RTOL)
    # the run reached its sustain phase well inside 2 s
    assert [p[0] for p in summary["phases"]] == ["excite", "sustain"] and summary["phases"][1][1] < 1.5
    page = tmp_path / "view.html"
    assert main(["view", str(run), "--html", str(page)]) == 0
    assert page.stat().st_size > 100_000
    assert path.read_text() == text
    assert "Traceback" not in capsys.readouterr().err


def test_proposals_follow_the_stated_rules(robots):
    for robot in robots.values():
        p, q = robot.params, robot.q_star
        M = robot.mass_matrix(q)
        G = robot.gravity_jacobian(q)
        K_eff = np.diag(p.stiffness) + 0.5 * (G + G.T)
        lam = scipy.linalg.eigh(K_eff, M, eigvals_only=True)
        # first intrinsic mode at the target frequency; K_eff positive definite with margin
        f0 = math.sqrt(lam[0]) / (2 * math.pi)
        assert f0 == pytest.approx(scaffold.DEFAULT_FREQUENCY, rel=FREQUENCY_RTOL)
        ratio = np.linalg.eigvalsh(K_eff / np.sqrt(np.outer(p.stiffness, p.stiffness)))[0]
        assert ratio >= scaffold.MIN_KEFF_RATIO
        # damping ratio, motor inertia share and motor-loop margin, to the rounding of the proposal
        m_ii = np.diag(M)
        zeta = scaffold.DEFAULT_DAMPING_RATIO
        np.testing.assert_allclose(p.damping, 2 * zeta * np.sqrt(p.stiffness * m_ii), rtol=2e-3)
        np.testing.assert_allclose(p.motor_inertia, scaffold.DEFAULT_INERTIA_RATIO * m_ii, rtol=1e-3)
        np.testing.assert_allclose(np.sqrt(p.kp / p.motor_inertia) / np.sqrt(lam[-1]),
                                   scaffold.DEFAULT_LOOP_MARGIN, rtol=2e-3)
        assert p.kd_is_critical and p.gear_ratio.tolist() == [scaffold.GEAR_RATIO] * robot.n
        assert np.all(np.isinf(p.deflection_limit))
        assert shape_robot(robot).f0_hz == pytest.approx(scaffold.DEFAULT_FREQUENCY, rel=FREQUENCY_RTOL)


def test_robot_specific_choices(files, robots):
    ur10 = robots["ur10"]
    # torque limits are the URDF efforts; the rest pose is not the stretched-out zero pose:
    # elbow bent (elbow singularity) and wrist_2 turned (wrist singularity)
    assert ur10.params.torque_limit.tolist() == [330.0, 330.0, 150.0, 54.0, 54.0, 54.0]
    assert ur10.q_star[2] != 0.0 and ur10.q_star[4] != 0.0
    assert "mid-range" in files["ur10"].read_text()
    pendulum = robots["double_pendulum"]
    assert pendulum.joint_range.tolist() == [[-math.inf, math.inf]] * 2
    assert np.all(np.isinf(pendulum.params.torque_limit))  # the URDF's efforts are 0: none given
    assert pendulum.q_star[1] != 0.0  # not the straight (singular) pose
    kinova = robots["kinova"]
    assert kinova.joint_names == ["j2s6s200_joint_2", "j2s6s200_joint_3", "j2s6s200_joint_5"]
    text = files["kinova"].read_text()
    assert "locked_joints = { j2s6s200_joint_1 = " in text and "j2s6s200_joint_6 = " in text
    # the SRDF's arm_up pose, with joint 3 wrapped by 2 pi into its URDF range
    assert kinova.q_star[1] == pytest.approx(-1.5707 + 2 * math.pi, abs=1e-3)
    assert np.all((kinova.q_star >= kinova.joint_range[:, 0]) & (kinova.q_star <= kinova.joint_range[:, 1]))


def test_existing_file_and_unknown_robot_are_one_line_errors(files, tmp_path, capsys):
    assert main(["init-params", "ur10", "--out", str(files["ur10"])]) == 2
    assert "exists already" in capsys.readouterr().err
    assert main(["init-params", "ur11", "--out", str(tmp_path / "x.toml")]) == 2
    err = capsys.readouterr().err
    assert "(did you mean 'ur10'?)" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x.toml").exists()
    assert main(["init-params", "ur10", "--out", str(tmp_path / "x.toml"), "--frequency", "-1"]) == 2
    assert "frequency=-1.0: expected a finite number > 0 Hz" in capsys.readouterr().err


def test_every_option_states_its_default():
    parser = build_parser("init-params")
    sub = next(a for a in parser._actions if a.dest == "command").choices["init-params"]
    for action in sub._actions:
        if action.option_strings and action.dest not in ("help", "out"):
            assert f"(default: {action.default:g})" in action.help, action.dest
