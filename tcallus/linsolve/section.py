"""The ``[solver]`` configuration section: the linear solver of the poroelastic u-p
system (:mod:`tcallus.linsolve.registry` builds it), its tolerances and processes.
"""
from __future__ import annotations

from dataclasses import dataclass

from tcallus.config.registry import register_section
from tcallus.config.schema import Section, param

__all__ = ["SolverConfig"]


@register_section("solver")
@dataclass(frozen=True)
class SolverConfig(Section):
    """Linear solver of the poroelastic u-p system."""

    _prefix = "solver"

    name: str = param("auto", "Solver: auto (the default: direct while its factor is "
                      "predicted to fit in 40 % of the memory, mg-gmres beyond; on every grid "
                      "measured, L0-L3, direct was the fastest), direct (multifrontal signed "
                      "Cholesky on the grid's nested-dissection tree, factorised once per day), "
                      "jacobi-cg (the design's Jacobi-preconditioned Krylov solve: matrix-free "
                      "MINRES on the element operator, on the device; slow on refined grids), "
                      "schur-cg (CG on the Schur complement with inner Jacobi-PCG: the "
                      "jacobi-cg of earlier releases), mf-mg (GMRES with the multigrid block "
                      "preconditioner, the finest level matrix-free; small strain), "
                      "Taichi's sparse LDLT, or GMRES with geometric-multigrid block "
                      "preconditioning (Taichi kernels).",
                      choices=("auto", "direct", "jacobi-cg", "schur-cg", "taichi-ldlt", "mg-gmres",
                               "mf-mg"))
    rtol: float = param(1e-10, "Outer relative residual tolerance of schur-cg (mg-gmres and "
                        "jacobi-cg test each block against their own default).",
                        "dimensionless", min=0.0, max=1e-2, min_exclusive=True,
                        max_exclusive=True)
    inner_rtol: float = param(1e-12, "Relative tolerance of the inner (displacement-block) "
                              "solves of the iterative solvers.", "dimensionless", min=0.0,
                              max=1e-2, min_exclusive=True, max_exclusive=True)
    max_iterations: int = param(0, "Maximum iterations of an iterative solve; 0 = automatic "
                                "(2000 for mg-gmres, mf-mg and schur-cg, 50 x the unknowns for "
                                "jacobi-cg).", "dimensionless", min=0)
    stabilisation: float = param(0.25, "Pressure stabilisation factor f of the equal-order "
                                 "elements, beta = f h^2 / H_A (Aguilar et al. 2008); 0 = none.",
                                 "dimensionless", min=0.0)
    strain_limit: float = param(10.0, "A day whose octahedral shear strain exceeds this in any "
                                "element stops the run as failed (strain explosion). Strains "
                                "near 1 already occur at the re-entrant corner of the cortex "
                                "end on refined grids (a stress singularity), so the default "
                                "only catches a broken model.", "dimensionless", min=0.0,
                                min_exclusive=True)
    processes: int = param(0, "Processes that factorise the direct solver's nested-dissection "
                           "tree (this one and worker processes sharing the factor; the factor "
                           "is bitwise that of one process); 0 = automatic: all cores of the "
                           "process from 20,000 unknowns (level >= 1), one below. The command "
                           "line's --processes overrides it.", "processes", min=0, max=1024)
