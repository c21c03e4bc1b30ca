"""Independent 1D reference of finite-strain confined consolidation (Gibson, England &
Hussey 1967 type), by the method of lines in the Lagrangian coordinate.

Written separately from the finite elements (no tcallus.poro import): a column of
reference height ``H`` (mm) on an impermeable base (Z = 0), drained at the top
(Z = H), laterally confined, under a nominal (dead-load) compressive traction
t(t) (MPa) on the top. With the axial stretch s(Z, t) = 1 + du/dZ (= J), the
effective nominal stress P'(s) = s S_zz(s) of the solid law and incompressible
constituents::

    equilibrium  dP/dZ = 0,  P = P'(s) - p = -t(t)      =>  p = P'(s) + t(t)
    mass         ds/dt = d/dZ ( (k/s) dp/dZ )           (K0 = J k F^-1 F^-T = k/s)
    base         dp/dZ = 0;   top: p = 0, i.e. P'(s_top) = -t(t);   s(Z, 0) = 1.

St Venant-Kirchhoff: S_zz = (lam + 2 mu)(s^2 - 1)/2; FEBio neo-Hookean:
S_zz = mu (1 - 1/s^2) + lam ln(s) / s^2; linear (small strain): P' = (lam + 2 mu)(s - 1),
K0 = k. Finite volumes (cell centres, second order) on ``cells`` cells, integrated
by scipy's ``solve_ivp`` (Radau, tight tolerances) or, to isolate the spatial error of
a backward-Euler discretisation, by backward Euler at given times
(:func:`solve_backward_euler`). Units: mm, MPa, s, k in mm^4/(N s).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from ..poro.elasticity import lame


def nominal_stress(s, lam: float, mu: float, solid: str):
    """Effective axial nominal stress P'(s) of confined compression (MPa)."""
    s = np.asarray(s, dtype=float)
    if solid == "svk":
        return s * (lam + 2 * mu) * (s * s - 1) / 2
    if solid == "neo-hookean":
        return s * (mu * (1 - 1 / s ** 2) + lam * np.log(s) / s ** 2)
    if solid == "linear":
        return (lam + 2 * mu) * (s - 1)
    raise ValueError(f"solid={solid!r}")


class Column:
    """The 1D problem (module docstring); ``traction(t)``: compressive nominal traction (MPa)."""

    def __init__(self, *, E: float, nu: float, k: float, H: float, traction, solid: str,
                 cells: int = 400):
        self.lam, self.mu = lame(E, nu)
        self.k, self.H, self.traction, self.solid = k, H, traction, solid
        self.n = int(cells)
        self.dz = H / self.n
        self.zc = (np.arange(self.n) + 0.5) * self.dz

    def P(self, s):
        return nominal_stress(s, self.lam, self.mu, self.solid)

    def s_top(self, t: float) -> float:
        tr = float(self.traction(t))
        if tr == 0:
            return 1.0
        # SVK's nominal stress has its extremum at s = 1/sqrt(3): the root above it
        lo = 1 / np.sqrt(3) + 1e-12 if self.solid == "svk" else 1e-6
        return brentq(lambda s: float(self.P(s)) + tr, lo, 1.0 + 1e-12, xtol=1e-15)

    def perm(self, s):
        return self.k if self.solid == "linear" else self.k / s

    def rhs(self, t: float, s: np.ndarray) -> np.ndarray:
        tr = float(self.traction(t))
        p = self.P(s) + tr
        st = self.s_top(t)
        kf = self.perm(0.5 * (s[1:] + s[:-1]))
        q = np.zeros(self.n + 1)  # fluxes at the faces (reference, out of +Z)
        q[1:-1] = -kf * (p[1:] - p[:-1]) / self.dz
        q[-1] = -self.perm(0.5 * (s[-1] + st)) * (0.0 - p[-1]) / (0.5 * self.dz)
        return -(q[1:] - q[:-1]) / self.dz

    def _jac(self, t: float, s: np.ndarray) -> sp.csc_matrix:
        """Tridiagonal Jacobian of rhs by finite differences in three colours."""
        n = self.n
        f0 = self.rhs(t, s)
        rows, cols, vals = [], [], []
        for c in range(3):
            idx = np.arange(c, n, 3)
            h = 1e-7 * np.maximum(1.0, np.abs(s[idx]))
            ds = np.zeros(n)
            ds[idx] = h
            df = (self.rhs(t, s + ds) - f0)
            for j, hj in zip(idx, h):
                for i in (j - 1, j, j + 1):
                    if 0 <= i < n:
                        rows.append(i)
                        cols.append(j)
                        vals.append(df[i] / hj)
        return sp.csc_matrix((vals, (rows, cols)), shape=(n, n))

    def outputs(self, t: float, s: np.ndarray) -> tuple[float, float]:
        """(top settlement -u(H) mm, base pressure p(0) MPa, extrapolated to Z = 0)."""
        settle = -float(np.sum(s - 1.0) * self.dz)
        p = self.P(s) + float(self.traction(t))
        p0 = 1.5 * p[0] - 0.5 * p[1]  # dp/dZ = 0 at the base: second order
        return settle, float(p0)

    def solve_ivp(self, times: np.ndarray, rtol: float = 1e-10, atol: float = 1e-12):
        """Settlement and base pressure at ``times`` (time-converged)."""
        sol = solve_ivp(self.rhs, (0.0, float(times[-1])), np.ones(self.n), method="Radau",
                        t_eval=times, rtol=rtol, atol=atol, jac=lambda t, y: self._jac(t, y))
        if not sol.success:
            raise RuntimeError(f"reference solve_ivp failed: {sol.message}")
        return np.array([self.outputs(t, sol.y[:, i]) for i, t in enumerate(sol.t)])

    def solve_backward_euler(self, times: np.ndarray, tol: float = 1e-13):
        """The same at ``times`` with backward Euler over exactly those steps."""
        s = np.ones(self.n)
        out, t_old = [], 0.0
        for t in times:
            dt = t - t_old
            y = s.copy()
            for _ in range(50):
                g = y - s - dt * self.rhs(t, y)
                A = sp.identity(self.n, format="csc") - dt * self._jac(t, y)
                dy = spla.spsolve(A, g)
                y = y - dy
                if np.max(np.abs(dy)) < tol:
                    break
            else:
                raise RuntimeError("reference backward Euler: no convergence")
            s, t_old = y, t
            out.append(self.outputs(t, s))
        return np.array(out)
