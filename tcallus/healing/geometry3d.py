"""The tibia callus voxelised on a 3D structured grid (quarter model, axial load).

The same dimensions and regions as the axisymmetric model
(:func:`tcallus.healing.geometry.build_callus_model`, :class:`CallusDimensions`), with
each element classified by the radius and height of its centre
(:func:`tcallus.healing.geometry.classify`), so the cortex tube, the canal and the
callus profile become staircases of voxels whose error vanishes as h -> 0. The quarter
x >= 0, y >= 0, z >= 0 is the symmetry reduction for the axial load (symmetry planes
x = 0, y = 0 and the fracture plane z = 0); bending and torsion need the half or the
full cross-section (issue 24). Boundary conditions as in 2D: rollers on the three
symmetry planes, the axial load as a uniform traction on the cortex end (z = L; the
quarter of the force over the voxelised end area, so the total force is exact), drained
marrow end and periosteal cortex surface (the lateral faces of cortex voxels that face
the void), the rest impermeable. IFS: the mean axial displacement of the nodes of the
fragment end (the bottom faces of the cortex voxels at z = gap/2) over gap/2.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..grid import graded_axis
from ..grids.structured import StructuredGrid
from . import geometry as geo


@dataclass
class CallusModel3D:
    """The voxelised quarter model (module docstring)."""

    dims: geo.CallusDimensions
    h: float
    grid: StructuredGrid
    region: np.ndarray          # int32 (nx, ny, nz) region codes (geometry.REGION_NAMES)
    drained_nodes: np.ndarray   # bool (n_nodes,)
    load_faces: np.ndarray      # (n, 4) node indices of the cortex-end faces
    load_areas: np.ndarray      # (n,) mm^2
    ifs_nodes: np.ndarray       # node indices of the fragment end

    def interfragmentary_strain(self, u: np.ndarray) -> float:
        """IFS of nodal displacements ``u`` (n_nodes, 3): mean -u_z of the fragment end
        over gap/2."""
        return float(-u[self.ifs_nodes, 2].mean() / (0.5 * self.dims.gap))


def build_callus_model_3d(dims: geo.CallusDimensions | None = None, h: float = 1.0, *,
                          far_field_factor: float = 2.0) -> CallusModel3D:
    """Voxelise the quarter callus with spacing ``h`` (mm) near the callus and
    ``far_field_factor * h`` in z beyond it (as the 2D model's z axis)."""
    dims = geo.CallusDimensions() if dims is None else dims
    dims.validate()
    if not h > 0:
        raise ValueError(f"h = {h!r} mm: must be > 0")
    xy = graded_axis([0.0, dims.cortex_inner_radius, dims.cortex_outer_radius,
                      dims.callus_outer_radius], h)
    z = geo._z_axis(dims, h, h * far_field_factor)
    full = StructuredGrid((xy, xy, z))
    centres = [0.5 * (a[1:] + a[:-1]) for a in full.axes]
    X, Y, Z = np.meshgrid(*centres, indexing="ij")
    region = geo.classify(dims, np.hypot(X, Y), Z)
    for code in (geo.CORTEX, geo.MARROW, geo.GAP, geo.INTERNAL_CALLUS, geo.EXTERNAL_CALLUS):
        if not (region == code).any():
            raise ValueError(f"grid too coarse: no {geo.REGION_NAMES[code]} voxel at h = {h} mm")
    grid = StructuredGrid((xy, xy, z), region != geo.VOID)
    cortex = region == geo.CORTEX
    void = region == geo.VOID
    # the periosteal surface: lateral faces of cortex voxels whose neighbour is void
    drained = np.zeros(grid.n_nodes, dtype=bool)
    for axis in (0, 1):
        exposed = np.zeros_like(cortex)
        sl_in = [slice(None)] * 3
        sl_out = [slice(None)] * 3
        sl_in[axis] = slice(0, -1)
        sl_out[axis] = slice(1, None)
        exposed[tuple(sl_in)] = cortex[tuple(sl_in)] & void[tuple(sl_out)]
        drained[grid.element_faces(exposed, axis, 1)[0].ravel()] = True
    # the marrow end: the z = L faces of the marrow voxels
    top = np.zeros_like(cortex)
    top[:, :, -1] = True
    drained[grid.element_faces(top & (region == geo.MARROW), 2, 1)[0].ravel()] = True
    load_faces, load_areas = grid.element_faces(top & cortex, 2, 1)
    kg = int(np.searchsorted(z, dims.gap / 2 - 1e-9))  # the first cortex layer
    first = np.zeros_like(cortex)
    first[:, :, kg] = cortex[:, :, kg]
    ifs_nodes = np.unique(grid.element_faces(first, 2, 0)[0])
    return CallusModel3D(dims=dims, h=float(h), grid=grid, region=region,
                         drained_nodes=drained, load_faces=load_faces, load_areas=load_areas,
                         ifs_nodes=ifs_nodes)
