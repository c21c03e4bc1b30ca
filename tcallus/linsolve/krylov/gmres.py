"""Restarted right-preconditioned GMRES / FGMRES in a weighted inner product (numpy).

Minimises |W (b - A x)| (W = diag(``weights``), e.g. 1 / the block scales of a
block system, so that every block converges) over x0 + M K_k, M ~ A^-1 the
preconditioner, with Givens rotations and modified (``"mgs"``) or classical
(``"cgs"``, with an optional second pass) Gram-Schmidt. ``flexible=True``
(FGMRES) keeps the preconditioned vectors z_k = M v_k and updates
x += sum y_k z_k, so M may change from one application to the next;
``flexible=False`` updates x += M (sum y_k v_k) (one vector fewer per step;
M must be a fixed linear operator).

The order of the floating-point operations with the defaults is that of the
large-strain GMRES it replaced (``tcallus.poro.large_strain.preconditioned_gmres``
of before), so its Newton iterates are unchanged bit for bit.
"""
from __future__ import annotations

import numpy as np

from ..base import SolverError
from .result import KrylovResult, Operator, not_converged

ORTHOGONALISATIONS = ("mgs", "cgs")
#: margin on the true residual at a restart (the rotated estimate met the tolerance;
#: the true residual may exceed it by round-off)
RESTART_MARGIN = 1.0000001


def _mgs(V: list, wv: np.ndarray, Hh: np.ndarray, k: int) -> float:
    """Modified Gram-Schmidt of ``wv`` against V[0..k] into column k of Hh; its norm."""
    for i in range(k + 1):
        Hh[i, k] = float(V[i] @ wv)
        wv -= Hh[i, k] * V[i]
    return float(np.linalg.norm(wv))


def _cgs(V: list, wv: np.ndarray, Hh: np.ndarray, k: int, passes: int) -> float:
    """Classical Gram-Schmidt of ``wv`` against V[0..k] into column k of Hh, ``passes``
    1 or 2, 0: a second pass when the first cancelled more than 1 - 1/sqrt(2) of the
    norm (Daniel et al. 1976); its norm."""
    before = float(wv @ wv)
    Vk = np.asarray(V[:k + 1])
    nrm2 = before
    for p in range(2):
        h = Vk @ wv
        wv -= h @ Vk
        Hh[:k + 1, k] += h
        nrm2 = float(wv @ wv)
        if p == 0 and not (passes == 2 or (passes == 0 and nrm2 < 0.5 * before)):
            break
    return float(np.sqrt(nrm2))


def cycle_arrays(m: int, beta: float):
    """(Hessenberg (m + 1) x m, Givens cosines, sines, rotated right-hand side g with
    g[0] = beta) of a cycle of m Arnoldi steps."""
    g = np.zeros(m + 1)
    g[0] = beta
    return np.zeros((m + 1, m)), np.zeros(m), np.zeros(m), g


def givens_column(Hh: np.ndarray, cs: np.ndarray, sn: np.ndarray, g: np.ndarray, k: int,
                  hn: float) -> None:
    """Column k of the Hessenberg matrix (its subdiagonal ``hn``) rotated by the earlier
    Givens rotations and its own (stored in cs[k], sn[k]), and applied to g, in place."""
    for i in range(k):  # previous rotations on the new column
        t = cs[i] * Hh[i, k] + sn[i] * Hh[i + 1, k]
        Hh[i + 1, k] = -sn[i] * Hh[i, k] + cs[i] * Hh[i + 1, k]
        Hh[i, k] = t
    d = float(np.hypot(Hh[k, k], hn))
    cs[k], sn[k] = (Hh[k, k] / d, hn / d) if d > 0 else (1.0, 0.0)
    Hh[k, k] = d
    g[k + 1] = -sn[k] * g[k]
    g[k] = cs[k] * g[k]


def least_squares(Hh: np.ndarray, g: np.ndarray, k: int, name: str) -> np.ndarray:
    """y of the rotated k x k triangular system R y = g (a cycle's update); a singular or
    non-finite R is a breakdown (:class:`SolverError` naming ``name``)."""
    R = np.triu(Hh[:k, :k])
    if not np.all(np.isfinite(R)) or np.any(np.diag(R) == 0.0):
        raise SolverError(f"{name} broke down (the preconditioned operator is singular "
                          "or not finite)")
    return np.linalg.solve(R, g[:k])


def gmres(apply_A: Operator, b: np.ndarray, *, apply_M: Operator | None = None,
          weights: np.ndarray | None = None, x0: np.ndarray | None = None,
          rtol: float = 1e-10, atol: float = 0.0, restart: int = 30,
          max_iterations: int = 200, orthogonalisation: str = "mgs", passes: int = 1,
          flexible: bool = True, inner_margin: float = 1.0, raise_on_failure: bool = True,
          name: str = "GMRES") -> KrylovResult:
    """x with A x = b to |W r| <= max(rtol |W b|, atol) (module docstring).

    ``x0``: the initial iterate (default 0); ``restart``: Arnoldi steps per cycle;
    ``max_iterations``: Arnoldi steps in all; ``orthogonalisation``: ``"mgs"`` or
    ``"cgs"`` (with ``passes``, see :func:`_cgs`); ``inner_margin``: a cycle ends
    once the rotated residual estimate is below ``inner_margin`` x the tolerance
    (the true residual is checked at each restart); ``raise_on_failure``: raise
    :class:`SolverError` when ``max_iterations`` pass without convergence (else
    return the result with ``converged=False``); ``name`` starts the error
    messages. A singular or non-finite least-squares problem (breakdown) raises."""
    if orthogonalisation not in ORTHOGONALISATIONS:
        raise ValueError(f"orthogonalisation={orthogonalisation!r}; allowed: "
                         f"{', '.join(ORTHOGONALISATIONS)}")
    if restart < 1 or max_iterations < 0:
        raise ValueError(f"restart={restart} must be >= 1 and max_iterations="
                         f"{max_iterations} >= 0")
    apply_M = apply_M if apply_M is not None else (lambda v: v)
    weights = np.ones(b.size) if weights is None else weights
    x = np.zeros(b.size) if x0 is None else np.array(x0, dtype=float)
    bn = float(np.linalg.norm(weights * b))
    if bn == 0.0 and x0 is None:
        return KrylovResult(x, 0, [0.0], True)
    target = max(rtol * bn, atol)
    if x0 is None:
        r, beta = weights * b, bn
    else:
        r = weights * (b - apply_A(x))
        beta = float(np.linalg.norm(r))
    out = KrylovResult(x, 0, [beta], True)
    if beta <= target or beta == 0.0:
        return out
    its = 0
    while its < max_iterations:
        m = min(restart, max_iterations - its)
        V = [r / beta]
        Z = []
        Hh, cs, sn, g = cycle_arrays(m, beta)
        k_done = 0
        for k in range(m):
            z = apply_M(V[k] / weights)
            if flexible:
                Z.append(z)
            wv = weights * apply_A(z)
            hn = _mgs(V, wv, Hh, k) if orthogonalisation == "mgs" else _cgs(V, wv, Hh, k, passes)
            givens_column(Hh, cs, sn, g, k, hn)
            its += 1
            k_done = k + 1
            if abs(g[k + 1]) <= inner_margin * target or hn == 0.0:
                break
            V.append(wv / hn)
        y = least_squares(Hh, g, k_done, name)
        if flexible:
            for zi, yi in zip(Z, y):
                x += yi * zi
        else:
            x += apply_M((y @ np.asarray(V[:k_done])) / weights)
        r = weights * (b - apply_A(x))
        beta = float(np.linalg.norm(r))
        out.iterations = its
        out.residuals.append(beta)
        if beta <= target * RESTART_MARGIN or beta == 0.0:
            return out
    ref = bn if bn > 0 else 1.0
    return not_converged(out, f"{name}: no convergence in {max_iterations} iterations "
                              f"(weighted residual {beta / ref:.2e} > {target / ref:.1e})",
                         raise_on_failure)
