"""Benchmark: the large-strain residual and tangent assembly, before and after.

For each level (``--levels``, default 0 1 2) it builds the paper's callus model
(:func:`bench.common.setup`: heterogeneous day-0-like tissues, the paper's boundary
conditions), solves one small-strain backward-Euler step to the 500 N peak (dt = 0.05
s) for a deformed state x (gap strains ~ 20 %), starts a large-strain step from
x_n = 0.7 x and times, in the same process, interleaved, ``LargeStrain.residual(x)``
and ``LargeStrain.tangent(x)`` of the two assembly paths:

* ``reference``: the test oracle ``tests/oracles/large_strain_reference.py``
  (imported via ``sys.path`` from ``tests/oracles``: it is not part of the package):
  the element kernel before the speed-up (Gauss-point sums straight into the global
  element arrays) with its own helpers, ``np.bincount`` for the vectors and scipy's
  COO -> CSR for the matrices;
* ``gather`` (the default): the kernel with register accumulation and static index
  loops, then the deterministic gather kernels (:mod:`tcallus.poro.gather_kernels`)
  into the fixed CSR patterns and dof vectors.

Per level and path: the median and the minimum ms of ``--repeat`` calls (the 2-vCPU
machine is shared: the minimum is the least disturbed), the ratio reference / gather,
and the largest relative differences of the residual and of the K, Q, C data between
the paths (round-off of the kernels' fast-math contraction). The first call of each
path (compilation, or loading from the offline cache) is reported separately.

``OPENBLAS_NUM_THREADS=1`` as the other benchmarks. It asserts nothing.

Usage::

    python bench/large_strain_assembly.py                 # levels 0 1 2
    python bench/large_strain_assembly.py --levels 2 --repeat 21 --json out/asm.json
"""
import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"  # before numpy / scipy are imported

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

_ROOT = Path(__file__).resolve().parent.parent
for _p in (_ROOT, _ROOT / "tests" / "oracles"):  # the package, and the oracle of the tests
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))

import numpy as np  # noqa: E402

PATHS = ("reference", "gather")
DT = 0.05
FORCE = 500.0


def deformed_state(level: int):
    """(system, unit load, x): the 500 N small-strain step of the level's callus."""
    import scipy.sparse.linalg as spla

    from bench.common import setup
    from tcallus.poro.assembly import PoroSystem
    from tcallus.poro.dofs import traction_load_vector

    case = setup(level)
    system = PoroSystem(case.grid, case.bc)
    system.set_materials(case.materials)
    unit = traction_load_vector(case.grid, case.bc, system.dofs, 1.0)
    lu = spla.splu(system.matrix(DT).tocsc())
    x = lu.solve(system.rhs(FORCE * unit, np.zeros(system.n)))
    return system, unit, x


class _Reference:
    """The oracle with the interface timed here: residual(x), tangent(x)."""

    def __init__(self, system, unit, x_n):
        self.args = (system, unit)
        self.x_n = x_n

    def residual(self, x):
        from large_strain_reference import reference_step

        return reference_step(*self.args, x, self.x_n, DT, FORCE, want_tangent=False)

    def tangent(self, x):
        from large_strain_reference import reference_step

        return reference_step(*self.args, x, self.x_n, DT, FORCE)


def run_level(level: int, repeat: int) -> dict:
    from tcallus.poro.large_strain import LargeStrain

    system, unit, x = deformed_state(level)
    forms, first, out = {}, {}, {}
    for name in PATHS:
        if name == "reference":
            fo = _Reference(system, unit, 0.7 * x)
        else:
            fo = LargeStrain(system, unit)
            fo.begin_step(0.7 * x, DT, FORCE)
        t0 = time.perf_counter()
        res = fo.residual(x)
        st = fo.tangent(x)
        first[name] = time.perf_counter() - t0
        forms[name] = fo
        out[name] = (res.r, {b: getattr(st, b) for b in "KQC"})
    times = {(name, what): [] for name in PATHS for what in ("residual", "tangent")}
    for _ in range(repeat):  # interleaved: both paths see the same machine load
        for name in PATHS:
            fo = forms[name]
            for what in ("residual", "tangent"):
                t0 = time.perf_counter()
                getattr(fo, what)(x)
                times[name, what].append(time.perf_counter() - t0)
    rel = lambda a, b: float(abs(a - b).max() / max(abs(a).max(), 1e-300))  # noqa: E731
    ref, new = out["reference"], out["gather"]
    row = {"level": level, "unknowns": int(system.n), "elements": int(system.grid.n_elements),
           "active": int(system.grid.active.sum()), "repeat": repeat,
           "first_s": first, "diff_residual": rel(ref[0], new[0]),
           "diff_matrices": max(rel(ref[1][b], new[1][b]) for b in "KQC")}
    for (name, what), ts in times.items():
        row[f"{name}_{what}_ms"] = 1e3 * float(np.median(ts))
        row[f"{name}_{what}_min_ms"] = 1e3 * float(np.min(ts))
    return row


def print_table(rows):
    hdr = (f"{'L':>2} {'unknowns':>8} {'what':9s} {'reference ms':>12} {'(min)':>7} "
           f"{'gather ms':>9} {'(min)':>7} {'ratio':>6}  {'max rel diff':>12}")
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        for what in ("residual", "tangent"):
            a, b = r[f"reference_{what}_ms"], r[f"gather_{what}_ms"]
            d = r["diff_residual"] if what == "residual" else r["diff_matrices"]
            print(f"{r['level']:>2} {r['unknowns']:>8d} {what:9s} {a:12.1f} "
                  f"{r[f'reference_{what}_min_ms']:7.1f} {b:9.1f} "
                  f"{r[f'gather_{what}_min_ms']:7.1f} {a / b:6.2f}  {d:12.2e}")
    print("\nfirst residual + tangent (compile or offline-cache load, gather plans): "
          + ", ".join(f"L{r['level']} " + " / ".join(f"{k} {v:.2f} s"
                                                     for k, v in r["first_s"].items())
                      for r in rows))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--levels", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--repeat", type=int, default=15, help="timed calls per path and level")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--json", default=None, help="write the rows (and metadata) to this file")
    args = ap.parse_args(argv)
    from tcallus import runtime

    runtime.init("cpu", threads=args.threads)
    rows = []
    for level in args.levels:
        rows.append(run_level(level, args.repeat))
        print(f"  level {level}: done", flush=True)
    print()
    print_table(rows)
    if args.json:
        meta = {"python": platform.python_version(), "machine": platform.machine(),
                "cpus": os.cpu_count(), "argv": sys.argv, "time": time.ctime()}
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        with open(args.json, "w") as f:
            json.dump({"meta": meta, "rows": rows}, f, indent=1)
        print(f"\nwrote {args.json}")
    return rows


if __name__ == "__main__":
    main()
