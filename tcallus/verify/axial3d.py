"""Day 0 of the paper's callus in 3D against the axisymmetric model (small strain).

The voxelised quarter model (:func:`tcallus.healing.geometry3d.build_callus_model_3d`)
with the day-0 materials of the 2D model (granulation tissue in the callus, Table 1's
cortex and marrow, taken per region from the 2D simulation's own materials), the 500 N
ramp in the 2D model's steps, through the hexahedral element
(:class:`~tcallus.poro.structured_model.StructuredPoroModel`); the 2D model is
:class:`~tcallus.healing.simulation.HealingSimulation` with ``mechanics.kinematics =
"small"`` at the same spacing. Reports both IFS and their ratio (used by
``bench/axial_3d.py`` and the tests).
"""
from __future__ import annotations

import numpy as np


def day0_ifs(h: float, config=None, solver=None, return_state: bool = False) -> dict:
    """{h, ifs_2d, ifs_3d, ratio, gap_gamma_2d / _3d, gap_velocity_2d / _3d (the gap's
    volume-weighted means of the octahedral shear strain and of the fluid velocity, um/s),
    elements_3d, unknowns_3d, solve_s, iterations} at spacing ``h`` (mm); ``solver``: the 3D model's linear solver (default: the direct
    solver), e.g. ``make_solver("mf-mg")``; ``return_state``: also ``x``, the state at
    peak load."""
    import time

    from ..config import Config
    from ..healing import geometry as geo
    from ..healing.geometry3d import build_callus_model_3d
    from ..healing.simulation import HealingSimulation
    from ..poro.ramp import ramp_history
    from ..poro.structured_model import StructuredBC, StructuredPoroModel

    cfg = (config or Config.default()).replace(
        **{"model.element_size": float(h), "model.level": 0, "mechanics.kinematics": "small"})
    sim = HealingSimulation(cfg)
    state = sim.initial_state()
    mats = sim._materials(state)
    r2 = sim.advance(state)
    by_region = {}
    reg2 = sim.region.ravel()
    for code in np.unique(reg2[reg2 != geo.VOID]):
        sel = reg2 == code
        vals = {k: np.ravel(getattr(mats, k))[sel] for k in ("E", "nu", "perm", "porosity")}
        for k, v in vals.items():
            if not np.allclose(v, v[0], rtol=1e-12):
                raise ValueError(f"day-0 {k} is not uniform in the {geo.REGION_NAMES[int(code)]}")
        by_region[int(code)] = {k: float(v[0]) for k, v in vals.items()}
    m3 = build_callus_model_3d(geo.CallusDimensions(**cfg.geometry.dims_dict()), h,
                               far_field_factor=cfg.model.far_field_factor)
    reg3 = m3.region.ravel()
    E, nu, perm, poro = (np.array([by_region.get(int(c), {}).get(k, 1.0) for c in reg3])
                         for k in ("E", "nu", "perm", "porosity"))
    lo = cfg.loading
    force = float(lo.peak_force) / 4.0  # the quarter
    traction = -force / float(m3.load_areas.sum())
    bc = StructuredBC(fixed={(0, 0): (0,), (1, 0): (1,), (2, 0): (2,)},
                      drained_nodes=m3.drained_nodes,
                      face_tractions=[(m3.load_faces, m3.load_areas, 2, traction)])
    model = StructuredPoroModel(m3.grid, bc, E=E, nu=nu, perm=perm,
                                stab_factor=cfg.solver.stabilisation, solver=solver)
    times, forces = ramp_history(float(lo.peak_force), float(lo.ramp_time), int(lo.ramp_steps))
    t0 = time.perf_counter()
    x = model.run(times, forces / float(lo.peak_force))[-1]
    solve_s = time.perf_counter() - t0
    u, _ = model.nodal(x)
    ifs3 = -m3.interfragmentary_strain(u[:, 2])  # compression positive
    # the gap's volume-weighted means of the two stimuli, 3D against the 2D history row's
    st3 = model.stimuli(x, porosity=poro)
    vol = np.prod(np.meshgrid(*m3.grid.spacing(), indexing="ij"), axis=0).ravel()
    gap = reg3 == geo.GAP
    means3 = {k: float(np.sum(st3[k][gap] * vol[gap]) / vol[gap].sum())
              for k in ("octahedral_shear_strain", "fluid_velocity_um_s")}
    model.solver.close()
    gap_2d = {"octahedral_shear_strain": float(r2.row["gap_gamma_mean"]),
              "fluid_velocity_um_s": float(r2.row["gap_velocity_mean_um_s"])}
    return {"h": float(h), "ifs_2d": float(r2.ifs), "ifs_3d": ifs3, "ratio": ifs3 / float(r2.ifs),
            "gap_gamma_2d": gap_2d["octahedral_shear_strain"],
            "gap_gamma_3d": means3["octahedral_shear_strain"],
            "gap_velocity_2d": gap_2d["fluid_velocity_um_s"],
            "gap_velocity_3d": means3["fluid_velocity_um_s"],
            "elements_3d": int(m3.grid.active.sum()), "unknowns_3d": model.n_u + model.n_p,
            "solve_s": solve_s, "iterations": int(model.solver.stats["iterations"]),
            **({"x": x} if return_state else {})}
