"""The Architecture page's claims: a new law or a new robot is one file, and the page names real files."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest

import sea_pin
from sea_pin import Experiment, run_experiment
from sea_pin.dynamics import robots
from sea_pin.studies.experiment import available_laws

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "architecture.md"

LAW = '''"""A test law: hold the motors at theta* (the rest), whatever the plant does."""

from sea_pin.laws.base import Controller


class Hold(Controller):
    name = "hold-rest"

    def control(self, k, t, state):
        s = self.systems
        return s.kp * (s.theta_star - state.theta) - s.kd * state.dtheta + s.holding_torque


def from_experiment(settings):
    return Hold()
'''


def test_a_law_is_one_file(tmp_path, monkeypatch):
    (tmp_path / "holdrest.py").write_text(LAW)
    monkeypatch.setattr(sea_pin.laws, "__path__", [*sea_pin.laws.__path__, str(tmp_path)])
    assert "holdrest" in available_laws()
    result = run_experiment(Experiment(robot="paper-hw", law="holdrest", duration=0.3))
    assert result.status == "ok" and result.law == "hold-rest"
    assert max(abs(result.q[-1] - result.q[0])) < 1e-9  # at rest it stays at rest


def test_a_bundled_robot_is_one_parameter_file(tmp_path, monkeypatch):
    for name in ("paper_hw.toml", "paper_hw.urdf", "paper_sim.toml", "paper_sim.urdf"):
        shutil.copy(robots.urdf_dir() / name, tmp_path / name)
    text = (tmp_path / "paper_hw.toml").read_text().replace('name = "paper-hw"', 'name = "my-arm"')
    (tmp_path / "my_arm.toml").write_text(text.replace("amplitude = 0.15", "amplitude = 0.05"))
    monkeypatch.setattr(robots, "urdf_dir", lambda: tmp_path)
    found = robots._find_bundled()
    assert found["my-arm"] == "my_arm.toml" and found["paper-hw"] == "paper_hw.toml"
    monkeypatch.setattr(robots, "BUNDLED_ROBOTS", found)
    arm = robots.load_robot("my-arm")
    assert arm.name == "my-arm" and arm.defaults.amplitude == 0.05
    assert Experiment(robot="my-arm").resolved_schedule().phases[0].until_amplitude == 0.05


def test_the_page_names_files_and_modules_that_exist():
    text = PAGE.read_text()
    paths = set(re.findall(r"`(src/sea_pin/[\w/]+(?:\.py)?)`", text))
    named = {"src/sea_pin/laws/NAME.py", "src/sea_pin/engine/metrics.py", "src/sea_pin/studies/NAME.py"}
    assert named <= paths
    for p in paths:
        assert (ROOT / p).parent.is_dir() and ("NAME" in p or (ROOT / p).is_file()), p
    package = Path(sea_pin.__file__).parent
    rows = [line.split("|") for line in text.splitlines() if line.startswith(("| `", "| helpers"))]
    assert len(rows) == 8  # one per layer
    for cells in rows:
        layer = re.findall(r"`(\w+)/?`", cells[1])
        folder = package / layer[0] if layer and (package / layer[0]).is_dir() else package
        for name in re.findall(r"`(\w+)/?`", re.sub(r"\([^)]*\)", "", cells[3])):  # not what is in (...)
            module = (folder / f"{name}.py").exists() or (folder / name).is_dir()
            assert module or hasattr(sea_pin.io, name), (cells[1], name)


@pytest.mark.parametrize("hook", ["start", "prepare", "control", "reference", "evaluation_windows", "failed",
                                  "phases", "info", "cycle_period", "unfinished", "desired_trajectory"])
def test_the_page_names_every_hook_of_the_contract(hook):
    assert f"`{hook}" in PAGE.read_text() or f"law.{hook}" in PAGE.read_text()
