"""Shared setup of the benchmarks: the paper's callus model with day-0-like
heterogeneous materials, at a refinement level.

``setup(level)`` is the one code path that benchmarks (and tests) use to
build the model; it does not initialise Taichi (entry points do).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tcallus.healing import geometry as geo
from tcallus.healing import tissues as ts
from tcallus.poro.assembly import ElementMaterials
from tcallus.poro.dofs import BoundaryConditions

#: the paper's load: 500 N ramp over 0.5 s, 10 backward-Euler steps
PEAK_FORCE_N = 500.0
RAMP_TIME_S = 0.5
RAMP_STEPS = 10


@dataclass
class Case:
    """Everything a poroelastic run of one refinement level needs."""

    level: int
    callus: geo.CallusModel
    bc: BoundaryConditions
    materials: ElementMaterials
    tissue: np.ndarray  # (nr, nz) TissueCode per element (-1 in the void)

    @property
    def grid(self):
        return self.callus.grid

    @property
    def n_elements(self) -> int:
        return int(self.callus.grid.n_active)


def callus_bc(callus: geo.CallusModel) -> BoundaryConditions:
    """u_r = 0 on the axis, u_z = 0 on the fracture plane, p = 0 on the drained
    faces, the axial traction on the cortical shaft end (top cortex faces)."""
    return BoundaryConditions(fix_ur=callus.axis_nodes, fix_uz=callus.symmetry_nodes,
                              drained=callus.drained_nodes, load_mode="traction",
                              load_faces=callus.load_faces, load_sign=-1.0)


def heterogeneous_tissues(callus: geo.CallusModel) -> np.ndarray:
    """Tissue code per element: cortex cortical bone; gap and external callus
    granulation, with woven (immature) bone in the outer half of the external
    callus (r > (r_co + R_c) / 2); internal callus fibrous tissue beyond the
    gap (z > gap/2), granulation within it; marrow marrow."""
    d = callus.dims
    rc, zc = callus.grid.element_centres()
    reg = callus.region
    code = np.full(reg.shape, -1, dtype=np.int16)
    T = ts.TissueCode
    code[reg == geo.CORTEX] = T.CORTICAL_BONE
    code[reg == geo.MARROW] = T.MARROW
    code[reg == geo.GAP] = T.GRANULATION
    ext = reg == geo.EXTERNAL_CALLUS
    code[ext] = T.GRANULATION
    code[ext & (rc > 0.5 * (d.cortex_outer_radius + d.callus_outer_radius))] = T.IMMATURE_BONE
    inner = reg == geo.INTERNAL_CALLUS
    code[inner] = T.GRANULATION
    code[inner & (zc > 0.5 * d.gap)] = T.FIBROUS
    return code


def materials_from_tissues(callus: geo.CallusModel, code: np.ndarray) -> ElementMaterials:
    """Per-element ElementMaterials (solver units: MPa, mm^4/(N s)); void
    elements get granulation values (they carry no unknowns)."""
    fill = ts.GRANULATION
    E = np.full(code.shape, fill.E)
    nu = np.full(code.shape, fill.nu)
    k = np.full(code.shape, fill.permeability_mm4)
    phi = np.full(code.shape, fill.porosity)
    for c in np.unique(code[code >= 0]):
        t = ts.tissue(int(c))
        m = code == c
        E[m], nu[m], k[m], phi[m] = t.E, t.nu, t.permeability_mm4, t.porosity
    return ElementMaterials(E=E, nu=nu, perm=k, porosity=phi)


def setup(level: int, h: float = 0.5) -> Case:
    """The callus model at refinement ``level`` (near-field spacing h / 2**level)
    with heterogeneous materials and the paper's boundary conditions."""
    callus = geo.build_callus_model(h=h, level=level)
    code = heterogeneous_tissues(callus)
    return Case(level=level, callus=callus, bc=callus_bc(callus),
                materials=materials_from_tissues(callus, code), tissue=code)


def rel_diff(states, ref, n_u: int) -> float:
    """max over steps and over the u and p blocks of |x - x_ref|_inf / |x_ref|_inf."""
    worst = 0.0
    for x, y in zip(states, ref):
        for sl in (slice(0, n_u), slice(n_u, None)):
            d = np.abs(y[sl]).max()
            if d > 0:
                worst = max(worst, float(np.abs(x[sl] - y[sl]).max() / d))
    return worst


def splu_day(system, dt: float, unit, forces, **splu_options):
    """scipy ``splu`` of the step matrix, factorised once and reused for the
    ramp: the benchmarks' baseline. Returns (lu, A, states, factor s, solve s);
    the factor time includes ``matrix(dt).tocsc()``."""
    import time

    import scipy.sparse.linalg as spla

    t0 = time.perf_counter()
    A = system.matrix(dt).tocsc()
    lu = spla.splu(A, **splu_options)
    t1 = time.perf_counter()
    x = np.zeros(system.n)
    states = []
    for F in forces:
        x = lu.solve(system.rhs(F * unit, x))
        states.append(x)
    return lu, A, states, t1 - t0, time.perf_counter() - t1


def random_voxel_model(h: float, seed: int = 7):
    """(the 3D voxelised callus at spacing h mm, its small-strain u-p model with random
    materials: E 1-1000 MPa, nu 0.3, k 1e-3-1e-1 mm^4/(N s), storage 1e-3 1/MPa; the
    quarter's symmetry planes fixed, the callus surface drained), for operator checks and
    benches."""
    from tcallus.healing.geometry3d import build_callus_model_3d
    from tcallus.poro.structured_model import StructuredBC, StructuredPoroModel

    m3 = build_callus_model_3d(h=h)
    rng = np.random.default_rng(seed)
    ne = m3.grid.n_elements
    bc = StructuredBC(fixed={(0, 0): (0,), (1, 0): (1,), (2, 0): (2,)},
                      drained_nodes=m3.drained_nodes)
    model = StructuredPoroModel(m3.grid, bc, E=rng.uniform(1, 1e3, ne), nu=0.3,
                                perm=rng.uniform(1e-3, 1e-1, ne), storage=1e-3)
    return m3, model
