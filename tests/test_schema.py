"""The parameter-file schema: one source for validation, init-params comments and the reference."""

import math
import re

import numpy as np
import pytest

from sea_pin import load_robot
from sea_pin._validation import did_you_mean, reject_unknown
from sea_pin.dynamics import schema
from sea_pin.dynamics.parameters import SeaParameters
from sea_pin.dynamics.robots import urdf_dir
from sea_pin.errors import ConfigurationError, DimensionError, ParameterError
from sea_pin.studies.scaffold import scaffold_parameters

COMMENT = re.compile(r"^#   type: (?P<type>.*); unit: (?P<unit>.*); default: (?P<default>.*)$")


@pytest.fixture(scope="module")
def init_params_text():
    return scaffold_parameters("double_pendulum").to_toml()


def _comments(text):
    """Key path -> (type, unit, default, meaning) parsed from an init-params file."""
    out, table, block = {}, "", []
    for line in text.splitlines():
        if line.startswith("[") and not line.startswith("[sea.per_joint"):
            table, block = line.strip("[]"), []
        elif line.startswith("# proposed:") or line.startswith("#           "):
            continue
        elif line.startswith("#") and not re.match(r"^# ?[a-z_]+ = |^# \[sea\.per_joint", line):
            block.append(line)
        else:
            name = re.match(r"^(?:# )?([a-z_]+) = |^# \[sea\.(per_joint)\.", line)
            if name and block:
                key = name.group(1) or name.group(2)
                fields = COMMENT.match(block[-1])
                head = " ".join(b[2:].strip() for b in block[:-1])
                assert head.startswith(f"{key}: "), head
                out[f"{table}.{key}" if table else key] = (
                    fields["type"], fields["unit"], fields["default"], head[len(key) + 2 :]
                )
            block = []
    return out


def _reference_rows(page):
    """Key path -> (type, unit, default, meaning) parsed from the reference page's tables."""
    out, table = {}, None
    for line in page.splitlines():
        if line.startswith("## "):
            title = line[3:]
            table = "" if title == "Top level" else title.strip("[]")
        elif line.startswith("| `"):
            cells = [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", line)[1:-1]]
            key = cells[0].strip("`")
            out[f"{table}.{key}" if table else key] = tuple(cells[1:])
    return out


def test_reference_page_and_init_params_comments_agree_key_by_key(init_params_text):
    written = _comments(init_params_text)
    reference = _reference_rows(schema.reference_markdown())
    paths = [k.path for k in schema.KEYS]
    assert sorted(written) == sorted(paths)
    assert sorted(reference) == sorted(paths)
    for path in paths:
        assert written[path] == reference[path], path
    # and both say what the schema says
    k = schema.key("sea.stiffness")
    assert reference["sea.stiffness"] == (k.type_text, "Nm/rad", "required", k.meaning)
    assert reference["motor.gearbox_efficiency"][2].startswith("0.8")


def test_reference_page_documents_every_table():
    page = schema.reference_markdown()
    assert page.startswith("# Parameter file reference\n")
    for title in ("## Top level", "## [sea]", "## [sea.per_joint.NAME]", "## [controller]", "## [rest]",
                  "## [motor]"):
        assert title in page
    for name in schema.PER_JOINT_KEYS:
        assert f"`{name}`" in page


def _paper_sim_file(tmp_path, extra="", replace=None):
    text = (urdf_dir() / "paper_sim.toml").read_text()
    text = text.replace('urdf = "paper_sim.urdf"', f'urdf = "{urdf_dir() / "paper_sim.urdf"}"')
    for old, new in (replace or {}).items():
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / "p.toml"
    path.write_text(text + extra)
    return path


@pytest.mark.parametrize(
    ("replace", "extra", "bad", "suggestion"),
    [
        ({'name = "paper-sim"': 'nmae = "paper-sim"'}, "", "'nmae'", "did you mean 'name'?"),
        ({"[controller]": "[controler]"}, "", "'controler'", "did you mean 'controller'?"),
        ({"stiffness = [400.0": "stiffnes = [400.0"}, "", "'stiffnes'", "did you mean 'stiffness'?"),
        ({"rate_hz = 1000.0": "rate = 1000.0"}, "", "'rate'", "did you mean 'rate_hz'?"),
        ({}, "\n[sea.per_joint.joint2]\ndampng = 1.0\n", "'dampng'", "did you mean 'damping'?"),
        ({"torque_constant = 0.0404": "torque_constnt = 0.0404"}, "", "'torque_constnt'",
         "did you mean 'torque_constant'?"),
        ({"q_star = [0.0, 0.0]": "qstar = [0.0, 0.0]"}, "", "'qstar'", "did you mean 'q_star'?"),
    ],
)
def test_unknown_key_or_table_is_an_error_with_a_suggestion(tmp_path, replace, extra, bad, suggestion):
    path = _paper_sim_file(tmp_path, extra, replace)
    with pytest.raises(ParameterError) as info:
        load_robot(path)
    message = str(info.value)
    assert str(path) in message and bad in message and suggestion in message


def test_values_of_the_wrong_type_name_the_key_and_the_expected_type(tmp_path):
    path = _paper_sim_file(tmp_path, replace={"damping = [8.0, 3.2]": 'damping = "soft"'})
    with pytest.raises(ParameterError, match=r"damping = 'soft' has the wrong type; expected number or list"):
        load_robot(path)
    path = _paper_sim_file(tmp_path, replace={'name = "paper-sim"': 'name = "paper-sim"\nrest = 1.0',
                                              "[rest]\n": "[controller.more]\n"})
    with pytest.raises(ParameterError, match=r"'rest' must be a table \[rest\]"):
        load_robot(path)


def test_urdf_and_example_robot_data_are_exclusive(tmp_path):
    path = _paper_sim_file(tmp_path, replace={'name = "paper-sim"': 'name = "x"\nexample_robot_data = "ur5"'})
    with pytest.raises(ParameterError, match="keep exactly one of them"):
        load_robot(path)


def test_motor_fields_default_to_the_schema_and_are_validated():
    n = 3
    base = dict(stiffness=[100.0] * n, damping=[0.0] * n, motor_inertia=[0.1] * n, gear_ratio=[100.0] * n,
                deflection_limit=[math.inf] * n, torque_limit=[math.inf] * n, kp=[1000.0] * n)
    p = SeaParameters(**base)
    np.testing.assert_array_equal(p.torque_constant, [0.0404] * n)
    np.testing.assert_array_equal(p.winding_resistance, [0.573] * n)
    np.testing.assert_array_equal(p.gearbox_efficiency, [0.8] * n)
    d = p.to_dict()
    assert d["torque_constant"] == [0.0404] * n and d["gearbox_efficiency"] == [0.8] * n
    assert d["joint_range"] is None
    assert SeaParameters(**base, gearbox_efficiency=1.0).gearbox_efficiency.tolist() == [1.0] * n
    with pytest.raises(ParameterError, match=r"efficiency=\[1.2, 1.2, 1.2\]: entries \[0, 1, 2\] exceed 1"):
        SeaParameters(**base, gearbox_efficiency=1.2)
    with pytest.raises(ParameterError, match="gearbox_efficiency.*must be positive"):
        SeaParameters(**base, gearbox_efficiency=[0.8, 0.0, 0.8])
    with pytest.raises(ParameterError, match=r"torque_constant=\[-1.0, 0.1, 0.1\] \[Nm/A\]: entries \[0\]"):
        SeaParameters(**base, torque_constant=[-1.0, 0.1, 0.1])
    with pytest.raises(ParameterError, match=r"winding_resistance.*\[Ohm\]"):
        SeaParameters(**base, winding_resistance=0.0)
    with pytest.raises(DimensionError, match=r"torque_constant has shape \(2,\), expected \(3,\)"):
        SeaParameters(**base, torque_constant=[0.1, 0.1])


def test_motor_table_and_per_joint_overrides_reach_the_parameters(tmp_path):
    path = _paper_sim_file(
        tmp_path,
        "\n[sea.per_joint.joint2]\ngearbox_efficiency = 0.7\nkd = 5.0\njoint_range = [-1.0, 2.0]\n",
        {"winding_resistance = 0.573": "winding_resistance = [0.5, 0.6]"},
    )
    p = load_robot(path).params
    np.testing.assert_array_equal(p.winding_resistance, [0.5, 0.6])
    np.testing.assert_array_equal(p.gearbox_efficiency, [0.8, 0.7])
    # kd "critical" for joint 1, 5.0 for joint 2: 2 sqrt(K_P B) = 2 sqrt(1000 * 0.1)
    np.testing.assert_allclose(p.kd, [2.0 * math.sqrt(100.0), 5.0], rtol=1e-15)
    assert p.joint_range.tolist()[1] == [-1.0, 2.0]


def test_per_joint_list_of_the_wrong_length_names_the_joints(tmp_path):
    path = _paper_sim_file(tmp_path, replace={"damping = [8.0, 3.2]": "damping = [8.0, 3.2, 1.0]"})
    with pytest.raises(ParameterError, match=r"\[sea\] damping has 3 values but the robot has 2 joints "
                                             r"\['joint1', 'joint2'\]"):
        load_robot(path)


def test_did_you_mean_and_reject_unknown():
    assert did_you_mean("stifness", ["stiffness", "damping"]) == " (did you mean 'stiffness'?)"
    assert did_you_mean("zzz", ["stiffness", "damping"]) == ""
    reject_unknown(["duration"], ["duration", "robot"], "experiment file")
    with pytest.raises(ConfigurationError, match=r"experiment file: unknown keys 'durations' \(did you mean "
                                                 r"'duration'\?\); 'robt' \(did you mean 'robot'\?\)"):
        reject_unknown(["durations", "robt"], ["duration", "robot"], "experiment file",
                       error=ConfigurationError)


def test_unknown_schema_path_is_an_error():
    with pytest.raises(ParameterError, match="did you mean 'sea.stiffness'"):
        schema.key("sea.stifness")
