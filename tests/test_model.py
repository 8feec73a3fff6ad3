"""M(q) from the URDFs against the analytic formula, and the model's input checks."""

import numpy as np
import pinocchio as pin
import pytest

from fixtures import TABLE1, planar_two_link_mass_matrix
from sea_pin import load_robot
from sea_pin.dynamics.model import SeaRobot
from sea_pin.dynamics.parameters import SeaParameters
from sea_pin.dynamics.robots import urdf_dir
from sea_pin.errors import (
    DimensionError,
    ParameterError,
    RobotFileError,
    RobotModelError,
    SeaPinError,
)

RTOL = 1e-12


@pytest.mark.parametrize("name", ["paper-sim", "paper-hw"])
def test_mass_matrix_matches_analytic_two_link(name):
    robot = load_robot(name)
    p = TABLE1[name]
    rng = np.random.default_rng(1)
    for q in rng.uniform(-np.pi, np.pi, size=(20, 2)):
        expected = planar_two_link_mass_matrix(q, p["m"], p["c"], p["J"], p["l1"])
        np.testing.assert_allclose(robot.mass_matrix(q), expected, rtol=RTOL, atol=1e-15)


@pytest.mark.parametrize("name", ["paper-sim", "paper-hw"])
def test_parallel_axis_term_counted_once(name):
    # M22 is the inertia of link 2 about its joint axis, J2 of Table 1 — not J2 + m c^2.
    robot = load_robot(name)
    p = TABLE1[name]
    assert robot.mass_matrix(np.zeros(2))[1, 1] == pytest.approx(p["J"][1], rel=RTOL)
    assert robot.mass_matrix(np.zeros(2))[1, 1] != pytest.approx(
        p["J"][1] + p["m"][1] * p["c"][1] ** 2, rel=1e-3
    )


@pytest.mark.parametrize("name", ["paper-sim", "paper-hw"])
def test_planar_robot_has_no_gravity_and_consistent_terms(name):
    robot = load_robot(name)
    assert not robot.has_gravity
    rng = np.random.default_rng(2)
    q, v, a = rng.normal(size=(3, 2))
    np.testing.assert_allclose(
        robot.rnea(q, v, a), robot.mass_matrix(q) @ a + robot.nonlinear_effects(q, v), rtol=1e-12
    )
    C = robot.coriolis_matrix(q, v)
    np.testing.assert_allclose(C @ v, robot.nonlinear_effects(q, v), rtol=1e-12, atol=1e-14)


def _params(n=2, **kw):
    base = dict(
        stiffness=[100.0] * n,
        damping=[1.0] * n,
        motor_inertia=[0.1] * n,
        gear_ratio=[100.0] * n,
        deflection_limit=[1.0] * n,
        torque_limit=[100.0] * n,
        kp=[1000.0] * n,
    )
    base.update(kw)
    return SeaParameters(**base)


def test_kd_defaults_to_critical_damping():
    p = _params(motor_inertia=[0.1, 0.4])
    np.testing.assert_allclose(p.kd, 2 * np.sqrt(np.array([1000.0, 1000.0]) * [0.1, 0.4]))
    p2 = p.replace(kp=[4000.0, 4000.0])
    np.testing.assert_allclose(p2.kd, 2 * np.sqrt(4000.0 * np.array([0.1, 0.4])))


@pytest.mark.parametrize(
    ("field", "value", "fragment"),
    [
        ("stiffness", [100.0, 0.0], "must be positive"),
        ("stiffness", [100.0, -5.0], "must be positive"),
        ("motor_inertia", [0.0, 0.1], "must be positive"),
        ("damping", [-1.0, 1.0], "non-negative"),
    ],
)
def test_non_positive_parameters_rejected(field, value, fragment):
    with pytest.raises(ParameterError, match=fragment) as info:
        _params(**{field: value})
    assert field in str(info.value) and str(value[0]) in str(info.value) or fragment in str(info.value)


def test_wrong_length_parameter_vector():
    robot = load_robot("paper-sim")
    with pytest.raises(DimensionError, match=r"expected \(2,\)"):
        robot.with_stiffness([1.0, 2.0, 3.0])
    with pytest.raises(DimensionError, match="2 revolute joints"):
        SeaRobot(robot.model, _params(n=3))


def test_missing_files():
    with pytest.raises(RobotFileError, match="does not exist"):
        load_robot("/nonexistent/robot.urdf")
    with pytest.raises(RobotFileError, match="does not exist"):
        load_robot("/nonexistent/robot.toml")
    with pytest.raises(RobotFileError, match="neither a bundled name"):
        load_robot("no-such-robot")
    assert issubclass(RobotFileError, FileNotFoundError)


def test_urdf_without_parameter_file(tmp_path):
    src = urdf_dir() / "paper_sim.urdf"
    dst = tmp_path / "arm.urdf"
    dst.write_text(src.read_text())
    with pytest.raises(RobotFileError, match="arm.toml"):
        load_robot(dst)
    robot = load_robot(dst, params=urdf_dir() / "paper_sim.toml")
    assert robot.n == 2


def test_massless_link_rejected(tmp_path):
    text = (urdf_dir() / "paper_sim.urdf").read_text()
    # make link 2 massless: its joint then moves nothing and M(q) is singular
    head, tail = text.split('<link name="link2">')
    tail = tail.replace('<mass value="5.0"/>', '<mass value="0.0"/>', 1)
    import re

    tail = re.sub(
        r"<inertia [^>]*/>",
        '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>',
        tail,
        count=1,
    )
    (tmp_path / "massless.urdf").write_text(head + '<link name="link2">' + tail)
    with pytest.raises(RobotModelError, match="singular or indefinite") as info:
        load_robot(tmp_path / "massless.urdf", params=urdf_dir() / "paper_sim.toml")
    assert "joint2" in str(info.value)


def test_free_flyer_and_prismatic_rejected(tmp_path):
    model = pin.buildModelFromUrdf(str(urdf_dir() / "paper_sim.urdf"), pin.JointModelFreeFlyer())
    with pytest.raises(RobotModelError, match="JointModelFreeFlyer"):
        SeaRobot(model, _params(n=model.nv))
    text = (
        (urdf_dir() / "paper_sim.urdf")
        .read_text()
        .replace('<joint name="joint2" type="revolute">', '<joint name="joint2" type="prismatic">')
    )
    (tmp_path / "prismatic.urdf").write_text(text)
    with pytest.raises(RobotModelError, match="joint2.*JointModelP") as info:
        load_robot(tmp_path / "prismatic.urdf", params=urdf_dir() / "paper_sim.toml")
    assert "locked_joints" in str(info.value)
    assert issubclass(RobotModelError, SeaPinError) and issubclass(RobotModelError, ValueError)


def test_continuous_joint_rejected(tmp_path):
    text = (
        (urdf_dir() / "paper_sim.urdf")
        .read_text()
        .replace('<joint name="joint1" type="revolute">', '<joint name="joint1" type="continuous">')
    )
    (tmp_path / "cont.urdf").write_text(text)
    with pytest.raises(RobotModelError, match="nq=2, nv=1"):
        load_robot(tmp_path / "cont.urdf", params=urdf_dir() / "paper_sim.toml")


def test_armature_is_refused():
    robot = load_robot("paper-sim")
    model = robot.model.copy()
    model.armature[:] = 0.1
    with pytest.raises(RobotModelError, match="armature"):
        SeaRobot(model, robot.params)


def test_uniform_defaults_with_per_joint_override(tmp_path):
    toml = (urdf_dir() / "paper_sim.toml").read_text()
    toml = toml.replace('urdf = "paper_sim.urdf"', f'urdf = "{urdf_dir() / "paper_sim.urdf"}"')
    toml = toml.replace("stiffness = [400.0, 400.0]", "stiffness = 300.0")
    toml += "\n[sea.per_joint.joint2]\nstiffness = 150.0\n"
    (tmp_path / "p.toml").write_text(toml)
    robot = load_robot(tmp_path / "p.toml")
    np.testing.assert_array_equal(robot.params.stiffness, [300.0, 150.0])
    (tmp_path / "bad.toml").write_text(toml.replace("[sea.per_joint.joint2]", "[sea.per_joint.elbow]"))
    with pytest.raises(ParameterError, match="elbow"):
        load_robot(tmp_path / "bad.toml")


def test_energy_includes_all_terms():
    robot = load_robot("paper-hw")
    q, dq, th, dth = (
        np.array([0.1, -0.2]),
        np.array([0.3, 0.1]),
        np.array([0.0, 0.1]),
        np.array([1.0, 2.0]),
    )
    M = robot.mass_matrix(q)
    K, B = robot.params.stiffness, robot.params.motor_inertia
    expected = 0.5 * dq @ M @ dq + 0.5 * np.sum(B * dth**2) + 0.5 * np.sum(K * (th - q) ** 2)
    assert robot.total_energy(q, dq, th, dth) == pytest.approx(expected, rel=1e-12)
