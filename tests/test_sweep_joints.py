"""Issue 15's check: ``sea-pin sweep --joints`` on the UR5 over two of its six joints agrees point
by point with single runs of the same stiffness (the other joints at their file values)."""

from __future__ import annotations

import numpy as np

import sea_pin
from sea_pin.cli import main
from sea_pin.io import load_sweep
from sea_pin.laws.generator import Seed

#: Short runs: a quick excitation (xi = -0.5 from a 0.02 rad/s seed) to 0.05 rad, one sustain
#: period; 2.5 s covers both and the start of the stop phase.
SCHEDULE = sea_pin.DampingSchedule.excite_sustain_stop(-0.5, amplitude=0.05, sustain_periods=1)
JOINTS = ("shoulder_lift_joint", "elbow_joint")
K1, K2 = (300.0, 600.0), (250.0,)
#: Numbers of a summary compared between a sweep point and its single run (all of them are
#: the same bits: the point runs in a batch, the single run alone, with the same substeps).
KEYS = ("status", "lambda0", "alpha", "beta", "eigenvalue_variation", "max_link_tracking_error",
        "max_motor_tracking_error", "motor_energy", "motor_energy_abs", "window", "max_amplitude",
        "sustain_amplitude", "stiffness", "limits", "phases")


def test_sweep_over_two_ur5_joints_agrees_with_single_runs(tmp_path):
    ur5 = sea_pin.load_robot("ur5")
    base = sea_pin.Experiment(robot="ur5", duration=2.5, schedule=SCHEDULE, seed=Seed(epsilon=0.02))
    base.to_toml(tmp_path / "base.toml")
    out = tmp_path / "sweep"
    assert main(["sweep", str(tmp_path / "base.toml"), "--joints", ",".join(JOINTS),
                 "--k1", f"{K1[0]}:{K1[1]}:2", "--k2", f"{K2[0]}:{K2[0]}:1", "--out", str(out)]) == 0
    sweep = load_sweep(out)
    assert sweep.joints == (1, 2) and sweep.shape == (2, 1)
    substeps = sweep.experiment["substeps"]
    for i, k1 in enumerate(K1):
        stiffness = ur5.params.stiffness.copy()
        stiffness[[1, 2]] = k1, K2[0]
        experiment = base.replace(substeps=substeps, sea={"stiffness": stiffness.tolist()})
        single = sea_pin.run_experiment(experiment)
        point = sweep.point(i, 0)
        assert point.status == "ok", point.reason
        np.testing.assert_array_equal(point.stiffness, stiffness)  # the other joints keep 360, 38, 40, 2.7
        for key in KEYS:
            assert point.summary[key] == single.summary[key], key
        assert np.isfinite(point.alpha) and point.alpha > 1.0
    # the two points differ: the sweep did change the swept joint
    assert sweep.point(0, 0).lambda0 != sweep.point(1, 0).lambda0
