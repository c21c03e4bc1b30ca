"""The heterogeneous callus case shared by the verification cases and the tests: the
callus geometry with granulation tissue (Table 1: E 1 MPa, nu 0.17, k 1e-14 m^4/(N s),
porosity 0.8) in the callus, cortex (20 GPa, 0.3, 1e-17, 0.04) and marrow (E 2 MPa),
void elements outside (E 0: ignored by validation). Units: MPa, mm^4/(N s)."""
from __future__ import annotations

import numpy as np

from ..healing import geometry as geo
from ..poro.assembly import ElementMaterials

K_SI_TO_MM = 1e12  #: m^4/(N s) -> mm^4/(N s)


def contrast_materials(cm: geo.CallusModel, seed: int | None = None) -> ElementMaterials:
    """The element materials of ``cm`` (a :func:`~tcallus.healing.geometry.build_callus_model`)
    with the cortex / callus / marrow contrast (1 MPa .. 20 GPa); ``seed``: random E
    (x 1..1000) and k (x 0.01..10) per non-cortex element."""
    reg = cm.region.ravel()
    ne = cm.grid.n_elements
    E, nu = np.ones(ne), np.full(ne, 0.17)
    k, por = np.full(ne, 1e-14 * K_SI_TO_MM), np.full(ne, 0.8)
    c = reg == geo.CORTEX
    E[c], nu[c], k[c], por[c] = 20000.0, 0.3, 1e-17 * K_SI_TO_MM, 0.04
    E[reg == geo.MARROW] = 2.0
    if seed is not None:
        rng = np.random.default_rng(seed)
        s = ~c
        E[s] *= 10 ** rng.uniform(0, 3, s.sum())
        k[s] *= 10 ** rng.uniform(-2, 1, s.sum())
    E[reg == geo.VOID] = 0.0
    return ElementMaterials(E, nu, k, por)
