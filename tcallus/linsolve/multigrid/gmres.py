"""Geometric multigrid on the structured grid and the preconditioned GMRES step solver.

The step matrix of one backward-Euler step (:class:`~tcallus.linsolve.base.StepSystem`)::

    A = [ K      -Q ]      K: displacement block (SPD), C = dt H + L + M (PSD)
        [ -Q^T   -C ]

is solved by restarted GMRES, right-preconditioned by the block upper
triangular preconditioner::

    P = [ K   -Q  ]      P^-1 r:  y_p = -S^-1 r_p,  y_u = K^-1 (r_u + Q y_p)
        [ 0   -S^ ]

where S^ = C + diag(schur_mass) (for the poroelastic core: the lumped
r-weighted mass over the drained bulk modulus K_dr = lam + 2 mu / 3, supplied
with the step system) approximates the pressure Schur complement
C + Q^T K^-1 Q robustly in the material parameters, and K^-1 and S^-1 are
each one V-cycle of geometric multigrid:

* prolongation P_l: bilinear interpolation from the coarse node grid (every
  other grid line, the last one kept; weights from the actual, graded,
  coordinates), per displacement component, between existing unknowns only:
  prescribed unknowns (u_r = 0 on the axis, u_z = 0 on the fracture plane,
  p = 0 on drained nodes) are dropped, and a coarse node carries an unknown
  when some fine unknown interpolates from it (so void elements and the
  staircase surface of the callus are followed); the rigid-platen unknown
  is carried to every level;
* Galerkin coarse operators A_{l+1} = P_l^T A_l P_l (scipy, once per day), so
  stiffness jumps (1 MPa callus next to 20 GPa cortex) and voids are seen
  on every coarse grid;
* Chebyshev smoothing on D^-1 A over [lmax / ratio, lmax] (lmax by a few
  Lanczos steps, times 1.1), ``u_cycle`` / ``p_cycle`` = (pre, post) steps;
  with pre = post the V-cycle is symmetric positive definite (usable in CG);
* the coarsest level (<= ``coarse_size`` unknowns) by a dense inverse.

The level matrices are stored with f32 values (they only define the
preconditioner; all arithmetic is f64); the step matrix blocks used for the
residual are f64. Everything that depends on the matrix values (Galerkin
products, smoother bounds, coarse inverses) is set up once per step system
(version, dt), i.e. once per day, and reused for all ramp steps. The V-cycles, matrix
products and the Arnoldi process run as Taichi kernels
(:mod:`tcallus.linsolve.multigrid.kernels`): on the CPU one fused kernel launch per
GMRES solve (the device-side GMRES of :mod:`tcallus.linsolve.krylov.taichi_gmres`), on
GPU backends the numpy GMRES of :mod:`tcallus.linsolve.krylov` with the products and
V-cycles one parallel kernel per pass.

Convergence is block-wise: |r_u| <= rtol s_u and |r_p| <= rtol s_p with s the
size of the terms that balance in each block equation (the p-equation terms
are 1e2-1e3 times smaller than the u-equation ones, so |r| <= rtol |b| would
leave p badly converged); GMRES uses the inner product u.v + w^2 p.q with
w = s_u / s_p. Measured on the callus: the states then agree with the
direct solve to about 2 rtol.

Warm start (``warm_start``): ``"project"`` (default) corrects the given
initial guess (the extrapolation from the previous ramp steps that
:meth:`PoroelasticModel.run` passes) by the minimal-residual combination of
the solutions of the earlier steps of the day (Fischer 1998: the matrix is
fixed over the day, so A x_i is known exactly); ``"given"`` uses the given
guess as is; ``"zero"`` ignores it. Measured (bench/solver.py --warm-start, L0-L2):
zero 370, extrapolated ~260 (-30 %), projected ~185 (-50 %) iterations per
day.

Measured on the 2-core development machine (bench/solver.py): iterations
per ramp step ~18-20 from L0 (7k unknowns) to L3 (456k); one day at L2 in
~8-10 s (scipy splu: 14-23 s) with 1/8 of splu's memory, but the multifrontal
``direct`` solver is ~3x faster than this solver at every level up to L3
with about the same memory, so :class:`AutoSolver` uses it while its factor
fits in memory.
"""
from __future__ import annotations

import logging
import time

import numpy as np
import scipy.sparse as sp
import taichi as ti

from .. import krylov
from ..krylov import projection
from ..base import LinearSolver, SolverError
from . import kernels as kern
from .hierarchy import Hierarchy, p_node_maps, prolongations, u_node_maps

log = logging.getLogger(__name__)

WARM_STARTS = ("project", "given", "zero")


# ----------------------------------------------------------- Taichi storage
HDR = kern.HDR


class MGStore:
    """Level matrices, smoother data and level vectors of one or more
    hierarchies as the packed Taichi ndarrays ``iv, fv, W`` (layout:
    :mod:`tcallus.linsolve.multigrid.kernels`). ``extra``: further CSR matrices by name
    (Q, Q^T, C for the step matrix). Arrays are reallocated only when their
    sizes change (a new day keeps the patterns) and refilled otherwise.
    """

    def __init__(self):
        self._shapes = None
        self.iv = self.fv = self.W = None

    def load(self, hierarchies: list[Hierarchy], extra: dict[str, sp.csr_matrix],
             header: dict[int, int] | None = None) -> None:
        """Pack the hierarchies (level matrices with f32 values: they only
        define the preconditioner, arithmetic stays f64) and the ``extra``
        matrices (f64 values) with the header entries ``header``."""
        gmats: list[sp.csr_matrix] = []
        levels, coarse, lp, dinv = [], [], [], []
        self.ranges = []
        voff = coff = 0

        def add(M):
            gmats.append(sp.csr_matrix(M))
            return len(gmats) - 1

        for h in hierarchies:
            l0 = len(levels)
            for l, A in enumerate(h.As):
                last = l == len(h.As) - 1
                row = [A.shape[0], voff, add(A), -1 if last else add(h.Ps[l]),
                       -1 if last else add(h.Rs[l]), -1]
                if last:
                    row[5] = coff
                    coarse.append(h.cinv.ravel())
                    coff += h.cinv.size
                levels.append(row)
                lp.append(h.cheb(l))
                dinv.append(h.dinv[l])
                voff += A.shape[0]
            self.ranges.append((l0, len(levels)))
        fmats = [sp.csr_matrix(M) for M in extra.values()]
        self.mat_id = {name: len(gmats) + i for i, name in enumerate(extra)}
        mats = gmats + fmats
        ng = len(gmats)
        nnz = np.array([M.nnz for M in mats], dtype=np.int64)
        nrow = np.array([M.shape[0] for M in mats], dtype=np.int64)
        gpos = np.concatenate([[0], np.cumsum(nnz[:ng])])  # value positions in gv
        fpos = np.concatenate([[0], np.cumsum(nnz[ng:])])  # ... in fv
        n_lv, n_mm = 6 * len(levels), 2 * len(mats)
        ptr0 = HDR + n_lv + n_mm
        ppos = ptr0 + np.concatenate([[0], np.cumsum(nrow + 1)])
        idx_g = int(ppos[-1])
        idx_f = idx_g + int(gpos[-1])
        total_i = idx_f + int(fpos[-1])
        n_fval = int(fpos[-1])
        total_f = n_fval + coff + 2 * len(levels)
        if max(total_i, total_f) >= 2 ** 31 - 1:
            raise SolverError("multigrid: more than 2^31 stored entries")
        iv = np.zeros(total_i, dtype=np.int32)
        hdr = np.zeros(HDR, dtype=np.int64)
        hdr[10], hdr[11], hdr[12], hdr[13] = HDR, HDR + n_lv, idx_g, n_fval
        hdr[14], hdr[20], hdr[21] = n_fval + coff, idx_f, voff
        for k, v in (header or {}).items():
            hdr[k] = v
        iv[:HDR] = hdr
        iv[HDR:HDR + n_lv] = np.asarray(levels, dtype=np.int64).ravel()
        iv[HDR + n_lv:ptr0] = np.stack([ppos[:-1], nrow], axis=1).ravel()
        gv = np.empty(max(int(gpos[-1]), 1), dtype=np.float32)
        fv = np.empty(total_f)
        for i, M in enumerate(mats):
            if i < ng:
                base, ib = gpos[i], idx_g
                gv[gpos[i]:gpos[i + 1]] = M.data
            else:
                base, ib = fpos[i - ng], idx_f
                fv[fpos[i - ng]:fpos[i - ng + 1]] = M.data
            iv[ppos[i]:ppos[i + 1]] = M.indptr + base
            iv[ib + base:ib + base + M.nnz] = M.indices
        fv[n_fval:n_fval + coff] = np.concatenate(coarse) if coarse else []
        fv[n_fval + coff:] = np.asarray(lp, dtype=np.float64).ravel()
        W = np.zeros((5, voff))
        W[kern.DI] = np.concatenate(dinv)
        W = W.ravel()
        shapes = (total_i, total_f, gv.size, voff)
        if shapes != self._shapes:
            self.iv = ti.ndarray(ti.i32, total_i)
            self.fv = ti.ndarray(ti.f64, total_f)
            self.gv = ti.ndarray(ti.f32, gv.size)
            self.W = ti.ndarray(ti.f64, 5 * voff)
            self._shapes = shapes
        self.iv.from_numpy(iv)
        self.fv.from_numpy(fv)
        self.gv.from_numpy(gv)
        self.W.from_numpy(W)
        self.level_rows = levels
        self.nv = voff
        self.nbytes = int(total_i * 4 + total_f * 8 + gv.size * 4 + 5 * voff * 8)

    @property
    def core(self):
        """(iv, fv, gv, W): the kernels' first arguments."""
        return self.iv, self.fv, self.gv, self.W

    def vcycle_levels(self, l0: int, l1: int, cycle: tuple[int, int], fused: bool) -> None:
        """X_l0 = V-cycle (pre, post) applied to B_l0 on levels l0..l1-1."""
        pre, post = (int(c) for c in cycle)
        core = self.core
        if fused:
            kern.vcycle_fused(*core, l0, l1, pre, post)
            return
        for l in range(l0, l1 - 1):
            if pre > 0:
                kern.k_smooth(*core, l, True, pre)
                kern.k_residual_restrict(*core, l)
            else:
                kern.k_restrict_rhs(*core, l)
        kern.k_coarse(*core, l1 - 1)
        for l in range(l1 - 2, l0 - 1, -1):
            kern.k_prolong(*core, l)
            if post > 0:
                kern.k_smooth(*core, l, False, post)

    def apply(self, which: int, b: np.ndarray, cycle: tuple[int, int],
              fused: bool = True) -> np.ndarray:
        """One V-cycle of hierarchy ``which`` on a numpy vector (tests, CG, the coarse
        levels of ``mf-mg``)."""
        l0, l1 = self.ranges[which]
        n, off = self.level_rows[l0][:2]
        io = self.__dict__.setdefault("_io", {})  # one vector per size: allocated once
        bt = io.get(n)
        if bt is None:
            bt = io[n] = ti.ndarray(ti.f64, n)
        bt.from_numpy(np.ascontiguousarray(b, dtype=np.float64))
        kern.set_row(self.W, kern.BR * self.nv + off, bt)
        self.vcycle_levels(l0, l1, cycle, fused)
        kern.get_row(self.W, kern.XR * self.nv + off, bt)
        return bt.to_numpy()


# ------------------------------------------------------------------ solver
class MultigridGMRES(LinearSolver):
    """Restarted GMRES, right-preconditioned by the block upper triangular
    multigrid preconditioner (module docstring); Taichi kernels. Set up per
    step system like every :class:`~tcallus.linsolve.base.LinearSolver`: the
    prolongations once per structure (grid + boundary conditions), the
    displacement hierarchy once per version (K), the pressure hierarchy once
    per (version, dt).

    Options: ``rtol`` (block-relative residual, see :meth:`_solve`; the
    default 5e-8 kept the callus states within 1.6e-7 of the direct solve),
    ``maxit`` (total iterations per solve), ``restart``, ``u_cycle`` /
    ``p_cycle`` ((pre, post) Chebyshev steps of the V-cycles on K and S^),
    ``ratio`` (Chebyshev interval [lmax / ratio, lmax]), ``coarse_size``
    (unknowns of the coarsest level), ``warm_start`` (project / given /
    zero), ``history`` (solutions kept for the projection), ``fused`` (one
    kernel launch per solve, the default on the CPU backend; off: one
    parallel kernel per pass, the form for GPUs), ``reorth`` (Gram-Schmidt:
    1 or 2 passes, 0 = a second pass when needed), ``schur`` (modulus of
    S^: "bulk" lam + 2 mu / 3, "plane" lam + mu or "aggregate" lam + 2 mu,
    and a factor), ``keep_reference`` (keep the scipy pressure hierarchy
    for :meth:`Hierarchy.reference` checks), ``smooth_prolongation`` (the displacement
    prolongations smoothed by one Jacobi step, :class:`Hierarchy`: measured on healing
    days 1-2 at L2, 331 / 338 iterations a day without, 225 / 211 with, the day 8 % and
    12 % shorter; at L0 as many seconds, a third fewer iterations).

    Tuning measured at L1 (iterations per day): u_cycle (2, 2) 202, (1, 2)
    230, (3, 3) 180 (slower per iteration), (1, 1) 359; p_cycle (1, 1) 202,
    (2, 2) 212; schur moduli within 5 %.
    """

    name = "mg-gmres"

    def __init__(self, rtol: float = 5e-8, maxit: int = 500, restart: int = 50,
                 u_cycle: tuple[int, int] = (2, 2), p_cycle: tuple[int, int] = (1, 1),
                 ratio: float = 20.0, coarse_size: int = 400, warm_start: str = "project",
                 history: int = 10, fused: bool | None = None, reorth: int = 0,
                 schur: tuple[str, float] = ("bulk", 1.0), keep_reference: bool = False,
                 smooth_prolongation: bool = True):
        super().__init__()
        self.smooth_prolongation = bool(smooth_prolongation)
        self.schur = schur
        self.keep_reference = bool(keep_reference)
        if warm_start not in WARM_STARTS:
            raise ValueError(f"warm_start={warm_start!r}; allowed: {', '.join(WARM_STARTS)}")
        if not (0 < rtol < 1):
            raise ValueError(f"rtol={rtol} must be in (0, 1)")
        if maxit < 1 or restart < 1 or history < 0:
            raise ValueError("maxit and restart must be >= 1, history >= 0")
        for name, cyc in (("u_cycle", u_cycle), ("p_cycle", p_cycle)):
            if len(cyc) != 2 or min(cyc) < 0 or max(cyc) > 4 or sum(cyc) == 0:
                raise ValueError(f"{name}={cyc!r}: (pre, post) Chebyshev steps in 0..4, not both 0")
        if reorth not in (0, 1, 2):
            raise ValueError(f"reorth={reorth}: 1 or 2 Gram-Schmidt passes, 0 adaptive")
        self.rtol, self.maxit, self.restart = float(rtol), int(maxit), int(restart)
        self.u_cycle = tuple(int(c) for c in u_cycle)
        self.p_cycle = tuple(int(c) for c in p_cycle)
        self.ratio, self.coarse_size = float(ratio), int(coarse_size)
        self.warm_start, self.history = warm_start, int(history)
        self.fused, self.reorth = fused, int(reorth)
        self._P_key = None
        self._Ku_key = None
        self.store = MGStore()
        self.timings: dict = {}
        self.last_initial_residual = float("nan")

    # setup -------------------------------------------------------------
    def _setup(self, system):
        from ...runtime import on_cpu

        t0 = time.perf_counter()
        self._fused = self.fused if self.fused is not None else on_cpu()
        if system.hints is None:
            raise SolverError("mg-gmres: the step system has no grid hints (a structured "
                              "node grid is needed for the prolongations)")
        if self._P_key != system.structure:  # grid + boundary conditions: fixed per structure
            hints = system.hints
            if len(hints.shape) != 2:
                raise SolverError(f"mg-gmres: a 2-D node grid is needed, got {hints.shape}")
            r, z = hints.axes
            maps, tied = u_node_maps(hints)
            self._Pu = prolongations(r, z, maps, tied, self.coarse_size)
            self._Pp = prolongations(r, z, p_node_maps(hints, system.n_u), -1, self.coarse_size)
            self._P_key = system.structure
            self._Ku_key = None
        t1 = time.perf_counter()
        ukey = (system.structure, system.version)
        if ukey != self._Ku_key:  # K does not depend on dt
            self._hu = Hierarchy(system.K, self._Pu, self.u_cycle, self.ratio,
                                 smooth_prolongation=self.smooth_prolongation)
            self._Ku_key = ukey
        t2 = time.perf_counter()
        C = system.C
        self._hp = Hierarchy(system.schur_approximation(*self.schur), self._Pp, self.p_cycle,
                             self.ratio)
        t3 = time.perf_counter()
        Q = system.Q.tocsr()
        QT = Q.T.tocsr()
        for M in (Q, QT, C):
            M.sort_indices()
        n_u, n, m = system.n_u, system.n, self.restart
        nl_u = len(self._hu.As)
        nl_p = len(self._hp.As)
        # header (mg_kernels): 0 n_u, 1 n, 2-5 level ranges, 6-9 K, Q, Q^T, C, 15 restart,
        # 16-19 cycles
        n0 = 3 * nl_u - 2 + 3 * nl_p - 2  # level matrices come first
        hdr = {0: n_u, 1: n, 2: 0, 3: nl_u, 4: nl_u, 5: nl_u + nl_p, 6: n0, 7: n0 + 1,
               8: n0 + 2, 9: n0 + 3, 15: m, 16: self.u_cycle[0], 17: self.u_cycle[1],
               18: self.p_cycle[0], 19: self.p_cycle[1]}
        self.store.load([self._hu, self._hp], {"K": system.K.tocsr(), "Q": Q, "QT": QT, "C": C},
                        hdr)
        assert self.store.ranges == [(0, nl_u), (nl_u, nl_u + nl_p)]
        assert self.store.mat_id["K"] == n0 and self.store.mat_id["C"] == n0 + 3
        if not self.keep_reference:  # the store holds them now; the u hierarchy is kept
            self._hp.release()      # for a change of dt with the same materials
        if getattr(self, "_kshape", None) != (m, n):
            self.V = ti.ndarray(ti.f64, (m + 4) * n)
            self.Hs = ti.ndarray(ti.f64, (m + 1, m + 5))
            self._vec = ti.ndarray(ti.f64, n)
            self._kshape = (m, n)
        self.n, self.n_u = n, n_u
        self._Y = np.zeros((0, n))  # projection history: A Y = W, W orthonormal
        self._Wp = np.zeros((0, n))
        self._w2 = None  # GMRES weight of the pressure block (set by the first solve)
        t4 = time.perf_counter()
        self.timings = {"prolongation_s": t1 - t0, "u_hierarchy_s": t2 - t1,
                        "p_hierarchy_s": t3 - t2, "upload_s": t4 - t3,
                        "u_levels": self._hu.sizes, "p_levels": self._hp.sizes,
                        "store_mb": self.store.nbytes / 2 ** 20,
                        "krylov_mb": (m + 4) * n * 8 / 2 ** 20}
        log.debug("mg-gmres setup: u levels %s, p levels %s, %.3f s", self._hu.sizes,
                  self._hp.sizes, t4 - t0)

    # vectors ---------------------------------------------------------------
    def _put(self, row: int, x: np.ndarray) -> None:
        self._vec.from_numpy(np.ascontiguousarray(x, dtype=np.float64))
        kern.set_row(self.V, row * self.n, self._vec)

    def _get(self, row: int) -> np.ndarray:
        kern.get_row(self.V, row * self.n, self._vec)
        return self._vec.to_numpy()

    def matvec(self, x: np.ndarray) -> np.ndarray:
        """A x with the stored blocks (Taichi kernels)."""
        m = self.restart
        self._put(m + 1, x)
        kern.k_matvec(*self.store.core[:2], self.V, m + 1, 0)
        return self._get(0)

    def precondition(self, r: np.ndarray) -> np.ndarray:
        """P^-1 r with the block preconditioner (tests)."""
        self._put(0, r)
        self._prec_row(0)
        return self._get(self.restart + 1)

    # kernels -------------------------------------------------------------
    def _prec_row(self, j: int) -> None:
        """V[m + 1] = P^-1 V[j]."""
        iv, fv, gv, W = self.store.core
        if self._fused:
            kern.prec_fused(iv, fv, gv, W, self.V, j)
            return
        (ul0, ul1), (pl0, pl1) = self.store.ranges
        kern.k_prec_p_rhs(iv, W, self.V, j)
        self.store.vcycle_levels(pl0, pl1, self.p_cycle, False)
        kern.k_prec_u_rhs(iv, fv, W, self.V, j)
        self.store.vcycle_levels(ul0, ul1, self.u_cycle, False)
        kern.k_prec_u_out(iv, W, self.V)

    def _gmres_numpy(self, tol: float, maxit: int, w2: float) -> int:
        """The GMRES of ``gmres_fused`` (:func:`tcallus.linsolve.krylov.gmres`, the same
        algorithm: classical Gram-Schmidt with ``reorth``, M applied to the combined
        basis) on numpy vectors, the products by one parallel kernel per pass (GPU
        backends): x (row m + 2 of V) updated; returns the iterations."""
        m, n_u = self.restart, self.n_u
        weights = np.concatenate([np.ones(n_u), np.full(self.n - n_u, np.sqrt(w2))])
        res = krylov.gmres(self.matvec, self._get(m + 3), apply_M=self.precondition,
                           weights=weights, x0=self._get(m + 2), rtol=0.0, atol=tol,
                           restart=m, max_iterations=maxit, orthogonalisation="cgs",
                           passes=self.reorth, flexible=False, inner_margin=0.5,
                           raise_on_failure=False, name="mg-gmres")
        self._put(m + 2, res.x)
        return res.iterations

    # solve -----------------------------------------------------------------
    def _initial_guess(self, rhs, x0):
        if self.warm_start == "zero" or x0 is None:
            x = np.zeros(self.n)
        else:
            x = np.array(x0, dtype=np.float64)
        if self.warm_start == "project" and self._Wp.shape[0]:
            r = rhs - self.matvec(x)
            x = x + (self._Wp @ r) @ self._Y
        return x

    def _remember(self, x: np.ndarray) -> None:
        """Add a solution to the projection history (A Y = W, W orthonormal)."""
        if self.warm_start != "project" or self.history == 0:
            return
        self._Wp, self._Y = projection.remember(self._Wp, self._Y, x, self.matvec(x),
                                                self.history)

    def _scales(self, xrow: int, brow: int) -> tuple[float, float, float, float]:
        """(|r_u|, |r_p|, s_u, s_p) for x = V[xrow], b = V[brow] (see mg_kernels._scales)."""
        v = kern.k_scales(*self.store.core[:2], self.V, xrow, brow)
        return float(v[0]), float(v[1]), float(v[2]), float(v[3])

    def _solve(self, rhs, x0):
        """Converged when both blocks' residuals are below ``rtol`` times the size
        of the terms that balance in them: |r_u| <= rtol s_u, |r_p| <= rtol s_p
        (s_u = |K u| + |Q p| + |f|, s_p = |Q^T u| + |C p| + |g|). The p-equation
        terms are ~1e2-1e3 times smaller than the u-equation ones, so an
        unweighted |r| <= rtol |b| would leave p ~1e3 times less accurate;
        GMRES therefore works in the inner product u.v + w^2 p.q with
        w = s_u / s_p (from the previous solve, or from P^-1 b on the first)."""
        m = self.restart
        if float(np.linalg.norm(rhs)) == 0.0:
            return np.zeros(self.n), 0
        x = self._initial_guess(rhs, x0)
        self._put(m + 2, x)
        self._put(m + 3, rhs)
        if self._w2 is None:  # block scales of the preconditioned right-hand side
            kern.set_row(self.V, 0, self._vec)  # _vec holds rhs (last _put)
            self._prec_row(0)
            _, _, su, sp = self._scales(m + 1, m + 3)
            self._w2 = (su / sp) ** 2 if su > 0 and sp > 0 else 1.0
        w2 = self._w2
        total, first = 0, True
        while True:
            ru, rp, su, sp = self._scales(m + 2, m + 3)
            if not (np.isfinite(ru) and np.isfinite(rp)):
                raise SolverError("mg-gmres: non-finite residual (check materials and boundary "
                                  "conditions)")
            rel = max(ru / su if su > 0 else 0.0, rp / sp if sp > 0 else 0.0)
            if first:
                self.last_initial_residual = rel
                first = False
            if ru <= self.rtol * su and rp <= self.rtol * sp:
                break
            if total >= self.maxit:
                raise SolverError(f"mg-gmres: no convergence in {self.maxit} iterations "
                                  f"(relative residual {rel:.2e} > {self.rtol:.1e})")
            if su > 0 and sp > 0:
                w2 = (su / sp) ** 2
            tol = self.rtol * su
            if self._fused:
                res = kern.gmres_fused(*self.store.core, self.V, self.Hs, tol,
                                       self.maxit - total, self.reorth, w2)
                its = int(res[0])
            else:
                its = self._gmres_numpy(tol, self.maxit - total, w2)
            total += its
        self._w2 = w2
        x = self._get(m + 2)
        self._remember(x)
        return x, total
