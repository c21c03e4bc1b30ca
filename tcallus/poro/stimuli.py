"""Mechanical stimuli per element, evaluated at the element centroid.

From the centroid strain tensor (eps_rr, eps_zz, eps_tt hoop, eps_rz tensor
shear, not engineering) and pressure gradient:

* principal strains e1 >= e2 >= e3 (eps_tt is principal in axisymmetry);
* octahedral shear strain gamma_oct = (2/3) sqrt((e1-e2)^2 + (e2-e3)^2 + (e3-e1)^2);
* Darcy flux q = -k grad p (mm/s); interstitial fluid velocity v = q / porosity
  (the speed of the fluid relative to the solid, which is what the
  precursor cells feel; Prendergast et al. 1997); both reported, magnitudes
  in um/s (:data:`VELOCITY_DEFINITIONS` names them; ``velocity`` chooses which is
  also returned as ``fluid_velocity_um_s``);
* hydrostatic stress of the total stress tr(sigma' - alpha p I)/3 (MPa,
  tension positive), and the pore pressure p (MPa).
"""
from __future__ import annotations

from types import MappingProxyType
from typing import Mapping

import numpy as np

#: the fluid velocities the mechanics provide: definition -> the stimulus holding it
#: (a regulation rule declares the one it reads, tcallus.healing.stimuli.rule_velocity)
VELOCITY_DEFINITIONS: Mapping[str, str] = MappingProxyType({
    "interstitial": "interstitial_velocity_um_s",  # Darcy flux / porosity
    "darcy": "darcy_flux_um_s",
})


def velocity_stimulus(velocity: str) -> str:
    """The stimulus name of the fluid velocity ``velocity`` (a key of
    :data:`VELOCITY_DEFINITIONS`); ``ValueError`` naming the allowed ones otherwise."""
    if velocity not in VELOCITY_DEFINITIONS:
        raise ValueError(f"velocity={velocity!r}; allowed: {', '.join(VELOCITY_DEFINITIONS)}")
    return VELOCITY_DEFINITIONS[velocity]


def octahedral_shear_strain(e1, e2, e3):
    """gamma_oct = (2/3) sqrt((e1-e2)^2 + (e2-e3)^2 + (e3-e1)^2) of principal (tensor)
    strains; the one definition both formulations use."""
    return (2.0 / 3.0) * np.sqrt((e1 - e2) ** 2 + (e2 - e3) ** 2 + (e3 - e1) ** 2)


def compute_stimuli(system, x: np.ndarray, velocity: str = "interstitial") -> dict[str, np.ndarray]:
    """Per-element stimuli (flat arrays of length n_elements; void elements 0)."""
    fluid = velocity_stimulus(velocity)
    c = system.centroid_fields(x)
    m = system.materials
    err, ezz, ett, erz, p, dpr, dpz = c.T
    half = 0.5 * (err + ezz)
    rad = np.sqrt((0.5 * (err - ezz)) ** 2 + erz ** 2)
    a, b = half + rad, half - rad
    e = np.sort(np.stack([a, b, ett], axis=1), axis=1)[:, ::-1]
    e1, e2, e3 = e.T
    gamma = octahedral_shear_strain(e1, e2, e3)
    qr, qz = -m.perm * dpr, -m.perm * dpz
    darcy = np.hypot(qr, qz) * 1e3  # mm/s -> um/s
    act = system.grid.active.ravel()
    inter = np.zeros_like(darcy)
    inter[act] = darcy[act] / m.porosity[act]
    lam, mu = m.lame()
    ev = err + ezz + ett
    hyd = np.where(act, (3 * lam + 2 * mu) * ev / 3.0 - m.alpha * p, 0.0)
    out = {
        "eps_rr": err, "eps_zz": ezz, "eps_tt": ett, "eps_rz": erz,
        "eps_1": e1, "eps_2": e2, "eps_3": e3, "eps_vol": ev,
        "octahedral_shear_strain": gamma,
        "darcy_flux_um_s": darcy,
        "interstitial_velocity_um_s": inter,
    }
    out["fluid_velocity_um_s"] = out[fluid]
    out.update(pore_pressure_mpa=p, hydrostatic_stress_mpa=hyd)
    return out
