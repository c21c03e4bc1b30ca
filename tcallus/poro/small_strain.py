"""The linear small-strain biphasic formulation (the first :class:`Formulation`).

Over a backward-Euler step of ``dt`` (s) from x_n = [u_n | p_n] to the total
axial force F (N) (blocks of :class:`~tcallus.poro.assembly.PoroSystem`)::

    R(x) = b - A x,    A = [ K      -Q ],    b = [ F f_1                          ]
                           [ -Q^T   -C ]         [ -Q^T u_n - (L + M) p_n          ]

with f_1 the load vector of a unit force and C = dt H + L + M. The tangent A
is constant over a day (it changes with the materials and dt only), so the
solver factorises it once per day, and Newton converges in one iteration:
from x = 0, R(0) = b (taken as is, without the product A 0), so the first
iterate is exactly the linear solve A^-1 b.
"""
from __future__ import annotations

import numpy as np

from ..linsolve.base import StepSystem
from .assembly import PoroSystem
from .formulation import Formulation, Residual
from .stimuli import compute_stimuli


class LinearSmallStrain(Formulation):
    """Linear small-strain biphasic step on a :class:`PoroSystem` (module docstring);
    ``unit_load``: the displacement-block load vector of a total force of 1 N."""

    linear = True

    def __init__(self, system: PoroSystem, unit_load: np.ndarray):
        self.system = system
        self.unit_load = unit_load
        self._b = None
        self._dt = None

    @property
    def n_u(self) -> int:
        return self.system.dofs.n_u

    @property
    def n(self) -> int:
        return self.system.n

    def begin_step(self, x_n, dt, force):
        self._dt = float(dt)
        self._b = self.system.rhs(force * self.unit_load, x_n)

    def tangent(self, x):
        return self.system.step_system(self._dt)

    def residual(self, x):
        b, n_u = self._b, self.n_u
        f, g = b[:n_u], b[n_u:]
        if x is None:  # R(0) = b
            return Residual(b, float(np.linalg.norm(f)), float(np.linalg.norm(g)))
        st: StepSystem = self.tangent(x)
        u, p = x[:n_u], x[n_u:]
        QT = self.system.q_transpose() if st.Q is self.system.Q else st.Q.T
        Ku, Qp, QTu, Cp = st.K @ u, st.Q @ p, QT @ u, st.C @ p
        r = np.concatenate([f - (Ku - Qp), g + QTu + Cp])
        nrm = np.linalg.norm
        return Residual(r, float(nrm(Ku) + nrm(Qp) + nrm(f)),
                        float(nrm(QTu) + nrm(Cp) + nrm(g)))

    def stimuli(self, x, velocity="interstitial"):
        return compute_stimuli(self.system, x, velocity=velocity)
