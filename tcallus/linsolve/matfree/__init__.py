"""Matrix-free solvers: the step matrix applied element by element on the device.

* ``operator``: :class:`ElementOperator`, the element matrices of a step system
  (:class:`~tcallus.linsolve.base.ElementBlocks`) and the gather tables in Taichi
  ndarrays, allocated once per grid structure; products y = A x, its diagonal and the
  block residual norms as kernels (any element size: the 2D axisymmetric 12 x 12 and the
  3D hexahedral 32 x 32 alike);
* ``kernels``: the Taichi kernels behind it and the MINRES iteration;
* ``jacobi_minres``: :class:`JacobiMinres`, the ``jacobi-cg`` solver: MINRES with the
  block-Jacobi (diagonal) preconditioner on the element operator.
"""
from .jacobi_minres import JacobiMinres
from .operator import ElementOperator

__all__ = ["ElementOperator", "JacobiMinres"]
