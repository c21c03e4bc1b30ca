"""Sparse LDL^T of the step matrix with Taichi's (Eigen) direct solver.

The step matrix of a backward-Euler step (:meth:`~tcallus.linsolve.base.StepSystem.matrix`)::

    A = [ K      -Q ]     K SPD (displacement), C = dt H + L + M PSD (pressure)
        [ -Q^T   -C ]

is symmetric *quasi-definite* when C is positive definite: then A = P L D L^T P^T
exists for every symmetric permutation P, without pivoting, with n_u positive
and n_p negative pivots (Vanderbei 1995). ``ti.linalg.SparseSolver(
solver_type="LDLT")`` is Eigen's ``SimplicialLDLT`` (lower triangle, AMD
ordering, no pivoting), so it factorises A directly. Here C is positive
definite whenever the pressure mesh touches a drained node (the Darcy and
stabilisation terms are Laplacians; the Dirichlet nodes make them definite).

When C is only semi-definite (stabilisation off and dt -> 0, so C -> 0) the
factorisation still exists for most orderings but can lose accuracy: measured
on the callus model at level 1 with ``stab_factor = 0`` and dt = 1e-12 s the
raw LDL^T solve was off by 1.3e-4 (relative, displacements). Every solve is
therefore checked by its componentwise (Oettli-Prager) backward error
``max_i |b - A x|_i / (|A| |x| + |b|)_i`` and improved by iterative
refinement with the same factor while that error is above ``refine_tol``; a
solution whose backward error stays above ``fail_tol`` raises
:class:`~tcallus.linsolve.base.SolverError`.

The factor is computed once per step system (the base class caches by
its key) and reused for every ramp step of the day. The Taichi sparse matrix is
filled from the lower triangle of the assembled blocks (COO ndarrays) by one
kernel into a ``ti.linalg.SparseMatrixBuilder``; Eigen sums duplicates.

CPU only: Taichi's CUDA sparse matrices and solvers are f32, too coarse for
this system (its blocks span many orders of magnitude: displacements ~1e-3 mm
against pressures ~1 MPa, permeabilities 1e-5..1e-1 mm^4/(N s)).

Measured on the callus model (bench/solver.py, heterogeneous day-0 materials,
dt = 0.05 s, 2-vCPU machine): accuracy against scipy splu + iterative
refinement 2e-11..2e-10 at levels 0-3 without any refinement step (backward
error ~1e-15), also for dt = 1e-6, 1e-12 and 0 with the default stabilisation
(levels 0-1);
plain scipy ``spsolve``/``splu`` (COLAMD, partial pivoting) is itself off by
3e-6 (level 0) to 5e-4 (level 3) in p, so compare with a refined reference,
not with it. Factorisation 0.10, 0.55, 4.5, 22 s at levels 0-3 (7k, 29k,
114k, 456k unknowns; a run with load average 2-5 took 7.5 and 121 s at
levels 2-3): 2-5x faster than default splu (0.18, 2.9, 13.8, 77 s), about
equal to the ``direct`` solver's nested-dissection SuperLU at levels 0-1 and
1.8-2.4x slower at levels 2-3 (2.5, 9.4 s): Eigen's simplicial
(non-supernodal) AMD factorisation scales worse than nested dissection.
With stab_factor = 0 and dt = 0 (C = 0 exactly) the factorisation was ~100x
slower (9-16 s at level 0), presumably subnormal arithmetic; it stayed accurate.
"""
# no "from __future__ import annotations": Taichi kernels need evaluated annotations

import logging
import time

import numpy as np
import scipy.sparse as sp
import taichi as ti

from ..base import LinearSolver, SolverError

log = logging.getLogger(__name__)

I32_1D = ti.types.ndarray(dtype=ti.i32, ndim=1)
F64_1D = ti.types.ndarray(dtype=ti.f64, ndim=1)


@ti.kernel
def _fill_triplets(builder: ti.types.sparse_matrix_builder(), rows: I32_1D, cols: I32_1D,
                   vals: F64_1D):
    # serialized: each += appends one triplet (an atomic counter in parallel)
    ti.loop_config(serialize=True)
    for k in range(vals.shape[0]):
        builder[rows[k], cols[k]] += vals[k]


def lower_triangle_coo(system) -> sp.coo_matrix:
    """Lower triangle of the step matrix, straight from the blocks.

    Unknowns are ordered [u | p], so the lower triangle is tril(K), the
    whole -Q^T block and tril(-C).
    """
    n_u = system.n_u
    n = system.n
    K = sp.tril(system.K, format="coo")
    QT = system.Q.T.tocoo()
    C = sp.tril(system.C, format="coo")
    rows = np.concatenate([K.row, QT.row + n_u, C.row + n_u])
    cols = np.concatenate([K.col, QT.col, C.col + n_u])
    vals = np.concatenate([K.data, -QT.data, -C.data])
    return sp.coo_matrix((vals, (rows, cols)), shape=(n, n))


class TaichiLDLTSolver(LinearSolver):
    """LDL^T (Eigen SimplicialLDLT via ``ti.linalg.SparseSolver``) of the full
    step matrix, factorised once per step system.

    The fill-reducing ordering is Eigen's AMD (Taichi also offers COLAMD: on
    the level-0 callus its factorisation took 30 s against 0.07 s, so it is
    not exposed).

    Parameters
    ----------
    refine_tol : iterative refinement runs while the componentwise backward
        error of a solution exceeds this (default 1e-13; a stable solve of this
        system gives ~1e-16..1e-14).
    max_refine : at most this many refinement steps per solve.
    fail_tol : a solution whose backward error is still above this after the
        refinement raises :class:`SolverError` (default 1e-9).
    """

    name = "taichi-ldlt"

    def __init__(self, *, refine_tol: float = 1e-13, max_refine: int = 3, fail_tol: float = 1e-9):
        super().__init__()
        if max_refine < 0:
            raise ValueError(f"taichi-ldlt: max_refine={max_refine} must be >= 0")
        self.refine_tol = float(refine_tol)
        self.max_refine = int(max_refine)
        self.fail_tol = float(fail_tol)
        self._solver = None
        self._A = None
        self._absA = None
        #: the last setup: seconds of matrix (scipy blocks -> COO ndarrays and
        #: the CSR copy for residuals), fill (kernel), build (Eigen triplets ->
        #: CSC), factor (analyse + factorise), probe (accuracy check); the probe's
        #: backward and forward errors and refinement steps
        self.timings: dict[str, float] = {}
        self.last_backward_error = float("nan")
        self.last_refinements = 0
        self.stats["refinements"] = 0

    def _setup(self, system):
        from ...runtime import current_arch

        dt = system.dt
        arch = current_arch()
        if arch not in (None, "cpu"):
            raise SolverError(f"taichi-ldlt: needs the CPU backend (arch={arch!r}); Taichi's "
                              "CUDA sparse solvers are f32 only, too coarse for this system. "
                              "Use solver='direct'")
        self._solver = None  # free the previous factor before making a new one
        t0 = time.perf_counter()
        low = lower_triangle_coo(system)
        n = system.n
        m = low.nnz
        rows = ti.ndarray(ti.i32, m)
        cols = ti.ndarray(ti.i32, m)
        vals = ti.ndarray(ti.f64, m)
        rows.from_numpy(low.row.astype(np.int32))
        cols.from_numpy(low.col.astype(np.int32))
        vals.from_numpy(np.ascontiguousarray(low.data, dtype=np.float64))
        # full matrix (scipy CSR) for the residual checks; |A| for the backward error
        A = system.matrix().tocsr()
        self._A = A
        self._absA = abs(A)
        t1 = time.perf_counter()
        builder = ti.linalg.SparseMatrixBuilder(n, n, max_num_triplets=m, dtype=ti.f64)
        _fill_triplets(builder, rows, cols, vals)
        t2 = time.perf_counter()
        mat = builder.build(dtype=ti.f64)
        del builder, rows, cols, vals
        t3 = time.perf_counter()
        solver = ti.linalg.SparseSolver(dtype=ti.f64, solver_type="LDLT", ordering="AMD")
        solver.compute(mat)
        ok = solver.info()
        t4 = time.perf_counter()
        self.timings = {"matrix_s": t1 - t0, "fill_s": t2 - t1, "build_s": t3 - t2,
                        "factor_s": t4 - t3, "n": n, "nnz_lower": m}
        if not ok:
            raise SolverError(
                f"taichi-ldlt: LDL^T factorisation failed (Eigen reported a zero pivot; n={n}, "
                f"dt={dt:g} s). The step matrix is not quasi-definite: the pressure block "
                "C = dt H + L + M is singular (no drained node, stab_factor = 0 and dt = 0?). "
                "Use solver='direct' (LU with pivoting)")
        self._solver = solver
        self._probe(n, dt)
        self.timings["probe_s"] = time.perf_counter() - t4
        log.debug("taichi-ldlt: n=%d, fill %.3f s, build %.3f s, factor %.3f s, probe "
                  "backward error %.1e", n, t2 - t1, t3 - t2, t4 - t3,
                  self.timings["probe_backward_error"])

    def _probe(self, n: int, dt: float) -> None:
        """Solve A x = A x_ref for a random x_ref; raise if even refinement
        cannot make the solution backward stable."""
        x_ref = np.random.default_rng(12345).uniform(0.5, 1.5, n)
        b = self._A @ x_ref
        try:
            x, _ = self._refined_solve(b)
        except SolverError as exc:
            self._solver = None
            raise SolverError(f"taichi-ldlt: factor of the step matrix (n={n}, dt={dt:g} s) "
                              f"fails the accuracy probe: {exc}") from None
        self.timings["probe_backward_error"] = self.last_backward_error
        self.timings["probe_refinements"] = self.last_refinements
        self.timings["probe_forward_error"] = float(np.abs(x - x_ref).max() / np.abs(x_ref).max())

    def _backward_error(self, b, x, r) -> float:
        den = self._absA @ np.abs(x) + np.abs(b)
        num = np.abs(r)
        with np.errstate(invalid="ignore", divide="ignore"):
            q = np.where(den > 0, num / np.where(den > 0, den, 1.0), np.where(num > 0, np.inf, 0.0))
        return float(q.max()) if q.size else 0.0

    def _solve(self, rhs, x0):
        x, k = self._refined_solve(rhs)
        self.stats["refinements"] += k
        return x, 0

    def _refined_solve(self, rhs) -> tuple[np.ndarray, int]:
        b = np.ascontiguousarray(rhs, dtype=np.float64)
        x = np.asarray(self._solver.solve(b), dtype=np.float64)
        r = b - self._A @ x
        err = self._backward_error(b, x, r)
        k = 0
        while err > self.refine_tol and k < self.max_refine and np.all(np.isfinite(x)):
            dx = np.asarray(self._solver.solve(r), dtype=np.float64)
            x_new = x + dx
            r_new = b - self._A @ x_new
            err_new = self._backward_error(b, x_new, r_new)
            k += 1
            if not err_new < err:  # stagnated: keep the better one
                break
            x, r, err = x_new, r_new, err_new
        self.last_backward_error = err
        self.last_refinements = k
        if not err <= self.fail_tol:
            raise SolverError(
                f"taichi-ldlt: inaccurate solution, componentwise backward error {err:.2e} > "
                f"{self.fail_tol:.0e} after {k} refinement steps; the LDL^T pivots are unstable "
                "(pressure block C nearly singular: stab_factor = 0 with a tiny dt?). "
                "Use solver='direct'")
        if k:
            log.debug("taichi-ldlt: %d refinement steps, backward error %.1e", k, err)
        return x, k
