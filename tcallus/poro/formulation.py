"""The formulation seam: one time step as a nonlinear system for Newton's method.

A formulation discretises the balance of momentum and of fluid mass over one
backward-Euler step. Over the step from the accepted state x_n = [u_n | p_n]
(t_n) to t_n + dt under the load F (N, total axial force) it defines

    R(x; x_n, F) = F_ext(F) - F_int(x; x_n, dt)        (out-of-balance, per unknown)
    K_T(x)       = dF_int / dx                          (the tangent, a StepSystem)

and the ramp driver (:mod:`tcallus.poro.ramp`) solves R(x) = 0 by Newton's
method, K_T(x_k) dx = R(x_k), x_{k+1} = x_k + dx, until the residual test of
:class:`~tcallus.poro.ramp.NewtonOptions` holds. The tangent is handed to the
linear solver as a :class:`~tcallus.linsolve.base.StepSystem`: a formulation
returns a system with the same ``key`` while its tangent is unchanged (the
solver then keeps its factorisation) and a new ``version`` when it changes.

The unknowns are ordered [u | p] with ``n_u`` displacement unknowns first;
nothing here knows the grid's dimension. Units: forces N, fluxes mm^3/s x dt,
displacements mm, pressures MPa.

Formulations: :class:`~tcallus.poro.small_strain.LinearSmallStrain` (today's
linear, small-strain biphasic model: a constant tangent, one iteration per
step). A large-strain total-Lagrangian formulation plugs in here with the
same methods: its residual and tangent depend on x, ``end_step`` updates
its history, ``stimuli`` evaluates its strain measures.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from ..linsolve.base import StepSystem


@dataclass
class Residual:
    """R(x) and the size of the terms that balance in each block equation.

    ``r``: the out-of-balance vector (u rows in N, p rows in mm^3 over the
    step); ``scale_u`` / ``scale_p``: the norms of the terms that balance in
    the u and p equations (|K u| + |Q p| + |f| and |Q^T u| + |C p| + |g| for
    the linear formulation); the Newton test is |r_u| <= rtol scale_u and
    |r_p| <= rtol scale_p.
    """

    r: np.ndarray
    scale_u: float
    scale_p: float


class Formulation(ABC):
    """One step R(x; x_n, F) = 0 (module docstring). Call order per step:
    :meth:`begin_step`, then :meth:`residual` / :meth:`tangent` at the Newton
    iterates, then :meth:`end_step` with the converged x."""

    #: True when R is affine in x with a constant tangent over the step: Newton
    #: then starts from x = 0 and its first iterate is the linear solve K_T^-1 R(0)
    linear: bool = False

    @property
    @abstractmethod
    def n_u(self) -> int:
        """Displacement unknowns (the first block)."""

    @property
    @abstractmethod
    def n(self) -> int:
        """All unknowns."""

    @abstractmethod
    def begin_step(self, x_n: np.ndarray, dt: float, force: float) -> None:
        """Start the step from the accepted state ``x_n`` over ``dt`` (s) to the
        total load ``force`` (N)."""

    def initial_iterate(self, x_n: np.ndarray, guess: np.ndarray) -> np.ndarray | None:
        """Newton's starting point; ``guess`` is the driver's extrapolation from
        the previous steps. ``None``: start from x = 0 (a linear formulation: its
        first iterate is then exactly the linear solve of the step). Default:
        the guess."""
        return None if self.linear else guess

    @abstractmethod
    def residual(self, x: np.ndarray | None) -> Residual:
        """R(x) at an iterate of the current step (``None``: x = 0)."""

    @abstractmethod
    def tangent(self, x: np.ndarray | None) -> StepSystem:
        """K_T(x) (``None``: x = 0); the same key while the tangent is unchanged."""

    def end_step(self, x: np.ndarray) -> None:
        """Accept the converged state of the step (history variables); nothing
        by default."""

    @abstractmethod
    def stimuli(self, x: np.ndarray, velocity: str = "interstitial") -> dict[str, np.ndarray]:
        """Per-element mechanical stimuli of the state ``x`` (flat arrays;
        strains dimensionless, velocities um/s, stresses MPa)."""
