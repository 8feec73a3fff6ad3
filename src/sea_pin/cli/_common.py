"""Helpers shared by the sub-commands: argument types, the robot options, output folders, progress."""

from __future__ import annotations

import argparse
import contextlib
import fnmatch
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from .._io import atomic_output_dir
from .._validation import parse_float_list
from ..dynamics.model import FALLBACK_AMPLITUDE
from ..dynamics.robots import bundled_robot_names, robot_defaults
from ..errors import OutputExistsError, SeaPinError


def floats(name: str) -> Any:
    """An argparse ``type`` reading ``"1,2.5,3"``, whose errors name the flag ``name``."""
    def parse(text: str) -> list[float]:
        try:
            return parse_float_list(text, name)
        except SeaPinError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    return parse


def default_amplitudes() -> str:
    """The bundled robots' default amplitude targets, for help texts: "paper-sim 0.5, ..., other robots 0.2".

    Read from each robot's parameter file (``[defaults] amplitude``), the one place they are written.
    """
    given = [f"{name} {robot_defaults(name).amplitude_or():g}" for name in bundled_robot_names()]
    return ", ".join([*given, f"other robots {FALLBACK_AMPLITUDE:g}"])


def add_robot_argument(p: argparse.ArgumentParser, *, default: str | None = None,
                       default_robot: str | None = None) -> None:
    """The ``--robot`` option; ``default_robot`` words its default (default: ``default``)."""
    p.add_argument(
        "--robot",
        default=default,
        help=f"bundled robot ({', '.join(bundled_robot_names())}) or a .toml/.urdf path "
        f"(default: {default_robot or default})",
    )


def add_stiffness_argument(p: argparse.ArgumentParser, *, note: str = "") -> None:
    """The ``--stiffness`` option; ``note`` is added to its help."""
    p.add_argument(
        "--stiffness",
        type=floats("--stiffness"),
        metavar="K1,K2,...",
        help=f"spring stiffness per joint [Nm/rad]{note} (default: the robot's parameter file)",
    )


def add_robot_arguments(
    p: argparse.ArgumentParser, *, default_robot: str = "the experiment file's robot, else paper-sim"
) -> None:
    """The ``--robot`` and ``--stiffness`` options; ``default_robot`` words ``--robot``'s default."""
    add_robot_argument(p, default_robot=default_robot)
    add_stiffness_argument(p)


@contextlib.contextmanager
def output_folder(path: str | os.PathLike[str], command: str, marker: str,
                  patterns: Sequence[str]) -> Iterator[Path]:
    """The ``--out`` folder of a command, written atomically (:func:`~sea_pin._io.atomic_output_dir`).

    The command writes into the yielded temporary folder, renamed to ``path`` when the block
    succeeds; a failure leaves ``path`` as it was. An existing non-empty folder is replaced
    only when it is an earlier output of the same command: it holds ``marker`` and nothing
    that ``patterns`` (the names the command writes, shell-style) do not match. So a rerun
    overwrites its own results, but ``--out ~`` or a folder of other files is refused before
    any work starts.

    Args:
        path: The ``--out`` value.
        command: The sub-command, for the message.
        marker: A file every output of the command holds (e.g. ``summary.json``).
        patterns: Names of everything the command may write.

    Raises:
        OutputExistsError: ``path`` is a file or a folder of other files.
    """
    target = Path(path).expanduser().resolve()
    replace = False
    if target.is_dir():
        names = sorted(p.name for p in target.iterdir())
        if names:
            foreign = [n for n in names if not any(fnmatch.fnmatchcase(n, pat) for pat in patterns)]
            if marker not in names or foreign:
                odd = foreign or names
                shown = ", ".join(repr(n) for n in odd[:3]) + (", ..." if len(odd) > 3 else "")
                raise OutputExistsError(
                    f"--out {str(path)!r} is a folder that holds {shown}, not an earlier 'sea-pin {command}' "
                    f"output (which holds {marker}); choose a new or empty folder, or remove it")
            replace = True
    with atomic_output_dir(target, replace=replace) as tmp:
        yield tmp


def show_progress() -> bool:
    """Whether to draw progress bars: stderr is a terminal and the ``CI`` variable is unset."""
    return sys.stderr.isatty() and not os.environ.get("CI")


def progress_bar(total: float | None, unit: str, desc: str) -> Any:
    """A tqdm bar on stderr when :func:`show_progress`, else ``None``."""
    if not show_progress():
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit=unit, unit_scale=True, desc=desc, file=sys.stderr, dynamic_ncols=True)


def echo_with(bar: Any, replace: tuple[str, str] | None = None) -> Callable[[str], None]:
    """A printer of progress messages that keeps ``bar`` (or ``None``) below them.

    ``replace`` = (old, new) rewrites a temporary output path into the final one.
    """
    def echo(message: str) -> None:
        if replace is not None:
            message = message.replace(*replace)
        if bar is None:
            print(message, flush=True)
        else:
            bar.write(message)

    return echo
