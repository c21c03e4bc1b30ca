"""The 3D model's symmetry reductions against the full length (small strain, day 0).

The healing loop's 3D model (:mod:`tcallus.healing.voxel_mechanics`) stands on z >= 0
with a boundary condition on the fracture plane: symmetric (u_z = 0) for the axial force
and bending, antisymmetric (u_x = u_y = p = 0, u_z point supports) for torsion and shear.
The reference here is built independently of those conditions: the same voxel section
on the full length -L <= z <= L (both fragments, the callus mirrored), the far cortex
end z = -L clamped (on rollers for the axial force; the loaded end guided for shear, as
in the reduced model), loaded on the near end z = L by the same tractions, drained on the mirror
images of the same faces. Both run the same day-0 materials (taken per region from the
loop's own day 0) through the same 500 N-style ramp. The relative movement of the two
fragment ends is compared: axial IFS, the relative bending rotation about x, the
relative rotation about z. They differ by the far-end effect (clamped against loaded by
tractions: St Venant, decaying with the distance to the gap) and round-off.
"""
from __future__ import annotations

import numpy as np

#: load case -> the configuration keys of the loop's model
CASES = {
    "axial": {"loading.peak_force": 500.0},
    "bending": {"loading.peak_force": 0.0, "loading.bending_moment": 2.0},
    "torsion": {"loading.peak_force": 0.0, "loading.torque": 5.0},
    "shear": {"loading.peak_force": 0.0, "loading.shear_force": 200.0},
}


def _end_motion(xyz: np.ndarray, u: np.ndarray, w: np.ndarray) -> dict[str, float]:
    """Mean axial displacement, rotation about x (u_z = a + b y) and about z (least
    squares) of a fragment end's nodes with the area shares ``w``."""
    x, y = xyz[:, 0], xyz[:, 1]
    sw = np.sqrt(w)
    A = np.stack([np.ones_like(y), y], axis=1) * sw[:, None]
    (_, bx), *_ = np.linalg.lstsq(A, u[:, 2] * sw, rcond=None)
    tz = np.sum(w * (x * u[:, 1] - y * u[:, 0])) / np.sum(w * (x ** 2 + y ** 2))
    return {"uz": float(w @ u[:, 2]), "uy": float(w @ u[:, 1]), "rot_x": float(bx),
            "rot_z": float(tz)}


def reduced_vs_full_length(h: float, case: str) -> dict:
    """{case, h, reduced: {ifs, bending_rad, torsion_rad}, full_length: {...}, unknowns}
    of the load ``case`` (:data:`CASES`) at voxel size ``h`` (mm)."""
    from ..config import Config
    from ..healing import geometry as geo
    from ..healing.simulation import HealingSimulation
    from ..healing.voxel_mechanics import boundary_conditions
    from ..poro.structured_model import StructuredBC, StructuredPoroModel
    from ..grids.structured import StructuredGrid

    if case not in CASES:
        raise ValueError(f"case={case!r}; allowed: {', '.join(CASES)}")
    cfg = Config.default().replace(**{"model.dimension": 3, "mechanics.kinematics": "small",
                                      "model.voxel_size": float(h), **CASES[case]})
    sim = HealingSimulation(cfg)
    r = sim.advance(sim.initial_state())
    m3 = sim.geometry
    gap = m3.dims.gap
    red = _end_motion(m3.grid.node_coordinates()[m3.ifs_nodes],
                      np.stack([np.ravel(r.fields[k])[m3.ifs_nodes]
                                for k in ("u_x", "u_y", "u_z")], axis=1), m3.ifs_weights)
    reduced = {"ifs": -red["uz"] / (0.5 * gap), "bending_rad": 2 * red["rot_x"],
               "torsion_rad": 2 * red["rot_z"], "shear_mm": 2 * red["uy"]}

    # the full length: z mirrored, the far end clamped ------------------------------------
    x, y, z = m3.grid.axes
    nz = z.size - 1
    zf = np.concatenate([-z[:0:-1], z])
    full = StructuredGrid((x, y, zf))
    X, Y, Z = full.element_centres()
    region = geo.classify(m3.dims, np.hypot(X, Y), np.abs(Z))
    grid = StructuredGrid((x, y, zf), region != geo.VOID)
    # the loop's materials per voxel, mirrored
    mech = sim.poro.model
    mats = {}
    for k in ("E", "nu", "perm"):
        a = getattr(mech, k).reshape(m3.grid.shape)
        mats[k] = np.concatenate([a[:, :, ::-1], a], axis=2).ravel()
    nshape = m3.grid.node_shape

    def mirror_nodes(mask: np.ndarray) -> np.ndarray:
        """A node mask of the reduced model on both halves of the full length."""
        m = np.asarray(mask).reshape(nshape)
        out = np.zeros((nshape[0], nshape[1], 2 * nz + 1), dtype=bool)
        out[:, :, nz:] = m
        out[:, :, :nz + 1] |= m[:, :, ::-1]
        return out.ravel()

    def shift(nodes: np.ndarray, top: bool) -> np.ndarray:
        i, j, k = np.unravel_index(nodes, nshape)
        return np.ravel_multi_index((i, j, nz + k if top else nz - k), grid.node_shape)

    bc_red = boundary_conditions(m3, force=sim.poro.loads["force_n"],
                                 bending_moment=sim.poro.loads["bending_moment_nm"],
                                 torque=sim.poro.loads["torque_nm"],
                                 shear_force=sim.poro.loads["shear_force_n"])
    # the far end: the cortex end (the mirror of the loaded faces; the marrow end is free
    # as on the loaded side) clamped for the moments, on rollers (u_z = 0) for the axial
    # force, whose loaded end is free to expand
    far = np.unique(shift(m3.load_faces.ravel(), False))
    comps = (2,) if case == "axial" else (0, 1, 2)
    fixed = {face: c for face, c in bc_red.fixed.items() if face[0] < 2}  # x = 0, y = 0
    tractions = [(shift(f.ravel(), True).reshape(f.shape), a, c, v)
                 for f, a, c, v in bc_red.face_tractions]
    # the loaded end guided as the reduced model's (shear: its u_z one unknown)
    tied = [np.stack([shift(t[:, 0], True), t[:, 1]], axis=1) for t in bc_red.tied]
    bc = StructuredBC(fixed=fixed, drained_nodes=mirror_nodes(m3.drained_nodes),
                      face_tractions=tractions, tied=tied,
                      fixed_nodes=[(int(n), c) for n in far for c in comps])
    model = StructuredPoroModel(grid, bc, stab_factor=cfg.solver.stabilisation, **mats)
    model.run(sim.times, sim.ramp_factors)
    u, _ = model.nodal(model.last_state)
    xyz = grid.node_coordinates()
    top, bottom = shift(m3.ifs_nodes, True), shift(m3.ifs_nodes, False)
    w = m3.ifs_weights
    a, b = _end_motion(xyz[top], u[top], w), _end_motion(xyz[bottom], u[bottom], w)
    full_length = {"ifs": -(a["uz"] - b["uz"]) / gap, "bending_rad": a["rot_x"] - b["rot_x"],
                   "torsion_rad": a["rot_z"] - b["rot_z"], "shear_mm": a["uy"] - b["uy"]}
    sim.poro.solver.close()
    model.solver.close()
    return {"case": case, "h": float(h), "reduced": reduced, "full_length": full_length,
            "unknowns": {"reduced": sim.poro.n_unknowns, "full_length": model.n_u + model.n_p}}


#: the quantity each case compares
_QUANTITY = {"axial": ("ifs", "axial IFS"), "bending": ("bending_rad", "relative rotation "
             "about x (rad)"), "torsion": ("torsion_rad", "relative rotation about z (rad)"),
             "shear": ("shear_mm", "relative shear displacement along y (mm)")}


def case_reductions_3d(p: dict) -> list[dict]:
    """tcallus verify: the quarter (axial), half (bending) and antisymmetric full section
    (torsion) against the full-length model at ``p["h"]`` mm."""
    rows = []
    for case in p["cases"]:
        r = reduced_vs_full_length(p["h"], case)
        key, what = _QUANTITY[case]
        a, b = r["reduced"][key], r["full_length"][key]
        rows.append(dict(case="reductions_3d", quantity=f"{case}: {what} of the reduced model "
                         f"vs the full length, h = {p['h']:g} mm", rel_error=abs(a / b - 1),
                         tolerance=p["tolerance"], value=a, reference=b))
    return rows


#: name -> (case function returning Row dicts, parameter overrides of the defaults)
REDUCTION_CASES = {"reductions_3d": (case_reductions_3d, {"h": 2.0, "tolerance": 1e-4,
                                                          "cases": ("axial", "bending",
                                                                    "torsion", "shear")})}
