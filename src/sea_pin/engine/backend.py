"""How the engine calls Pinocchio: one small object per batch of systems.

Every rigid-body term of a closed-loop run goes through a :class:`Backend`: the plant's link
accelerations (ABA, at every RK4 stage), and the batched inverse dynamics (RNEA) and mass
matrices that the laws and the metrics evaluate for whole time chunks at once. A batch of
one calls ``pinocchio.aba`` on one ``pin.Data``; a larger batch calls ``abaInParallel`` on a
``ModelPool``; both evaluate the same algorithm (ABA in the WORLD convention), so a system's
bits do not depend on its batch. Systems with different Pinocchio models (a plant with
perturbed masses) are evaluated one model at a time.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from .._validation import FloatArray
from ..errors import ParameterError

#: Pinocchio threads by default: one. On the 2-core target machine two OpenMP threads made
#: sweeps slower (fork/join per call); use both cores through worker processes instead.
DEFAULT_THREADS = 1

#: Batches smaller than this run Pinocchio on one thread whatever ``threads`` says.
SMALL_BATCH = 32

_POOLS: dict[int, tuple[pin.Model, pin.ModelPool, int]] = {}


def model_pool(model: pin.Model, threads: int) -> pin.ModelPool:
    """A :class:`pinocchio.ModelPool` for ``model`` with at least ``threads`` datas (cached).

    A pool copies the model when it is created, so it is cached per model object; build a
    new robot (not a mutated model) when the model changes.
    """
    hit = _POOLS.get(id(model))
    if hit is None or hit[0] is not model or hit[2] < threads:
        hit = (model, pin.ModelPool(model, max(threads, 1)), max(threads, 1))
        _POOLS[id(model)] = hit
    return hit[1]


class Backend:
    """Pinocchio calls for a batch of systems (leading axis = system, joints last).

    Args:
        models: One Pinocchio model per system; systems sharing one model object share one
            pool (the usual case: only SEA parameters differ).
        threads: Pinocchio threads for batched calls (batches below :data:`SMALL_BATCH` use one).
    """

    def __init__(self, models: Sequence[pin.Model], threads: int | None = None) -> None:
        if not models:
            raise ParameterError("a backend needs at least one model")
        threads = DEFAULT_THREADS if threads is None else int(threads)
        if threads < 1:
            raise ParameterError(f"threads={threads!r} must be a positive integer")
        self.models = tuple(models)
        self.nb = len(self.models)
        self.n = int(self.models[0].nv)
        self.threads = threads if self.nb >= SMALL_BATCH else 1
        #: Indices of the systems of each distinct model, in first-seen order.
        self.groups: list[tuple[pin.Model, np.ndarray]] = []
        seen: dict[int, int] = {}
        for b, m in enumerate(self.models):
            if id(m) not in seen:
                seen[id(m)] = len(self.groups)
                self.groups.append((m, []))  # type: ignore[arg-type]
            self.groups[seen[id(m)]][1].append(b)  # type: ignore[attr-defined]
        self.groups = [(m, np.array(idx)) for m, idx in self.groups]
        self.shared = len(self.groups) == 1
        self.model = self.models[0]
        self._data = [m.createData() for m, _ in self.groups]
        self._pools = [model_pool(m, self.threads) for m, _ in self.groups]

    # ------------------------------------------------------------------ plant stages
    def aba(self, q: FloatArray, dq: FloatArray, tau: FloatArray) -> FloatArray:
        """Link accelerations ABA(q, dq, tau) [rad/s^2] of every system; arrays (nb, n).

        For a batch of one the arrays may also be 1-D (n,) (the plant's fast path).
        """
        if q.ndim == 1:
            return pin.aba(self.model, self._data[0], q, dq, tau, pin.Convention.WORLD)
        if self.nb == 1:
            return pin.aba(self.model, self._data[0], q[0], dq[0], tau[0], pin.Convention.WORLD)[None]
        out = np.empty(q.shape)
        if self.shared:
            pin.abaInParallel(
                self.threads,
                self._pools[0],
                np.ascontiguousarray(q).T,
                np.ascontiguousarray(dq).T,
                np.ascontiguousarray(tau).T,
                out.T,
            )
            return out
        for (model, idx), data in zip(self.groups, self._data, strict=True):
            for b in idx.tolist():
                out[b] = pin.aba(model, data, q[b], dq[b], tau[b], pin.Convention.WORLD)
        return out

    def plant_aba(self) -> Any:
        """The plant stages' ABA into a buffer: ``aba(q, dq, tau, out)``.

        (:data:`~sea_pin.dynamics.plant.AbaInto`.)

        Arrays (nb, n) whose rows may be strided (the plant's work rows); 1-D (n,) for a batch
        of one. A batch that shares one model calls ``abaInParallel`` on the strided views directly.
        """
        model, data, world = self.model, self._data[0], pin.Convention.WORLD
        if self.nb == 1:
            aba = pin.aba

            def single(q: FloatArray, dq: FloatArray, tau: FloatArray, out: FloatArray) -> None:
                out[:] = aba(model, data, q, dq, tau, world)

            return single
        if self.shared:
            parallel, threads, pool = pin.abaInParallel, self.threads, self._pools[0]

            def batch(q: FloatArray, dq: FloatArray, tau: FloatArray, out: FloatArray) -> None:
                parallel(threads, pool, q.T, dq.T, tau.T, out.T)

            return batch

        def grouped(q: FloatArray, dq: FloatArray, tau: FloatArray, out: FloatArray) -> None:
            out[:] = self.aba(q, dq, tau)

        return grouped

    # ------------------------------------------------------------------ chunk-level calls
    def rnea(
        self, q: FloatArray, v: FloatArray, a: FloatArray, systems: np.ndarray | None = None
    ) -> FloatArray:
        """Inverse dynamics M(q) a + c(q, v) + g(q) [Nm] for arrays (..., n) of any leading shape.

        One ``rneaInParallel`` call per distinct model. When systems have different models,
        ``systems`` gives the system of each row of the axis before the joints (default: that
        axis is the system axis, length nb).
        """
        q, v, a = np.broadcast_arrays(q, v, a)
        shape = q.shape
        if self.shared:
            return self._rnea(self._pools[0], q, v, a).reshape(shape)
        ids = np.arange(self.nb) if systems is None else np.asarray(systems)
        owner = np.empty(self.nb, dtype=np.int64)
        for g, (_, idx) in enumerate(self.groups):
            owner[idx] = g
        rows = np.broadcast_to(owner[ids][:, None], shape[-2:])  # group of every row
        out = np.empty(shape)
        for g, pool in enumerate(self._pools):
            sel = (Ellipsis, rows[:, 0] == g, slice(None))
            out[sel] = self._rnea(pool, q[sel], v[sel], a[sel]).reshape(q[sel].shape)
        return out

    def _rnea(self, pool: pin.ModelPool, q: FloatArray, v: FloatArray, a: FloatArray) -> FloatArray:
        cols = int(np.prod(q.shape[:-1]))
        out = np.empty((cols, self.n))
        pin.rneaInParallel(
            self.threads,
            pool,
            q.reshape(cols, self.n).T,
            v.reshape(cols, self.n).T,
            a.reshape(cols, self.n).T,
            out.T,
        )
        return out

    def mass(self, q: FloatArray, systems: np.ndarray | None = None) -> FloatArray:
        """Mass matrices M(q) [kg m^2] for q (..., n), shape (..., n, n) (``systems`` as :meth:`rnea`).

        Column i is RNEA(q, 0, e_i) - RNEA(q, 0, 0) (one batched call), symmetrised.
        """
        n = self.n
        Q = np.broadcast_to(q, (n + 1,) + q.shape)
        A = np.zeros(Q.shape)
        for i in range(n):
            A[i + 1, ..., i] = 1.0
        tau = self.rnea(Q, np.zeros(Q.shape), A, systems)  # (n + 1, ..., n)
        M = np.moveaxis(tau[1:] - tau[:1], 0, -1)  # (..., row, column)
        return 0.5 * (M + np.swapaxes(M, -1, -2))

    def __getstate__(self) -> dict[str, Any]:
        """Backends hold Pinocchio data; they are rebuilt, not pickled."""
        raise TypeError("a Backend is not picklable; checkpoints rebuild it from the robots")
