"""The law contract (sea_pin.laws.base.Controller): the engine reads a law only through its hooks.

Every law runs through a proxy that records each attribute the engine reads of it; the
records must be hooks the abstract base declares. The law's own methods run on the real law,
so only the engine's reads are seen. Static checks: no getattr/hasattr on a law in the
engine, and the engine (make_systems + Engine) assembled in one place, ``simulate``.
"""

from __future__ import annotations

import ast
import inspect
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import sea_pin
from sea_pin import (
    Checkpoint,
    Controller,
    DampingSchedule,
    NnmLaw,
    PaperLaw,
    Passive,
    SetpointPD,
    ThresholdLaw,
    load_robot,
    simulate,
)

SRC = Path(sea_pin.__file__).parent

#: The hooks of the contract (callable) and the one attribute (the law's name).
HOOKS = {name for name, value in vars(Controller).items()
         if not name.startswith("_") and callable(value)}


class Recorder:
    """Stands in for a law: forwards everything, remembers what was read."""

    def __init__(self, law: Controller) -> None:
        object.__setattr__(self, "_law", law)
        object.__setattr__(self, "read", set())

    def __getattr__(self, name: str) -> Any:
        self.read.add(name)
        return getattr(self._law, name)

    def __setattr__(self, name: str, value: Any) -> None:
        raise AssertionError(f"the engine set {name!r} on the law")


def test_the_contract_lists_every_hook_and_control_is_abstract():
    assert HOOKS == {"start", "prepare", "control", "reference", "evaluation_windows", "failed", "phases",
                     "info", "cycle_period", "unfinished", "desired_trajectory", "state_dict",
                     "load_state_dict"}
    assert Controller.__abstractmethods__ == frozenset({"control"})
    with pytest.raises(TypeError, match="abstract method '?control"):

        class NoControl(Controller):
            pass

        NoControl()  # type: ignore[abstract]
    # every hook is typed: annotations for each parameter and the return value
    for name in HOOKS:
        sig = inspect.signature(getattr(Controller, name))
        assert sig.return_annotation is not inspect.Signature.empty, name
        assert all(p.annotation is not inspect.Parameter.empty for p in sig.parameters.values()
                   if p.name != "self"), name


@pytest.mark.parametrize("make", [
    lambda: PaperLaw(DampingSchedule.excite_sustain_stop(amplitude=0.05, sustain_periods=1.0)),
    lambda: ThresholdLaw(0.05, sustain_periods=1.0),
    lambda: NnmLaw(0.05, sustain_periods=1.0, excite_periods=2.0, stop_periods=1.0),
    lambda: Passive(initial_q=[0.1, 0.0]),
    lambda: SetpointPD([0.05, 0.0]),
], ids=["paper", "threshold", "nnm", "passive", "setpoint"])
def test_the_engine_reads_only_the_contract(make, tmp_path):
    hw = load_robot("paper-hw")
    law = Recorder(make())
    results = simulate([hw, hw.replace(kp=0.9 * hw.params.kp)], law, 3.0, keep=True,  # type: ignore[arg-type]
                       checkpoint=Checkpoint(tmp_path / "state.pkl", every=0.0), chunk=500)
    assert law.read <= HOOKS | {"name"}, law.read - HOOKS
    assert {"start", "control", "evaluation_windows", "failed", "state_dict"} <= law.read
    # a resumed run restores the law through the contract too
    again = Recorder(make())
    resumed = simulate([hw, hw.replace(kp=0.9 * hw.params.kp)], again, 3.0, keep=True,  # type: ignore[arg-type]
                       checkpoint=Checkpoint(tmp_path / "state.pkl", every=1e9), chunk=500)
    assert "load_state_dict" in again.read and again.read <= HOOKS | {"name"}
    for a, b in zip(results, resumed, strict=True):
        assert a.status == b.status
        np.testing.assert_array_equal(a.q, b.q)


def _engine_files() -> list[Path]:
    return sorted((SRC / "engine").glob("*.py"))


def test_the_engine_asks_no_law_for_attributes_by_name():
    for path in _engine_files():
        for node in ast.walk(ast.parse(path.read_text())):
            by_name = isinstance(node, ast.Call) and getattr(node.func, "id", "") in ("getattr", "hasattr")
            if by_name and node.args:
                target = ast.unparse(node.args[0])
                assert "law" not in target, f"{path.name}:{node.lineno}: {ast.unparse(node)}"


def test_the_engine_is_assembled_in_one_place():
    """make_systems and Engine are called only by simulate: every run goes through it."""
    calls = []
    for path in sorted(SRC.rglob("*.py")):
        tree = ast.parse(path.read_text())
        for func in ast.walk(tree):
            if not isinstance(func, ast.FunctionDef | ast.AsyncFunctionDef):
                continue
            for node in ast.walk(func):
                func_node = getattr(node, "func", None)
                name = getattr(func_node, "id", getattr(func_node, "attr", ""))
                if isinstance(node, ast.Call) and name in ("Engine", "make_systems"):
                    calls.append((path.relative_to(SRC).as_posix(), func.name, name))
    assert sorted(set(calls)) == [("engine/loop.py", "simulate", "Engine"),
                                  ("engine/loop.py", "simulate", "make_systems")]
