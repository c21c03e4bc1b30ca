"""Closed-form biphasic / poroelastic benchmark solutions (pure numpy/scipy).

Units: mm, N, MPa, s; permeability ``k`` in mm^4/(N s) (1 mm^4/(N s) equals
1e-12 m^4/(N s)). Compression, settlement and load are positive. Constituents
are intrinsically incompressible (linear biphasic theory, Mow et al. 1980).
With Lame constants ``lam, mu`` from ``E, nu``: aggregate modulus
``H_A = lam + 2 mu`` and consolidation coefficient ``c = k H_A``.

Cases
-----
1. Confined compression of a layer (Terzaghi 1923; biphasic creep of Mow,
   Kuei, Lai & Armstrong, J. Biomech. Eng. 1980, 102:73-84). Height ``h``,
   impermeable fixed bottom ``z = 0``, free-draining loaded top ``z = h``:
   :func:`terzaghi_pressure`, :func:`terzaghi_top_displacement` and their
   ``*_ramp`` versions.
2. Unconfined compression of a cylinder between rigid, frictionless,
   impermeable platens with a free-draining rim (Armstrong, Lai & Mow,
   J. Biomech. Eng. 1984, 106:165-173). Radius ``a``:
   :func:`armstrong_roots`, :func:`unconfined_axial_strain`,
   :func:`unconfined_rim_displacement`, :func:`unconfined_pressure` and their
   ``*_ramp`` versions.

Step versions load with ``sigma0`` at ``t = 0+``. Ramp versions load linearly
from 0 to ``sigma0`` over ``0 <= t <= t0`` and hold it afterwards; they are the
Duhamel superposition ``R(t) = (sigma0/t0) int_0^min(t,t0) G(t - s) ds`` of the
unit step response ``G``, integrated in closed form term by term: a series term
``A exp(-b t)`` becomes ``(A/t0) exp(-b (t - T)) (1 - exp(-b T)) / b`` and a
constant ``A`` becomes ``A T / t0``, with ``T = min(t, t0)``.

All functions broadcast their position and time arguments against each other
(use ``z[:, None], t[None, :]`` for a space-time grid) and require ``t >= 0``.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import brentq
from scipy.special import j0, j1

from ..poro import elasticity

__all__ = [
    "lame",
    "aggregate_modulus",
    "terzaghi_pressure",
    "terzaghi_top_displacement",
    "terzaghi_pressure_ramp",
    "terzaghi_top_displacement_ramp",
    "armstrong_roots",
    "unconfined_axial_strain",
    "unconfined_rim_displacement",
    "unconfined_pressure",
    "unconfined_axial_strain_ramp",
    "unconfined_rim_displacement_ramp",
    "unconfined_pressure_ramp",
]


# --------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------
def _check_nu(nu: float) -> None:
    if not (-1.0 < nu < 0.5):
        raise ValueError(f"nu must lie in (-1, 0.5), got {nu!r}")


def _check_positive(**params: float) -> None:
    for name, value in params.items():
        if not value > 0:
            raise ValueError(f"{name} must be > 0, got {value!r}")


def _check_terms(n_terms: int) -> None:
    if int(n_terms) < 1:
        raise ValueError(f"n_terms must be >= 1, got {n_terms!r}")


def _time(t: ArrayLike) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    if np.any(t < 0):
        raise ValueError("t must be >= 0")
    return t


def lame(E: float, nu: float) -> tuple[float, float]:
    """Lame constants ``(lam, mu)`` of the drained solid from ``E, nu``."""
    _check_positive(E=E)
    _check_nu(nu)
    return elasticity.lame(E, nu)


def aggregate_modulus(E: float, nu: float) -> float:
    """Confined (aggregate) modulus ``H_A = lam + 2 mu = E (1-nu)/((1+nu)(1-2nu))``."""
    lam, mu = lame(E, nu)
    return lam + 2 * mu


def _ramp_factor(b: np.ndarray, t: np.ndarray, t0: float) -> np.ndarray:
    """Ramp image of ``exp(-b t)``: ``exp(-b (t-T)) (1 - exp(-b T)) / (b t0)``, T = min(t, t0)."""
    T = np.minimum(t, t0)
    return np.exp(-b * (t - T)) * -np.expm1(-b * T) / (b * t0)


# --------------------------------------------------------------------------
# 1. confined compression (Terzaghi / Mow et al. 1980)
# --------------------------------------------------------------------------
def _terzaghi_setup(z, t, E, nu, k, h, n_terms):
    _check_positive(E=E, k=k, h=h)
    _check_nu(nu)
    _check_terms(n_terms)
    H_A = aggregate_modulus(E, nu)
    m = (2 * np.arange(int(n_terms)) + 1) * np.pi / 2  # m_n = (2n+1) pi / 2
    b = m**2 * k * H_A / h**2  # decay rates m_n^2 c / h^2
    t = _time(t)
    if z is None:
        return H_A, m, b, t[..., None], None
    z, t = np.broadcast_arrays(np.asarray(z, dtype=float), t)
    return H_A, m, b, t[..., None], ((h - z) / h)[..., None]


def terzaghi_pressure(
    z: ArrayLike, t: ArrayLike, *, E: float, nu: float, k: float, h: float,
    sigma0: float, n_terms: int = 200,
) -> np.ndarray:
    """Pore pressure of confined creep under a step load ``sigma0``.

    ``p(z, t) = sigma0 sum_n (2/m_n) sin(m_n zeta) exp(-m_n^2 c t / h^2)``,
    ``zeta = (h - z)/h``, ``m_n = (2n+1) pi/2``, ``c = k H_A``
    (Terzaghi 1923; Mow et al. 1980). ``p(h, t) = 0``; ``p -> sigma0`` in the
    interior as ``t -> 0+`` (Fourier sine series of a constant: slow, Gibbs
    oscillation near the drained top at very small ``t``).
    """
    _, m, b, t, zeta = _terzaghi_setup(z, t, E, nu, k, h, n_terms)
    return sigma0 * np.sum(2 / m * np.sin(m * zeta) * np.exp(-b * t), axis=-1)


def terzaghi_top_displacement(
    t: ArrayLike, *, E: float, nu: float, k: float, h: float,
    sigma0: float, n_terms: int = 200,
) -> np.ndarray:
    """Settlement of the loaded top under a step load (compression positive).

    ``w_top(t) = (sigma0 h / H_A) [1 - sum_n (2/m_n^2) exp(-m_n^2 c t / h^2)]``
    (Mow et al. 1980). ``w_top(0) = 0`` since ``sum_n 2/m_n^2 = 1``; the
    truncated series leaves ~``0.2/n_terms`` of ``sigma0 h/H_A`` only for
    ``t`` below about ``h^2 / (c m_N^2)``.
    """
    H_A, m, b, t, _ = _terzaghi_setup(None, t, E, nu, k, h, n_terms)
    return sigma0 * h / H_A * (1 - np.sum(2 / m**2 * np.exp(-b * t), axis=-1))


def terzaghi_pressure_ramp(
    z: ArrayLike, t: ArrayLike, *, E: float, nu: float, k: float, h: float,
    sigma0: float, t0: float, n_terms: int = 200,
) -> np.ndarray:
    """Pore pressure of confined compression under a ramp load 0 -> sigma0 over t0.

    Duhamel superposition of :func:`terzaghi_pressure`, with ``T = min(t, t0)``,
    ``b_n = m_n^2 c / h^2``:
    ``p = (sigma0/t0) sum_n (2/m_n) sin(m_n zeta) exp(-b_n (t-T)) (1 - exp(-b_n T)) / b_n``.
    """
    _check_positive(t0=t0)
    _, m, b, t, zeta = _terzaghi_setup(z, t, E, nu, k, h, n_terms)
    return sigma0 * np.sum(2 / m * np.sin(m * zeta) * _ramp_factor(b, t, t0), axis=-1)


def terzaghi_top_displacement_ramp(
    t: ArrayLike, *, E: float, nu: float, k: float, h: float,
    sigma0: float, t0: float, n_terms: int = 200,
) -> np.ndarray:
    """Top settlement under a ramp load 0 -> sigma0 over t0 (compression positive).

    Duhamel superposition of :func:`terzaghi_top_displacement`, ``T = min(t, t0)``:
    ``w_top = (sigma0 h / H_A) [T/t0 - sum_n (2/m_n^2) exp(-b_n (t-T)) (1 - exp(-b_n T)) / (b_n t0)]``.
    """
    _check_positive(t0=t0)
    H_A, m, b, t, _ = _terzaghi_setup(None, t, E, nu, k, h, n_terms)
    T = np.minimum(t[..., 0], t0) / t0
    return sigma0 * h / H_A * (T - np.sum(2 / m**2 * _ramp_factor(b, t, t0), axis=-1))


# --------------------------------------------------------------------------
# 2. unconfined compression (Armstrong, Lai & Mow 1984)
# --------------------------------------------------------------------------
def armstrong_roots(nu: float, n_roots: int) -> np.ndarray:
    """First ``n_roots`` positive roots of ``3 H_A J0(x) = 8 mu J1(x)/x``.

    Characteristic equation of Armstrong, Lai & Mow (1984). It depends on
    ``nu`` only, through ``H_A/mu = 2(1-nu)/(1-2nu)``. Roots are bracketed by
    sign changes on a fine grid (step 0.05, well below the ~pi spacing), then
    refined with Brent's method.
    """
    _check_nu(nu)
    _check_terms(n_roots)
    return _armstrong_roots(float(nu), int(n_roots)).copy()


@lru_cache(maxsize=32)
def _armstrong_roots(nu: float, n_roots: int) -> np.ndarray:
    """Cached worker of :func:`armstrong_roots` (callers must not modify the result)."""
    ratio = 2 * (1 - nu) / (1 - 2 * nu)  # H_A / mu

    def f(x):
        return 3 * ratio * j0(x) - 8 * j1(x) / x

    x = np.arange(1e-3, (n_roots + 2) * np.pi, 0.05)
    fx = f(x)
    idx = np.nonzero(np.sign(fx[:-1]) * np.sign(fx[1:]) < 0)[0][:n_roots]
    roots = np.array([brentq(f, x[i], x[i + 1], xtol=1e-13) for i in idx])
    if roots.size < n_roots:  # pragma: no cover - the grid always suffices
        raise RuntimeError(f"found only {roots.size} of {n_roots} roots")
    roots.flags.writeable = False
    return roots


def _armstrong_setup(t, E, nu, k, a, n_terms):
    _check_positive(E=E, k=k, a=a)
    _check_nu(nu)
    _check_terms(n_terms)
    lam, mu = lame(E, nu)
    H_A = lam + 2 * mu
    alpha = _armstrong_roots(float(nu), int(n_terms))
    beta = alpha**2 * k * H_A / a**2  # beta_n = alpha_n^2 c / a^2
    C = 4 * H_A / (9 * H_A**2 * alpha**2 - 48 * mu * H_A + 64 * mu**2)
    return H_A, mu, alpha, beta, C, _time(t)


def unconfined_axial_strain(
    t: ArrayLike, *, E: float, nu: float, k: float, a: float,
    sigma0: float, n_terms: int = 60,
) -> np.ndarray:
    """Axial (compressive) strain of unconfined creep under a step stress sigma0.

    ``eps(t) = sigma0 [1/E - sum_n C_n exp(-beta_n t)]``,
    ``C_n = 4 H_A / (9 H_A^2 alpha_n^2 - 48 mu H_A + 64 mu^2)``,
    ``beta_n = alpha_n^2 c / a^2`` (Armstrong, Lai & Mow 1984).
    ``eps(0+) = sigma0/(3 mu)`` (isochoric), ``eps(inf) = sigma0/E``.
    """
    _, _, _, beta, C, t = _armstrong_setup(t, E, nu, k, a, n_terms)
    return sigma0 * (1 / E - np.sum(C * np.exp(-beta * t[..., None]), axis=-1))


def unconfined_rim_displacement(
    t: ArrayLike, *, E: float, nu: float, k: float, a: float,
    sigma0: float, n_terms: int = 60,
) -> np.ndarray:
    """Normalised outward rim displacement ``u_r(a, t)/a`` under a step stress.

    ``u_r(a,t)/a = sigma0 [nu/E + sum_n C_n exp(-beta_n t)]`` (Armstrong et al.
    1984), so ``eps + u_r(a)/a = (1 + nu) sigma0 / E`` at all times;
    ``u_r(a,0+)/a = sigma0/(6 mu)``.
    """
    _, _, _, beta, C, t = _armstrong_setup(t, E, nu, k, a, n_terms)
    return sigma0 * (nu / E + np.sum(C * np.exp(-beta * t[..., None]), axis=-1))


def _pressure_coeffs(r, t, E, nu, k, a, n_terms):
    """Spatial factor ``P_n(r)`` of the pressure terms ``sigma0 P_n(r) exp(-beta_n t)``."""
    H_A, mu, alpha, beta, _, t = _armstrong_setup(t, E, nu, k, a, n_terms)
    r, t = np.broadcast_arrays(np.asarray(r, dtype=float), t)
    denom = alpha * j1(alpha) * (3 * H_A - 16 * mu / alpha**2 * (1 - 4 * mu / (3 * H_A)))
    P = 2 * H_A * (j0(alpha * r[..., None] / a) - j0(alpha)) / denom
    return P, beta, t[..., None]


def unconfined_pressure(
    r: ArrayLike, t: ArrayLike, *, E: float, nu: float, k: float, a: float,
    sigma0: float, n_terms: int = 60,
) -> np.ndarray:
    """Pore pressure ``p(r, t)`` of unconfined creep under a step stress sigma0.

    ``p = sigma0 sum_n 2 H_A (J0(alpha_n r/a) - J0(alpha_n)) exp(-beta_n t)
    / (alpha_n J1(alpha_n) [3 H_A - (16 mu/alpha_n^2)(1 - 4 mu/(3 H_A))])``
    (Armstrong et al. 1984). ``p(r, 0+) = sigma0/3`` inside (series converges
    slowly there: use many terms at small ``t``), ``p(a, t) = 0``; ``p(0, t)``
    overshoots ``sigma0/3`` at early times (Mandel-Cryer effect).
    """
    P, beta, t = _pressure_coeffs(r, t, E, nu, k, a, n_terms)
    return sigma0 * np.sum(P * np.exp(-beta * t), axis=-1)


def unconfined_axial_strain_ramp(
    t: ArrayLike, *, E: float, nu: float, k: float, a: float,
    sigma0: float, t0: float, n_terms: int = 60,
) -> np.ndarray:
    """Axial strain under a ramp stress 0 -> sigma0 over t0, then held.

    ``t <= t0``: ``eps = (sigma0/t0) [t/E - sum C_n (1 - exp(-beta_n t))/beta_n]``;
    ``t > t0``: ``eps = (sigma0/t0) [t0/E - sum C_n (exp(-beta_n (t-t0)) - exp(-beta_n t))/beta_n]``
    (Duhamel superposition of :func:`unconfined_axial_strain`).
    """
    _check_positive(t0=t0)
    _, _, _, beta, C, t = _armstrong_setup(t, E, nu, k, a, n_terms)
    T = np.minimum(t, t0) / t0
    return sigma0 * (T / E - np.sum(C * _ramp_factor(beta, t[..., None], t0), axis=-1))


def unconfined_rim_displacement_ramp(
    t: ArrayLike, *, E: float, nu: float, k: float, a: float,
    sigma0: float, t0: float, n_terms: int = 60,
) -> np.ndarray:
    """``u_r(a, t)/a`` under a ramp stress 0 -> sigma0 over t0, then held.

    With ``T = min(t, t0)`` (Duhamel superposition of
    :func:`unconfined_rim_displacement`):
    ``u_r/a = (sigma0/t0) [nu T/E + sum C_n exp(-beta_n (t-T)) (1 - exp(-beta_n T))/beta_n]``.
    """
    _check_positive(t0=t0)
    _, _, _, beta, C, t = _armstrong_setup(t, E, nu, k, a, n_terms)
    T = np.minimum(t, t0) / t0
    return sigma0 * (nu * T / E + np.sum(C * _ramp_factor(beta, t[..., None], t0), axis=-1))


def unconfined_pressure_ramp(
    r: ArrayLike, t: ArrayLike, *, E: float, nu: float, k: float, a: float,
    sigma0: float, t0: float, n_terms: int = 60,
) -> np.ndarray:
    """Pore pressure under a ramp stress 0 -> sigma0 over t0, then held.

    With ``P_n(r)`` the spatial factor of :func:`unconfined_pressure` and
    ``T = min(t, t0)`` (Duhamel superposition):
    ``p = (sigma0/t0) sum_n P_n(r) exp(-beta_n (t-T)) (1 - exp(-beta_n T))/beta_n``.
    """
    _check_positive(t0=t0)
    P, beta, t = _pressure_coeffs(r, t, E, nu, k, a, n_terms)
    return sigma0 * np.sum(P * _ramp_factor(beta, t, t0), axis=-1)
