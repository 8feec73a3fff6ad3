"""How the engine's per-system inner loops are compiled (numba).

The kernels (in the modules they serve, compiled by :func:`jit`) are plain loops over
systems written once and used for a batch of one and for a batch of thousands alike, so that
a system's bits never depend on its batch: they run in a fixed order, without ``fastmath``
(no reassociation, no contraction into fused multiply-adds), and numba compiles the same
code whatever the batch size. A kernel writes no physics of its own: it calls the one
function of an equation marked :func:`jitable` (e.g. the plant's
:func:`~sea_pin.dynamics.plant.spring_torque`, the RK4 formulas of
:mod:`sea_pin.dynamics.rk4`, :mod:`sea_pin.dynamics.energy`'s power formulas: plain
arithmetic, run by Python on numpy arrays and compiled into the kernels that call them).

Compiled code is cached beside the sources (numba's ``cache=True``; under
``NUMBA_CACHE_DIR`` when that is set): the first use on a new machine compiles for a few
seconds, later processes load it. numba's own cache checks only the kernel's file, but a
kernel compiles in the functions and constants of the modules it imports; so the cache of a
kernel made by :func:`jit` is keyed by the contents of its module and of every module of its
package that module imports, directly or through others (:func:`kernel_sources`). Editing
any of them recompiles the kernel at its next use.
"""

from __future__ import annotations

import ast
import hashlib
import os
import sys
from collections.abc import Callable
from functools import cache
from pathlib import Path
from typing import Any, TypeVar

import numba
import numba.extending
from numba.core import caching, config

F = TypeVar("F", bound=Callable[..., Any])


def jitable(fn: F) -> F:
    """``fn`` unchanged for Python callers, and compiled into the kernels that call it."""
    numba.extending.register_jitable(fn)
    return fn


def jit(fn: F) -> F:
    """``fn`` compiled by numba in nopython mode: cached, GIL released, strict IEEE arithmetic.

    The cache is keyed by the sources the kernel compiles in (:func:`kernel_sources`).
    """
    _register(fn)
    return numba.njit(cache=True, nogil=True, fastmath=False, error_model="numpy")(fn)  # type: ignore[return-value]


def vectorize(signatures: list[str]) -> Callable[[F], Any]:
    """``numba.vectorize(signatures)``: a compiled ufunc, cached like the kernels of :func:`jit`."""

    def make(fn: F) -> Any:
        _register(fn)
        return numba.vectorize(signatures, cache=True)(fn)

    return make


# ------------------------------------------------------------------ the cache key
#: Kernels made by :func:`jit` and :func:`vectorize`: id of the code object -> (the code object,
#: the name of the module that defines it). By identity: equal code in another file is another kernel.
_KERNELS: dict[int, tuple[Any, str]] = {}


def _register(fn: Callable[..., Any]) -> None:
    _KERNELS[id(fn.__code__)] = (fn.__code__, fn.__module__)


def kernel_modules() -> set[str]:
    """The modules that define kernels of :func:`jit` (those imported so far)."""
    return {module for _, module in _KERNELS.values()}


def _module_file(name: str) -> Path | None:
    """The source file of module ``name`` of an imported top-level package (``None`` if there is none).

    Found from the package's folder, so a module that is not imported yet is found too.
    """
    top, _, rest = name.partition(".")
    package = sys.modules.get(top)
    init = getattr(package, "__file__", None)
    if init is None:
        return None
    base = Path(init).resolve().parent.joinpath(*rest.split(".")) if rest else Path(init).resolve().parent
    for candidate in (base.with_suffix(".py"), base / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


@cache
def _imported_modules(name: str, path: Path) -> frozenset[str]:
    """Names of the modules of ``name``'s top-level package that its source imports (at any depth)."""
    top = name.partition(".")[0]
    parts = (name if path.name == "__init__.py" else name.rpartition(".")[0]).split(".")
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
        if isinstance(node, ast.ImportFrom):
            head = parts[: len(parts) - (node.level - 1)] if node.level else []
            base = ".".join(head + ([node.module] if node.module else []))
            if base.partition(".")[0] == top:  # the module, and the names that are modules of it
                out.update([base, *(f"{base}.{a.name}" for a in node.names)])
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.partition(".")[0] == top)
    return frozenset(out)


@cache
def kernel_sources(module: str) -> tuple[Path, ...]:
    """The source files a kernel of ``module`` may compile in, sorted.

    Its own file and every file of its top-level package that it imports, directly or through
    the modules it imports (a superset of what numba compiles into it: the jitable functions
    and the global constants it reads).
    """
    seen: dict[str, Path] = {}
    todo = [module]
    while todo:
        name = todo.pop()
        path = None if name in seen else _module_file(name)
        if path is not None:
            seen[name] = path
            todo.extend(_imported_modules(name, path))
    return tuple(sorted(set(seen.values())))


@cache
def source_digest(module: str) -> str:
    """SHA-256 of the contents of :func:`kernel_sources` (with their names): the cache key."""
    digest = hashlib.sha256()
    for path in kernel_sources(module):
        digest.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


class _Digest:
    """A kernel's cache stamp: :func:`source_digest`, computed when numba first compares or saves it.

    numba asks for the stamp when a kernel is decorated, at import; deferring the digest to the
    kernel's first use keeps ``import sea_pin`` from reading its sources. Saved as the plain
    digest string.
    """

    def __init__(self, module: str) -> None:
        self.module = module

    def __str__(self) -> str:
        return source_digest(self.module)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, str | _Digest) and str(self) == str(other)

    def __ne__(self, other: object) -> bool:
        return not self == other

    def __hash__(self) -> int:
        return hash(str(self))

    def __reduce__(self) -> tuple[type[str], tuple[str]]:
        return str, (str(self),)


class DependencyCacheLocator(caching.InTreeCacheLocator):
    """numba's cache beside the sources (or under ``NUMBA_CACHE_DIR``) for the kernels of :func:`jit`.

    A cached kernel is fresh only while every source it compiles in is unchanged
    (:func:`source_digest`).
    """

    def __init__(self, py_func: Any, py_file: str) -> None:
        super().__init__(py_func, py_file)
        self._module = _KERNELS[id(py_func.__code__)][1]
        folder = getattr(config, "CACHE_DIR", "")  # NUMBA_CACHE_DIR
        if folder:
            self._cache_path = os.path.join(folder, self.get_suitable_cache_subpath(py_file))

    def get_source_stamp(self) -> Any:
        """The digest of the kernel's sources (:class:`_Digest`) instead of its own file's time and size."""
        return _Digest(self._module)

    @classmethod
    def from_function(cls, py_func: Any, py_file: str) -> Any:
        """A locator for the kernels of :func:`jit` only (other functions: numba's own)."""
        code = getattr(py_func, "__code__", None)
        if _KERNELS.get(id(code), (None,))[0] is not code:
            return None
        return super().from_function(py_func, py_file)


if DependencyCacheLocator not in caching.CacheImpl._locator_classes:
    caching.CacheImpl._locator_classes.insert(0, DependencyCacheLocator)
