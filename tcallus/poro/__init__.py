"""Axisymmetric biphasic (Biot) poroelasticity, u-p formulation.

Governing equations (small strain, quasi-static, mm-N-MPa-s):

    div(sigma' - alpha p I) = 0,    sigma' = lam tr(eps) I + 2 mu eps
    alpha d(div u)/dt + (1/M) dp/dt - div(k grad p) = 0

with incompressible constituents by default (biphasic theory of Mow et al.
1980: alpha = 1, 1/M = 0). Discretisation: bilinear Q1 displacement and Q1
pressure on the structured (r, z) grid, stabilised by the pressure-increment
gradient term of Aguilar et al. (2008), beta = h^2 / (4 (lam + 2 mu)), which
removes the checkerboard in the undrained limit and vanishes at steady state;
backward Euler in time.

Modules:

* ``elements``: Taichi element kernels (stiffness, coupling, Darcy,
  stabilisation, storage; centroid strains and pressure gradients);
* ``dofs``: boundary conditions, the numbering of unknowns, load vectors;
* ``assembly``: element materials and the global blocks K, Q, H, L, M
  (:class:`PoroSystem`), the step systems handed to the linear solvers
  (:mod:`tcallus.linsolve`) with their grid hints and Schur-complement
  diagonal;
* ``formulation``: the formulation seam (residual and tangent of a step);
* ``small_strain``: the linear small-strain formulation;
* ``large_strain/``, ``large_strain_kernels``, ``hyperelastic``: the
  total-Lagrangian large-strain formulation (``[mechanics] kinematics =
  "large"``: ``formulation``, ``newton_policy``, ``predictor``, ``stimuli``), its
  Taichi residual/tangent kernel and the solid laws;
* ``ramp``: load histories and the Newton driver of each backward-Euler step;
* ``stimuli``: per-element strains, fluid velocity and stresses.
"""
