"""The common result of the Krylov methods."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..base import SolverError

#: a linear map on numpy vectors (v -> A v)
Operator = Callable[[np.ndarray], np.ndarray]


@dataclass
class KrylovResult:
    """``x``: the iterate; ``iterations``: operator products in the Krylov
    process (GMRES: Arnoldi steps over all restarts); ``residuals``: the residual
    norms the method tested (GMRES: the true weighted residual at the start and at
    each restart, CG: the residual each iteration, MINRES: its estimate in the
    M^-1 norm each iteration), the first the initial one; ``converged``: the last
    met the tolerance."""

    x: np.ndarray
    iterations: int
    residuals: list[float] = field(default_factory=list)
    converged: bool = True


def not_converged(result: KrylovResult, message: str, raise_on_failure: bool) -> KrylovResult:
    """``result`` marked unconverged, or :class:`SolverError` with ``message``."""
    result.converged = False
    if raise_on_failure:
        raise SolverError(message)
    return result


def start(apply_A: Operator, b: np.ndarray, apply_M: Operator | None, x0: np.ndarray | None,
          max_iterations: int | None, per_unknown: int):
    """The opening every Krylov method shares: ``(x, r, apply_M, max_iterations)`` with
    ``x = x0`` (copied) or 0, ``r = b - A x`` (``b`` itself when ``x0`` is None, no
    product), the identity for a missing ``apply_M`` and ``per_unknown * n`` iterations
    when ``max_iterations`` is None."""
    n = b.size
    max_iterations = per_unknown * n if max_iterations is None else int(max_iterations)
    apply_M = apply_M if apply_M is not None else (lambda v: v)
    x = np.zeros(n) if x0 is None else np.array(x0, dtype=float)
    r = b - apply_A(x) if x0 is not None else b.astype(float)
    return x, r, apply_M, max_iterations
