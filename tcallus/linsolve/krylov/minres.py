"""Preconditioned MINRES (numpy): symmetric, possibly indefinite A; SPD M.

The Lanczos process of M A with the Paige & Saunders (1975) updates (as in
scipy's ``minres``), minimising the M-weighted residual |b - A x|_M over the
Krylov space; its estimate phi_k is the residual the stopping test reads.
"""
from __future__ import annotations

import numpy as np

from ..base import SolverError
from .result import KrylovResult, Operator, not_converged, start


def minres(apply_A: Operator, b: np.ndarray, *, apply_M: Operator | None = None,
           x0: np.ndarray | None = None, rtol: float = 1e-10, atol: float = 0.0,
           max_iterations: int | None = None, raise_on_failure: bool = True,
           name: str = "MINRES") -> KrylovResult:
    """x with A x = b to phi_k <= max(rtol phi_0, atol), phi_k the residual estimate
    |b - A x_k| in the M norm (M ~ A^-1, ``apply_M``, SPD; default the identity: the
    2-norm). ``max_iterations`` defaults to 5 n. An indefinite or non-finite M
    (r^T M r < 0) raises :class:`SolverError`; so does non-convergence unless
    ``raise_on_failure=False``."""
    x, r1, apply_M, max_iterations = start(apply_A, b, apply_M, x0, max_iterations, 5)
    y = apply_M(r1)

    def lanczos_norm(r, my) -> float:
        v = float(r @ my)
        if not v >= 0.0:
            raise SolverError(f"{name} broke down: r^T M r = {v:.3g} (the preconditioner is "
                              "not positive definite, or not finite)")
        return float(np.sqrt(v))

    beta1 = lanczos_norm(r1, y)
    out = KrylovResult(x, 0, [beta1], True)
    target = max(rtol * beta1, atol)
    if beta1 <= target or beta1 == 0.0:
        return out
    old_beta, beta = 0.0, beta1
    dbar = epsilon = 0.0
    phibar = beta1
    cs, sn = -1.0, 0.0
    w = np.zeros(b.size)
    w2 = np.zeros(b.size)
    r2 = r1
    tiny = np.finfo(float).eps
    for k in range(1, max_iterations + 1):
        v = y / beta
        y = apply_A(v)
        if k >= 2:
            y = y - (beta / old_beta) * r1
        alpha = float(v @ y)
        y = y - (alpha / beta) * r2
        r1, r2 = r2, y
        y = apply_M(r2)
        old_beta, beta = beta, lanczos_norm(r2, y)
        # the previous rotation on the new column of the tridiagonal matrix, then a new one
        old_eps = epsilon
        delta = cs * dbar + sn * alpha
        gbar = sn * dbar - cs * alpha
        epsilon = sn * beta
        dbar = -cs * beta
        gamma = max(float(np.hypot(gbar, beta)), tiny)
        cs, sn = gbar / gamma, beta / gamma
        phi = cs * phibar
        phibar = sn * phibar
        w1, w2 = w2, w
        w = (v - old_eps * w1 - delta * w2) / gamma
        x += phi * w
        out.iterations = k
        out.residuals.append(abs(phibar))
        if not np.isfinite(phibar):
            raise SolverError(f"{name} broke down: non-finite residual estimate")
        if abs(phibar) <= target or beta == 0.0:
            return out
    return not_converged(out, f"{name}: no convergence in {max_iterations} iterations "
                              f"(residual estimate {abs(phibar):.2e} > {target:.1e})",
                         raise_on_failure)
