"""Compiled forward/backward substitution with a multifrontal factor
(:mod:`tcallus.linsolve.direct.solve_kernels`), for the preconditioner solves.

One :class:`Substitution` per symbolic analysis: the front tables as flat
integer arrays, the split of the tree into tasks (independent subtrees,
shared by the Taichi thread pool) and top fronts, and the scratch arrays. Its
:meth:`~Substitution.solve` takes the factor buffer in float64 or float32.

Measured at L2 (114k unknowns, 1701 fronts) on the 2-core machine by
``bench/substitution.py``: see there; the Python solve of
:class:`~tcallus.linsolve.direct.multifrontal.MultifrontalFactor` stays the one of
the direct solver's own solves (bitwise that of earlier releases).
"""
from __future__ import annotations

import numpy as np

from ...bound_kernel import BoundLaunches
from . import solve_kernels as sk


class Substitution:
    """Forward and backward substitution with the factor of ``symbolic`` in
    ``n_tasks`` independent subtrees (the first cut of the tree that has that many,
    :func:`~tcallus.linsolve.direct.multifrontal.task_roots`) and the top fronts."""

    def __init__(self, symbolic, n_tasks: int = 8):
        from ...runtime import ensure_init
        from .multifrontal import task_roots

        ensure_init()
        sym = symbolic
        self.symbolic = sym
        nfr = len(sym.fronts)
        self.own_start = np.asarray(sym.own_start, dtype=np.int32)
        self.own_size = np.asarray(sym.own_size, dtype=np.int32)
        self.fac_off = np.asarray(sym.factor_offset, dtype=np.int64)
        sizes = np.array([b.size for b in sym.bnd_pos], dtype=np.int64)
        self.bnd_ptr = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int32)
        self.bnd_pos = (np.concatenate(sym.bnd_pos) if nfr else np.zeros(0)).astype(np.int32)
        if n_tasks > 1:
            roots, tops = task_roots(sym, int(n_tasks))
        else:
            roots, tops = [nfr - 1], []
        roots = sorted(roots)
        self.task_first = np.array([sym.first[r] for r in roots], dtype=np.int32)
        self.task_end = np.array([r + 1 for r in roots], dtype=np.int32)
        self.tops = np.array(sorted(tops), dtype=np.int32)
        top_pos = [np.arange(self.own_start[f], self.own_start[f] + self.own_size[f])
                   for f in self.tops]
        self.top_pos = (np.concatenate(top_pos) if top_pos else np.zeros(0)).astype(np.int32)
        self.top_index = np.full(sym.n, -1, dtype=np.int32)
        self.top_index[self.top_pos] = np.arange(self.top_pos.size)
        self.sign = np.asarray(sym.sign_pos, dtype=np.float64)
        self.acc = np.zeros((max(len(roots), 1), max(int(sizes.max(initial=0)), 1)))
        self.delta = np.zeros((max(len(roots), 1), max(self.top_pos.size, 1)))
        self.y = np.zeros(sym.n)
        self.order = np.asarray(sym.order, dtype=np.int32)
        #: the factor per precision ("single", "double"): (row layout for the forward
        #: substitution, column layout for the backward one)
        self.factors: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        # the right-hand side and solution buffers of the bound launches (one launch per
        # precision, each bound with its factor arrays: tcallus.bound_kernel)
        self._b = np.zeros(sym.n)
        self._x = np.zeros(sym.n)
        self._launches = BoundLaunches()

    @property
    def bwd(self) -> np.ndarray | None:
        """The single-precision factor in the column layout (None before :meth:`load`)."""
        return self.factors.get("single", (None, None))[1]

    @property
    def fwd(self) -> np.ndarray | None:
        """The single-precision factor in the row layout (None before :meth:`load`)."""
        return self.factors.get("single", (None, None))[0]

    def load(self, buf: np.ndarray, precision: str = "single") -> None:
        """Take the factor values ``buf`` (float64, laid out as
        :class:`~tcallus.linsolve.direct.multifrontal.MultifrontalFactor`'s buffer).
        ``"single"``: rounded to float32 twice, in the column layout of the buffer (the
        backward substitution) and in the row layout of the forward one
        (:func:`~.solve_kernels.row_layout`), so that both run as dot products over
        contiguous entries. ``"double"``: ``buf`` itself (referenced, not copied) for
        the backward substitution and a float64 copy in the row layout."""
        n = self.symbolic.factor_entries
        src = np.ascontiguousarray(buf, dtype=np.float64)
        if precision == "single":
            fwd, bwd = self.factors.get("single", (None, None))
            if bwd is None or bwd.size != n:
                fwd, bwd = np.empty(n, dtype=np.float32), np.empty(n, dtype=np.float32)
            sk.to_single(src, bwd)
            sk.row_layout(src, fwd, self.own_size, self.fac_off, self.bnd_ptr)
        elif precision == "double":
            fwd = self.factors.get("double", (None, None))[0]
            if fwd is None or fwd.size != n:
                fwd = np.empty(n, dtype=np.float64)
            bwd = src
            sk.row_layout_double(src, fwd, self.own_size, self.fac_off, self.bnd_ptr)
        else:
            raise ValueError(f"precision={precision!r}: single or double")
        self.factors[precision] = (fwd, bwd)

    def solve(self, b: np.ndarray, precision: str = "single") -> np.ndarray:
        """x ~ A^-1 b with the loaded factor of ``precision`` (sums in float64)."""
        if precision not in self.factors:
            raise RuntimeError(f"Substitution.solve({precision!r}) before load()")
        fwd, bwd = self.factors[precision]  # a new factor's arrays are bound again
        self._b[:] = b
        self._launches.launch(
            precision, sk.substitute, self._b, self._x, self.y, self.order, fwd, bwd,
            self.own_start, self.own_size, self.fac_off, self.bnd_ptr, self.bnd_pos,
            self.top_index, self.task_first, self.task_end, self.tops, self.top_pos,
            self.sign, self.acc, self.delta, self.task_first.size <= 1)
        return self._x.copy()
