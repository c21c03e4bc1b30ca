"""The small axisymmetric models of the verification cases (:mod:`tcallus.verify.cases`,
:mod:`tcallus.verify.column3d`): a confined column and an unconfined cylinder, built
with tcallus's own grid, boundary conditions and solver from a case's parameters."""
from __future__ import annotations

import numpy as np

from ..grid import AxisymGrid
from ..poro.assembly import ElementMaterials
from ..poro.dofs import BoundaryConditions
from ..poro.ramp import PoroelasticModel

K_SI_TO_MM = 1e12  # m^4/(N s) -> mm^4/(N s)


def confined_model(p: dict) -> tuple[PoroelasticModel, AxisymGrid]:
    h = p["size"]
    g = AxisymGrid(np.linspace(0.0, 0.1 * h, 3), np.linspace(0.0, h, int(p["grid"]) + 1))
    faces = np.zeros((g.nr, g.nz), bool)
    faces[:, -1] = True
    bc = BoundaryConditions(fix_ur=g.boundary_nodes("axis") | g.boundary_nodes("outer"),
                            fix_uz=g.boundary_nodes("bottom"), drained=g.boundary_nodes("top"),
                            load_mode="traction", load_faces=faces)
    m = ElementMaterials.uniform(g, E=p["E"], nu=p["nu"], perm=p["k"] * K_SI_TO_MM)
    return PoroelasticModel(g, bc, m, solver=p["solver"], stab_factor=p["stab_factor"]), g


def unconfined_model(p: dict) -> tuple[PoroelasticModel, AxisymGrid]:
    a = p["size"]
    n = int(p["grid"])
    g = AxisymGrid(np.linspace(0.0, a, n + 1), np.linspace(0.0, 0.5 * a, max(2, n // 4) + 1))
    bc = BoundaryConditions(fix_ur=g.boundary_nodes("axis"), fix_uz=g.boundary_nodes("bottom"),
                            drained=g.boundary_nodes("outer"), load_mode="rigid",
                            load_nodes=g.boundary_nodes("top"))
    m = ElementMaterials.uniform(g, E=p["E"], nu=p["nu"], perm=p["k"] * K_SI_TO_MM)
    return PoroelasticModel(g, bc, m, solver=p["solver"], stab_factor=p["stab_factor"]), g
