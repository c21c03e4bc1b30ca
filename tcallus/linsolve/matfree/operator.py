"""The step matrix as an element operator on the device (:mod:`.kernels`).

:class:`ElementOperator` holds, in Taichi ndarrays on the chosen arch, the element
matrices of a step system (:class:`~tcallus.linsolve.base.ElementBlocks`), their
unknowns, the incidence table that gathers each row, and the vectors of the Krylov
method. The tables are built once per grid structure; a new day only copies the
element matrices in (one host-to-device copy of ne m^2 values). Memory per unknown
at the 2D callus: the element matrices ~ 144 x 8 B per element (about 3 unknowns
each) plus ~ 20 vectors of 8 B.
"""
from __future__ import annotations

import numpy as np
import taichi as ti

from ..base import ElementBlocks
from . import kernels as kern

#: chunks of the reductions (fixed: the sums do not depend on the thread count)
CHUNKS = 256


class ElementOperator:
    """y = A x element by element for step systems of one structure (fixed element
    unknowns; the element matrices change per :meth:`load`).

    ``n``: unknowns (u and p), ``n_u``: the displacement ones (numbered first).
    ``precision``: "double" (float64 element matrices) or "single" (float32, half the
    memory; the products and sums stay float64)."""

    VECTORS = ("b", "x", "r1", "r2", "y", "v", "w", "w2", "dinv")

    def __init__(self, blocks: ElementBlocks, n: int, n_u: int, precision: str = "double"):
        from ...runtime import ensure_init

        ensure_init()
        if precision not in ("double", "single"):
            raise ValueError(f"precision={precision!r}: double or single")
        dofs = np.asarray(blocks.dofs)
        if dofs.ndim != 2 or dofs.size and (dofs.max() >= n or dofs.min() < -1):
            raise ValueError("ElementBlocks.dofs: (ne, m) unknowns in [-1, n)")
        self.n, self.n_u = int(n), int(n_u)
        self.ne, self.m = dofs.shape
        self.dofs = dofs.copy()
        flat = dofs.ravel()
        slot = np.flatnonzero(flat >= 0)
        order = np.argsort(flat[slot], kind="stable")  # rows in order, elements ascending
        slot = slot[order]
        counts = np.bincount(flat[slot], minlength=self.n)
        if np.any(counts == 0):
            raise ValueError(f"ElementBlocks: {int(np.sum(counts == 0))} unknowns belong to "
                             "no element")
        ptr = np.concatenate([[0], np.cumsum(counts)])
        self.n_slots = int(slot.size)
        i32 = ti.i32
        self.inc_ptr = ti.ndarray(i32, self.n + 1)
        self.inc_off = ti.ndarray(i32, slot.size)
        self.inc_row = ti.ndarray(i32, slot.size)
        self.edof = ti.ndarray(i32, self.ne * self.m)
        if self.ne * self.m * self.m >= 2 ** 31:
            raise ValueError("ElementOperator: more than 2^31 element-matrix entries")
        self.inc_ptr.from_numpy(ptr.astype(np.int32))
        self.inc_off.from_numpy((slot * self.m).astype(np.int32))
        self.inc_row.from_numpy((slot // self.m * self.m).astype(np.int32))
        self.edof.from_numpy(np.where(flat >= 0, flat, self.n).astype(np.int32))
        self.precision = precision
        self.Ae = ti.ndarray(ti.f64 if precision == "double" else ti.f32,
                             self.ne * self.m * self.m)
        #: the vectors, n + 1 entries each: the last one stays 0 (prescribed unknowns)
        self.vec = {k: ti.ndarray(ti.f64, self.n + 1) for k in self.VECTORS}
        zero = np.zeros(self.n + 1)
        for v in self.vec.values():
            v.from_numpy(zero)
        self.sc = ti.ndarray(ti.f64, kern.N_SLOTS)
        self.part = ti.ndarray(ti.f64, (8, max(1, min(CHUNKS, self.n))))
        self.norms = ti.ndarray(ti.f64, 8)
        self._tables = (self.inc_ptr, self.inc_off, self.inc_row)
        self._diag = None
        self.load(blocks)

    @property
    def nbytes(self) -> int:
        """Device memory of the operator and its vectors (bytes)."""
        item = 8 if self.precision == "double" else 4
        return int(self.ne * self.m * self.m * item
                   + 4 * (self.ne * self.m + 2 * self.n_slots + self.n + 1)
                   + 8 * self.n * len(self.VECTORS))

    def load(self, blocks: ElementBlocks) -> None:
        """The element matrices of another step system of the same structure."""
        if not np.array_equal(np.asarray(blocks.dofs), self.dofs):
            raise ValueError("ElementOperator.load: element unknowns of another structure")
        dt = np.float64 if self.precision == "double" else np.float32
        A = np.asarray(blocks.matrices)
        self.Ae.from_numpy(np.ascontiguousarray(A, dtype=dt).reshape(-1))
        ok = self.dofs >= 0
        diag = np.diagonal(A, axis1=1, axis2=2)
        self._diag = np.bincount(self.dofs[ok], weights=diag[ok], minlength=self.n)

    def put(self, name: str, x: np.ndarray) -> None:
        """Copy the n-vector ``x`` into the device vector ``name`` (its last entry 0)."""
        self.vec[name].from_numpy(np.concatenate([np.asarray(x, dtype=np.float64), [0.0]]))

    def get(self, name: str) -> np.ndarray:
        """The device vector ``name`` (n entries)."""
        return self.vec[name].to_numpy()[:self.n]

    def matvec(self, x: np.ndarray) -> np.ndarray:
        """A x (numpy in and out: for tests and the numpy Krylov methods)."""
        self.put("v", x)
        kern.apply(*self._tables, self.Ae, self.edof, self.vec["v"], self.vec["y"], self.m)
        return self.get("y")

    def diagonal(self) -> np.ndarray:
        """diag(A) (summed over the elements in numpy when the matrices are loaded)."""
        return self._diag.copy()

    def block_norms(self, x_name: str = "x", b_name: str = "b") -> tuple[float, ...]:
        """(|r_u|, |r_p|, s_u, s_p) of r = b - A x for the device vectors ``x_name``,
        ``b_name``: s_u = |A_uu u| + |A_up p| + |b_u|, s_p likewise (the size of the
        terms that balance in each block equation)."""
        kern.block_norms(*self._tables, self.Ae, self.edof, self.n_u, self.vec[x_name],
                         self.vec[b_name], self.part, self.norms, self.m)
        q = np.sqrt(np.maximum(self.norms.to_numpy(), 0.0))
        return q[0], q[4], q[1] + q[2] + q[3], q[5] + q[6] + q[7]
