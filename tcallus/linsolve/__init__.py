"""Linear solvers of the step systems, behind a matrix-level interface.

A discretisation hands its solver a :class:`~tcallus.linsolve.base.StepSystem`
(the assembled blocks of one step, the block sizes n_u / n_p, grid hints and a
Schur-complement diagonal); no solver sees a material law or a grid class.

Modules:

* ``base``: :class:`StepSystem`, :class:`GridHints`, the :class:`LinearSolver`
  interface (setup cached per step system, solve) and :class:`SolverError`;
* ``registry``: solvers by name (``make_solver``) and from the ``[solver]``
  configuration section (``solver_from_config``), ``SOLVERS``;
* ``auto``: :class:`AutoSolver`, ``direct`` while its factor fits in memory,
  ``mg-gmres`` beyond;
* ``krylov/``: GMRES / FGMRES, CG and MINRES on callables (numpy), and the
  fused Taichi GMRES of ``mg-gmres``;
* ``direct/``: ``solver`` (:class:`DirectSolver`), ``multifrontal`` (signed
  Cholesky on the nested-dissection tree), ``mf_team`` (its worker processes),
  ``_lapack`` (BLAS / LAPACK without the GIL), ``ordering`` (geometric nested
  dissection), ``taichi_ldlt`` (Taichi's sparse LDL^T);
* ``multigrid/``: ``hierarchy`` (prolongations, Galerkin levels, Chebyshev
  smoothing), ``gmres`` (:class:`MultigridGMRES`), ``kernels`` (Taichi);
* ``matfree/``: ``operator`` (:class:`ElementOperator`: the step matrix element by
  element on the device), ``jacobi_minres`` (:class:`JacobiMinres`, ``jacobi-cg``:
  the design's Jacobi-preconditioned Krylov solve, matrix-free MINRES), ``kernels``;
* ``cg/``: ``schur_cg`` (:class:`SchurJacobiCG`, ``schur-cg``: the ``jacobi-cg`` of
  earlier releases, CG on the Schur complement, kept as its baseline), ``kernels``
  (Taichi Jacobi-PCG).
"""
