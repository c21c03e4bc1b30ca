"""Linear solvers by name, and from the ``[solver]`` section of the configuration.

=============== ==============================================================
``auto``        ``direct`` while its factor is predicted to fit in memory,
                ``mg-gmres`` beyond (:mod:`tcallus.linsolve.auto`)
``direct``      multifrontal signed Cholesky on the grid's nested-dissection
                tree, factorised once per step system
                (:mod:`tcallus.linsolve.direct.solver`)
``taichi-ldlt`` Taichi's (Eigen) sparse LDL^T with iterative refinement
                (:mod:`tcallus.linsolve.direct.taichi_ldlt`)
``mg-gmres``    GMRES with a block-triangular geometric-multigrid
                preconditioner (:mod:`tcallus.linsolve.multigrid.gmres`)
``jacobi-cg``   matrix-free MINRES with the Jacobi preconditioner on the element
                operator, on the device (:mod:`tcallus.linsolve.matfree`)
``mf-mg``       GMRES with mg-gmres's block multigrid preconditioner, the finest
                level matrix-free (the step operator computed on the fly from the
                materials; :mod:`tcallus.linsolve.matfree.mf_mg`)
``schur-cg``    CG on the pressure Schur complement with inner Jacobi-PCG on the
                assembled K (:mod:`tcallus.linsolve.cg.schur_cg`; ``jacobi-cg``
                before the matrix-free solver, kept as its baseline)
=============== ==============================================================

The solver modules are imported when a solver is built, so importing this
module stays cheap (the configuration and the command line use it).
"""
from __future__ import annotations

import importlib

from .base import LinearSolver

#: name -> (module, class, {solver option: [solver] config key})
_REGISTRY = {
    "direct": ("tcallus.linsolve.direct.solver", "DirectSolver", {"processes": "processes"}),
    "jacobi-cg": ("tcallus.linsolve.matfree.jacobi_minres", "JacobiMinres",
                  {"maxit": "max_iterations"}),
    "mf-mg": ("tcallus.linsolve.matfree.mf_mg", "MatrixFreeMG", {"maxit": "max_iterations"}),
    "schur-cg": ("tcallus.linsolve.cg.schur_cg", "SchurJacobiCG",
                 {"rtol": "rtol", "inner_rtol": "inner_rtol", "maxit": "max_iterations"}),
    "taichi-ldlt": ("tcallus.linsolve.direct.taichi_ldlt", "TaichiLDLTSolver", {}),
    "mg-gmres": ("tcallus.linsolve.multigrid.gmres", "MultigridGMRES", {"maxit": "max_iterations"}),
    "auto": ("tcallus.linsolve.auto", "AutoSolver", {"maxit": "max_iterations",
                                                     "processes": "processes"}),
}

#: the solver names
SOLVERS = tuple(_REGISTRY)
#: ``max_iterations = 0`` (the default: automatic) per solver: the limit passed (None:
#: the solver's own, jacobi-cg's 50 x the unknowns)
AUTOMATIC_MAX_ITERATIONS = {"jacobi-cg": None, "schur-cg": 2000, "mg-gmres": 2000,
                            "mf-mg": 2000, "auto": 2000}


def _check(name: str) -> None:
    if name not in _REGISTRY:
        raise ValueError(f"solver={name!r} is not known; allowed: {', '.join(SOLVERS)}")


def solver_class(name: str) -> type[LinearSolver]:
    """The class of the solver ``name`` (ValueError naming the allowed ones if unknown)."""
    _check(name)
    module, cls, _ = _REGISTRY[name]
    return getattr(importlib.import_module(module), cls)


def make_solver(name: str, **options) -> LinearSolver:
    """A new solver ``name`` with its keyword ``options`` (see each class)."""
    return solver_class(name)(**options)


def config_options(config) -> dict:
    """The options that the ``[solver]`` section ``config`` (a
    :class:`~tcallus.config.SolverConfig`, or anything with its attributes)
    sets for its solver ``config.name``: the iterative solvers' tolerances and
    iteration limit (0: :data:`AUTOMATIC_MAX_ITERATIONS`), the direct solver's
    processes (``mg-gmres``'s and ``jacobi-cg``'s tolerances are per block and keep
    their own defaults, see :class:`~tcallus.linsolve.multigrid.gmres.MultigridGMRES`)."""
    _check(config.name)
    out = {opt: getattr(config, key) for opt, key in _REGISTRY[config.name][2].items()}
    if out.get("maxit") == 0:  # automatic
        auto = AUTOMATIC_MAX_ITERATIONS[config.name]
        if auto is None:
            del out["maxit"]
        else:
            out["maxit"] = auto
    return out


def solver_from_config(config) -> LinearSolver:
    """The solver of the ``[solver]`` section ``config`` with its options."""
    return make_solver(config.name, **config_options(config))
