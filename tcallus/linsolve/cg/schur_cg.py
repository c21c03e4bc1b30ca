"""The ``schur-cg`` solver: CG on the pressure Schur complement with inner Jacobi-PCG
(named ``jacobi-cg`` before the matrix-free solver of :mod:`tcallus.linsolve.matfree`).

Conjugate gradients on S = C + Q^T K^-1 Q (SPD), preconditioned by the
diagonal of S^ = C + diag(schur_mass) (Jacobi), with every K^-1 applied by an
inner Jacobi-preconditioned CG written as Taichi kernels (:mod:`.kernels`).
Warm-started from the previous step. Slow on high stiffness contrast (the
inner CG needs ~800-1600 iterations per solve on the callus, whose stiffness
ranges over 2e4): it is the user's named baseline, not a production solver.
"""
from __future__ import annotations

import logging

import numpy as np
import scipy.sparse as sp
import taichi as ti

from ..base import LinearSolver, SolverError
from . import kernels as kern

log = logging.getLogger(__name__)


class TaichiJacobiPCG:
    """Jacobi-PCG on a fixed SPD CSR matrix, Taichi kernels."""

    def __init__(self, A: sp.csr_matrix, fused: bool):
        A = A.tocsr()
        n = A.shape[0]
        d = A.diagonal()
        if np.any(d <= 0):
            raise SolverError("schur-cg: displacement block has a non-positive diagonal")
        self.n = n
        self.fused = fused
        self.indptr = ti.ndarray(ti.i32, n + 1)
        self.indices = ti.ndarray(ti.i32, A.indices.size)
        self.data = ti.ndarray(ti.f64, A.data.size)
        self.indptr.from_numpy(A.indptr.astype(np.int32))
        self.indices.from_numpy(A.indices.astype(np.int32))
        self.data.from_numpy(A.data.astype(np.float64))
        self.dinv = ti.ndarray(ti.f64, n)
        self.dinv.from_numpy(1.0 / d)
        self.b, self.x, self.r, self.z, self.p, self.q = (ti.ndarray(ti.f64, n) for _ in range(6))

    def solve(self, b: np.ndarray, x0: np.ndarray | None, rtol: float, maxit: int) -> tuple[np.ndarray, int]:
        bn = float(np.linalg.norm(b))
        if bn == 0.0:
            return np.zeros(self.n), 0
        self.b.from_numpy(np.ascontiguousarray(b, dtype=np.float64))
        self.x.from_numpy(np.zeros(self.n) if x0 is None else np.ascontiguousarray(x0, dtype=np.float64))
        tol2 = (rtol * bn) ** 2
        args = (self.indptr, self.indices, self.data)
        if self.fused:
            res = kern.pcg_fused(*args, self.dinv, self.b, self.x, self.r, self.z, self.p, self.q,
                                 tol2, int(maxit))
            its, rr = int(res[0]), float(res[1])
        else:
            rz, rr = kern.residual_init(*args, self.dinv, self.b, self.x, self.r, self.z, self.p)
            its = 0
            while its < maxit and rr > tol2:
                pq = kern.spmv_dot(*args, self.p, self.q)
                rz_new, rr = kern.update_residual(rz / pq, self.dinv, self.x, self.r, self.z, self.p, self.q)
                kern.update_direction(rz_new / rz, self.z, self.p)
                rz = rz_new
                its += 1
        if not rr <= tol2:
            raise SolverError(f"schur-cg: inner PCG did not converge in {maxit} iterations "
                              f"(relative residual {np.sqrt(rr) / bn:.2e} > {rtol:.1e})")
        return self.x.to_numpy(), its


class SchurJacobiCG(LinearSolver):
    """CG on the pressure Schur complement with inner Jacobi-PCG on K."""

    name = "schur-cg"

    def __init__(self, rtol: float = 1e-10, inner_rtol: float = 1e-12, maxit: int = 2000,
                 inner_maxit: int = 100000, fused: bool | None = None):
        super().__init__()
        self.rtol, self.inner_rtol = rtol, inner_rtol
        self.maxit, self.inner_maxit = maxit, inner_maxit
        self.fused = fused
        self._inner = None
        self._inner_key = None
        self._u_prev = None

    def _setup(self, system):
        from ...runtime import on_cpu

        fused = self.fused if self.fused is not None else on_cpu()
        ikey = (system.structure, system.version)
        if ikey != self._inner_key:  # K does not depend on dt
            self._inner = TaichiJacobiPCG(system.K, fused)
            self._inner_key = ikey
        self.Q = system.Q.tocsr()
        self.QT = self.Q.T.tocsr()
        self.C = system.C
        # Jacobi preconditioner of S^ = C + M_p / K_dr (lumped r-weighted mass
        # over the drained bulk modulus, supplied by the discretisation)
        self.Sdinv = 1.0 / system.schur_approximation("bulk").diagonal()

    def _k_solve(self, b, x0=None):
        x, its = self._inner.solve(b, x0, self.inner_rtol, self.inner_maxit)
        self._inner_its += its
        return x

    def _solve(self, rhs, x0):
        n_u = self.system.n_u
        f, g = rhs[:n_u], rhs[n_u:]
        self._inner_its = 0
        p = np.zeros(g.size) if x0 is None else x0[n_u:].copy()
        u_guess = None if x0 is None else x0[:n_u]
        # u(p) = K^-1 (f + Q p); Schur system S p = -g - Q^T K^-1 f with
        # S = C + Q^T K^-1 Q. Residual r = -g - Q^T u(p) - C p; its scale is the
        # size of the terms that balance in it.
        u = self._k_solve(f + self.Q @ p, u_guess)
        QTu, Cp = self.QT @ u, self.C @ p
        r = -g - QTu - Cp
        bnorm = np.linalg.norm(g) + np.linalg.norm(QTu) + np.linalg.norm(Cp)
        if bnorm == 0.0:
            return np.concatenate([u, p]), self._inner_its
        z = self.Sdinv * r
        d = z.copy()
        rz = r @ z
        outer = 0
        while np.linalg.norm(r) > self.rtol * bnorm:
            if outer >= self.maxit:
                raise SolverError(f"schur-cg: Schur CG did not converge in {self.maxit} iterations "
                                  f"(relative residual {np.linalg.norm(r) / bnorm:.2e})")
            w = self._k_solve(self.Q @ d)  # K^-1 Q d
            Sd = self.C @ d + self.QT @ w
            a = rz / (d @ Sd)
            p += a * d
            u += a * w
            r -= a * Sd
            z = self.Sdinv * r
            rz_new = r @ z
            d = z + (rz_new / rz) * d
            rz = rz_new
            outer += 1
        log.debug("schur-cg: %d outer, %d inner iterations", outer, self._inner_its)
        self.last_outer = outer
        return np.concatenate([u, p]), self._inner_its
