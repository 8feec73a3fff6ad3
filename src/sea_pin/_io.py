"""Writing files so that a failure never leaves a half-written file or folder, in safe formats.

:func:`atomic_write` writes one file through a temporary sibling and an atomic rename;
:func:`atomic_output_dir` does the same for a whole output folder. The formats every result
file uses are written and read here: JSON (:func:`write_json`, :func:`read_json`, with
:func:`json_safe` for numpy values and undefined numbers) and ``.npz`` archives of plain
arrays (:func:`save_npz`, :func:`load_npz`: no pickled objects either way). The result types
are saved and loaded by :mod:`sea_pin.io`, which builds on these. Both create what they
write with the permissions of an ordinary ``open()`` (0666, or 0777 for folders, less the
process umask: typically 0644 and 0755), unlike :func:`tempfile.mkstemp` and
:func:`tempfile.mkdtemp`, which give 0600 and 0700.

Atomic means with respect to other processes and to this one failing or being killed: a
reader sees the old content or the new, never a part. A crash of the whole machine before
the page cache is flushed may still lose the new content (there is no ``fsync``).
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import secrets
import shutil
import zipfile
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from .errors import OutputExistsError

#: Attempts at a fresh random name before giving up (a clash is a 1-in-2^48 event).
_NAME_ATTEMPTS = 100


def _temp_sibling(path: Path, make: Callable[[Path], None]) -> Path:
    """Create a hidden sibling ``.NAME.<random>.tmp`` of ``path`` with ``make``; return it."""
    for _ in range(_NAME_ATTEMPTS):
        candidate = path.with_name(f".{path.name}.{secrets.token_hex(6)}.tmp")
        try:
            make(candidate)
        except FileExistsError:
            continue
        return candidate
    raise FileExistsError(f"no free temporary name beside {path} after {_NAME_ATTEMPTS} attempts")


def atomic_write(path: str | os.PathLike[str], write: Callable[[BinaryIO], object]) -> Path:
    """Write a file through a temporary file in the same folder and an atomic rename.

    Args:
        path: The file to (over)write; its folder must exist.
        write: Called with the temporary file opened for binary writing, e.g.
            ``lambda f: np.savez_compressed(f, **arrays)``.

    Returns:
        ``path`` as a :class:`~pathlib.Path`. The file has mode 0666 less the umask.
        If ``write`` raises, ``path`` is untouched and the temporary file removed.
    """
    target = Path(path)
    # os.open applies the umask to 0o666, as open() does; mkstemp would force 0o600.
    fds: list[int] = []

    def create(p: Path) -> None:
        fds.append(os.open(p, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), 0o666))

    tmp = _temp_sibling(target, create)
    try:
        with os.fdopen(fds[0], "wb") as fh:
            write(fh)
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return target


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """:func:`atomic_write` of ``text`` encoded as UTF-8."""
    data = text.encode("utf-8")
    return atomic_write(path, lambda f: f.write(data))


@contextlib.contextmanager
def atomic_output_dir(path: str | os.PathLike[str], *, replace: bool = False) -> Iterator[Path]:
    """Fill a temporary sibling folder, renamed to ``path`` only when the block succeeds.

    A failure in the block (any exception, including :class:`KeyboardInterrupt`) removes the
    temporary folder and leaves ``path`` as it was, so no half-written output folder is left.
    A process killed outright leaves only a hidden ``.NAME.<random>.tmp`` sibling.

    Args:
        path: The output folder to create. Missing parent folders are created.
        replace: Whether an existing non-empty folder at ``path`` may be replaced. An empty
            folder is always replaced; a file at ``path`` never is.

    Yields:
        The temporary folder (mode 0777 less the umask) to write the outputs into.

    Raises:
        OutputExistsError: ``path`` is a file, or a non-empty folder and ``replace`` is
            false. Checked before the block runs, so no work is done in vain.

    Example::

        with atomic_output_dir(args.out, replace=True) as tmp:
            atomic_write_text(tmp / "summary.json", text)
    """
    target = Path(path)
    _check_replaceable(target, replace)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temp_sibling(target, lambda p: p.mkdir(0o777))  # mkdir applies the umask
    try:
        yield tmp
        _check_replaceable(target, replace)  # the folder may have appeared meanwhile
        old: Path | None = None
        if target.is_dir():
            # rename() onto a non-empty folder fails: move the old one aside first.
            old = target.with_name(f".{target.name}.{secrets.token_hex(6)}.old")
            target.rename(old)
        try:
            tmp.rename(target)
        except BaseException:
            if old is not None:
                old.rename(target)
            raise
        if old is not None and old.is_symlink():
            old.unlink()
        elif old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _check_replaceable(target: Path, replace: bool) -> None:
    if target.is_dir():
        if replace or not any(target.iterdir()):
            return
        raise OutputExistsError(
            f"output folder {str(target)!r} exists and is not empty; choose another folder or remove it"
        )
    if target.exists() or target.is_symlink():
        raise OutputExistsError(
            f"output path {str(target)!r} exists and is not a folder; choose another path"
        )


# ------------------------------------------------------------------------ formats
def json_safe(obj: Any) -> Any:
    """Plain Python for JSON: arrays to lists, numpy scalars to numbers, non-finite floats to None."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, np.generic):
        return json_safe(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def json_text(obj: Any, *, indent: int | None = 2) -> str:
    """``obj`` as JSON text (:func:`json_safe` first: no NaN or Infinity in the file)."""
    return json.dumps(json_safe(obj), indent=indent, allow_nan=False)


def write_json(path: str | os.PathLike[str], obj: Any, *, indent: int | None = 2) -> Path:
    """Write ``obj`` as JSON (:func:`json_text`), atomically."""
    return atomic_write_text(path, json_text(obj, indent=indent))


def read_json(path: str | os.PathLike[str]) -> Any:
    """Read a JSON file (UTF-8)."""
    return json.loads(Path(path).read_text(encoding="utf-8"))


def save_npz(path: str | os.PathLike[str], arrays: Mapping[str, Any]) -> Path:
    """Write arrays as a compressed ``.npz``, atomically; the bytes depend only on the arrays.

    Every entry is a plain array (``allow_pickle=False``: object arrays are refused) stored with
    a fixed timestamp, so the same arrays always give the same file.
    """

    def write(fh: BinaryIO) -> None:
        with zipfile.ZipFile(fh, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            for key, value in arrays.items():
                buf = io.BytesIO()
                np.lib.format.write_array(buf, np.asanyarray(value), allow_pickle=False)
                info = zipfile.ZipInfo(f"{key}.npy", date_time=(1980, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                zf.writestr(info, buf.getvalue())

    return atomic_write(path, write)


def load_npz(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """Every array of an ``.npz`` file, read without unpickling anything."""
    with np.load(Path(path), allow_pickle=False) as z:
        return {k: z[k] for k in z.files}
