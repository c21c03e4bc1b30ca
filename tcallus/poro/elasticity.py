"""Isotropic linear elasticity of the drained solid: the Lame constants.

``lam = E nu / ((1 + nu)(1 - 2 nu))``, ``mu = E / (2 (1 + nu))`` (MPa for E in MPa);
the one conversion from (E, nu) every formulation, verification case and closed form
uses.
"""
from __future__ import annotations

import numpy as np


def lame(E, nu) -> tuple[np.ndarray, np.ndarray]:
    """Lame constants ``(lam, mu)`` of Young's modulus ``E`` and Poisson's ratio ``nu``
    (scalars or arrays, broadcast elementwise; -1 < nu < 0.5 is the caller's check)."""
    E = np.asarray(E, dtype=float)
    nu = np.asarray(nu, dtype=float)
    return E * nu / ((1 + nu) * (1 - 2 * nu)), E / (2 * (1 + nu))
