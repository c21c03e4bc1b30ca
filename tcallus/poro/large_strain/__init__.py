"""Total-Lagrangian large-strain biphasic formulation (a :class:`Formulation`).

Unknowns [u | p] (solid displacement mm, pore pressure MPa) on the reference
configuration (R, Z), axisymmetric and torsionless, dV0 = 2 pi R dR dZ. Over
a backward-Euler step of ``dt`` (s) from the accepted state x_n to the total
axial force F (N) the residual is::

    R_u(x) = F f_1 - int B^T (F S(E) - J p F^-T) dV0                      (N)
    R_p(x) = int N (J - J_n) dV0 + dt int Grad N . K0 Grad p dV0
             + L (p - p_n)                                               (mm^3)

with F = I + Grad u (hoop stretch 1 + u_r/R), E = (F^T F - I)/2, S the
second Piola-Kirchhoff stress of the drained solid
(:mod:`tcallus.poro.hyperelastic`: St Venant-Kirchhoff or FEBio's
neo-Hookean), incompressible constituents (Biot alpha = 1, no storage),
K0 = J F^-1 k F^-T Table 1's constant spatial permeability k pulled back,
L the stabilisation of the small-strain model (Aguilar et al. 2008,
beta = f h^2 / H_A on the reference grid, on the pressure increment, so it
vanishes at steady state) and f_1 the load vector of a 1 N dead load
(:func:`~tcallus.poro.dofs.traction_load_vector`: a uniform nominal traction
on the reference area). At u = 0 the tangent is entry for entry the
small-strain matrix [[K, -Q], [-Q^T, -C]] (same quadrature, same
stabilisation, same scaling), so a small load gives the small-strain answer.

Tangent (the sign convention of the small-strain system, whose mass
residual is R_p = g + Q^T u + C p): Newton solves A dx = R with
A = -dR/dx = [[K_T, -Q_T], [-Q_T^T - G, -(H_T + L)]], with K_T the
material + geometric + pressure stiffness, Q_T = int B^T J F^-T N dV0 (the
same matrix in both coupling blocks) and G = dt d/du (int Grad N . K0 Grad p)
the only non-symmetric term. The symmetric part (G dropped) is handed to the
linear solver (a symmetric LDL^T, its symbolic analysis reused: the pattern
is the small-strain one), and the exact Newton system is solved by GMRES
right-preconditioned with that factorisation,
so Newton keeps its quadratic rate (:func:`tcallus.linsolve.krylov.gmres`). The factorisation's solves inside GMRES run in
single precision by default (``preconditioner_precision``: the factor rounded to
float32 and applied by compiled kernels, :mod:`tcallus.linsolve.direct.substitution`;
GMRES itself stays in double, on the exact tangent). ``newton="full"`` refactorises the
symmetric part every iteration; ``"modified"`` factorises at the day's first
iteration and keeps that factorisation as the preconditioner of the later
iterations and ramp steps (GMRES still solves the current exact tangent),
refactorising once a GMRES solve needs more than ``refactor_iterations`` (7)
(``per_step=True``: a fresh factorisation at each ramp step's start, the
default before the day-to-day predictor made the steps' Newton start close
enough for the day-long factor to pay). Each step starts from the ramp
driver's extrapolation corrected by the same step's extrapolation error of the
day before (:mod:`~tcallus.poro.large_strain.predictor`).

A non-positive J at any Gauss point raises :class:`NonPositiveJacobian`
(a :class:`~tcallus.linsolve.base.SolverError` naming the element, its r and
z), which the ramp driver answers by cutting the step.

Modules: ``formulation`` (:class:`LargeStrain`: residual, tangent, the step; its
factory and the model options of a ``[mechanics]`` section), ``newton_policy`` (the
forcing term, the GMRES solve with the precision fallback, the refactorisation
rule), ``predictor`` (the day-to-day initial iterate and its memory), ``stimuli``
(the closed-form stimuli at the element centroids).
"""
from .formulation import (STIMULUS_STRAINS, LargeStrain, NonPositiveJacobian,
                          large_strain_factory, model_options)
from .newton_policy import (DAY_REFACTOR_ITERATIONS, FINISH, FORCING, FORCING_MAX,
                            FRESH_FACTOR_ITERATIONS, NEWTON_METHODS, PRECISIONS)
from .predictor import MEMORY_STEPS

__all__ = ["DAY_REFACTOR_ITERATIONS", "FINISH", "FORCING", "FORCING_MAX",
           "FRESH_FACTOR_ITERATIONS", "MEMORY_STEPS", "NEWTON_METHODS", "PRECISIONS",
           "STIMULUS_STRAINS", "LargeStrain", "NonPositiveJacobian", "large_strain_factory",
           "model_options"]
