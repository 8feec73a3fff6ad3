"""`sea-pin view`: command-line front end of :mod:`sea_pin.views.meshcat`."""

from __future__ import annotations

import argparse

from ..views.meshcat import SeaViewer, load_target


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``sea-pin view``."""
    parser.add_argument("target", metavar="EXPERIMENT.toml | RESULT_DIR",
                        help="experiment file (run first) or a result folder (trajectory.npz, "
                             "summary.json)")
    parser.add_argument("--html", metavar="OUT.html",
                        help="write one standalone page that plays offline, with a legend, a time "
                             "slider and the run's time (default: play the run in a live viewer on "
                             "127.0.0.1)")
    parser.add_argument("--fps", type=float, default=30.0, help="animation frames per second")
    parser.add_argument("--speed", type=float, default=1.0, help="playback speed (1 = real time)")
    parser.add_argument("--robot",
                        help="draw on this robot instead of the recorded one (default: the "
                             "recorded robot)")
    parser.add_argument("--no-wait", action="store_true",
                        help="live view: start playing without waiting for a browser")


def run(args: argparse.Namespace) -> int:
    """Run ``sea-pin view``; returns the exit code."""
    result, robot = load_target(args.target, args.robot)
    if args.html:
        with SeaViewer(robot) as viewer:
            out = viewer.export_html(result, args.html, fps=args.fps, speed=args.speed)
        print(f"wrote {out} ({out.stat().st_size} bytes); open it in any browser")
        return 0
    with SeaViewer(robot) as viewer:
        print(f"meshcat viewer: {viewer.url}")
        if not args.no_wait:
            print("waiting for a browser to connect ...")
            viewer.viewer.wait()
        viewer.play(result, speed=args.speed, fps=args.fps)
    return 0

