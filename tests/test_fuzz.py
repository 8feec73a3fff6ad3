"""Fuzzing the public boundary: parameter files, experiment files and command-line values (issue 10).

Hypothesis generates parameter files (paper-hw's, with values replaced by negative, zero,
NaN, inf, huge, tiny, wrongly sized or typed ones, keys removed and unknown keys added),
experiment files and values of ``simulate``, ``sweep``, ``design`` and ``init-params``. Each
either runs or ends with a :class:`~sea_pin.errors.SeaPinError`: on the command line one
``sea-pin: error:`` line and exit code 2 (3 for a divergence), never a traceback (any other
exception fails the test), and a written ``summary.json`` never holds a NaN.

Runs are short (0.05-0.2 s) and the work limit is lowered to :data:`MAX_WORK` RK4 steps, so
that a value the limits accept still runs in a few seconds.
"""

import contextlib
import io
import itertools
import json
import math
import shutil
import tomllib
from pathlib import Path

import pytest
import tomli_w
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from sea_pin.cli import main

ROOT = Path(__file__).resolve().parents[1]
PAPER_HW = tomllib.loads((ROOT / "urdf" / "paper_hw.toml").read_text())
#: Work limit of the fuzzed runs [RK4 steps]: ~1-3 s of simulation at most.
MAX_WORK = 2e5

FUZZ = settings(max_examples=40, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

#: Numbers that break things: signs, zero, NaN, infinities, huge, tiny and subnormal.
EDGE = st.sampled_from([0.0, -0.0, -1.0, -5.0, 1e-300, 5e-324, 1e-12, 1e12, 1e30, 1e300, math.nan, math.inf,
                        -math.inf])
NUMBER = st.one_of(EDGE, st.floats(width=64), st.floats(1e-3, 1e3), st.integers(-(2**70), 2**70))
VALUE = st.one_of(
    NUMBER,
    st.lists(NUMBER, max_size=4),
    st.text(max_size=6),
    st.booleans(),
    st.dictionaries(st.text(max_size=4), NUMBER, max_size=2),
)


@pytest.fixture
def sandbox(tmp_path, monkeypatch):
    """A folder holding paper-hw's URDF, a fresh output name per call, and the low work limit."""
    monkeypatch.setenv("SEA_PIN_MAX_WORK", str(MAX_WORK))
    monkeypatch.setenv("CI", "1")
    shutil.copy(ROOT / "urdf" / "paper_hw.urdf", tmp_path)
    names = (f"out{i}" for i in itertools.count())
    return tmp_path, lambda: tmp_path / next(names)


def run_cli(argv):
    """``sea-pin ARGV`` in this process: (exit code, stdout, stderr); other exceptions propagate."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


def _no_nan(token):
    raise AssertionError(f"summary.json holds {token}")


def check_outcome(code, err, out_dir):
    """It ran (a NaN-free summary.json when one is written), or it ended with one error line."""
    event(f"exit {code}" + ("" if code == 0 else f": {err.split(':')[2].strip()[:40]}"))
    assert "Traceback" not in err
    if code == 0:
        summary = out_dir / "summary.json"
        if summary.exists():
            json.loads(summary.read_text(), parse_constant=_no_nan)
        return
    assert code in (2, 3), err
    assert err.startswith("sea-pin: error: ") and err.count("\n") == 1, err
    if out_dir.exists():  # only the sweep keeps a resumable folder
        assert not (out_dir / "summary.json").exists()


@st.composite
def parameter_files(draw):
    """paper-hw's parameter file with one to three keys replaced, removed or added."""
    data = json.loads(json.dumps(PAPER_HW))
    for _ in range(draw(st.integers(1, 3))):
        tables = [k for k, v in data.items() if isinstance(v, dict)]
        table = draw(st.sampled_from([None, *tables]))
        target = data if table is None else data[table]
        action = draw(st.sampled_from(["replace", "replace", "remove", "add"]))
        keys = [k for k in target if not isinstance(target[k], dict)]
        if action == "add" or not keys:
            target[draw(st.text(min_size=1, max_size=8))] = draw(VALUE)
        elif action == "remove":
            del target[draw(st.sampled_from(keys))]
        else:
            target[draw(st.sampled_from(keys))] = draw(VALUE)
    return data


@FUZZ
@given(params=parameter_files(), duration=st.sampled_from([0.05, 0.1, 0.2]))
def test_fuzzed_parameter_files_run_or_fail_with_one_line(sandbox, params, duration):
    folder, fresh = sandbox
    path = folder / "robot.toml"
    path.write_text(tomli_w.dumps(params))
    out = fresh()
    code, _, err = run_cli(["simulate", "--robot", path, "--duration", duration, "--out", out])
    check_outcome(code, err, out)
    code, _, err = run_cli(["modes", "--robot", path])
    check_outcome(code, err, out)


EXPERIMENT = {"robot": "paper-hw", "duration": 0.2, "substeps": 5,
              "seed": {"epsilon": 1e-3, "direction": [1.0, 1.0]}, "sea": {"stiffness": [7.0, 2.4]},
              "schedule": {"transition": "quarter-period",
                           "phase": [{"name": "excite", "xi": -0.3, "until_amplitude": 0.15},
                                     {"name": "sustain", "xi": 0.0, "periods": 4.0},
                                     {"name": "stop", "xi": 0.3}]}}


@st.composite
def experiment_files(draw):
    """A short paper-hw experiment with one or two entries replaced, removed or added."""
    data = json.loads(json.dumps(EXPERIMENT))
    places = [(data, k) for k in ("duration", "substeps", "mode", "lambda0", "feedforward", "law", "robot",
                                  "passive", "initial_q")]
    places += [(data["seed"], k) for k in ("epsilon", "direction")]
    places += [(data["sea"], k) for k in ("stiffness", "damping", "kp", "rate_hz", "q_star", "torque_limit")]
    places += [(data["schedule"], "transition")]
    places += [(p, k) for p in data["schedule"]["phase"]
               for k in ("xi", "until_amplitude", "periods", "duration")]
    for _ in range(draw(st.integers(1, 2))):
        target, key = draw(st.sampled_from(places))
        action = draw(st.sampled_from(["replace", "replace", "remove", "add"]))
        if action == "remove":
            target.pop(key, None)
        elif action == "add":
            target[draw(st.text(min_size=1, max_size=8))] = draw(VALUE)
        else:
            target[key] = draw(VALUE)
    return data


@FUZZ
@given(experiment=experiment_files())
def test_fuzzed_experiment_files_run_or_fail_with_one_line(sandbox, experiment):
    folder, fresh = sandbox
    path = folder / "exp.toml"
    path.write_text(tomli_w.dumps(experiment))
    out = fresh()
    code, _, err = run_cli(["simulate", path, "--out", out])
    check_outcome(code, err, out)


def number_text():
    """A command-line number: repr of a float or int, or something that is not one."""
    return st.one_of(NUMBER.map(repr), NUMBER.map(lambda x: f"{x:g}" if isinstance(x, float) else str(x)),
                     st.text(alphabet="0123456789.-+eEinfa,: ", max_size=8))


def numbers_text():
    """A command-line list "K1,K2,...": zero to three numbers, any of them bad."""
    return st.lists(NUMBER.map(repr), max_size=3).map(",".join) | st.text(alphabet="0123456789.-e,",
                                                                          max_size=10)


def sometimes_bad(good):
    """``good`` values two times in three, else a bad number (or text)."""
    return st.one_of(good, good, number_text())


def pair(lo, hi):
    return st.tuples(st.floats(lo, hi), st.floats(lo, hi)).map(lambda t: f"{t[0]!r},{t[1]!r}")


SIMULATE_FLAGS = {
    "--stiffness": st.one_of(pair(2.0, 10.0), pair(2.0, 10.0), numbers_text()),
    "--kp": st.one_of(pair(300.0, 3000.0), pair(300.0, 3000.0), numbers_text()),
    "--xi": sometimes_bad(st.floats(-0.6, -0.05).map(repr)),
    "--amplitude": sometimes_bad(st.floats(0.01, 0.3).map(repr)),
    "--rate": sometimes_bad(st.floats(300.0, 3000.0).map(repr)),
    "--substeps": sometimes_bad(st.integers(1, 12).map(str)),
    "--law": st.sampled_from(["paper", "passive", "nnm", "threshold", "papr", ""]),
}


@FUZZ
@given(flags=st.dictionaries(st.sampled_from(sorted(SIMULATE_FLAGS)), st.just(None), min_size=1, max_size=3),
       data=st.data(),
       duration=st.sampled_from(["0.05", "0.1", "0.2", "0.2", "0.2", "0.2", "0", "-0.1", "nan", "1e9", "x"]))
def test_fuzzed_simulate_values_run_or_fail_with_one_line(sandbox, flags, data, duration):
    _, fresh = sandbox
    argv = ["simulate", "--robot", "paper-hw", "--duration", duration]
    for flag in flags:
        argv += [flag, data.draw(SIMULATE_FLAGS[flag], label=flag)]
    out = fresh()
    code, _, err = run_cli([*argv, "--out", out])
    check_outcome(code, err, out)


def grid_text():
    """START:STOP:COUNT, often sane, else with any of the three bad, or not a grid at all."""
    good = st.tuples(st.floats(2.0, 8.0), st.floats(2.0, 8.0), st.integers(1, 2)).map(
        lambda t: f"{t[0]!r}:{t[0] if t[2] == 1 else t[1]!r}:{t[2]}")
    bad = st.tuples(NUMBER, NUMBER, st.one_of(st.integers(-3, 3), NUMBER)).map(
        lambda t: ":".join(map(repr, t)))
    return st.one_of(good, good, good, bad, st.text(alphabet="0123456789.-:e", max_size=10))


@settings(FUZZ, max_examples=25)
@given(k1=grid_text(), k2=grid_text(), amplitude=sometimes_bad(st.floats(0.01, 0.1).map(repr)),
       joints=st.sampled_from(["0,1", "0,1", "1,0", "0,0", "0", "joint1,joint2", "joint1,nope", "5,1",
                               "-1,0"]),
       batch=st.sampled_from(["1", "3", "256", "256", "0", "-2", "1.5"]))
def test_fuzzed_sweep_values_run_or_fail_with_one_line(sandbox, k1, k2, amplitude, joints, batch):
    _, fresh = sandbox
    out = fresh()
    code, _, err = run_cli(["sweep", "--robot", "paper-hw", "--duration", "0.1", "--k1", k1, "--k2", k2,
                            "--amplitude", amplitude, "--joints", joints, "--batch-size", batch,
                            "--out", out])
    check_outcome(code, err, out)


def bounds_text():
    good = st.tuples(st.floats(2.0, 5.0), st.floats(5.5, 9.0)).map(lambda t: f"{t[0]!r}:{t[1]!r}")
    bad = st.tuples(NUMBER, NUMBER).map(lambda t: f"{t[0]!r}:{t[1]!r}")
    rows = st.lists(st.one_of(good, good, bad), min_size=1, max_size=2).map(",".join)
    return st.one_of(rows, rows, st.text(alphabet="0123456789.-:,e", max_size=10))


@settings(FUZZ, max_examples=20)
@given(bounds=bounds_text(), budget=st.sampled_from(["1", "2", "2", "0", "-1", "1e9", "x"]),
       grid=st.sampled_from(["1", "1", "2", "0", "-1"]),
       lambda0=st.one_of(st.none(), st.none(), sometimes_bad(st.floats(100.0, 5000.0).map(repr))))
def test_fuzzed_design_values_run_or_fail_with_one_line(sandbox, bounds, budget, grid, lambda0):
    folder, fresh = sandbox
    exp = folder / "exp.toml"
    exp.write_text(tomli_w.dumps({**EXPERIMENT, "duration": 1.0}))
    out = fresh()
    argv = ["design", exp, "--bounds", bounds, "--budget", budget, "--grid-points", grid, "--out", out]
    code, _, err = run_cli(argv + ([] if lambda0 is None else ["--lambda0", lambda0]))
    check_outcome(code, err, out)


@settings(FUZZ, max_examples=15)
@given(option=st.sampled_from(["--frequency", "--damping-ratio", "--inertia-ratio", "--loop-margin"]),
       value=number_text())
def test_fuzzed_init_params_values_write_a_loadable_file_or_nothing(sandbox, option, value):
    _, fresh = sandbox
    path = fresh().with_suffix(".toml")
    code, _, err = run_cli(["init-params", "double_pendulum", "--out", path, option, value])
    check_outcome(code, err, path)
    if code == 0:
        check_outcome(*run_cli(["modes", "--robot", path])[::2], path)
    else:
        assert not path.exists()
        assert not list(path.parent.glob(f".{path.name}.*"))  # no temporary file left
