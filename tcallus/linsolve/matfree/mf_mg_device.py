"""``mf-mg``'s solve with its vectors on the device: the GMRES basis, the iterate, the
preconditioner's V-cycles (the matrix-free finest level, the level-0 transfers, the
coarse levels in the multigrid store) in Taichi ndarrays, launched kernel by kernel.

The algorithm is that of :class:`~tcallus.linsolve.matfree.mf_mg.MatrixFreeMG` (the
block upper triangular preconditioner, one V-cycle per block, GMRES right-preconditioned
in the block-weighted inner product, restarted), with classical Gram-Schmidt and a
second pass where the first cancelled most of the norm (``orthogonalisation="cgs",
passes=0`` of :func:`tcallus.linsolve.krylov.gmres`: one or two reductions a step instead
of one per basis vector). What crosses between host and device in a solve: the right-hand side and the
start in, the solution out, and per GMRES step the (k + 1) Gram-Schmidt coefficients
and a few norms (scalars; the small Hessenberg problem is solved on the host). So the
traffic of a day is a constant number of vectors per ramp step, not a copy per kernel
launch (bench/transfers.py, issue 23 item 3).

This is the form for GPU backends (``MatrixFreeMG(vectors="auto")`` takes it wherever
:func:`tcallus.runtime.on_cpu` is False); on the CPU backend the numpy form is faster
(the kernels read numpy arrays in place there, and a launch costs more than numpy's
vector operation at these sizes) and it is tested there against it, also under the
device emulation (``TCALLUS_EMULATE_DEVICE=1``).
"""
from __future__ import annotations

import numpy as np
import taichi as ti

from ..krylov.gmres import cycle_arrays, givens_column, least_squares
from ..multigrid import kernels as mgk
from . import device_vectors as dv

#: the working vectors (each n + 1 entries) besides the basis
_WORK = ("x", "b", "z", "t", "t2", "rhs", "res", "cr", "cd", "ad", "s", "yp")
#: inner-margin of a cycle (the rotated estimate against the target), as mg-gmres's
INNER_MARGIN = 0.5


class _DeviceCSR:
    """One scipy CSR matrix as three device ndarrays (f64 values)."""

    def __init__(self, M):
        M = M.tocsr()
        self.rows = int(M.shape[0])
        self.indptr = ti.ndarray(ti.i32, M.indptr.size)
        self.indptr.from_numpy(M.indptr.astype(np.int32))
        self.indices = ti.ndarray(ti.i32, max(M.indices.size, 1))
        self.indices.from_numpy(np.resize(M.indices.astype(np.int32), max(M.indices.size, 1)))
        self.data = ti.ndarray(ti.f64, max(M.data.size, 1))
        self.data.from_numpy(np.resize(M.data.astype(np.float64), max(M.data.size, 1)))
        self.nbytes = int(M.indptr.size * 4 + M.indices.size * 12)

    def apply(self, src, soff: int, dst, doff: int, accumulate: bool) -> None:
        dv.csr_apply(self.indptr, self.indices, self.data, self.rows, src, soff, dst, doff,
                     int(accumulate))


class DeviceSolve:
    """The device vectors and level-0 data of one :class:`MatrixFreeMG` set-up (made in
    its ``_setup`` when it solves on the device; the vectors kept while n and the
    restart length stay, the transfers and diagonals reloaded each set-up)."""

    def __init__(self, n: int, n_u: int, restart: int):
        self.n, self.n_u, self.m = int(n), int(n_u), int(restart)
        N = self.n + 1
        self.N = N
        self.V = ti.ndarray(ti.f64, (self.m + 1) * N)
        self.vec = {name: ti.ndarray(ti.f64, N) for name in _WORK}
        self.dinv = ti.ndarray(ti.f64, N)
        self.extra = ti.ndarray(ti.f64, max(self.n - self.n_u, 1))
        self.h = ti.ndarray(ti.f64, self.m + 2)
        self.part = ti.ndarray(ti.f64, max(8, self.m + 2) * dv.chunks(N))
        self.transfers: dict = {}
        self.host_copies = 0  # vectors copied between host and device (bench, tests)

    @property
    def nbytes(self) -> int:
        return int(((self.m + 1) + len(_WORK) + 1) * self.N * 8
                   + sum(R.nbytes + P.nbytes for R, P in self.transfers.values()))

    def load(self, mg) -> None:
        """The level-0 data of ``mg``'s hierarchies: the inverse diagonals, the Schur
        shift, the smoothed transfers R_0, P_0 (f64 on the device)."""
        d = np.zeros(self.N)
        d[:self.n_u] = mg._hu.dinv[0]
        d[self.n_u:self.n] = mg._hp.dinv[0]
        self.dinv.from_numpy(d)
        self.extra.from_numpy(np.resize(np.asarray(mg._schur_diag, dtype=np.float64),
                                        max(self.n - self.n_u, 1)))
        self.transfers = {name: (_DeviceCSR(h.Rs[0]), _DeviceCSR(h.Ps[0]))
                          for name, h in (("u", mg._hu), ("p", mg._hp))}
        self.host_copies = 0

    # host <-> device ----------------------------------------------------------
    def put(self, name: str, x: np.ndarray) -> None:
        xe = np.zeros(self.N)
        xe[:self.n] = x
        self.vec[name].from_numpy(xe)
        self.host_copies += 1

    def get(self, name: str) -> np.ndarray:
        self.host_copies += 1
        return self.vec[name].to_numpy()[:self.n]

    # the preconditioner ----------------------------------------------------------
    def _block_product(self, mg, block: str, x, y) -> None:
        """y = the fine operator of block ``block`` applied to the rows of x (u: K x_u;
        p: (C + diag(schur_mass)) x_p), other rows of y 0."""
        mg.products += 1
        mg._op.apply_device(x, y, block)
        if block == "p":
            dv.shifted_negate(y, x, self.extra, self.n_u, self.n - self.n_u)

    def _smooth(self, mg, block: str, h, x, b, degree: int, from_zero: bool) -> None:
        """``degree`` Chebyshev steps on the rows of ``block`` (:meth:`Hierarchy.smooth`)."""
        if degree == 0:
            if from_zero:
                lo, cnt = self._rows(block)
                dv.fill(x, lo, cnt, 0.0)
            return
        lo, cnt = self._rows(block)
        v = self.vec
        theta, delta = h.cheb(0)
        sigma = theta / delta
        rho = 1.0 / sigma
        if not from_zero:
            self._block_product(mg, block, x, v["ad"])
        dv.chebyshev_start(x, v["cr"], v["cd"], b, v["ad"], self.dinv, lo, cnt, theta,
                           int(from_zero))
        for _ in range(degree - 1):
            rho_new = 1.0 / (2.0 * sigma - rho)
            self._block_product(mg, block, v["cd"], v["ad"])
            dv.chebyshev_next(x, v["cr"], v["cd"], v["ad"], self.dinv, lo, cnt,
                              rho_new * rho, 2.0 * rho_new / delta)
            rho = rho_new

    def _rows(self, block: str) -> tuple[int, int]:
        return (0, self.n_u) if block == "u" else (self.n_u, self.n - self.n_u)

    def _vcycle(self, mg, block: str, x, b) -> None:
        """x (rows of ``block``) = one V-cycle of that block's hierarchy on b (its rows):
        the finest level matrix-free, the coarse levels in the store (parallel passes)."""
        h = mg._hu if block == "u" else mg._hp
        lo, cnt = self._rows(block)
        v = self.vec
        store = mg._store
        which = mg._coarse_ids[block]
        l0, l1 = store.ranges[which]
        off = store.level_rows[l0][1]
        R, P = self.transfers[block]
        self._smooth(mg, block, h, x, b, h.pre, True)
        self._block_product(mg, block, x, v["t2"])
        dv.difference(b, v["t2"], v["res"], lo, cnt)
        R.apply(v["res"], lo, store.W, mgk.BR * store.nv + off, False)
        store.vcycle_levels(l0, l1, (h.pre, h.post), False)
        P.apply(store.W, mgk.XR * store.nv + off, x, lo, True)
        self._smooth(mg, block, h, x, b, h.post, False)

    def precondition(self, mg, r, z) -> None:
        """z = M r (:meth:`MatrixFreeMG._precondition_block`): y_p = -S^-1 r_p,
        y_u = K^-1 (r_u + Q y_p); ``r`` and ``z`` device vectors of n + 1."""
        v = self.vec
        n_u, n_p = self.n_u, self.n - self.n_u
        self._vcycle(mg, "p", v["yp"], r)              # S^-1 r_p
        dv.scaled_copy(v["yp"], n_u, z, n_u, n_p, -1.0)  # z_p = y_p
        mg.products += 1
        mg._op.apply_device(z, v["t"], "coupling")     # t_u = -Q y_p
        dv.difference(r, v["t"], v["b"], 0, n_u)       # r_u + Q y_p
        self._vcycle(mg, "u", z, v["b"])
        dv.fill(z, self.n, 1, 0.0)

    # GMRES -------------------------------------------------------------------
    def _apply(self, mg, x, y) -> None:
        mg.products += 1
        mg._op.apply_device(x, y, "full")

    def block_norms(self, mg, xname: str = "x", bname: str = "rhs"):
        """(|r_u|, |r_p|, s_u, s_p) of x against b, as
        :meth:`MatrixFreeMG._block_norms` (the u and p columns of A x applied apart)."""
        v = self.vec
        n_u, n = self.n_u, self.n
        x = v[xname]
        dv.scaled_copy(x, 0, v["t"], 0, self.N, 1.0)
        dv.fill(v["t"], n_u, n - n_u, 0.0)        # [x_u; 0]
        dv.scaled_copy(x, 0, v["t2"], 0, self.N, 1.0)
        dv.fill(v["t2"], 0, n_u, 0.0)             # [0; x_p]
        self._apply(mg, v["t"], v["z"])
        self._apply(mg, v["t2"], v["ad"])
        s = dv.block_sums(v[bname], v["z"], v["ad"], n_u, n, self.part)
        s = np.sqrt(np.maximum([float(s[i]) for i in range(8)], 0.0))
        return s[0], s[1], s[2] + s[3] + s[4], s[5] + s[6] + s[7]

    def gmres(self, mg, wu: float, wp: float, atol: float, max_iterations: int) -> int:
        """Restarted GMRES on A x = b (device vectors "x", "rhs"; x updated) in the inner
        product weighted by (wu, wp) per block, to |W (b - A x)| <= atol; returns the
        iterations (:func:`tcallus.linsolve.krylov.gmres`, cgs, a conditional second pass)."""
        v = self.vec
        n, n_u, N, m = self.n, self.n_u, self.N, self.m
        V, part, hbuf = self.V, self.part, self.h
        its = 0

        def residual() -> float:  # V[0] = W (b - A x); returns its norm
            self._apply(mg, v["x"], v["t"])
            dv.weighted_residual(v["rhs"], v["t"], V, 0, n_u, n, wu, wp)
            return float(np.sqrt(max(dv.dot(V, 0, V, 0, n, part), 0.0)))

        beta = residual()
        while beta > atol and beta != 0.0 and its < max_iterations:
            mm = min(m, max_iterations - its)
            dv.scaled_copy(V, 0, V, 0, n, 1.0 / beta)
            Hh, cs, sn, g = cycle_arrays(mm, beta)
            k_done = 0
            for k in range(mm):
                dv.block_scale(V, k * N, v["s"], 0, n_u, n, 1.0 / wu, 1.0 / wp)
                self.precondition(mg, v["s"], v["z"])
                self._apply(mg, v["z"], v["t"])
                dv.block_scale(v["t"], 0, V, (k + 1) * N, n_u, n, wu, wp)
                wb = (k + 1) * N
                before = dv.dot(V, wb, V, wb, n, part)
                for p_ in range(2):  # classical Gram-Schmidt; a second pass only when the
                    # first cancelled more than 1 - 1/sqrt(2) of the norm (Daniel et al.)
                    dv.multi_dot(V, N, k + 1, V, wb, n, part, hbuf)
                    hk = hbuf.to_numpy()[:k + 1]
                    dv.combine_rows(V, N, k + 1, hbuf, V, wb, n, 1.0, -1.0)
                    Hh[:k + 1, k] += hk
                    nrm2 = dv.dot(V, wb, V, wb, n, part)
                    if p_ == 0 and not nrm2 < 0.5 * before:
                        break
                hn = float(np.sqrt(max(nrm2, 0.0)))
                givens_column(Hh, cs, sn, g, k, hn)
                its += 1
                k_done = k + 1
                if abs(g[k + 1]) <= INNER_MARGIN * atol or hn == 0.0:
                    break
                dv.scaled_copy(V, (k + 1) * N, V, (k + 1) * N, n, 1.0 / hn)
            y = least_squares(Hh, g, k_done, "mf-mg (device) GMRES")
            ye = np.zeros(self.m + 2)
            ye[:k_done] = y
            hbuf.from_numpy(ye)
            dv.combine_rows(V, N, k_done, hbuf, v["t2"], 0, n, 0.0, 1.0)
            dv.block_scale(v["t2"], 0, v["s"], 0, n_u, n, 1.0 / wu, 1.0 / wp)
            self.precondition(mg, v["s"], v["z"])
            dv.axpy(v["x"], 0, 1.0, v["z"], 0, n)
            beta = residual()
        return its
