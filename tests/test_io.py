"""sea_pin._io: atomic files and output folders with ordinary permissions."""

import os
import stat
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from sea_pin._io import atomic_output_dir, atomic_write, atomic_write_text
from sea_pin.errors import OutputExistsError, SeaPinError


@pytest.fixture(params=[0o022, 0o077, 0o002])
def umask(request):
    old = os.umask(request.param)
    yield request.param
    os.umask(old)


def mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


def siblings(path):
    """Everything in path's folder except path itself (temporary leftovers)."""
    return sorted(p.name for p in path.parent.iterdir() if p != path)


# ------------------------------------------------------------------------ atomic_write
def test_atomic_write_gives_the_permissions_of_open(tmp_path, umask):
    path = atomic_write(tmp_path / "a.json", lambda f: f.write(b"{}"))
    assert path == tmp_path / "a.json" and path.read_bytes() == b"{}"
    with open(tmp_path / "plain", "wb"):
        pass
    assert mode(path) == mode(tmp_path / "plain") == 0o666 & ~umask
    assert siblings(path) == ["plain"]


def test_atomic_write_replaces_and_writes_numpy(tmp_path):
    path = tmp_path / "t.npz"
    atomic_write(path, lambda f: np.savez_compressed(f, x=np.arange(3)))
    atomic_write(path, lambda f: np.savez_compressed(f, x=np.arange(4)))
    with np.load(path) as z:
        np.testing.assert_array_equal(z["x"], np.arange(4))
    assert atomic_write_text(tmp_path / "r.md", "β = 0.33\n").read_text(encoding="utf-8") == "β = 0.33\n"
    assert siblings(path) == ["r.md"]


@pytest.mark.parametrize("exc", [ValueError("half-way"), KeyboardInterrupt()])
def test_a_failure_mid_write_leaves_the_old_file_and_no_temporary(tmp_path, exc):
    path = tmp_path / "summary.json"
    path.write_text("old")

    def write(f):
        f.write(b"new, half")
        raise exc

    with pytest.raises(type(exc)):
        atomic_write(path, write)
    assert path.read_text() == "old"
    assert siblings(path) == []


# ------------------------------------------------------------------ atomic_output_dir
def test_output_dir_appears_whole_with_normal_permissions(tmp_path, umask):
    out = tmp_path / "deep" / "run"
    with atomic_output_dir(out) as tmp:
        assert tmp.parent == out.parent and tmp.name.startswith(".run.") and tmp.is_dir()
        assert not out.exists()
        atomic_write_text(tmp / "summary.json", "{}")
        (tmp / "sub").mkdir()
    assert sorted(p.name for p in out.iterdir()) == ["sub", "summary.json"]
    assert mode(out) == mode(out / "sub") == 0o777 & ~umask
    assert mode(out / "summary.json") == 0o666 & ~umask
    assert siblings(out) == []


@pytest.mark.parametrize("exc", [RuntimeError("failed mid-write"), KeyboardInterrupt()])
def test_a_failure_leaves_no_output_folder(tmp_path, exc):
    out = tmp_path / "run"
    with pytest.raises(type(exc)), atomic_output_dir(out) as tmp:
        atomic_write_text(tmp / "trajectory.npz", "part")
        raise exc
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_a_failure_keeps_the_folder_it_would_have_replaced(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "summary.json").write_text("previous run")
    with pytest.raises(RuntimeError), atomic_output_dir(out, replace=True) as tmp:
        (tmp / "summary.json").write_text("half")
        raise RuntimeError
    assert [p.name for p in tmp_path.iterdir()] == ["run"]
    assert (out / "summary.json").read_text() == "previous run"


def test_existing_folder_is_replaced_only_when_allowed(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "old.txt").write_text("old")
    ran = []
    with pytest.raises(OutputExistsError, match=r"output folder '.*run' exists and is not empty"):
        with atomic_output_dir(out):
            ran.append(True)
    assert ran == []  # refused before any work
    assert (out / "old.txt").read_text() == "old"
    with atomic_output_dir(out, replace=True) as tmp:
        (tmp / "new.txt").write_text("new")
    assert [p.name for p in out.iterdir()] == ["new.txt"]
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_an_empty_folder_or_a_file_at_the_path(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    with atomic_output_dir(empty) as tmp:
        (tmp / "a").write_text("a")
    assert [p.name for p in empty.iterdir()] == ["a"]
    file = tmp_path / "file"
    file.write_text("x")
    with pytest.raises(OutputExistsError, match="exists and is not a folder") as info:
        with atomic_output_dir(file, replace=True):
            pass
    assert isinstance(info.value, SeaPinError) and isinstance(info.value, FileExistsError)
    assert file.read_text() == "x"


def test_a_folder_appearing_during_the_run_is_not_clobbered(tmp_path):
    out = tmp_path / "run"
    with pytest.raises(OutputExistsError), atomic_output_dir(out) as tmp:
        (tmp / "mine").write_text("mine")
        out.mkdir()
        (out / "theirs").write_text("theirs")
    assert [p.name for p in out.iterdir()] == ["theirs"]
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_a_killed_process_leaves_no_output_folder(tmp_path):
    out = tmp_path / "run"
    code = textwrap.dedent(f"""
        import os, signal
        from sea_pin._io import atomic_output_dir, atomic_write_text
        with atomic_output_dir({str(out)!r}) as tmp:
            atomic_write_text(tmp / "summary.json", "{{}}")
            os.kill(os.getpid(), signal.SIGKILL)
    """)
    res = subprocess.run([sys.executable, "-c", code], capture_output=True)
    assert res.returncode == -9
    assert not out.exists()
    leftovers = [p.name for p in tmp_path.iterdir()]
    assert len(leftovers) == 1 and leftovers[0].startswith(".run.") and leftovers[0].endswith(".tmp")
