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

For the healing loop the model carries what the 2D :class:`~tcallus.healing.geometry.CallusModel`
does, on voxels: the cell domain (gap, callus, marrow), the cell origins (paper Fig. 5)
as voxel layers: soft tissue = external callus voxels with a face on the void (or on the
grid's outer faces), periosteum = external callus voxels whose x- or y- neighbour is
cortex, marrow = marrow voxels resting on internal callus (z- neighbour), all = their
union, and the held regions; the probes of the paper's Figs 7-8 in the voxel of the x-z
section (y = 0+) at the 2D probe's (r, z); the drainable faces of
:data:`~tcallus.healing.geometry.DRAINABLE_FACES` as voxel faces. Element masks have the
voxel shape (nx, ny, nz); flat indices are C order (:mod:`tcallus.grids.structured`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from typing import Mapping, Sequence

from ..errors import InputError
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
    cell_domain: np.ndarray | None = None    # bool voxels: gap, callus, marrow
    origin_masks: dict | None = None         # name -> bool voxels (as the 2D model's)
    surface_nodes: dict | None = None        # drainable face name -> bool (n_nodes,)
    drained_faces: tuple = geo.DEFAULT_DRAINED
    probes: dict | None = None               # name -> flat voxel index
    probe_points: dict | None = None         # name -> (r, z) mm (on the x-z section)
    level: int = 0

    def interfragmentary_strain(self, u_z: np.ndarray) -> float:
        """Mean axial displacement of the fragment end over gap/2 (``u_z`` nodal, mm,
        flat): signed as the 2D model's, negative in compression."""
        return float(np.asarray(u_z).ravel()[self.ifs_nodes].mean() / (0.5 * self.dims.gap))

    def mask(self, *codes: int) -> np.ndarray:
        """Voxel mask of the union of the given region codes."""
        return np.isin(self.region, codes)

    def figure_model(self):
        """The 2D model the regions figure draws: none for the voxel model (its tissue
        maps show the x-z section)."""
        return None


def _neighbour(mask: np.ndarray, axis: int, step: int, outside: bool) -> np.ndarray:
    """``mask`` of each voxel's neighbour along ``axis`` (``step`` -1 or +1); beyond the
    grid: ``outside``."""
    out = np.full_like(mask, outside)
    src = [slice(None)] * mask.ndim
    dst = [slice(None)] * mask.ndim
    if step > 0:
        src[axis], dst[axis] = slice(1, None), slice(0, -1)
    else:
        src[axis], dst[axis] = slice(0, -1), slice(1, None)
    out[tuple(dst)] = mask[tuple(src)]
    return out


def build_callus_model_3d(dims: geo.CallusDimensions | None = None, h: float = 1.0, *,
                          far_field_factor: float = 2.0,
                          drained: Sequence[str] = geo.DEFAULT_DRAINED,
                          probes: Mapping[str, tuple[float, float]] | None = None
                          ) -> CallusModel3D:
    """Voxelise the quarter callus with spacing ``h`` (mm) near the callus and
    ``far_field_factor * h`` in z beyond it (as the 2D model's z axis); ``drained``:
    names of :data:`~tcallus.healing.geometry.DRAINABLE_FACES`; ``probes``: name -> (r, z)
    mm (default: the paper's three points)."""
    dims = geo.CallusDimensions() if dims is None else dims
    dims.validate()
    if not h > 0:
        raise InputError(f"model.voxel_size = {h!r} mm: must be > 0")
    for name in drained:
        if name not in geo.DRAINABLE_FACES:
            raise InputError(f"geometry.drained_faces: unknown face {name!r}; allowed: "
                             f"{', '.join(geo.DRAINABLE_FACES)}")
    xy = graded_axis([0.0, dims.cortex_inner_radius, dims.cortex_outer_radius,
                      dims.callus_outer_radius], h)
    z = geo._z_axis(dims, h, h * far_field_factor)
    full = StructuredGrid((xy, xy, z))
    X, Y, Z = full.element_centres()
    region = geo.classify(dims, np.hypot(X, Y), Z)
    for code in (geo.CORTEX, geo.MARROW, geo.GAP, geo.INTERNAL_CALLUS, geo.EXTERNAL_CALLUS):
        if not (region == code).any():
            raise InputError(f"grid too coarse: no {geo.REGION_NAMES[code]} voxel at "
                             f"model.voxel_size = {h:g} mm")
    grid = StructuredGrid((xy, xy, z), region != geo.VOID)
    cortex = region == geo.CORTEX
    void = region == geo.VOID
    ext = region == geo.EXTERNAL_CALLUS
    marrow = region == geo.MARROW

    def faces_nodes(elements: np.ndarray, axis: int, side: int) -> np.ndarray:
        out = np.zeros(grid.n_nodes, dtype=bool)
        out[grid.element_faces(elements, axis, side)[0].ravel()] = True
        return out

    top = np.zeros_like(cortex)
    top[:, :, -1] = True
    surface = {"periosteal_surface": np.zeros(grid.n_nodes, dtype=bool),
               "callus_surface": np.zeros(grid.n_nodes, dtype=bool),
               "marrow_end": faces_nodes(top & marrow, 2, 1),
               "cortex_end": faces_nodes(top & cortex, 2, 1)}
    for axis in (0, 1, 2):  # faces on the void or on the grid's outer faces
        exposed = _neighbour(void, axis, +1, outside=True)
        if axis < 2:
            surface["periosteal_surface"] |= faces_nodes(cortex & exposed, axis, 1)
        surface["callus_surface"] |= faces_nodes(ext & exposed, axis, 1)
    drained_nodes = np.zeros(grid.n_nodes, dtype=bool)
    for name in drained:
        drained_nodes |= surface[name]
    load_faces, load_areas = grid.element_faces(top & cortex, 2, 1)
    kg = int(np.searchsorted(z, dims.gap / 2 - 1e-9))  # the first cortex layer
    first = np.zeros_like(cortex)
    first[:, :, kg] = cortex[:, :, kg]
    ifs_nodes = np.unique(grid.element_faces(first, 2, 0)[0])

    # cell origins (voxel masks), as the 2D model's (module docstring)
    soft = ext & (_neighbour(void, 0, +1, True) | _neighbour(void, 1, +1, True)
                  | _neighbour(void, 2, +1, True))
    peri = ext & (_neighbour(cortex, 0, -1, False) | _neighbour(cortex, 1, -1, False))
    mar = marrow & _neighbour(region == geo.INTERNAL_CALLUS, 2, -1, False)
    origin = {"soft_tissue": soft, "periosteum": peri, "marrow": mar}
    for k, m in origin.items():
        if not m.any():
            raise InputError(f"grid too coarse: empty {k} cell origin at model.voxel_size = "
                             f"{h:g} mm")
    origin["all"] = soft | peri | mar
    for k, codes in geo.HELD_ORIGIN_REGIONS.items():
        origin[k] = np.isin(region, codes)

    model = CallusModel3D(dims=dims, h=float(h), grid=grid, region=region,
                          drained_nodes=drained_nodes, load_faces=load_faces,
                          load_areas=load_areas, ifs_nodes=ifs_nodes,
                          cell_domain=np.isin(region, geo.CELL_REGIONS), origin_masks=origin,
                          surface_nodes=surface, drained_faces=tuple(drained), probes={},
                          probe_points={})
    pts = geo.default_probe_points(dims) if probes is None else dict(probes)
    for name, (pr, pz) in pts.items():  # on the x-z section, y = 0+
        i = int(np.clip(np.searchsorted(xy, pr, side="right") - 1, 0, xy.size - 2))
        k = int(np.clip(np.searchsorted(z, pz, side="right") - 1, 0, z.size - 2))
        if not (0 <= pr <= xy[-1] and 0 <= pz <= z[-1]) or region[i, 0, k] == geo.VOID:
            raise InputError(f"probes.{name} = ({pr:g}, {pz:g}) mm: outside the 3D model's "
                             "callus and bone")
        model.probes[name] = int(np.ravel_multi_index((i, 0, k), region.shape))
        model.probe_points[name] = (float(pr), float(pz))
    return model
