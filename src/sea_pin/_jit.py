"""Compiled loops (numba) for the engine's per-system inner work.

The kernels here are plain loops over systems written once and used for a batch of one and
for a batch of thousands alike, so that a system's bits never depend on its batch: they run
in a fixed order, without ``fastmath`` (no reassociation, no contraction into fused
multiply-adds), and numba compiles the same code whatever the batch size. Physics is not
written here: a kernel applies precomputed maps, or calls the one function of an equation
marked :func:`jitable` (e.g. :mod:`sea_pin.dynamics.energy`'s power formulas: plain
arithmetic, run by Python on numpy arrays and compiled into a kernel that calls them).

Compiled code is cached beside the sources (numba's ``cache=True``): the first use on a new
machine compiles for a few seconds, later processes load it. numba checks only the kernel's
own file for changes: after editing a :func:`jitable` function in another module, remove the
``__pycache__/*.nbi``/``*.nbc`` files (or set ``NUMBA_CACHE_DIR`` to a new folder).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

import numba
import numba.extending
import numpy as np

F = TypeVar("F", bound=Callable[..., Any])


def jitable(fn: F) -> F:
    """``fn`` unchanged for Python callers, and compiled into the kernels that call it."""
    numba.extending.register_jitable(fn)
    return fn


def jit(fn: F) -> F:
    """``fn`` compiled by numba in nopython mode: cached, GIL released, strict IEEE arithmetic."""
    return numba.njit(cache=True, nogil=True, fastmath=False, error_model="numpy")(fn)  # type: ignore[return-value]


@jit
def sparse_apply(  # pragma: no cover (compiled)
    values: np.ndarray, cols: np.ndarray, rows: np.ndarray, src: np.ndarray, dst: np.ndarray, col: int
) -> None:
    """dst[b, col + r] = sum over p in rows[r]..rows[r+1] of values[b, p] src[b, cols[p]], for every system b.

    A batch of matrices with one sparsity pattern (compressed rows: ``rows`` (R + 1,) offsets into
    ``cols``), each system its own ``values`` (B, nnz); a system's terms are added in the
    pattern's order. Four systems run side by side (four independent sums keep the adder busy;
    2x faster for large batches), the rest one by one: the same operations on each system's
    numbers either way. src and dst may be the same array when the written columns are not read.
    """
    nb = values.shape[0]
    nrows = rows.shape[0] - 1
    b = 0
    while b + 4 <= nb:
        for r in range(nrows):
            a0 = a1 = a2 = a3 = 0.0
            for p in range(rows[r], rows[r + 1]):
                c = cols[p]
                a0 += values[b, p] * src[b, c]
                a1 += values[b + 1, p] * src[b + 1, c]
                a2 += values[b + 2, p] * src[b + 2, c]
                a3 += values[b + 3, p] * src[b + 3, c]
            dst[b, col + r] = a0
            dst[b + 1, col + r] = a1
            dst[b + 2, col + r] = a2
            dst[b + 3, col + r] = a3
        b += 4
    while b < nb:
        for r in range(nrows):
            acc = 0.0
            for p in range(rows[r], rows[r + 1]):
                acc += values[b, p] * src[b, cols[p]]
            dst[b, col + r] = acc
        b += 1
