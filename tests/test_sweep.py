"""Stiffness sweeps: single runs vs sweep points, resume, executors, files, CLI hooks."""

import argparse
import json
import re
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sea_pin.cli import sweep as cli_sweep
from sea_pin.dynamics.schedule import DampingSchedule
from sea_pin.errors import ConfigurationError, ParameterError
from sea_pin.io import load_sweep, save_sweep
from sea_pin.studies.experiment import Experiment, run_experiment
from sea_pin.studies.sweep import grid_substeps, parse_grid, run_points, run_sweep
from sea_pin.views.plotting import save_sweep_maps

K1 = [300.0, 600.0]
K2 = [350.0, 650.0]


@pytest.fixture(scope="module")
def base():
    return Experiment(
        robot="paper-sim",
        duration=2.6,
        schedule=DampingSchedule.excite_sustain_stop(amplitude=0.3, sustain_periods=2.0),
    )


@pytest.fixture(scope="module")
def local(base):
    return run_sweep(base, K1, K2, progress=False, batch_size=2, num_threads=1)


def _assert_same(a, b):
    """Two sweeps hold the same bits: every array of sweep.npz."""
    for key, value in a.arrays().items():
        np.testing.assert_array_equal(value, b.arrays()[key], err_msg=key)


def test_sweep_points_equal_single_runs(base, local):
    assert local.alpha.shape == (2, 2)
    # a sweep integrates every point with one step, the finest of its grid
    assert local.experiment["substeps"] == grid_substeps(base, [(a, b) for a in K1 for b in K2])
    for i, k1 in enumerate(K1):
        for j, k2 in enumerate(K2):
            single = run_experiment(
                base.replace(substeps=local.experiment["substeps"], sea={"stiffness": [k1, k2]})
            )
            assert local.status[i, j] == single.summary["status"] == "ok"
            point = local.point(i, j).summary
            for key in (
                "alpha",
                "beta",
                "eigenvalue_variation",
                "lambda0",
                "max_link_tracking_error",
                "motor_energy",
                "window",
                "phases",
            ):
                assert point[key] == single.summary[key], key


def test_interrupted_sweep_resumes_to_identical_result(base, local, tmp_path):
    calls = []

    def stop_after_two(done, total):
        calls.append((done, total))
        if done >= 1.5 * base.duration:  # simulated system-seconds: half-way through the second point
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(base, K1, K2, out_dir=tmp_path, progress=stop_after_two, batch_size=1, num_threads=1)
    assert len(list((tmp_path / "points").glob("point_*.json"))) == 1
    seen = []
    resumed = run_sweep(
        base,
        K1,
        K2,
        out_dir=tmp_path,
        resume=True,
        batch_size=1,
        num_threads=1,
        progress=lambda d, t: seen.append(d),
    )
    # the progress bar counts simulated time; the finished point counts from the start
    assert seen[0] > base.duration and seen[-1] == pytest.approx(4 * base.duration, rel=1e-9)
    _assert_same(resumed, local)
    # a different grid in the same folder is refused
    with pytest.raises(ConfigurationError, match="different sweep"):
        run_sweep(base, K1, [350.0, 700.0], out_dir=tmp_path, resume=True, progress=False)


def test_process_pool_equals_local(base, local):
    with ProcessPoolExecutor(2) as ex:
        remote = run_sweep(base, K1, K2, executor=ex, progress=False, batch_size=1, num_threads=1)
    _assert_same(remote, local)


def test_dask_executor_equals_local(base, local):
    import distributed

    # processes=False with tcp on 127.0.0.1 (the default in-process transport rejects a host)
    with (
        distributed.LocalCluster(
            n_workers=1,
            threads_per_worker=2,
            processes=False,
            protocol="tcp",
            host="127.0.0.1",
            dashboard_address=None,
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        remote = run_sweep(
            base, K1, K2, executor=client.get_executor(), progress=False, batch_size=2, num_threads=1
        )
    _assert_same(remote, local)


def test_save_load_and_summary(local, tmp_path):
    save_sweep(local, tmp_path)
    save_sweep_maps(local, tmp_path)
    for name in ("sweep.npz", "summary.json", "alpha.png", "beta.png"):
        assert (tmp_path / name).stat().st_size > 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    best = local.argmax()
    i, j = best["i"], best["j"]
    assert best["alpha"] == np.max(local.alpha) == local.alpha[i, j]
    assert summary["argmax"]["k1"] == K1[i] and summary["argmax"]["k2"] == K2[j]
    assert summary["status_counts"]["ok"] == 4
    rho = summary["spearman_alpha_beta"]
    assert -1.0 <= rho <= 1.0
    loaded = load_sweep(tmp_path)
    _assert_same(loaded, local)
    np.testing.assert_array_equal(loaded.k1, K1)


def test_general_stiffness_list_and_failures(base):
    recs = run_points(base, [[400.0, 400.0]])
    assert recs[0].status == "ok" and recs[0].alpha > 1.0
    diverging = base.replace(duration=0.1, sea={"motor_inertia": 1e-3, "kd": 10.0})
    res = run_sweep(diverging, [100.0], [100.0, 800.0], progress=False)
    assert list(res.status.ravel()) == ["diverged", "diverged"]
    for reason in res.reasons.ravel():
        assert re.search(r"DivergenceError: simulation diverged at t=0\.0\d* s", reason), reason
    with pytest.raises(ConfigurationError, match="no grid point"):
        res.argmax()


def test_bad_inputs_are_named(base):
    with pytest.raises(ParameterError, match="START:STOP:COUNT"):
        parse_grid("100-800-36", "k1")
    with pytest.raises(ParameterError, match="'100:800:x'"):
        parse_grid("100:800:x", "k1")
    with pytest.raises(ParameterError, match="START:STOP:COUNT"):
        parse_grid("100:800:0", "k2")
    np.testing.assert_allclose(parse_grid("100:800:8"), np.linspace(100, 800, 8))
    timed = base.replace(schedule=DampingSchedule.excite_sustain_stop(amplitude=None, excite_duration=2.0))
    with pytest.raises(ConfigurationError, match="amplitude-triggered"):
        run_sweep(timed, K1, K2, progress=False)
    with pytest.raises(ParameterError, match="two distinct joints"):
        run_sweep(base, K1, K2, joints=(0, 0))
    with pytest.raises(ParameterError, match="out of range"):
        run_sweep(base, K1, K2, joints=(0, 5))
    with pytest.raises(ConfigurationError, match="work limit"):
        run_sweep(base, parse_grid("100:800:100000"), parse_grid("100:800:100000"), progress=False)


def test_cli_hooks(tmp_path, capsys):
    parser = argparse.ArgumentParser()
    cli_sweep.add_arguments(parser)
    args = parser.parse_args(
        [
            "--k1",
            "400:400:1",
            "--k2",
            "300:500:2",
            "--out",
            str(tmp_path),
            "--amplitude",
            "0.3",
            "--duration",
            "2.6",
        ]
    )
    assert cli_sweep.run(args) == 0
    out = capsys.readouterr().out
    assert "Spearman correlation of alpha with beta" in out and "argmax alpha" in out
    assert (tmp_path / "alpha.png").exists()
    loaded = load_sweep(tmp_path)
    assert loaded.alpha.shape == (1, 2) and np.all(loaded.status == "ok")
    bad = parser.parse_args(["--k1", "400", "--k2", "1:2:2", "--out", str(tmp_path)])
    with pytest.raises(ParameterError, match="--k1='400'"):
        cli_sweep.run(bad)


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 20000), st.integers(1, 16))
def test_balanced_batch_size_splits_the_grid_evenly(points, workers):
    from sea_pin.studies.sweep import balanced_batch_size

    size = balanced_batch_size(points, workers)
    batches = -(-points // size)
    rounds = -(-points // (workers * 512))
    assert 1 <= size <= 512
    # at most `rounds` batches per worker, and the batches are as large as they need to be
    assert batches <= workers * rounds
    assert size <= -(-points // (workers * rounds))


def test_cli_workers_equal_the_local_sweep(base, local, tmp_path):
    # `sea-pin sweep --workers 2`: a process pool with balanced batches, same bits as local
    parser = argparse.ArgumentParser()
    cli_sweep.add_arguments(parser)
    base.to_toml(tmp_path / "base.toml")
    args = parser.parse_args(
        [
            str(tmp_path / "base.toml"),
            "--k1",
            "300:600:2",
            "--k2",
            "350:650:2",
            "--out",
            str(tmp_path / "out"),
            "--workers",
            "2",
        ]
    )
    assert args.batch_size is None
    parsed = cli_sweep.experiment_from_args(args)
    assert parsed.resolved_schedule() == base.resolved_schedule()
    assert parsed.resolved_seed() == base.resolved_seed()
    assert cli_sweep.run(args) == 0
    _assert_same(load_sweep(tmp_path / "out"), local)
