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

F = TypeVar("F", bound=Callable[..., Any])


def jitable(fn: F) -> F:
    """``fn`` unchanged for Python callers, and compiled into the kernels that call it."""
    numba.extending.register_jitable(fn)
    return fn


def jit(fn: F) -> F:
    """``fn`` compiled by numba in nopython mode: cached, GIL released, strict IEEE arithmetic."""
    return numba.njit(cache=True, nogil=True, fastmath=False, error_model="numpy")(fn)  # type: ignore[return-value]
