"""Direct solvers of the step matrix.

* ``solver``: :class:`DirectSolver` (``direct``): multifrontal signed Cholesky,
  SuperLU as option and fallback, factorised once per step system;
* ``multifrontal``: the symbolic analysis on the nested-dissection tree and the
  numeric factorisation / solves on dense fronts;
* ``mf_team``: worker processes that factorise independent subtrees in shared
  memory;
* ``_lapack``: the BLAS / LAPACK calls through scipy's Cython pointers, without
  the GIL;
* ``ordering``: geometric nested dissection of the node grid (the one
  definition: the front tree and the node / unknown orderings);
* ``taichi_ldlt``: :class:`TaichiLDLTSolver` (``taichi-ldlt``), Eigen's sparse
  LDL^T through Taichi.
"""
