"""Known-answer cases shared by the tests: hand-written formulas, independent of the library."""

from __future__ import annotations

from pathlib import Path

import numpy as np

#: Table 1 of the paper, plus the assumed link-1 length 2 * CoM_1.
TABLE1 = {
    "paper-sim": {"m": (5.0, 5.0), "c": (0.166, 0.166), "J": (0.1386, 0.1386), "l1": 0.332},
    "paper-hw": {"m": (0.066, 0.118), "c": (0.042, 0.012), "J": (0.00021, 0.00009), "l1": 0.084},
}


def planar_two_link_mass_matrix(q: np.ndarray, m, c, J, l1: float) -> np.ndarray:
    """Analytic M(q) of a planar 2-link arm; J_i about the joint axes (parallel axis included once)."""
    c2 = np.cos(q[1])
    h = m[1] * l1 * c[1] * c2
    m11 = J[0] + J[1] + m[1] * l1**2 + 2.0 * h
    m12 = J[1] + h
    return np.array([[m11, m12], [m12, J[1]]])


def write_one_joint_sea(
    folder: Path,
    *,
    mass: float,
    com: float,
    J: float,
    K: float,
    B: float,
    D: float = 0.0,
    name: str = "one_joint",
) -> Path:
    """A single horizontal revolute link with one SEA; returns the parameter file path."""
    izz = J - mass * com**2
    urdf = f"""<?xml version="1.0"?>
<robot name="{name}">
  <link name="base"/>
  <joint name="joint1" type="revolute">
    <parent link="base"/><child link="link1"/>
    <origin xyz="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.14" upper="3.14" effort="100" velocity="100"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="{com} 0 0"/><mass value="{mass}"/>
      <inertia ixx="{izz}" ixy="0" ixz="0" iyy="{izz}" iyz="0" izz="{izz}"/>
    </inertial>
  </link>
</robot>
"""
    (folder / f"{name}.urdf").write_text(urdf)
    toml = f"""name = "{name}"
urdf = "{name}.urdf"
[sea]
stiffness = [{K}]
damping = [{D}]
motor_inertia = [{B}]
[controller]
kp = [1000.0]
"""
    path = folder / f"{name}.toml"
    path.write_text(toml)
    return path


def fft_peak_hz(t: np.ndarray, x: np.ndarray, pad: int = 8) -> float:
    """Frequency [Hz] of the largest spectral peak of x(t), Hann window, parabolic interpolation."""
    x = np.asarray(x, float) - np.mean(x)
    n = len(x) * pad
    spec = np.abs(np.fft.rfft(x * np.hanning(len(x)), n))
    freqs = np.fft.rfftfreq(n, t[1] - t[0])
    k = int(np.argmax(spec[1:])) + 1
    a, b, c = np.log(spec[k - 1 : k + 2] + 1e-300)
    shift = 0.5 * (a - c) / (a - 2 * b + c)
    return float(freqs[k] + shift * (freqs[1] - freqs[0]))


def passive_run(robot, x0, duration: float, substeps: int, torque=None):
    """(t, x) of the plant alone from the rest state x0 (zero velocities) under a constant torque.

    Runs the engine with the passive law; x is (T, 4n).
    """
    from sea_pin import Passive, simulate

    n = robot.n
    x0 = np.asarray(x0, float)
    assert not np.any(x0[n : 2 * n]) and not np.any(x0[3 * n :]), "passive runs start at rest"
    res = simulate(robot, Passive(x0[:n], x0[2 * n : 3 * n], np.zeros(n) if torque is None else torque),
                   duration, substeps=substeps)
    return res.t, np.concatenate((res.q, res.dq, res.theta, res.dtheta), axis=1)
