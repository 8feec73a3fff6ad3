"""The robot loader: honest joint limits, joint lists that name what is wrong, locking, robot names."""

import math

import numpy as np
import pinocchio as pin
import pytest

from sea_pin import load_robot
from sea_pin.cli import main
from sea_pin.dynamics.model import urdf_joint_range
from sea_pin.dynamics.robots import bundled_robot_names, load_description, locked_configuration
from sea_pin.errors import ParameterError, RobotFileError

UR10_JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
               "wrist_3_joint"]


def _write(tmp_path, text, name="robot.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


# ---------------------------------------------------------------------- joint limits
def test_lower_equal_upper_is_unlimited_with_a_note(tmp_path):
    text = 'example_robot_data = "double_pendulum"\n[sea]\nstiffness = 100.0\nmotor_inertia = 0.1\n'
    robot = load_robot(_write(tmp_path, text))
    # the URDF says lower = upper = 0 for both joints
    desc = load_description({"example_robot_data": "double_pendulum"}, tmp_path)
    assert desc.model.lowerPositionLimit.tolist() == [0.0, 0.0] == desc.model.upperPositionLimit.tolist()
    assert robot.joint_range.tolist() == [[-math.inf, math.inf]] * 2
    assert robot.params.to_dict()["joint_range"] == [[None, None], [None, None]]
    # every reader of the model's limits sees the same (the run's limit report does today)
    assert robot.model.lowerPositionLimit.tolist() == [-math.inf] * 2
    assert len(robot.notes) == 2
    assert robot.notes[0].startswith(
        "joint 'joint1': the URDF gives lower = 0, upper = 0 (no range); treated as unlimited"
    )


def test_joint_range_overrides_the_urdf(tmp_path):
    base = 'example_robot_data = "double_pendulum"\n[sea]\nstiffness = 100.0\nmotor_inertia = 0.1\n'
    robot = load_robot(_write(tmp_path, base + "joint_range = [-1.5, 1.5]\n"))
    assert robot.joint_range.tolist() == [[-1.5, 1.5], [-1.5, 1.5]]
    assert robot.model.upperPositionLimit.tolist() == [1.5, 1.5]
    assert robot.notes == ()
    robot = load_robot(_write(tmp_path, base + "[sea.per_joint.joint2]\njoint_range = [-0.5, 2.0]\n"))
    assert robot.joint_range.tolist() == [[-math.inf, math.inf], [-0.5, 2.0]]
    assert [n.split(":")[0] for n in robot.notes] == ["joint 'joint1'"]
    with pytest.raises(ParameterError, match=r"joint_range=.*rows \[1\] must be \[lo, hi\] with lo < hi"):
        load_robot(_write(tmp_path, base + "joint_range = [[-1.0, 1.0], [2.0, 1.0]]\n"))


def test_urdf_limits_are_kept_where_they_are_real():
    robot = load_robot("ur5")
    two_pi, pi = 6.28318530718, 3.14159265359  # as the URDF writes them
    assert robot.joint_range[:, 1].tolist() == [two_pi, two_pi, pi, two_pi, two_pi, two_pi]
    assert robot.notes == ()
    model = pin.buildSampleModelManipulator()
    model.lowerPositionLimit[2] = -1e308  # Pinocchio's "no limit"
    ranges, notes = urdf_joint_range(model)
    assert ranges[2].tolist() == [-math.inf, math.inf] and list(notes) == [model.names[3]]
    assert "gives no limit" in notes[model.names[3]]


# ---------------------------------------------------------------------- joint lists
def test_ur10_with_five_of_six_joints_names_the_missing_one(tmp_path):
    text = (
        'example_robot_data = "ur10"\n[sea]\njoints = ' + str(UR10_JOINTS[:5]).replace("'", '"')
        + "\nstiffness = [1000.0, 1000.0, 500.0, 50.0, 50.0]\nmotor_inertia = 0.1\n"
    )
    with pytest.raises(ParameterError) as info:
        load_robot(_write(tmp_path, text))
    message = str(info.value)
    assert "[sea] joints lists 5 joints but the robot has 6" in message
    assert "misses ['wrist_3_joint']" in message
    assert "locked_joints = { wrist_3_joint = 0.0 }" in message
    assert "deflection_limit" not in message  # no key the user never wrote
    # without a joint list, the first per-joint list of the wrong length says the same
    with pytest.raises(ParameterError, match=r"\[sea\] stiffness has 5 values but the robot has 6 joints"):
        load_robot(_write(tmp_path, text.replace("joints = ", "# joints = ")))
    # locking it, as the message says, loads the five
    robot = load_robot(_write(tmp_path, 'locked_joints = { wrist_3_joint = 0.0 }\n' + text))
    assert robot.joint_names == UR10_JOINTS[:5]


def test_unknown_and_misordered_joints(tmp_path):
    names = [*UR10_JOINTS[:5], "wrist_3"]
    text = 'example_robot_data = "ur10"\n[sea]\njoints = ' + str(names).replace("'", '"')
    text += "\nstiffness = 100.0\nmotor_inertia = 0.1\n"
    with pytest.raises(ParameterError, match=r"names 'wrist_3' \(did you mean 'wrist_3_joint'\?\), which"):
        load_robot(_write(tmp_path, text))
    swapped = [UR10_JOINTS[1], UR10_JOINTS[0], *UR10_JOINTS[2:]]
    text = text.replace(str(names).replace("'", '"'), str(swapped).replace("'", '"'))
    with pytest.raises(ParameterError, match="in another order; write them in model order"):
        load_robot(_write(tmp_path, text))


# ---------------------------------------------------------------------- locking
def test_locked_continuous_and_free_flyer_values():
    kinova = load_description({"example_robot_data": "kinova"}, None).model
    np.testing.assert_allclose(locked_configuration(kinova, "j2s6s200_joint_1", math.pi / 2), [0.0, 1.0],
                               atol=1e-16)
    free = pin.buildModelFromUrdf(str(load_robot("ur5").urdf_path), pin.JointModelFreeFlyer())
    q = [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    assert locked_configuration(free, "root_joint", q).tolist() == q
    with pytest.raises(ParameterError, match="has nq = 7 configuration values; give a list of 7 numbers"):
        locked_configuration(free, "root_joint", 0.0)
    with pytest.raises(ParameterError, match="'shoulder_pan' \\(did you mean 'shoulder_pan_joint'\\?\\)"):
        locked_configuration(free, "shoulder_pan", 0.0)


def test_armature_of_a_loader_is_dropped_with_a_note(tmp_path):
    text = ('example_robot_data = "talos_arm"\nlocked_joints = { gripper_left_joint = 0.0 }\n'
            "[sea]\nstiffness = 100.0\nmotor_inertia = 0.1\n")
    robot = load_robot(_write(tmp_path, text))
    assert np.all(robot.model.armature == 0.0)
    assert any("armature [0.1, 0.1, 0.1, 0.1, 0.1, 0.1] kg m^2 is dropped" in n for n in robot.notes)


# ---------------------------------------------------------------------- names
def test_unknown_robot_name_points_at_the_toml_route(capsys):
    assert main(["modes", "--robot", "ur10"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert 'example_robot_data = "ur10"' in err and "sea-pin init-params ur10 --out ur10.toml" in err
    assert str(bundled_robot_names()) in err
    with pytest.raises(RobotFileError, match=r"'ur6' is neither a bundled name .*\(did you mean 'ur5'\?\)"):
        load_robot("ur6")
    with pytest.raises(RobotFileError, match=r"example_robot_data = 'ur11' is not a robot of "
                                             r"example-robot-data \(did you mean 'ur10'\?\)"):
        load_description({"example_robot_data": "ur11"}, None)
