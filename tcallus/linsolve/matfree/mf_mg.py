"""The ``mf-mg`` solver: GMRES with a geometric-multigrid block preconditioner, its
finest level matrix-free.

The step matrix A = [[K, -Q], [-Q^T, -C]] is applied on the fly from the geometry
and materials (the step system's ``operator``, e.g.
:class:`~tcallus.poro.axisym_operator.AxisymStepOperator`): no fine-level matrix is
stored by the solver. The preconditioner is ``mg-gmres``'s block upper triangular one
(:mod:`tcallus.linsolve.multigrid.gmres`),

    y_p = -S^-1 r_p,   y_u = K^-1 (r_u + Q y_p),   S^ = C + diag(schur_mass),

K^-1 and S^-1 each one V-cycle with Chebyshev smoothing on D^-1 A
(:class:`~tcallus.linsolve.multigrid.hierarchy.Hierarchy`; K's prolongations smoothed by one
Jacobi step, ``smooth_prolongation``: on healing days the bilinear / trilinear
interpolation cuts across the bone forming inside soft tissue, and smoothing it took 29-64 %
fewer iterations a healing day in 2D and 3D, bench/README.md), whose finest-level
products K u, Q p and C p are the matrix-free operator applied to [u; 0] and [0; p].
The coarse levels are Galerkin products P^T A P of the assembled blocks (computed once
per day in the setup, then only the coarse levels are kept: a quarter of the unknowns
and less on the first coarse level), solved by dense inverse at the coarsest. GMRES is
restarted and right-preconditioned in the block-weighted inner product
(:func:`tcallus.linsolve.krylov.gmres`), started from the ramp's extrapolated
iterate corrected by the minimal-residual combination of the day's earlier solutions
(``history``; mg-gmres's ``"project"``), converged when both blocks' true residuals are below ``rtol`` times the size
of the terms that balance in them (as ``mg-gmres``).

GMRES rather than MINRES: the block-triangular preconditioner is not symmetric (the
symmetric block-diagonal one that MINRES needs takes about twice the iterations on
saddle-point systems; Elman, Silvester & Wathen 2014, ch. 4); the restart length bounds
the basis memory (``restart`` x n x 8 bytes).
"""
from __future__ import annotations

import logging

import numpy as np
import scipy.sparse as sp

from ..base import LinearSolver, SolverError
from ..krylov import gmres, projection
from ..multigrid.hierarchy import Hierarchy, p_node_maps, prolongations_nd, u_node_maps

log = logging.getLogger(__name__)


class _FineOperator:
    """A level-0 'matrix' for :class:`Hierarchy`'s V-cycle: ``@`` applies a diagonal
    block of the matrix-free step operator (``block`` "u": K u; "p": C p + d p)."""

    def __init__(self, solver: "MatrixFreeMG", block: str, extra_diag: np.ndarray | None = None):
        self.solver, self.block, self.extra = solver, block, extra_diag

    def __matmul__(self, v: np.ndarray) -> np.ndarray:
        s = self.solver
        n_u = s.n_u
        x = np.zeros(s.n)
        if self.block == "u":
            x[:n_u] = v
            return s._apply(x, "u")[:n_u]
        x[n_u:] = v
        return -s._apply(x, "p")[n_u:] + self.extra * v


class _CoarseLevels:
    """Levels 1..L of a :class:`Hierarchy` as a hierarchy of their own, for the Taichi
    store (:class:`~tcallus.linsolve.multigrid.gmres.MGStore`): its V-cycle below the
    matrix-free finest level runs in the multigrid kernels (level matrices with f32
    values, arithmetic in f64)."""

    def __init__(self, h: Hierarchy):
        self._h = h
        self.As, self.Ps, self.Rs = h.As[1:], h.Ps[1:], h.Rs[1:]
        self.dinv, self.cinv = h.dinv[1:], h.cinv

    def cheb(self, level: int) -> tuple[float, float]:
        return self._h.cheb(level + 1)


COARSE_FORMS = ("auto", "scipy", "fused", "parallel")
#: where the solve keeps its vectors: numpy on the host, or device ndarrays
#: (:mod:`.mf_mg_device`); "auto": the host on the CPU backend, the device elsewhere
VECTOR_FORMS = ("auto", "host", "device")


class MatrixFreeMG(LinearSolver):
    """GMRES + block geometric multigrid, the finest level matrix-free (module docstring)."""

    name = "mf-mg"

    def __init__(self, rtol: float = 5e-8, maxit: int = 500, restart: int = 30,
                 u_cycle: tuple[int, int] = (2, 2), p_cycle: tuple[int, int] = (1, 1),
                 ratio: float = 20.0, coarse_size: int = 400,
                 schur: tuple[str, float] = ("bulk", 1.0), history: int = 10,
                 smooth_prolongation: bool = True, coarse: str = "auto",
                 vectors: str = "auto"):
        super().__init__()
        if coarse not in COARSE_FORMS:
            raise ValueError(f"mf-mg: coarse={coarse!r}; allowed: {', '.join(COARSE_FORMS)}")
        if vectors not in VECTOR_FORMS:
            raise ValueError(f"mf-mg: vectors={vectors!r}; allowed: {', '.join(VECTOR_FORMS)}")
        self.vectors = vectors
        self._device = None  # the device vectors (mf_mg_device.DeviceSolve)
        self.smooth_prolongation = bool(smooth_prolongation)
        self.coarse = coarse
        self._store = None
        if not 0.0 < rtol < 1.0:
            raise ValueError(f"mf-mg: rtol={rtol} must be in (0, 1)")
        if maxit < 1 or restart < 1:
            raise ValueError("mf-mg: maxit and restart must be >= 1")
        self.rtol, self.maxit, self.restart = float(rtol), int(maxit), int(restart)
        self.u_cycle, self.p_cycle = tuple(u_cycle), tuple(p_cycle)
        self.ratio, self.coarse_size, self.schur = float(ratio), int(coarse_size), schur
        self.history = int(history)
        self._P_key = None
        self.products = 0  # matrix-free products applied (all blocks), for the bench

    def _setup(self, system) -> None:
        if system.hints is None:
            raise SolverError("mf-mg: a structured node grid (grid hints) is needed for the "
                              "prolongations")
        if system.schur_mass is None:
            raise SolverError("mf-mg: the step system supplies no Schur-complement diagonal "
                              "(schur_mass)")
        system.step_operator()  # refuses a system without one, before any work
        if self._P_key != system.structure:
            axes = system.hints.axes  # 2D or 3D
            maps, tied = u_node_maps(system.hints)
            self._Pu = prolongations_nd(axes, maps, tied, self.coarse_size)
            self._Pp = prolongations_nd(axes, p_node_maps(system.hints, system.n_u), -1,
                                        self.coarse_size)
            self._P_key = system.structure
        self.n, self.n_u = system.n, system.n_u
        sm = system.schur_mass(*self.schur)
        self._schur_diag = sm
        self._hu = self._hierarchy(system.K, self._Pu, self.u_cycle, _FineOperator(self, "u"),
                                   self.smooth_prolongation)
        S = system.C + sp.diags(sm)
        self._hp = self._hierarchy(S.tocsr(), self._Pp, self.p_cycle,
                                   _FineOperator(self, "p", sm))
        self._load_coarse()
        self._Y = np.zeros((0, self.n))   # the projection history: A Y = W, W orthonormal
        self._W = np.zeros((0, self.n))
        if self._on_device():
            from .mf_mg_device import DeviceSolve

            d = self._device
            if d is None or (d.n, d.n_u, d.m) != (self.n, self.n_u, self.restart):
                self._device = DeviceSolve(self.n, self.n_u, self.restart)
            self._device.load(self)

    def _on_device(self) -> bool:
        """Whether the solve keeps its vectors on the device (``vectors``; "auto": off
        the CPU backend). It needs coarse levels in the store (two or more levels in
        both hierarchies)."""
        from ...runtime import on_cpu

        want = self.vectors == "device" or (self.vectors == "auto" and not on_cpu())
        return want and set(self._coarse_ids) == {"u", "p"}

    def _load_coarse(self) -> None:
        """The coarse levels of both hierarchies into the Taichi store (``coarse``
        "fused": one serial kernel a V-cycle, "parallel": one parallel kernel a pass, the
        GPU form; "scipy": their V-cycles stay in :meth:`Hierarchy.vcycle`; "auto": scipy
        on the CPU, where the three took the same time on 3D healing days at 1 mm, 10.7-
        15.8 s a day; parallel on a GPU, so the vectors stay on the device there)."""
        from ...runtime import on_cpu

        form = self.coarse
        if form == "auto":
            form = "scipy" if on_cpu() and self.vectors != "device" else "parallel"
        if self.vectors == "device" and form == "scipy":
            form = "parallel"  # the device vectors' V-cycles run in the store
        self._coarse_form = form
        self._coarse_ids = {}
        views = []
        for name, h in (("u", self._hu), ("p", self._hp)):
            if form != "scipy" and len(h.As) > 1:
                self._coarse_ids[name] = len(views)
                views.append(_CoarseLevels(h))
        if views:
            from ..multigrid.gmres import MGStore

            if self._store is None:
                self._store = MGStore()
            self._store.load(views, {})

    def _vcycle(self, name: str, b: np.ndarray) -> np.ndarray:
        """One V-cycle of hierarchy ``name`` ("u" or "p"): the finest level's smoothing
        and residual matrix-free, the coarse levels in the store's kernels."""
        h = self._hu if name == "u" else self._hp
        which = self._coarse_ids.get(name)
        if which is None:
            return h.vcycle(b)
        x = h.smooth(0, None, b, h.pre)
        r = b - h.As[0] @ x
        xc = self._store.apply(which, h.Rs[0] @ r, (h.pre, h.post),
                               fused=self._coarse_form == "fused")
        x = x + h.Ps[0] @ xc
        return h.smooth(0, x, b, h.post)

    def _remember(self, x: np.ndarray) -> None:
        """Add a solution to the projection history of the day (mg-gmres's "project":
        the next start is corrected by the minimal-residual combination of the day's
        solutions, Fischer 1998; the matrix is fixed over the day)."""
        if self.history == 0:
            return
        self._W, self._Y = projection.remember(self._W, self._Y, x, self._apply(x),
                                               self.history)

    def _hierarchy(self, A, Ps, cycle, fine, smooth: bool = False) -> Hierarchy:
        h = Hierarchy(A, Ps, cycle, self.ratio, smooth_prolongation=smooth)
        h.As[0] = fine  # the finest level applied matrix-free from here on
        return h

    def _apply(self, x: np.ndarray, block: str = "full") -> np.ndarray:
        self.products += 1
        return self._op.matvec(x, block)

    def _precondition_block(self, r: np.ndarray) -> np.ndarray:
        n_u = self.n_u
        yp = -self._vcycle("p", r[n_u:])
        x = np.zeros(self.n)
        x[n_u:] = yp
        Qy = -self._apply(x, "coupling")[:n_u]  # the u rows of A [0; y_p]: -Q y_p
        yu = self._vcycle("u", r[:n_u] + Qy)
        return np.concatenate([yu, yp])

    def _block_norms(self, x: np.ndarray, b: np.ndarray) -> tuple[float, float, float, float]:
        n_u = self.n_u
        xu = np.zeros(self.n)
        xu[:n_u] = x[:n_u]
        xp = np.zeros(self.n)
        xp[n_u:] = x[n_u:]
        Au, Ap = self._apply(xu), self._apply(xp)  # the u and p columns of A x
        r = b - Au - Ap
        nrm = np.linalg.norm
        return (nrm(r[:n_u]), nrm(r[n_u:]), nrm(Au[:n_u]) + nrm(Ap[:n_u]) + nrm(b[:n_u]),
                nrm(Au[n_u:]) + nrm(Ap[n_u:]) + nrm(b[n_u:]))

    def _solve(self, rhs, x0):
        self._op = self.system.step_operator()
        n, n_u = self.n, self.n_u
        if not np.any(rhs):
            return np.zeros(n), 0
        x = np.zeros(n) if x0 is None else np.array(x0, dtype=np.float64)
        if self._W.shape[0]:
            x = x + (self._W @ (rhs - self._apply(x))) @ self._Y
        if self._device is not None and self._on_device():
            return self._solve_device(rhs, x)
        total = 0
        for _ in range(20):
            ru, rp, su, sp_ = self._block_norms(x, rhs)
            if not (np.isfinite(ru) and np.isfinite(rp)):
                raise SolverError("mf-mg: non-finite residual (check materials and boundary "
                                  "conditions)")
            rel = max(ru / su if su > 0 else 0.0, rp / sp_ if sp_ > 0 else 0.0)
            if ru <= self.rtol * su and rp <= self.rtol * sp_:
                self._remember(x)
                return x, total
            if total >= self.maxit:
                break
            # GMRES in the inner product weighting each block by 1 / its balance scale,
            # to the tolerance that brings both blocks below rtol (a tenth of it: the
            # weighted norm sums the two)
            if not (su > 0 and sp_ > 0):  # a block without terms (a zero start and
                # right-hand side there): the scales of the preconditioned right-hand side
                _, _, su2, sp2 = self._block_norms(self._precondition_block(rhs), rhs)
                su, sp_ = (su if su > 0 else su2) or 1.0, (sp_ if sp_ > 0 else sp2) or 1.0
            w = np.concatenate([np.full(n_u, 1.0 / su), np.full(n - n_u, 1.0 / sp_)])
            r0w = np.hypot(ru / su, rp / sp_)
            target = 0.1 * self.rtol
            res = gmres(self._apply, rhs, apply_M=self._precondition_block, weights=w, x0=x,
                        atol=target, rtol=0.0, restart=self.restart,
                        max_iterations=self.maxit - total, flexible=False,
                        raise_on_failure=False, name="mf-mg GMRES")
            x = res.x
            total += res.iterations
            if res.iterations == 0 and r0w > target:
                break
        raise SolverError(f"mf-mg: no convergence in {total} iterations (relative block "
                          f"residual {rel:.2e} > {self.rtol:.1e})")

    def _solve_device(self, rhs: np.ndarray, x: np.ndarray):
        """:meth:`_solve` with the vectors on the device (:mod:`.mf_mg_device`): the
        same stopping rule and weights; rhs and the start copied in, x out."""
        d = self._device
        d.put("x", x)
        d.put("rhs", rhs)
        total = 0
        rel = np.inf
        for _ in range(20):
            ru, rp, su, sp_ = d.block_norms(self)
            if not (np.isfinite(ru) and np.isfinite(rp)):
                raise SolverError("mf-mg: non-finite residual (check materials and boundary "
                                  "conditions)")
            rel = max(ru / su if su > 0 else 0.0, rp / sp_ if sp_ > 0 else 0.0)
            if ru <= self.rtol * su and rp <= self.rtol * sp_:
                x = d.get("x")
                self._remember(x)
                return x, total
            if total >= self.maxit:
                break
            if not (su > 0 and sp_ > 0):  # the scales of the preconditioned right-hand side
                d.precondition(self, d.vec["rhs"], d.vec["z"])
                _, _, su2, sp2 = d.block_norms(self, "z")
                su, sp_ = (su if su > 0 else su2) or 1.0, (sp_ if sp_ > 0 else sp2) or 1.0
            r0w = np.hypot(ru / su, rp / sp_)
            target = 0.1 * self.rtol
            its = d.gmres(self, 1.0 / su, 1.0 / sp_, target, self.maxit - total)
            total += its
            if its == 0 and r0w > target:
                break
        raise SolverError(f"mf-mg: no convergence in {total} iterations (relative block "
                          f"residual {rel:.2e} > {self.rtol:.1e})")
