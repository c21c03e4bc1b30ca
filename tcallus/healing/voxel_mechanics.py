"""The poroelastic analysis of the voxelised callus for the daily loop (model.dimension = 3).

:class:`VoxelMechanics` is to the 3D model what :class:`~tcallus.poro.ramp.PoroelasticModel`
is to the axisymmetric one, with the same methods the loop calls (``set_materials``,
``run``, ``stimuli``, ``nodal_fields``, ``n_unknowns``): the small-strain u-p model on
the hexahedral Q1-Q1 element (:class:`~tcallus.poro.structured_model.StructuredPoroModel`)
with the quarter model's boundary conditions (:mod:`tcallus.healing.geometry3d`): rollers
on the symmetry planes x = 0, y = 0 and the fracture plane z = 0, the quarter of the axial
force as a uniform traction on the cortex end, the drained faces p = 0.

Per day: the element matrices of the day's materials (one kernel and five bincounts,
the sparsity plans are made once), one set-up of the linear solver (every ramp step has
the same dt), one solve per ramp step. Units: mm, N, MPa, s.
"""
from __future__ import annotations

import numpy as np

from ..poro.assembly import ElementMaterials
from ..poro.ramp import RampResult
from ..poro.structured_model import StructuredBC, StructuredPoroModel
from .geometry3d import CallusModel3D

#: the nodal fields of a day (mm, mm, mm, MPa)
NODAL_NAMES = ("u_x", "u_y", "u_z", "p")


class VoxelMechanics:
    """The 3D quarter model's ramp (module docstring); ``solver``: a linear solver of
    :mod:`tcallus.linsolve`; ``peak_force`` (N) only scales the unit load."""

    nodal_names = NODAL_NAMES
    #: no day-to-day memory (large strain's predictor is 2D only)
    formulation = None

    def __init__(self, geometry: CallusModel3D, materials: ElementMaterials, *, solver,
                 stab_factor: float):
        self.geometry = geometry
        area = float(geometry.load_areas.sum())
        # the traction of 1 N of total force on the quarter's cortex end (MPa per N)
        unit = -0.25 / area
        self.bc = StructuredBC(fixed={(0, 0): (0,), (1, 0): (1,), (2, 0): (2,)},
                               drained_nodes=geometry.drained_nodes,
                               face_tractions=[(geometry.load_faces, geometry.load_areas, 2, unit)])
        self._porosity = np.asarray(materials.porosity, dtype=float).ravel()
        self.model = StructuredPoroModel(geometry.grid, self.bc, **self._arrays(materials),
                                         stab_factor=stab_factor, solver=solver)

    def _arrays(self, m: ElementMaterials) -> dict:
        act = self.geometry.grid.active.ravel()
        out = {}
        for k, fill in (("E", 1.0), ("nu", 0.3), ("perm", 1.0)):
            a = np.asarray(getattr(m, k), dtype=float).ravel()
            out[k] = np.where(act, a, fill)  # inactive voxels: any finite value
        out["alpha"] = 1.0 if m.alpha is None else np.asarray(m.alpha, float).ravel()
        out["storage"] = 0.0 if m.storage is None else np.asarray(m.storage, float).ravel()
        return out

    @property
    def n_unknowns(self) -> int:
        return int(self.model.n_u + self.model.n_p)

    @property
    def solver(self):
        return self.model.solver

    def set_materials(self, materials: ElementMaterials) -> None:
        self._porosity = np.asarray(materials.porosity, dtype=float).ravel()
        self.model.set_materials(**self._arrays(materials))

    def run(self, times, forces) -> RampResult:
        """The ramp to ``forces`` (N, total axial force of the full bone) at ``times``
        (s); the state at the last step in ``x``."""
        times = np.asarray(times, dtype=float)
        stats = self.model.solver.stats
        before = [int(stats["iterations"])]

        def record(t, x):
            its = int(stats["iterations"]) - before[0]
            before[0] = int(stats["iterations"])
            return its

        its = self.model.run(times, np.asarray(forces, dtype=float), record=record)
        x = self._last
        return RampResult(x=x, times=times, iterations=its, newton_iterations=[1] * len(its))

    @property
    def _last(self) -> np.ndarray:
        return self.model.last_state

    def stimuli(self, x: np.ndarray, velocity: str = "interstitial") -> dict:
        """Per-voxel stimuli of the state ``x`` (flat; the keys of
        :meth:`StructuredPoroModel.stimuli`)."""
        return self.model.stimuli(x, porosity=self._porosity, velocity=velocity)

    def nodal_fields(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """{u_x, u_y, u_z (mm), p (MPa)} per node (flat, the grid's node order)."""
        u, p = self.model.nodal(x)
        return {"u_x": u[:, 0], "u_y": u[:, 1], "u_z": u[:, 2], "p": p}
