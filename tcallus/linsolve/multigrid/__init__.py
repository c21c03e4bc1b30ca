"""Geometric multigrid on the structured node grid.

* ``hierarchy``: prolongations, Galerkin level operators, Chebyshev smoothers
  and the reference (numpy) V-cycle;
* ``gmres``: :class:`MultigridGMRES` (``mg-gmres``), restarted GMRES with the
  block upper-triangular multigrid preconditioner, and the Taichi storage of
  the levels;
* ``kernels``: the Taichi kernels (V-cycles, products, Arnoldi).
"""
