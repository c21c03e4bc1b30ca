"""Benchmark: the 3D hexahedral u-p model (tcallus.poro.structured_model) at three sizes.

A confined box (n x n x 2n elements of 1 mm, rollers on the sides, fixed base, drained
loaded top, a callus-like material: granulation E = 1 MPa, k = 1e-14 m^4/(N s)), one
backward-Euler step of dt = 0.05 s (a ramp step of the paper's load): per size the
unknowns, the element kernel, the CSR assembly, the solver's setup (factorisation) and
one solve, the factor's memory where the solver reports it, and the peak RSS growth.
The baseline is the smallest size measured in the same process (ratios per unknown).
Solvers (``--solvers``): ``multifrontal`` (the direct solver's default: signed
Cholesky on the grid's 3D nested-dissection tree, worker processes from 20k unknowns)
and ``superlu-colamd`` (SuperLU with COLAMD and partial pivoting), the ratio of the
factorisation to the first one's at each size: this bench says how far a global
factorisation carries the 3D model on this machine before the matrix-free multigrid of
issue 23 is needed.

``OPENBLAS_NUM_THREADS=1`` as bench/solver.py. It asserts nothing.

Usage::

    python bench/hex_box.py --sizes 4 8 12 16
"""
import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"  # before numpy / scipy are imported

import argparse  # noqa: E402
import resource  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

_ROOT = Path(__file__).resolve().parent.parent
if str(_ROOT) not in sys.path:
    sys.path.insert(0, str(_ROOT))

import numpy as np  # noqa: E402


SOLVERS = {"multifrontal": {}, "superlu-colamd": {"ordering": "colamd"}}


def run_size(n: int, solver: str = "multifrontal") -> dict:
    from tcallus.grids import StructuredGrid
    from tcallus.linsolve.direct.solver import DirectSolver
    from tcallus.poro.structured_model import StructuredBC, StructuredPoroModel

    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    g = StructuredGrid((np.linspace(0, n, n + 1), np.linspace(0, n, n + 1),
                        np.linspace(0, 2 * n, 2 * n + 1)))
    bc = StructuredBC(fixed={(0, 0): (0,), (0, 1): (0,), (1, 0): (1,), (1, 1): (1,),
                             (2, 0): (2,)}, drained=[(2, 1)], traction=[((2, 1), 2, -0.1)])
    t0 = time.perf_counter()
    m = StructuredPoroModel(g, bc, E=1.0, nu=0.3, perm=1e-14 * 1e12,
                            solver=DirectSolver(**SOLVERS[solver]))
    build_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    m.element_matrices()
    kernel_s = time.perf_counter() - t0
    system = m.step_system(0.05)
    t0 = time.perf_counter()
    m.solver.prepare(system)
    setup_s = time.perf_counter() - t0
    rhs = np.concatenate([m.unit_load, np.zeros(m.n_p)])
    t0 = time.perf_counter()
    x = m.solver.solve(rhs)
    solve_s = time.perf_counter() - t0
    res = np.linalg.norm(system.matrix() @ x - rhs) / np.linalg.norm(rhs)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024 - rss0
    m.solver.close()
    return {"n": n, "solver": solver, "elements": g.n_elements, "unknowns": m.n_u + m.n_p,
            "build_s": build_s, "kernel_s": kernel_s, "setup_s": setup_s, "solve_s": solve_s,
            "factor_mb": getattr(m.solver, "factor_bytes", 0) / 2 ** 20, "rss_mb": rss,
            "residual": res}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[4, 8, 12])
    ap.add_argument("--solvers", nargs="+", default=list(SOLVERS), choices=list(SOLVERS))
    args = ap.parse_args(argv)
    from tcallus import runtime

    runtime.init("cpu")
    run_size(2)  # compile / load the kernels
    rows = [run_size(n, s) for n in args.sizes for s in args.solvers]
    base = {r["n"]: r for r in rows if r["solver"] == args.solvers[0]}
    print(f"{'n':>3} {'solver':>15} {'elements':>8} {'unknowns':>8} {'build s':>8} "
          f"{'kernel s':>8} {'factor s':>9} {'solve s':>8} {'factor MB':>9} {'RSS MB':>7} "
          f"{'factor x ' + args.solvers[0]:>22} {'residual':>9}")
    for r in rows:
        rel = r["setup_s"] / base[r["n"]]["setup_s"]
        print(f"{r['n']:>3} {r['solver']:>15} {r['elements']:>8} {r['unknowns']:>8} "
              f"{r['build_s']:8.3f} {r['kernel_s']:8.3f} {r['setup_s']:9.3f} {r['solve_s']:8.3f} "
              f"{r['factor_mb']:9.1f} {r['rss_mb']:7.0f} {rel:22.2f} {r['residual']:9.1e}")
    return rows


if __name__ == "__main__":
    main()
