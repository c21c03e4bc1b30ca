"""Krylov methods on callables: the one implementation of GMRES, CG and MINRES.

Each method solves A x = b given ``apply_A`` (v -> A v) and optionally
``apply_M`` (v -> M v, M ~ A^-1, the preconditioner) over numpy vectors, and
returns a :class:`KrylovResult` (x, iterations, residual history, converged);
breakdown and (by default) non-convergence raise
:class:`~tcallus.linsolve.base.SolverError`.

* ``result``: :class:`KrylovResult`;
* ``gmres``: :func:`gmres`, restarted right-preconditioned GMRES / FGMRES in a
  weighted inner product (the large-strain Newton systems; the multigrid solver's
  form for GPU backends);
* ``cg``: :func:`cg`, preconditioned conjugate gradients (SPD A and M);
* ``minres``: :func:`minres`, preconditioned MINRES (symmetric, possibly
  indefinite A; SPD M);
* ``taichi_gmres``: the same GMRES as a Taichi ``ti.func`` (one fused
  device-side solve; its operator supplied as ``ti.func`` products), the fast
  backend of ``mg-gmres`` (:mod:`tcallus.linsolve.multigrid.kernels`), tested
  against :func:`gmres`.
"""
from .cg import cg
from .gmres import gmres
from .minres import minres
from .result import KrylovResult

__all__ = ["KrylovResult", "cg", "gmres", "minres"]
