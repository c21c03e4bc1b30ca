"""Conjugate-gradient solvers.

* ``schur_cg``: :class:`SchurJacobiCG` (``schur-cg``): CG on the pressure Schur
  complement, inner Jacobi-PCG on the displacement block (Taichi);
* ``kernels``: the Taichi kernels of the Jacobi-PCG.
"""
