"""Study: day 0 of the paper's callus in 3D (voxelised quarter) against the axisymmetric
model, small strain, at several spacings (tcallus.verify.axial3d.day0_ifs).

Per spacing h (mm) and 3D solver (``--solvers``: ``direct``, the multifrontal method on
the grid's 3D nested dissection; ``mf-mg``, the matrix-free multigrid GMRES): the 2D IFS,
the 3D IFS, their ratio, the ratios 3D / 2D of the gap's volume-weighted means of the
octahedral shear strain and of the fluid velocity, the 3D voxels and unknowns, the seconds of the pair, the
seconds of the 3D ramp (10 steps), its ratio to the first solver's in the same process,
the solver's iterations and the relative difference of the peak-load state to the first
solver's. It asserts nothing.

Usage::

    python bench/axial_3d.py --h 2 1.5 1 0.75
    python bench/axial_3d.py --h 2 1.5 1 --solvers direct mf-mg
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


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--h", type=float, nargs="+", default=[2.0, 1.5, 1.0])
    ap.add_argument("--solvers", nargs="+", default=["direct"], choices=["direct", "mf-mg"],
                    help="the 3D model's linear solver; the first is the baseline of the "
                         "ratio and of the state difference")
    args = ap.parse_args(argv)
    import numpy as np

    from tcallus import runtime
    from tcallus.linsolve.registry import make_solver
    from tcallus.verify.axial3d import day0_ifs

    runtime.init("cpu")
    print(f"{'h mm':>5} {'solver':>7} {'IFS 2D':>8} {'IFS 3D':>8} {'3D/2D':>6} {'gam3/2':>6} "
          f"{'vel3/2':>6} {'voxels':>7} {'unknowns':>9} {'s':>6} {'ramp s':>7} {'/first':>7} "
          f"{'its':>6} {'diff':>8}")
    rows = []
    for h in args.h:
        base = None
        for name in args.solvers:
            t0 = time.perf_counter()
            solver = make_solver(name)
            r = day0_ifs(h, solver=solver, return_state=True)
            solver.close()
            r["seconds"] = time.perf_counter() - t0
            r["solver"] = name
            x = r.pop("x")
            if base is None:
                base, xb, tb = r, x, r["solve_s"]
            r["diff"] = float(np.linalg.norm(x - xb) / np.linalg.norm(xb))
            r["ratio_to_base"] = r["solve_s"] / tb
            rows.append(r)
            print(f"{h:5.2f} {name:>7} {r['ifs_2d']:8.4f} {r['ifs_3d']:8.4f} {r['ratio']:6.3f} "
                  f"{r['gap_gamma_3d'] / r['gap_gamma_2d']:6.3f} "
                  f"{r['gap_velocity_3d'] / r['gap_velocity_2d']:6.3f} {r['elements_3d']:7d} {r['unknowns_3d']:9d} {r['seconds']:6.1f} "
                  f"{r['solve_s']:7.1f} {r['ratio_to_base']:7.2f} {r['iterations']:6d} "
                  f"{r['diff']:8.1e}", flush=True)
    return rows


if __name__ == "__main__":
    main()
