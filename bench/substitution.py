"""Benchmark: the single-precision compiled substitution against the double solve.

Per level (``--levels``, default 0 1 2), on the day-0 step matrix of the paper's
model factorised by the ``direct`` solver: ms per solve of

* ``solve f64``: :meth:`DirectSolver.solve` with ``compiled_solves = False`` (the
  multifrontal solve in Python and BLAS, on the two-process team from 50k unknowns, plus
  the residual check) - the baseline;
* ``solve f64 compiled``: the same with the compiled substitution in float64 (the
  default for a factor held in this process, i.e. below 50k unknowns);
* ``precondition f64``: the solve without the check (``single=False``);
* ``precondition f32``: the compiled substitution with the factor rounded to float32
  (``single=True``, :mod:`tcallus.linsolve.direct.substitution`), what the
  large-strain GMRES uses by default; ``f32 parallel loops``: the same kernel with its
  vector loops on the thread pool (``serial=False``, the form before the one-task
  kernel ran every loop in this thread);

interleaved in one process (round after round), medians and minima of ``--repeat``
calls; the ratio to the baseline; the relative error of the single solve against the
double one; the ms to round a new factor (once per factorisation).

``OPENBLAS_NUM_THREADS=1`` as bench/solver.py. It asserts nothing.

Usage::

    python bench/substitution.py --levels 0 1 2 --repeat 25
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

import numpy as np  # noqa: E402


def run_level(level: int, repeat: int) -> dict:
    from tcallus.config import Config
    from tcallus.healing.simulation import HealingSimulation

    sim = HealingSimulation(Config.default().replace({"model.level": level}))
    sim.advance(sim.initial_state())
    solver = sim.poro.solver
    direct = getattr(solver, "inner", solver)
    b = np.random.default_rng(0).standard_normal(direct._A.shape[0])
    x64 = solver.solve(b)
    x32 = solver.precondition(b, single=True)  # compiles, rounds the factor
    t0 = time.perf_counter()
    direct._subst.load(direct._mf.buf)
    from tcallus.linsolve.direct import solve_kernels as sk
    load_ms = (time.perf_counter() - t0) * 1e3
    def python_solve():
        direct.compiled_solves = False
        try:
            return solver.solve(b)
        finally:
            direct.compiled_solves = True

    def parallel_loops():  # the compiled f32 solve with the thread pool's dispatch
        sub = direct._subst
        fwd, bwd = sub.factors["single"]
        x = np.empty(sub.symbolic.n)
        sk.substitute(b, x, sub.y, sub.order, fwd, bwd, sub.own_start, sub.own_size,
                      sub.fac_off, sub.bnd_ptr, sub.bnd_pos, sub.top_index, sub.task_first,
                      sub.task_end, sub.tops, sub.top_pos, sub.sign, sub.acc, sub.delta, False)
        return x

    fns = {"solve f64": python_solve,
           "solve f64 compiled": lambda: solver.solve(b),
           "precondition f64": lambda: solver.precondition(b, single=False),
           "precondition f32": lambda: solver.precondition(b, single=True),
           "precondition f32 parallel loops": parallel_loops}
    times = {k: [] for k in fns}
    for _ in range(repeat):
        for k, f in fns.items():
            t0 = time.perf_counter()
            f()
            times[k].append(time.perf_counter() - t0)
    solver.close()
    return {"level": level, "unknowns": int(b.size), "factor_mb": direct._mf.nbytes / 2 ** 20,
            "load_ms": load_ms,
            "error": float(np.linalg.norm(x32 - x64) / np.linalg.norm(x64)),
            **{f"{k} median": float(np.median(v)) * 1e3 for k, v in times.items()},
            **{f"{k} min": float(np.min(v)) * 1e3 for k, v in times.items()}}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--levels", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--repeat", type=int, default=25)
    args = ap.parse_args(argv)
    from tcallus import runtime

    runtime.init("cpu")
    rows = [run_level(level, args.repeat) for level in args.levels]
    cols = ["solve f64", "solve f64 compiled", "precondition f64", "precondition f32",
            "precondition f32 parallel loops"]
    print(f"{'L':>2} {'unknowns':>8} {'factor MB':>9} " + " ".join(f"{c + ' ms':>22}" for c in cols)
          + f" {'compiled/f64':>12} {'f32/f64':>7} {'error f32':>9} {'round ms':>8}")
    for r in rows:
        base = r["solve f64 median"]
        print(f"{r['level']:>2} {r['unknowns']:>8d} {r['factor_mb']:9.0f} "
              + " ".join(f"{r[c + ' median']:13.2f} ({r[c + ' min']:5.2f})" for c in cols)
              + f" {r['solve f64 compiled median'] / base:12.2f}"
              f" {r['precondition f32 median'] / base:7.2f} {r['error']:9.1e} {r['load_ms']:8.1f}")
    return rows


if __name__ == "__main__":
    main()
