"""The ``jacobi-cg`` solver: matrix-free MINRES with the Jacobi preconditioner.

The design's "Jacobi-preconditioned CG" on the u-p step matrix

    A = [ K      -Q ]
        [ -Q^T   -C ]

which is symmetric but indefinite, so CG does not apply to it; MINRES is the
Lanczos (CG-type) method for symmetric indefinite matrices, and it takes an SPD
preconditioner: here M^-1 = diag(diag K, diag S^), S^ = C + diag(schur_mass) the
step system's approximation of the pressure Schur complement (the diagonal of C
alone can vanish where the tissue is undrained). A is applied element by element
(:class:`~.operator.ElementOperator`: no global matrix) and every iteration runs
on the device (:mod:`.kernels`): one fused launch per ``fused_steps`` iterations
in one thread, or one launch per iteration with parallel loops.

Converged when both blocks' residuals are below ``rtol`` times the size of the
terms that balance in them, |r_u| <= rtol s_u and |r_p| <= rtol s_p (as
``mg-gmres``), checked on the true residual: MINRES runs to its own estimate
(the M-norm residual) times ``rtol``; where the block test is not met it
restarts from its iterate with a tolerance tightened by ``ETA_FACTOR``, up to
``max_cycles`` times. MINRES's own target is relative to |b|_M, not to the start's
residual, so the extrapolated start of a ramp step saves iterations.

Its iterations grow with refinement and with the stiffness contrast (one-level
preconditioner; measured in bench/solver.py and bench/README.md): the design's
method, usable on small grids and as a baseline, not the production solver.
"""
from __future__ import annotations

import logging

import numpy as np

from ..base import LinearSolver, SolverError
from . import kernels as kern
from .operator import ElementOperator

log = logging.getLogger(__name__)

#: below this many unknowns the CPU runs MINRES fused in one thread (the dispatch of
#: a parallel loop costs more than the loop; bench/solver.py --solvers jacobi-cg)
FUSED_BELOW = 20_000
#: MINRES's own tolerance (on its M-norm residual estimate) is this times rtol, and
#: tightened by it again at a restart: the block test on the true residual is then
#: met in one cycle on the callus (a tighter estimate costs a few per cent more
#: iterations; a restart loses the Krylov space and costs about as many again)
ETA_FACTOR = 1e-2


class JacobiMinres(LinearSolver):
    """MINRES, Jacobi-preconditioned, on the step system's element operator."""

    name = "jacobi-cg"

    def __init__(self, rtol: float = 1e-8, maxit: int | None = None, fused: bool | None = None,
                 precision: str = "double", max_cycles: int = 6, fused_steps: int = 100_000,
                 check_every: int = 25):
        super().__init__()
        if not 0.0 < rtol < 1.0:
            raise ValueError(f"jacobi-cg: rtol={rtol} must be in (0, 1)")
        self.rtol = float(rtol)
        self.maxit = None if maxit is None else int(maxit)
        self.fused = fused
        self.precision = precision
        self.max_cycles = int(max_cycles)
        self.fused_steps = int(fused_steps)
        self.check_every = int(check_every)
        self.op: ElementOperator | None = None
        self._structure = None
        self.last_cycles = 0

    def _setup(self, system) -> None:
        if system.schur_mass is None:
            raise SolverError("jacobi-cg: the step system supplies no Schur-complement "
                              "diagonal (schur_mass); use the direct solver")
        blocks = system.element_blocks()
        if self.op is None or self._structure != system.structure or self.op.ne != blocks.n_elements:
            self.op = ElementOperator(blocks, system.n, system.n_u, self.precision)
            self._structure = system.structure
        else:
            self.op.load(blocks)
        op = self.op
        d = op.diagonal()
        n_u = system.n_u
        du = d[:n_u]
        dp = -d[n_u:] + system.schur_mass()
        if np.any(du <= 0) or np.any(dp <= 0) or not np.all(np.isfinite(d)):
            raise SolverError("jacobi-cg: the Jacobi preconditioner is not positive "
                              "(non-positive stiffness diagonal or Schur diagonal)")
        op.put("dinv", np.concatenate([1.0 / du, 1.0 / dp]))
        if self.fused is None:
            from ... import runtime

            self._fused = runtime.on_cpu() and system.n < FUSED_BELOW
        else:
            self._fused = bool(self.fused)

    def _run(self, eta: float, limit: int) -> tuple[int, int]:
        """MINRES from the device x until its M-norm residual estimate is below eta
        |b|_M; (status, iterations)."""
        op = self.op
        v = op.vec
        t = op._tables
        kern.minres_start(*t, op.Ae, op.edof, v["dinv"], v["b"], v["x"], v["r1"], v["r2"],
                          v["y"], v["v"], v["w"], v["w2"], op.sc, op.part, eta, float(limit), op.m)
        args = (*t, op.Ae, op.edof, v["dinv"], v["x"], v["r1"], v["r2"], v["y"], v["v"],
                v["w"], v["w2"], op.sc, op.part)
        while True:
            sc = op.sc.to_numpy()
            if sc[kern.DONE] != kern.RUNNING:
                return int(sc[kern.DONE]), int(sc[kern.ITER])
            if self._fused:
                kern.minres_fused(*args, self.fused_steps, op.m)
            else:
                for _ in range(self.check_every):
                    kern.minres_steps(*args, op.m)

    def _solve(self, rhs, x0):
        op = self.op
        n = op.n
        if not np.any(rhs):
            return np.zeros(n), 0
        op.put("b", rhs)
        op.put("x", np.zeros(n) if x0 is None else x0)
        maxit = self.maxit if self.maxit is not None else max(1000, 50 * n)
        total, eta = 0, self.rtol * ETA_FACTOR
        for cycle in range(self.max_cycles + 1):
            ru, rp, su, sp = op.block_norms()
            if not (np.isfinite(ru) and np.isfinite(rp)):
                raise SolverError("jacobi-cg: non-finite residual (check materials and "
                                  "boundary conditions)")
            rel = max(ru / su if su > 0 else 0.0, rp / sp if sp > 0 else 0.0)
            if ru <= self.rtol * su and rp <= self.rtol * sp:
                self.last_cycles = cycle
                return op.get("x"), total
            if total >= maxit or cycle == self.max_cycles:
                break
            if cycle > 0:  # the estimate was met but the block test not: tighten
                eta = max(eta * ETA_FACTOR, 1e-15)
            status, its = self._run(eta, maxit - total)
            total += its
            if status == kern.BREAKDOWN:
                raise SolverError("jacobi-cg: MINRES broke down (the preconditioner is not "
                                  "positive definite, or the values are not finite)")
        raise SolverError(f"jacobi-cg: no convergence in {total} MINRES iterations "
                          f"({cycle} restarts; relative block residual {rel:.2e} > "
                          f"{self.rtol:.1e})")
