"""The closed-form stimuli of the large-strain formulation at the element centroids.

:func:`centroid_kinematics` (F, p, Grad p at the centroids of the reference
elements) and :func:`large_strain_stimuli` (the strain measures, fluid velocities and
hydrostatic stress of :func:`tcallus.poro.stimuli.compute_stimuli`, for the
axisymmetric F's five components in closed form).
"""
from __future__ import annotations

import numpy as np

from ..assembly import PoroSystem
from ..stimuli import VELOCITY_DEFINITIONS, octahedral_shear_strain


def centroid_kinematics(system: PoroSystem, x: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(F (ne, 3, 3), p (ne,), Grad p (ne, 2)) at the element centroids (reference
    coordinates; void elements F = I, p = 0)."""
    g = system.grid
    ur, uz, p = system.dofs.scatter(x, g)
    en = g.element_nodes()
    hr = np.repeat(g.hr, g.nz)
    hz = np.tile(g.hz, g.nr)
    R = np.repeat(0.5 * (g.r_nodes[:-1] + g.r_nodes[1:]), g.nz)
    xa = np.array([-1.0, 1.0, 1.0, -1.0])
    ya = np.array([-1.0, -1.0, 1.0, 1.0])
    dR = 0.5 * xa[None, :] / hr[:, None]
    dZ = 0.5 * ya[None, :] / hz[:, None]
    Ur, Uz, P = ur[en], uz[en], p[en]
    F = np.zeros((g.n_elements, 3, 3))
    F[:, 0, 0] = 1 + (dR * Ur).sum(1)
    F[:, 0, 1] = (dZ * Ur).sum(1)
    F[:, 1, 0] = (dR * Uz).sum(1)
    F[:, 1, 1] = 1 + (dZ * Uz).sum(1)
    F[:, 2, 2] = 1 + 0.25 * Ur.sum(1) / R
    act = g.active.ravel()
    F[~act] = np.eye(3)
    pc = np.where(act, 0.25 * P.sum(1), 0.0)
    gp = np.stack([(dR * P).sum(1), (dZ * P).sum(1)], axis=1) * act[:, None]
    return F, pc, gp


def large_strain_stimuli(F: np.ndarray, p: np.ndarray, gP: np.ndarray, materials,
                         active: np.ndarray, solid: str, stimulus_strain: str,
                         velocity: str = "interstitial") -> dict[str, np.ndarray]:
    """The keys of :func:`tcallus.poro.stimuli.compute_stimuli` in large strain:
    eps_*: components (rr, zz, theta, rz tensor) of the Green-Lagrange strain
    (or the material logarithmic strain ln(C)/2) and its principal values,
    eps_vol its trace, the octahedral shear strain of its principal values;
    darcy_flux: the spatial relative flux |k grad_x p| (grad_x p = F^-T Grad p),
    interstitial: it over the current porosity 1 - (1 - phi_0)/J; the
    hydrostatic stress from the total Cauchy stress (tension positive); from the
    centroid kinematics (F, p, Grad p) of :func:`centroid_kinematics`, the
    :class:`~tcallus.poro.assembly.ElementMaterials` ``materials`` and the active-element
    mask ``active``."""
    if velocity not in VELOCITY_DEFINITIONS:
        raise ValueError(f"velocity={velocity!r}; allowed: {', '.join(VELOCITY_DEFINITIONS)}")
    m = materials
    act = active
    # closed forms of the axisymmetric F (five components): numpy's stacked 3 x 3
    # einsum / det / inv / eigvalsh took ~190 ms a day at L2, these ~10 ms (the
    # generic forms are the tests' reference)
    fa, fb, fc, fd, ft = F[:, 0, 0], F[:, 0, 1], F[:, 1, 0], F[:, 1, 1], F[:, 2, 2]
    j2 = fa * fd - fb * fc
    J = j2 * ft
    C00, C01, C11, C22 = fa * fa + fc * fc, fa * fb + fc * fd, fb * fb + fd * fd, ft * ft
    half = 0.5 * (C00 - C11)
    rad = np.sqrt(half * half + C01 * C01)  # the rz block's eigenvalues: mean +- rad
    mean = 0.5 * (C00 + C11)
    if stimulus_strain == "green-lagrange":
        err, ezz, erz, ett = 0.5 * (C00 - 1.0), 0.5 * (C11 - 1.0), 0.5 * C01, 0.5 * (C22 - 1.0)
        e_hi, e_lo = 0.5 * (mean + rad - 1.0), 0.5 * (mean - rad - 1.0)
    else:  # ln(C)/2: on the rz block alpha I + beta C (interpolation at the eigenvalues)
        lo = np.where(act, mean - rad, 1.0)
        e_lo = 0.5 * np.log(lo)
        xr = 2.0 * rad / lo  # lambda_hi / lambda_lo - 1 >= 0
        small = xr < 1e-8
        ratio = np.where(small, 1.0 - 0.5 * xr, np.log1p(xr) / np.where(small, 1.0, xr))
        beta = 0.5 * ratio / lo  # (f(hi) - f(lo)) / (hi - lo), f = ln / 2
        e_hi = e_lo + beta * 2.0 * rad
        alpha = e_lo - beta * lo
        err, ezz, erz = alpha + beta * C00, alpha + beta * C11, beta * C01
        ett = 0.5 * np.log(np.where(act, C22, 1.0))
    err, ezz, erz, ett, e_hi, e_lo = (np.where(act, v, 0.0) for v in
                                       (err, ezz, erz, ett, e_hi, e_lo))
    e = np.sort(np.stack([e_hi, e_lo, ett], axis=1), axis=1)[:, ::-1]
    e1, e2, e3 = e.T
    gamma = octahedral_shear_strain(e1, e2, e3)
    # grad_x p = F^-T Grad p (the rz block; void elements F = I)
    gR, gZ = gP[:, 0], gP[:, 1]
    gx0 = (fd * gR - fc * gZ) / j2
    gx1 = (fa * gZ - fb * gR) / j2
    darcy = np.where(act, np.hypot(m.perm * gx0, m.perm * gx1) * 1e3, 0.0)
    phi = 1.0 - (1.0 - m.porosity) / np.where(act, J, 1.0)
    inter = np.zeros_like(darcy)
    inter[act] = darcy[act] / phi[act]
    # hydrostatic total Cauchy stress: tr(F S F^T) / (3 J) - p, tr(F S F^T) = S : C
    lam, mu = m.lame()
    lam, mu = np.where(act, lam, 0.0), np.where(act, mu, 0.0)
    trC = C00 + C11 + C22
    if solid == "svk":
        Eg = (0.5 * (C00 - 1.0), 0.5 * (C11 - 1.0), 0.5 * C01, 0.5 * (C22 - 1.0))
        trE = Eg[0] + Eg[1] + Eg[3]
        E_C = Eg[0] * C00 + Eg[1] * C11 + 2.0 * Eg[2] * C01 + Eg[3] * C22
        SC = lam * trE * trC + 2.0 * mu * E_C
    else:
        SC = mu * (trC - 3.0) + 3.0 * lam * np.log(np.where(act, J, 1.0))
    hyd = np.where(act, SC / (3.0 * np.where(act, J, 1.0)) - p, 0.0)
    return {
        "eps_rr": err, "eps_zz": ezz, "eps_tt": ett, "eps_rz": erz,
        "eps_1": e1, "eps_2": e2, "eps_3": e3, "eps_vol": err + ezz + ett,
        "octahedral_shear_strain": gamma,
        "darcy_flux_um_s": darcy,
        "interstitial_velocity_um_s": inter,
        "fluid_velocity_um_s": inter if velocity == "interstitial" else darcy,
        "pore_pressure_mpa": p,
        "hydrostatic_stress_mpa": hyd,
    }


