"""``sea-pin init-params``: a complete, commented parameter file for any robot."""

from __future__ import annotations

import argparse

import numpy as np

from ..studies.scaffold import (
    DEFAULT_DAMPING_RATIO,
    DEFAULT_FREQUENCY,
    DEFAULT_INERTIA_RATIO,
    DEFAULT_LOOP_MARGIN,
    write_parameter_file,
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``sea-pin init-params``."""
    p.add_argument(
        "robot",
        metavar="ROBOT",
        help="an example-robot-data name (e.g. ur10, double_pendulum, z1) or a .urdf path",
    )
    p.add_argument(
        "--out", required=True, metavar="FILE", help="parameter file to write (required; never overwritten)"
    )
    p.add_argument(
        "--frequency",
        type=float,
        default=DEFAULT_FREQUENCY,
        metavar="HZ",
        help="target first intrinsic frequency at q* [Hz] that sets the stiffness "
        f"(default: {DEFAULT_FREQUENCY:g})",
    )
    p.add_argument(
        "--damping-ratio",
        type=float,
        default=DEFAULT_DAMPING_RATIO,
        metavar="ZETA",
        help=f"spring damping ratio of each joint alone [-] (default: {DEFAULT_DAMPING_RATIO:g})",
    )
    p.add_argument(
        "--inertia-ratio",
        type=float,
        default=DEFAULT_INERTIA_RATIO,
        metavar="R",
        help="motor inertia B as a share of the joint's link inertia M_ii(q*) [-] "
        f"(default: {DEFAULT_INERTIA_RATIO:g})",
    )
    p.add_argument(
        "--loop-margin",
        type=float,
        default=DEFAULT_LOOP_MARGIN,
        metavar="M",
        help="motor-loop bandwidth sqrt(K_P/B) as a multiple of the fastest intrinsic mode [-] "
        f"(default: {DEFAULT_LOOP_MARGIN:g})",
    )


def run(args: argparse.Namespace) -> int:
    """``sea-pin init-params``: write the file and say what was chosen."""
    sc = write_parameter_file(
        args.robot,
        args.out,
        frequency=args.frequency,
        damping_ratio=args.damping_ratio,
        inertia_ratio=args.inertia_ratio,
        loop_margin=args.loop_margin,
    )
    print(f"wrote {args.out}: {sc.name}, {len(sc.joints)} elastic joints {list(sc.joints)}")
    for joint, why in sc.locked_reasons.items():
        print(f"  locked {joint} = {sc.locked_joints[joint]} ({why})")
    print(f"  q* = {np.round(sc.q_star, 4).tolist()} rad: {sc.rest_rule}")
    print(
        f"  stiffness {sc.stiffness.tolist()} Nm/rad: first mode {sc.frequencies_hz[0]:.3g} Hz "
        f"(target {sc.frequency:g} Hz), fastest {sc.frequencies_hz[-1]:.3g} Hz"
    )
    for note in sc.notes:
        print(f"  note: {note}")
    print(f"next: sea-pin modes --robot {args.out}")
    return 0
