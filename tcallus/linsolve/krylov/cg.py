"""Preconditioned conjugate gradients (numpy): symmetric positive definite A and M."""
from __future__ import annotations

import numpy as np

from ..base import SolverError
from .result import KrylovResult, Operator, not_converged, start


def cg(apply_A: Operator, b: np.ndarray, *, apply_M: Operator | None = None,
       x0: np.ndarray | None = None, rtol: float = 1e-10, atol: float = 0.0,
       max_iterations: int | None = None, raise_on_failure: bool = True,
       name: str = "CG") -> KrylovResult:
    """x with A x = b to |b - A x| <= max(rtol |b|, atol) (2-norm, the criterion of
    scipy's ``cg``), M ~ A^-1 (``apply_M``, SPD; default the identity).
    ``max_iterations`` defaults to 10 n. A direction of non-positive curvature
    (p^T A p <= 0: A not positive definite) or r^T M r < 0 (M not positive definite)
    raises :class:`SolverError`; so does non-convergence unless
    ``raise_on_failure=False``."""
    x, r, apply_M, max_iterations = start(apply_A, b, apply_M, x0, max_iterations, 10)
    target = max(rtol * float(np.linalg.norm(b)), atol)
    rn = float(np.linalg.norm(r))
    out = KrylovResult(x, 0, [rn], True)
    if rn <= target:
        return out
    z = apply_M(r)
    rz = float(r @ z)
    p = z.copy()
    for k in range(1, max_iterations + 1):
        if not rz > 0.0:
            raise SolverError(f"{name} broke down: r^T M r = {rz:.3g} (the preconditioner "
                              "is not positive definite, or not finite)")
        q = apply_A(p)
        pq = float(p @ q)
        if not pq > 0.0:
            raise SolverError(f"{name} broke down: p^T A p = {pq:.3g} (the operator is not "
                              "positive definite, or not finite)")
        alpha = rz / pq
        x += alpha * p
        r -= alpha * q
        rn = float(np.linalg.norm(r))
        out.iterations = k
        out.residuals.append(rn)
        if rn <= target:
            return out
        z = apply_M(r)
        rz_new = float(r @ z)
        p = z + (rz_new / rz) * p
        rz = rz_new
    return not_converged(out, f"{name}: no convergence in {max_iterations} iterations "
                              f"(residual {rn:.2e} > {target:.1e})", raise_on_failure)
