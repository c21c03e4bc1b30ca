"""Study: gap size x initial interfragmentary strain after Claes et al. 1997 (sheep; gaps
1, 2, 6 mm x initial IFS ~7 % or ~31 %, 9 weeks), on the paper's tibia in 3D (quarter
model, small strain, the paper's rule, cells from all three origins; nothing tuned).

The initial IFS is set as the experiment set it, by the fixation: for 7 % an axial
fixator in parallel (``loading.fixator_axial_stiffness``) of the stiffness that gives
7 % at 500 N, k_f = k_c (IFS_0 / 0.07 - 1) with k_c = 500 N / (IFS_0 gap) from the
unfixed day 0 (exact for one elastic step; the ramp is poroelastic, so the day-0 IFS
reached is reported); for 31 % no fixator and the load that gives 31 % (IFS is linear
in the load on day 0). Per case, at day 63 (9 weeks): days to IFS < 0.01, the bridging
day, the callus bone volume (immature + mature, mm^3, the full bone) and a virtual
bending stiffness: the day-63 materials mirrored onto the half model, a pure moment of
1 N m about x applied over one long (drained) step, M / the relative rotation of the
fragment ends (N m/deg). It asserts nothing.

Usage::

    python bench/claes_3d.py --h 2
"""
import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"  # before numpy / scipy are imported

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

_ROOT = Path(__file__).resolve().parent.parent
if str(_ROOT) not in sys.path:
    sys.path.insert(0, str(_ROOT))

GAPS = (1.0, 2.0, 6.0)
TARGETS = (0.07, 0.31)


def _config(h: float, gap: float, **keys):
    from tcallus.config import Config

    return Config.default().replace(**{"model.dimension": 3, "mechanics.kinematics": "small",
                                       "model.voxel_size": h, "geometry.gap": gap, **keys})


def bending_stiffness(sim, state) -> float:
    """The virtual bending test (module docstring): N m per degree."""
    import numpy as np

    from tcallus.healing.geometry3d import build_callus_model_3d
    from tcallus.healing.voxel_mechanics import VoxelMechanics
    from tcallus.poro.assembly import ElementMaterials

    q = sim.geometry
    half = build_callus_model_3d(q.dims, q.h, far_field_factor=sim.config.model.far_field_factor,
                                 section="half")
    mats = sim._materials(state)

    def mirror(a):
        a = np.asarray(a, dtype=float).reshape(q.region.shape)
        return np.concatenate([a[:, ::-1, :], a], axis=1).ravel()

    m = ElementMaterials(E=mirror(mats.E), nu=mirror(mats.nu), perm=mirror(mats.perm),
                         porosity=mirror(mats.porosity))
    mech = VoxelMechanics(half, m, solver=None, stab_factor=sim.config.solver.stabilisation,
                          force=0.0, bending_moment=1.0)
    res = mech.run([1e4], [1.0])  # one long step: the drained (elastic) response
    angle = half.movements(mech.nodal_fields(res.x))["bending_angle_deg"]
    mech.solver.close()
    return 1.0 / abs(angle)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--h", type=float, default=2.0)
    ap.add_argument("--days", type=int, default=63)
    ap.add_argument("--gaps", type=float, nargs="+", default=list(GAPS))
    args = ap.parse_args(argv)
    import numpy as np

    from tcallus import runtime
    from tcallus.healing.simulation import HealingSimulation

    runtime.init("cpu")
    print(f"{'gap':>4} {'target':>6} {'k_f N/mm':>9} {'F N':>6} {'IFS0':>6} {'IFS<0.01':>8} "
          f"{'bridged':>7} {'bone mm3':>9} {'K N m/deg':>9} {'s':>5}")
    for gap in args.gaps:
        sim0 = HealingSimulation(_config(args.h, gap, **{"model.max_days": 1}))
        ifs0 = sim0.advance(sim0.initial_state()).ifs
        sim0.poro.solver.close()
        kc = 500.0 / (ifs0 * gap)
        for target in TARGETS:
            t0 = time.perf_counter()
            if ifs0 > target:
                kf, force = kc * (ifs0 / target - 1.0), 500.0
                keys = {"loading.fixator_axial_stiffness": kf}
            else:
                kf, force = 0.0, 500.0 * target / ifs0
                keys = {"loading.peak_force": force}
            sim = HealingSimulation(_config(args.h, gap, **{"model.max_days": args.days, **keys}))
            state = sim.run()
            below = next((d for d, v in enumerate(state.ifs_log) if v < 0.01), None)
            fr = sim.cells.cell_fraction(state.arrays)
            fractions = state.history.tissue_fractions(fr.ravel())
            bone = (fractions["immature_bone"] + fractions["mature_bone"]).reshape(sim.region.shape)
            vol = sim.grid.element_volumes()
            bone_mm3 = 4.0 * float(np.sum((bone * vol)[sim.regulated]))  # the full bone
            K = bending_stiffness(sim, state)
            print(f"{gap:4.1f} {target:6.2f} {kf:9.0f} {force:6.0f} {state.ifs_log[0]:6.3f} "
                  f"{'never' if below is None else below:>8} "
                  f"{'never' if state.bridged_day is None else state.bridged_day:>7} "
                  f"{bone_mm3:9.0f} {K:9.3f} {time.perf_counter() - t0:5.0f}", flush=True)
            sim.poro.solver.close()


if __name__ == "__main__":
    main()
