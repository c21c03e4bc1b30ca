"""Hyperelastic laws of the drained solid for the large-strain formulation (numpy).

Pure functions of the deformation gradient F (array (..., 3, 3)) and the
Lame parameters lam, mu (MPa, broadcast against F's leading shape), used by
the stimuli and by the tests; the Taichi element kernel
(:mod:`tcallus.poro.large_strain_kernels`) evaluates the same formulas
component by component, and the tests check the two against each other.

* St Venant-Kirchhoff (``"svk"``): S = lam tr(E) I + 2 mu E, E = (C - I)/2,
  C = F^T F: a linear-elastic material in a total-Lagrangian code (what the
  paper's DIANA analysis implies). dS/dE = lam I x I + 2 mu II (constant).
  It softens in compression (limit point at stretch 1/sqrt(3) in uniaxial
  stress).
* compressible neo-Hookean in FEBio's form (``"neo-hookean"``):
  S = mu (I - C^-1) + lam ln(J) C^-1, sigma = mu/J (b - I) + lam ln(J)/J I;
  dS/dE = lam C^-1 x C^-1 + (mu - lam ln J) (C^-1_IK C^-1_JL + C^-1_IL C^-1_JK).

Both have the small-strain limit sigma = lam tr(eps) I + 2 mu eps.
Units: stresses MPa.
"""
from __future__ import annotations

import numpy as np

from .elasticity import lame

SOLIDS = ("svk", "neo-hookean")


def _check(solid: str) -> None:
    if solid not in SOLIDS:
        raise ValueError(f"solid={solid!r}; allowed: {', '.join(SOLIDS)}")


def green_lagrange(F: np.ndarray) -> np.ndarray:
    """E = (F^T F - I)/2."""
    C = np.einsum("...kI,...kJ->...IJ", F, F)
    return 0.5 * (C - np.eye(3))


def pk2(F: np.ndarray, lam, mu, solid: str = "svk") -> np.ndarray:
    """Second Piola-Kirchhoff stress S (..., 3, 3) (MPa)."""
    _check(solid)
    lam = np.asarray(lam, dtype=float)[..., None, None]
    mu = np.asarray(mu, dtype=float)[..., None, None]
    I = np.eye(3)
    if solid == "svk":
        E = green_lagrange(F)
        return lam * np.trace(E, axis1=-2, axis2=-1)[..., None, None] * I + 2 * mu * E
    C = np.einsum("...kI,...kJ->...IJ", F, F)
    Ci = np.linalg.inv(C)
    J = np.linalg.det(F)[..., None, None]
    return mu * (I - Ci) + lam * np.log(J) * Ci


def cauchy(F: np.ndarray, lam, mu, solid: str = "svk") -> np.ndarray:
    """Effective Cauchy stress sigma' = F S F^T / J (..., 3, 3) (MPa)."""
    S = pk2(F, lam, mu, solid)
    J = np.linalg.det(F)[..., None, None]
    return np.einsum("...iI,...IJ,...jJ->...ij", F, S, F) / J


def material_tangent(F: np.ndarray, lam, mu, solid: str = "svk") -> np.ndarray:
    """dS/dE (..., 3, 3, 3, 3) (MPa)."""
    _check(solid)
    lam = np.asarray(lam, dtype=float)[..., None, None, None, None]
    mu = np.asarray(mu, dtype=float)[..., None, None, None, None]
    if solid == "svk":
        d = np.eye(3)
        Ci = np.broadcast_to(d, F.shape)
        lnJ = np.zeros(F.shape[:-2])[..., None, None, None, None]
    else:
        C = np.einsum("...kI,...kJ->...IJ", F, F)
        Ci = np.linalg.inv(C)
        lnJ = np.log(np.linalg.det(F))[..., None, None, None, None]
    ii = np.einsum("...IJ,...KL->...IJKL", Ci, Ci)
    sym = np.einsum("...IK,...JL->...IJKL", Ci, Ci) + np.einsum("...IL,...JK->...IJKL", Ci, Ci)
    return lam * ii + (mu - lam * lnJ) * sym


def uniaxial_strain_cauchy(stretch: float, E: float, nu: float, solid: str) -> float:
    """Closed-form axial Cauchy stress (MPa) of confined (uniaxial-strain) compression
    to ``stretch``: F = diag(1, stretch, 1). SVK: stretch (stretch^2 - 1)/2 (lam + 2 mu);
    neo-Hookean: (mu (stretch^2 - 1) + lam ln stretch) / stretch."""
    _check(solid)
    lam, mu = lame(E, nu)
    s = float(stretch)
    if solid == "svk":
        return s * (s * s - 1) / 2 * (lam + 2 * mu)
    return (mu * (s * s - 1) + lam * np.log(s)) / s
