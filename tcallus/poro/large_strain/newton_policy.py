"""The large-strain Newton policy: the inexact-Newton forcing term, the GMRES solve of
the exact tangent with the precision fallback of its preconditioner, and the
refactorisation rule of the kept factorisation.

Newton solves A_exact dx = R by GMRES (:func:`tcallus.linsolve.krylov.gmres`),
right-preconditioned by the factorisation of the tangent's symmetric part, in the
inner product weighted by 1 / the residual block scales, to the forcing tolerance
eta_k (:func:`forcing_tolerance`); the factorisation's solves run in single
precision unless ``preconditioner_precision = "double"``, a failed solve in single
repeated in double (:func:`solve_exact_tangent`). With ``newton = "modified"`` the
factorisation is kept until a GMRES solve needs more than ``refactor_iterations``
(:func:`refactor_next`).
"""
from __future__ import annotations

import logging

import numpy as np

from ...linsolve.base import SolverError
from ...linsolve.krylov import gmres
from ..formulation import Residual

log = logging.getLogger(__name__)

NEWTON_METHODS = ("full", "modified")
#: precisions of the factor's solves inside GMRES (the factor is computed in double)
PRECISIONS = ("single", "double")
#: GMRES iterations per Newton iteration with the current tangent's own factorisation
#: (measured 2-3 on the callus at 500 N)
FRESH_FACTOR_ITERATIONS = 3
#: the default ``refactor_iterations``: with one factorisation kept across the ramp
#: steps of a day (``per_step=False``, the default), the next iteration refactorises
#: once a GMRES solve needed more than this. Measured with the double-precision solves
#: (bench/large_strain.py, L1 / L2 x a small-strain day): 4: 5.26 / -, 5: 5.21 / 6.49,
#: 6: 5.76 / -, 10: 7.28 / -, by the cost of a single solve: 6.68 / 6.25, by the summed
#: extra cost: 5.67 / 6.62; with the single-precision solves (cheaper iterations, days
#: 5-14 interleaved): 5: 3.22 / 3.23 / 3.33 (L0 / L1 / L2), 7: 3.15 / 3.10 / 3.17,
#: 9: - / - / 3.39
DAY_REFACTOR_ITERATIONS = 7
#: GMRES tolerance eta_k = FORCING x (the Newton relative residual r_k), at most
#: FORCING_MAX, at least krylov_rtol: r_k+1 <= C r_k^2 + eta_k r_k stays quadratic
FORCING = 0.1
FORCING_MAX = 1e-2
#: with Newton's tolerance known, eta_k <= FINISH x tolerance / r_k as well: the
#: Krylov error eta_k r_k of the next iterate stays a tenth of the tolerance
FINISH = 0.1
#: the name of the GMRES solves in their error messages
GMRES_NAME = "GMRES on the exact Newton tangent"


def block_weights(res: Residual, n_u: int, n: int) -> np.ndarray:
    """The GMRES weights: 1 / the residual block scales (1 where a scale is 0)."""
    su = res.scale_u or 1.0
    spp = res.scale_p or 1.0
    return np.concatenate([np.full(n_u, 1.0 / su), np.full(n - n_u, 1.0 / spp)])


def forcing_tolerance(res: Residual, n_u: int, krylov_rtol: float,
                      newton_rtol: float | None) -> float:
    """eta_k = max(krylov_rtol, min(FORCING_MAX, FORCING r_k)), and with Newton's
    tolerance ``newton_rtol`` at most FINISH newton_rtol / r_k (r_k: the block-relative
    residual of ``res``)."""
    su = res.scale_u or 1.0
    spp = res.scale_p or 1.0
    # forcing term of inexact Newton: eta_k = 0.1 r_k keeps r_k+1 = O(r_k^2)
    # (quadratic) without solving the early iterations to krylov_rtol
    rel = max(np.linalg.norm(res.r[:n_u]) / su, np.linalg.norm(res.r[n_u:]) / spp)
    eta = min(FORCING_MAX, FORCING * rel)
    if newton_rtol is not None and rel > 0:
        # solved tightly enough that the Krylov error alone cannot keep this
        # iterate above Newton's tolerance: a step whose quadratic part already
        # meets it converges in this iteration instead of the next
        eta = min(eta, FINISH * newton_rtol / rel)
    return max(krylov_rtol, eta)


def solve_exact_tangent(apply_A, solver, r: np.ndarray, weights: np.ndarray, eta: float,
                        max_iterations: int, precision: str, stats: dict
                        ) -> tuple[np.ndarray, int]:
    """(dx, GMRES iterations) with A dx = r, preconditioned by ``solver.precondition``
    in ``precision``; a failure in single precision is repeated in double (counted in
    ``stats["single_fallbacks"]``)."""
    single = precision == "single"

    def solve(in_single: bool):
        out = gmres(apply_A, r, apply_M=lambda v: solver.precondition(v, single=in_single),
                    weights=weights, rtol=eta, max_iterations=max_iterations, name=GMRES_NAME)
        return out.x, out.iterations

    try:
        return solve(single)
    except SolverError as exc:
        if not single:
            raise
        # the factor rounded to single precision was not good enough (not seen on
        # the callus, whose preconditioned error is ~1e-7): the same solve in double
        log.warning("large strain: GMRES with the single-precision factor failed (%s); "
                    "solving again with the double-precision factor", exc)
        stats["single_fallbacks"] += 1
        return solve(False)


def refactor_next(iterations: int, refactor_iterations: int | None, solver_stats: dict) -> bool:
    """Whether the next tangent refactorises: the GMRES solve needed more than
    ``refactor_iterations``, or (None) its iterations beyond the
    :data:`FRESH_FACTOR_ITERATIONS` of a fresh factorisation cost more than a
    factorisation (timed from the solver's stats)."""
    if refactor_iterations is not None:
        return iterations > refactor_iterations
    st = solver_stats
    t_f = st["setup_s"] / max(st["setups"], 1)
    t_s = st["solve_s"] / max(st["solves"], 1)
    return (iterations - FRESH_FACTOR_ITERATIONS) * t_s > t_f
