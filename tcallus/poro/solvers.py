"""Linear solvers for one backward-Euler step, behind one interface.

``make_solver(name)`` returns a :class:`StepSolver`; names:

* ``direct``: sparse direct factorisation of the full symmetric quasi-definite
  step matrix (multifrontal signed Cholesky on the nested-dissection tree;
  SuperLU as option and fallback), factorised once per (materials, dt) and
  reused for every ramp step of the day.
* ``taichi-ldlt``: Taichi's sparse LDL^T (Eigen SimplicialLDLT) of the same
  matrix, with iterative refinement (:mod:`tcallus.poro.taichi_direct`).
* ``mg-gmres``: restarted GMRES with a block upper-triangular preconditioner,
  one geometric-multigrid V-cycle (Galerkin coarse operators, Chebyshev
  smoothing, Taichi kernels) on K and one on S^ (:mod:`tcallus.poro.multigrid`).
* ``auto``: ``direct`` while its factor fits in memory, ``mg-gmres`` beyond.
* ``jacobi-cg``: conjugate gradients on the pressure Schur complement
  S = C + Q^T K^-1 Q (SPD), preconditioned by the diagonal of
  S^ = dt H + L + M + M_p / K_dr (Jacobi), with every K^-1 applied by an inner
  Jacobi-preconditioned CG written as Taichi kernels. Warm-started from the
  previous step. Known to be slow on high stiffness contrast (it is the
  user's named baseline; see shared/notes/poroelastic-numerics.md).

A solver that does not reach its tolerance raises :class:`SolverError`.
"""
from __future__ import annotations

import logging
import time
from abc import ABC, abstractmethod

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
import taichi as ti

from . import pcg_kernels as kern

log = logging.getLogger(__name__)

SOLVERS = ("direct", "jacobi-cg", "taichi-ldlt", "mg-gmres", "auto")


class SolverError(RuntimeError):
    """A linear solve failed (no convergence, non-finite values)."""


class StepSolver(ABC):
    """Solves the step system of a :class:`~tcallus.poro.assembly.PoroSystem`."""

    name = "?"

    def __init__(self):
        self.system = None
        self._key = None
        self.stats = {"setup_s": 0.0, "solve_s": 0.0, "iterations": 0, "solves": 0}

    def prepare(self, system, dt: float) -> None:
        """(Re)build whatever depends on the matrices; cached per (materials, dt)."""
        key = (id(system), system.version, float(f"{dt:.12g}"))  # equal ramp steps share one setup
        if key == self._key:
            return
        t0 = time.perf_counter()
        self.system = system
        self._setup(system, float(dt))
        self._key = key
        self.stats["setup_s"] += time.perf_counter() - t0

    def solve(self, rhs: np.ndarray, x0: np.ndarray | None = None) -> np.ndarray:
        t0 = time.perf_counter()
        x, its = self._solve(rhs, x0)
        self.stats["solve_s"] += time.perf_counter() - t0
        self.stats["iterations"] += its
        self.stats["solves"] += 1
        self.last_iterations = its
        if not np.all(np.isfinite(x)):
            raise SolverError(f"{self.name}: non-finite solution")
        return x

    @abstractmethod
    def _setup(self, system, dt: float) -> None: ...

    @abstractmethod
    def _solve(self, rhs: np.ndarray, x0: np.ndarray | None) -> tuple[np.ndarray, int]: ...


class DirectSolver(StepSolver):
    """Sparse direct solve of the step matrix, factorised once per (materials, dt)
    and reused for every ramp step of the day.

    ``method="multifrontal"`` (default): signed-Cholesky ``A = L J L^T`` with
    dense fronts on the grid's nested-dissection tree
    (:mod:`tcallus.poro.multifrontal`): no pivoting (the matrix is symmetric
    quasi-definite), one triangle stored, dense work in BLAS-3. Independent
    subtrees go to ``threads`` processes (:mod:`tcallus.poro.mf_team`: this one
    and worker processes sharing the factor in shared memory; threads gained
    nothing, the per-front Python work holds the GIL). Default
    (:meth:`tree_processes`): the runtime's ``threads`` (``--threads N``), else
    all cores from :attr:`TEAM_MIN_UNKNOWNS` unknowns up, else one. Measured
    on the 2-core machine at L2: factorisation 1.6x, 10 solves 1.4x on 2
    processes; the factor is bitwise that of one process. If the workers
    cannot start or die, the solver goes on in one process (logged).
    ``method="superlu"``: SuperLU (scipy) in the same nested-dissection order
    without pivoting; stores L and U.

    Every solve checks its residual and refines iteratively; above
    ``check_rtol`` after refinement, or when a front is not definite, the
    solver falls back to ``ordering="colamd"``: SuperLU with COLAMD and
    partial pivoting (logged).
    """

    name = "direct"
    ORDERINGS = ("nested-dissection", "colamd")
    METHODS = ("multifrontal", "superlu")

    def __init__(self, ordering: str = "nested-dissection", check_rtol: float = 1e-8,
                 method: str = "multifrontal", threads: int | None = None):
        super().__init__()
        if ordering not in self.ORDERINGS:
            raise ValueError(f"ordering={ordering!r}; allowed: {', '.join(self.ORDERINGS)}")
        if method not in self.METHODS:
            raise ValueError(f"method={method!r}; allowed: {', '.join(self.METHODS)}")
        if threads is not None and int(threads) < 1:
            raise ValueError(f"threads={threads} must be >= 1")
        self.ordering = ordering
        self.method = method
        self.threads = None if threads is None else int(threads)
        self.check_rtol = check_rtol
        self._perm_key = None
        self._symbolic = None
        self._symbolic_key = None
        self._mf = None
        self._lu = None
        self._perm = None
        self._team = None
        self._team_failed = False
        self._team_closer = None

    #: below this many unknowns the tree is factorised in one process by default
    #: (L0, 7k unknowns: the processes' start ~0.7 s and per-solve hand-offs ~1 ms
    #: outweigh the gain; L1, 29k: 1.3x per day on 2 processes)
    TEAM_MIN_UNKNOWNS = 20_000
    #: the solves go through the team from this many unknowns (L1: ~1.0x, L2: 1.3-1.4x)
    TEAM_SOLVE_MIN_UNKNOWNS = 50_000

    def tree_processes(self, n: int) -> int:
        """Processes that factorise the tree: ``threads`` if given, else the
        runtime's ``threads`` (``--threads N``), else all cores for systems of
        at least :attr:`TEAM_MIN_UNKNOWNS` unknowns, else one."""
        from ..runtime import cpu_threads, requested_threads

        if self.threads is not None:
            return self.threads
        req = requested_threads()
        if req is not None:
            return int(req)
        return cpu_threads() if n >= self.TEAM_MIN_UNKNOWNS else 1

    def close(self) -> None:
        """Stop the worker processes, if any (also done at exit)."""
        if self._team_closer is not None:
            self._team_closer()
        self._team = self._team_closer = None

    @property
    def active_method(self) -> str | None:
        """What factorised the current matrix: ``multifrontal``, ``superlu`` (nested
        dissection, unpivoted) or ``colamd`` (SuperLU, partial pivoting)."""
        if self._mf is not None:
            return "multifrontal"
        if self._lu is not None:
            return "superlu" if self._perm is not None else "colamd"
        return None

    @property
    def factor_bytes(self) -> int:
        """Memory held by the current factor (bytes; SuperLU: values + indices of L and U)."""
        if self._mf is not None:
            return self._mf.nbytes
        if self._lu is not None:
            return int(12 * (self._lu.nnz))
        return 0

    def _setup(self, system, dt):
        self._A = system.matrix(dt)
        self._dt = dt
        self._mf = self._lu = None
        if self.ordering == "nested-dissection":
            try:
                if self.method == "multifrontal":
                    self._factor_multifrontal(system)
                else:
                    self._factor_superlu_nd(system)
                return
            except (RuntimeError, ValueError) as exc:
                log.warning("direct: %s factorisation failed (%s); falling back to SuperLU with "
                            "COLAMD and partial pivoting", self.method, exc)
        self._factor_colamd()

    def _factor_multifrontal(self, system):
        from .multifrontal import MultifrontalFactor, Symbolic

        if (self._symbolic is None or self._symbolic_key != id(system)
                or not self._symbolic.matches(self._A)):
            t0 = time.perf_counter()
            self._symbolic = Symbolic(system.grid, system.dofs, self._A)
            self._symbolic_key = id(system)
            self.stats["analysis_s"] = self.stats.get("analysis_s", 0.0) + time.perf_counter() - t0
        self._perm = None
        procs = self.tree_processes(self._A.shape[0])
        team = self._team_for(self._symbolic, procs)
        if team is not None:
            from .mf_team import TeamError

            try:
                self._mf = MultifrontalFactor(self._symbolic, self._A, team=team)
                if self._A.shape[0] < self.TEAM_SOLVE_MIN_UNKNOWNS:
                    self._mf.team = None  # solves in this process, on the shared factor
                return
            except TeamError as exc:
                log.warning("direct: the worker processes failed (%s); factorising in one "
                            "process from now on", exc)
                self.close()
                self._team_failed = True
        self._mf = MultifrontalFactor(self._symbolic, self._A, threads=1 if team else procs)

    def _team_for(self, symbolic, procs: int):
        """The worker-process team of this tree (started once), or None."""
        if procs < 2 or self._team_failed:
            return None
        if self._team is not None and self._team.symbolic is symbolic \
                and self._team.n_procs == procs:
            return self._team
        self.close()
        import weakref

        from .mf_team import SubtreeTeam

        t0 = time.perf_counter()
        try:
            team = SubtreeTeam(symbolic, procs)
        except Exception as exc:  # no /dev/shm room, no subprocesses, no local socket
            log.warning("direct: could not start %d worker processes (%s); factorising in "
                        "one process", procs, exc)
            self._team_failed = True
            return None
        self._team = team
        self._team_closer = weakref.finalize(self, team.close)
        # once per run, like the symbolic analysis
        self.stats["workers_start_s"] = self.stats.get("workers_start_s", 0.0) \
            + time.perf_counter() - t0
        return team

    def worker_pids(self) -> list[int]:
        """Process ids of the worker processes (empty: one process)."""
        return [p.pid for p in self._team.procs] if self._team is not None else []

    def _factor_superlu_nd(self, system):
        from .ordering import dof_nested_dissection

        if self._perm_key != id(system) or self._perm is None:
            self._perm = dof_nested_dissection(system.grid, system.dofs)
            self._perm_key = id(system)
        Ap = self._A[self._perm][:, self._perm].tocsc()
        self._lu = spla.splu(Ap, permc_spec="NATURAL", diag_pivot_thresh=0.0,
                             options=dict(SymmetricMode=True))

    def _factor_colamd(self):
        self._mf = None
        self._perm = None
        self._perm_key = None
        try:
            self._lu = spla.splu(self._A.tocsc(), permc_spec="COLAMD")
        except RuntimeError as exc:  # singular
            raise SolverError(f"direct: factorisation failed ({exc}); "
                              "check boundary conditions and materials") from exc

    def _apply(self, rhs):
        if self._mf is not None:
            if self._mf.team is not None:
                from .mf_team import TeamError

                try:
                    return self._mf.solve(rhs)
                except TeamError as exc:  # a worker died: same factor, one process
                    log.warning("direct: the worker processes failed (%s); solving in one "
                                "process from now on", exc)
                    self._mf.team = None
                    self._team_failed = True
                    self.close()
            return self._mf.solve(rhs)
        if self._perm is None:
            return self._lu.solve(rhs)
        x = np.empty_like(rhs)
        x[self._perm] = self._lu.solve(rhs[self._perm])
        return x

    def _solve(self, rhs, x0):
        bn = np.linalg.norm(rhs)
        if bn == 0.0:
            return np.zeros_like(rhs), 0
        x = self._apply(rhs)
        res = np.linalg.norm(self._A @ x - rhs) / bn
        for _ in range(2):  # iterative refinement, rarely needed
            if res <= self.check_rtol:
                break
            x = x + self._apply(rhs - self._A @ x)
            res = np.linalg.norm(self._A @ x - rhs) / bn
        if not res <= self.check_rtol and self.ordering != "colamd":
            log.warning("direct: residual %.2e after the unpivoted factorisation; "
                        "re-factorising with COLAMD and partial pivoting", res)
            self.ordering = "colamd"
            self._factor_colamd()
            x = self._lu.solve(rhs)
            res = np.linalg.norm(self._A @ x - rhs) / bn
        if not res <= max(self.check_rtol, 1e-6):
            raise SolverError(f"direct: relative residual {res:.2e} > 1e-6 (ill-conditioned "
                              "system: check for extreme material contrasts)")
        return x, 0


class TaichiJacobiPCG:
    """Jacobi-PCG on a fixed SPD CSR matrix, Taichi kernels."""

    def __init__(self, A: sp.csr_matrix, fused: bool):
        A = A.tocsr()
        n = A.shape[0]
        d = A.diagonal()
        if np.any(d <= 0):
            raise SolverError("jacobi-cg: displacement block has a non-positive diagonal")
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
            raise SolverError(f"jacobi-cg: inner PCG did not converge in {maxit} iterations "
                              f"(relative residual {np.sqrt(rr) / bn:.2e} > {rtol:.1e})")
        return self.x.to_numpy(), its


class SchurJacobiCG(StepSolver):
    """CG on the pressure Schur complement with inner Jacobi-PCG on K."""

    name = "jacobi-cg"

    def __init__(self, rtol: float = 1e-10, inner_rtol: float = 1e-12, maxit: int = 2000,
                 inner_maxit: int = 100000, fused: bool | None = None):
        super().__init__()
        self.rtol, self.inner_rtol = rtol, inner_rtol
        self.maxit, self.inner_maxit = maxit, inner_maxit
        self.fused = fused
        self._inner = None
        self._inner_key = None
        self._u_prev = None

    def _setup(self, system, dt):
        from ..runtime import current_arch

        fused = self.fused if self.fused is not None else (current_arch() in (None, "cpu"))
        ikey = (id(system), system.version)
        if ikey != self._inner_key:  # K does not depend on dt
            self._inner = TaichiJacobiPCG(system.K, fused)
            self._inner_key = ikey
        self.Q = system.Q.tocsr()
        self.QT = self.Q.T.tocsr()
        self.C = system.pp_block(dt)
        # Jacobi preconditioner of S^ = C + M_p / K_dr (lumped r-weighted mass)
        g = system.grid
        m = system.materials
        lam = m.E * m.nu / ((1 + m.nu) * (1 - 2 * m.nu))
        mu = m.E / (2 * (1 + m.nu))
        kdr = lam + 2 * mu / 3
        act = g.active.ravel()
        w = np.zeros(act.size)
        w[act] = g.element_volumes().ravel()[act] / 4.0 * m.alpha[act] ** 2 / kdr[act]
        _, gp = system.dofs.element_dofs(g)
        diag = self.C.diagonal().copy()
        gpl = gp - system.dofs.n_u
        ok = (gp >= 0) & act[:, None]
        np.add.at(diag, gpl[ok], np.repeat(w[:, None], 4, axis=1)[ok])
        self.Sdinv = 1.0 / diag

    def _k_solve(self, b, x0=None):
        x, its = self._inner.solve(b, x0, self.inner_rtol, self.inner_maxit)
        self._inner_its += its
        return x

    def _solve(self, rhs, x0):
        nu_ = self.system.dofs.n_u
        f, g = rhs[:nu_], rhs[nu_:]
        self._inner_its = 0
        p = np.zeros(g.size) if x0 is None else x0[nu_:].copy()
        u_guess = None if x0 is None else x0[:nu_]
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
                raise SolverError(f"jacobi-cg: Schur CG did not converge in {self.maxit} iterations "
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
        log.debug("jacobi-cg: %d outer, %d inner iterations", outer, self._inner_its)
        self.last_outer = outer
        return np.concatenate([u, p]), self._inner_its


def make_solver(name: str, **options) -> StepSolver:
    """Solver by name (see module docstring)."""
    if name == "direct":
        return DirectSolver(**options)
    if name == "jacobi-cg":
        return SchurJacobiCG(**options)
    if name == "taichi-ldlt":
        from .taichi_direct import TaichiLDLTSolver

        return TaichiLDLTSolver(**options)
    if name == "mg-gmres":  # imports stay local: multigrid imports this module
        from .multigrid import MultigridGMRES

        return MultigridGMRES(**options)
    if name == "auto":
        from .multigrid import AutoSolver

        return AutoSolver(**options)
    raise ValueError(f"solver={name!r} is not known; allowed: {', '.join(SOLVERS)}")
