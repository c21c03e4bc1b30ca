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
union, and the held regions; the probes of the paper's Figs 7-8 in the voxel of the y-z
section (x = 0+) at the 2D probe's (r, z) with y = r; the drainable faces of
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
    probe_points: dict | None = None         # name -> (r, z) mm (on the y-z section x = 0+)
    level: int = 0
    ifs_weights: np.ndarray | None = None    # of ifs_nodes: the end's area shares (sum 1)
    section: str = "quarter"                 # the cross-section (SECTIONS)
    share: float = 0.25                      # of the full bone's load the model carries
    antisymmetric: bool = False              # about z = 0 (torsion, shear): the movements

    def interfragmentary_strain(self, u_z: np.ndarray) -> float:
        """Mean axial displacement of the fragment end over gap/2 (``u_z`` nodal, mm,
        flat; the mean over the end's area, so every section gives the same): signed as
        the 2D model's, negative in compression."""
        return float(self.ifs_weights @ np.asarray(u_z).ravel()[self.ifs_nodes]
                     / (0.5 * self.dims.gap))

    def healing_strain(self, nodal: Mapping[str, np.ndarray]) -> float:
        """The IFS the healing test reads: the axial IFS (compression positive); about an
        antisymmetric fracture plane (torsion, shear) the interfragmentary shear strain,
        the largest relative tangential movement at the cortex's mid radius (the relative
        rotation (rad) x the mid radius + the relative shear displacement) / the gap."""
        if self.antisymmetric:
            r_mid = 0.5 * (self.dims.cortex_inner_radius + self.dims.cortex_outer_radius)
            mv = self.movements(nodal)
            angle = np.radians(abs(mv.get("torsion_angle_deg", 0.0)))
            return float((angle * r_mid + abs(mv.get("ifm_shear_mm", 0.0))) / self.dims.gap)
        return -self.interfragmentary_strain(nodal["u_z"])

    def movements(self, nodal: Mapping[str, np.ndarray]) -> dict[str, float]:
        """The interfragmentary movements beyond IFS (history columns) from the nodal
        displacements ``nodal`` (u_x, u_y, u_z, mm), fitted on the fragment end as a rigid
        motion (weighted by the end's area shares) and doubled (the other fragment is the mirror image): the half section's
        relative rotation about x, ``bending_angle_deg``, and the axial movements at the
        end's largest and smallest y, ``ifm_plus_y_mm`` / ``ifm_minus_y_mm`` (positive:
        opening); about an antisymmetric plane (torsion, shear) the relative displacement
        along y, ``ifm_shear_mm``, and in the full section the relative rotation about z,
        ``torsion_angle_deg`` (the history's ``ifs`` is then the shear strain,
        :meth:`healing_strain`; the relative axial movement is zero by antisymmetry)."""
        xyz = self.grid.node_coordinates()[self.ifs_nodes]
        u = np.stack([np.asarray(nodal[k]).ravel()[self.ifs_nodes] for k in ("u_x", "u_y", "u_z")],
                     axis=1)
        x, y = xyz[:, 0], xyz[:, 1]
        w = self.ifs_weights
        out = {}
        if self.antisymmetric:  # the fragments move opposite ways: twice the end's motion
            out["ifm_shear_mm"] = float(2.0 * (w @ u[:, 1]))
        if self.section == "half" and not self.antisymmetric:
            A = np.stack([np.ones_like(y), y], axis=1) * np.sqrt(w)[:, None]
            (_, slope), *_ = np.linalg.lstsq(A, u[:, 2] * np.sqrt(w), rcond=None)
            out["bending_angle_deg"] = float(np.degrees(2.0 * slope))
            out["ifm_plus_y_mm"] = float(2.0 * u[np.isclose(y, y.max()), 2].mean())
            out["ifm_minus_y_mm"] = float(2.0 * u[np.isclose(y, y.min()), 2].mean())
        if self.section == "full":
            theta = np.sum(w * (x * u[:, 1] - y * u[:, 0])) / np.sum(w * (x ** 2 + y ** 2))
            out["torsion_angle_deg"] = float(np.degrees(2.0 * theta))
        return out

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


#: the symmetry reductions of the cross-section: name -> (x mirrored, y mirrored, the
#: share of the full bone's load the model carries)
SECTIONS = {"quarter": (False, False, 0.25), "half": (False, True, 0.5),
            "full": (True, True, 1.0)}


def _mirrored(axis: np.ndarray) -> np.ndarray:
    return np.concatenate([-axis[:0:-1], axis])


def build_callus_model_3d(dims: geo.CallusDimensions | None = None, h: float = 1.0, *,
                          far_field_factor: float = 2.0,
                          drained: Sequence[str] = geo.DEFAULT_DRAINED,
                          probes: Mapping[str, tuple[float, float]] | None = None,
                          section: str = "quarter", nail_radius: float = 0.0,
                          marrow_source: bool = True, lock_length: float = 0.0,
                          antisymmetric: bool = False) -> CallusModel3D:
    """Voxelise the callus with spacing ``h`` (mm) near the callus and ``far_field_factor
    * h`` in z beyond it (as the 2D model's z axis), z >= 0; ``section``: the cross-section
    of :data:`SECTIONS` (quarter x, y >= 0; half x >= 0; full); ``drained``:
    names of :data:`~tcallus.healing.geometry.DRAINABLE_FACES`; ``probes``: name -> (r, z)
    mm (default: the paper's three points), on the y-z section x = 0+ at y = r;
    ``nail_radius``: an intramedullary nail (mm, 0 = none; a voxel staircase,
    :mod:`tcallus.healing.nail`), ``marrow_source`` False empties the marrow origin."""
    dims = geo.CallusDimensions() if dims is None else dims
    dims.validate()
    if not h > 0:
        raise InputError(f"model.voxel_size = {h!r} mm: must be > 0")
    if section not in SECTIONS:
        raise InputError(f"section = {section!r}; allowed: {', '.join(SECTIONS)}")
    for name in drained:
        if name not in geo.DRAINABLE_FACES:
            raise InputError(f"geometry.drained_faces: unknown face {name!r}; allowed: "
                             f"{', '.join(geo.DRAINABLE_FACES)}")
    mirror_x, mirror_y, share = SECTIONS[section]
    xy = graded_axis([0.0, dims.cortex_inner_radius, dims.cortex_outer_radius,
                      dims.callus_outer_radius], h)
    x = _mirrored(xy) if mirror_x else xy
    y = _mirrored(xy) if mirror_y else xy
    z = geo._z_axis(dims, h, h * far_field_factor)
    full = StructuredGrid((x, y, z))
    X, Y, Z = full.element_centres()
    if not 0.0 <= nail_radius < dims.cortex_inner_radius:
        raise InputError(f"nail.radius = {nail_radius:g} mm: must be in [0, "
                         f"geometry.cortex_inner_radius) = [0, {dims.cortex_inner_radius:g}) mm")
    lock_from = (dims.model_half_length - float(lock_length)
                 if nail_radius > 0 and lock_length > 0 else None)
    if lock_from is not None and not lock_from > dims.internal_callus_half_length:
        raise InputError(f"nail.lock_length = {lock_length:g} mm: the locking ring must lie "
                         "beyond the internal callus, < "
                         f"{dims.model_half_length - dims.internal_callus_half_length:g} mm")
    region = geo.classify(dims, np.hypot(X, Y), Z, nail_radius=float(nail_radius),
                          lock_from=lock_from)
    for code in (geo.CORTEX, geo.MARROW, geo.GAP, geo.INTERNAL_CALLUS, geo.EXTERNAL_CALLUS):
        if not (region == code).any():
            raise InputError(f"grid too coarse: no {geo.REGION_NAMES[code]} voxel at "
                             f"model.voxel_size = {h:g} mm")
    grid = StructuredGrid((x, y, z), region != geo.VOID)
    cortex = region == geo.CORTEX
    void = region == geo.VOID
    ext = region == geo.EXTERNAL_CALLUS
    marrow = region == geo.MARROW
    # beyond the grid: the void on its outer faces and on a mirrored axis's low face, a
    # symmetry plane (not void) on x = 0, y = 0 of the reduced sections and on z = 0
    low_outside = (mirror_x, mirror_y, False)

    def faces_nodes(elements: np.ndarray, axis: int, side: int) -> np.ndarray:
        out = np.zeros(grid.n_nodes, dtype=bool)
        out[grid.element_faces(elements, axis, side)[0].ravel()] = True
        return out

    def exposed(mask: np.ndarray, axis: int, side: int) -> np.ndarray:
        """Voxels of ``mask`` whose ``side`` face (0 low, 1 high) along ``axis`` is on
        the void."""
        return mask & _neighbour(void, axis, 1 if side else -1,
                                 outside=True if side else low_outside[axis])

    top = np.zeros_like(cortex)
    top[:, :, -1] = True
    surface = {"periosteal_surface": np.zeros(grid.n_nodes, dtype=bool),
               "callus_surface": np.zeros(grid.n_nodes, dtype=bool),
               "marrow_end": faces_nodes(top & marrow, 2, 1),
               "cortex_end": faces_nodes(top & cortex, 2, 1)}
    soft = np.zeros_like(ext)
    for axis in (0, 1, 2):
        for side in (0, 1):
            if axis < 2:
                surface["periosteal_surface"] |= faces_nodes(exposed(cortex, axis, side),
                                                             axis, side)
            surface["callus_surface"] |= faces_nodes(exposed(ext, axis, side), axis, side)
            soft |= exposed(ext, axis, side)
    drained_nodes = np.zeros(grid.n_nodes, dtype=bool)
    for name in drained:
        drained_nodes |= surface[name]
    load_faces, load_areas = grid.element_faces(top & cortex, 2, 1)
    kg = int(np.searchsorted(z, dims.gap / 2 - 1e-9))  # the first cortex layer
    first = np.zeros_like(cortex)
    first[:, :, kg] = cortex[:, :, kg]
    end_faces, end_areas = grid.element_faces(first, 2, 0)
    w = np.zeros(grid.n_nodes)
    np.add.at(w, end_faces.ravel(), np.repeat(end_areas / 4.0, 4))
    ifs_nodes = np.flatnonzero(w)
    ifs_weights = w[ifs_nodes] / w.sum()  # the Q1 face quadrature of the mean over the end

    # cell origins (voxel masks), as the 2D model's (module docstring); the periosteum's
    # cortex neighbour is on the side towards the bone axis
    peri = ext & (((X > 0) & _neighbour(cortex, 0, -1, False))
                  | ((X < 0) & _neighbour(cortex, 0, +1, False))
                  | ((Y > 0) & _neighbour(cortex, 1, -1, False))
                  | ((Y < 0) & _neighbour(cortex, 1, +1, False)))
    mar = marrow & _neighbour(region == geo.INTERNAL_CALLUS, 2, -1, False)
    origin = {"soft_tissue": soft, "periosteum": peri, "marrow": mar}
    for k, m in origin.items():
        if not m.any():
            raise InputError(f"grid too coarse: empty {k} cell origin at model.voxel_size = "
                             f"{h:g} mm")
    if not marrow_source:
        origin["marrow"] = np.zeros_like(mar)  # removed by the nail
    origin["all"] = soft | peri | origin["marrow"]
    for k, codes in geo.HELD_ORIGIN_REGIONS.items():
        origin[k] = np.isin(region, codes)

    model = CallusModel3D(dims=dims, h=float(h), grid=grid, region=region,
                          drained_nodes=drained_nodes, load_faces=load_faces,
                          load_areas=load_areas, ifs_nodes=ifs_nodes, ifs_weights=ifs_weights,
                          cell_domain=np.isin(region, geo.CELL_REGIONS), origin_masks=origin,
                          surface_nodes=surface, drained_faces=tuple(drained), probes={},
                          probe_points={}, section=section, share=share,
                          antisymmetric=bool(antisymmetric or section == "full"))
    i0 = section_index(x)
    pts = geo.default_probe_points(dims, nail_radius) if probes is None else dict(probes)
    for name, (pr, pz) in pts.items():  # on the y-z section x = 0+, at y = r
        j = int(np.clip(np.searchsorted(y, pr, side="right") - 1, 0, y.size - 2))
        k = int(np.clip(np.searchsorted(z, pz, side="right") - 1, 0, z.size - 2))
        if not (0 <= pr <= y[-1] and 0 <= pz <= z[-1]) or region[i0, j, k] == geo.VOID:
            raise InputError(f"probes.{name} = ({pr:g}, {pz:g}) mm: outside the 3D model's "
                             "callus and bone")
        model.probes[name] = int(np.ravel_multi_index((i0, j, k), region.shape))
        model.probe_points[name] = (float(pr), float(pz))
    return model


def section_index(x_nodes: np.ndarray) -> int:
    """The voxel layer of the y-z section x = 0+ (the figures' and probes' plane)."""
    return int(np.searchsorted(np.asarray(x_nodes), 0.0, side="right") - 1)
