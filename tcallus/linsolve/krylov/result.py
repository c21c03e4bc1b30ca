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
