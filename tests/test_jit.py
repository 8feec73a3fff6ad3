"""sea_pin._jit: compiled kernels, and a cache keyed by every source a kernel compiles in."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import sea_pin
from sea_pin._jit import kernel_modules, kernel_sources, source_digest

FORMULA = "from sea_pin._jit import jitable\n\n\n@jitable\ndef f(x):\n    return x + {}\n"
SCALE = "SCALE = {}\n"
KERNEL = ("from sea_pin._jit import jit\n\nfrom .formula import f\nfrom .scale import SCALE\n\n\n"
          "@jit\ndef k(x):\n    return SCALE * f(x)\n")
PLAIN = ("import numba\n\nfrom .formula import f\nfrom .scale import SCALE\n\n\n"
         "@numba.njit(cache=True)\ndef k(x):\n    return SCALE * f(x)\n")


def _package(root: Path, add: float, scale: float) -> None:
    pkg = root / "kpkg"
    pkg.mkdir(exist_ok=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "formula.py").write_text(FORMULA.format(add))
    (pkg / "scale.py").write_text(SCALE.format(scale))
    (pkg / "kernel.py").write_text(KERNEL)
    (pkg / "plain.py").write_text(PLAIN)


def _run(root: Path) -> tuple[list[float], str]:
    """(ours, plain numba's) k(1.0) in a fresh process, and numba's cache log."""
    code = "import kpkg.kernel, kpkg.plain; print(kpkg.kernel.k(1.0), kpkg.plain.k(1.0))"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(root), str(Path(sea_pin.__file__).parents[1])]),
           "NUMBA_DEBUG_CACHE": "1"}
    env.pop("NUMBA_CACHE_DIR", None)
    proc = subprocess.run([sys.executable, "-c", code], cwd=root, env=env, capture_output=True, text=True,
                          check=True)
    *log, last = proc.stdout.strip().splitlines()
    return [float(x) for x in last.split()], "\n".join(log)


def test_a_kernel_recompiles_when_a_module_it_compiles_in_changes(tmp_path):
    _package(tmp_path, 1.0, 1.0)
    assert _run(tmp_path)[0] == [2.0, 2.0]  # compiled and cached by both
    values, log = _run(tmp_path)
    assert values == [2.0, 2.0] and "data loaded" in log  # both loaded from the cache
    # the jitable formula changes in its own module; the kernels' files do not
    (tmp_path / "kpkg" / "formula.py").write_text(FORMULA.format(5.0))
    assert _run(tmp_path)[0] == [6.0, 2.0]  # plain numba keeps the stale kernel; ours recompiles
    # a global constant compiled in from another module
    (tmp_path / "kpkg" / "scale.py").write_text(SCALE.format(3.0))
    assert _run(tmp_path)[0][0] == 18.0


def test_the_sources_of_the_engine_kernels_are_what_they_compile_in():
    names = {m: {p.relative_to(Path(sea_pin.__file__).parent).as_posix() for p in kernel_sources(m)}
             for m in kernel_modules()}
    # the plant's RK4 stages compile in the RK4 formulas; the energy kernels the power formulas
    assert {"dynamics/plant.py", "dynamics/rk4.py"} <= names["sea_pin.dynamics.plant"]
    assert {"engine/metrics.py", "dynamics/energy.py"} <= names["sea_pin.engine.metrics"]
    assert {"dynamics/ramps.py", "dynamics/oscillator.py"} <= names["sea_pin.dynamics.ramps"]
    assert "dynamics/envelope.py" in names["sea_pin.dynamics.envelope"]
    # and nothing of a higher layer or of another package
    assert not any(p.startswith(("views/", "cli/", "studies/")) for files in names.values() for p in files)
    assert len(source_digest("sea_pin.dynamics.plant")) == 64
