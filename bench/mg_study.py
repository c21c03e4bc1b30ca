"""Study: geometric-multigrid GMRES vs direct solves, one day per mesh level.

One day = the paper's load, a 500 N ramp over 0.5 s in 10 backward-Euler
steps, on the heterogeneous callus model of :func:`bench.common.setup`
(stiffness 1 MPa .. 20 GPa). Per refinement level it runs, on the same
assembled matrices:

* ``scipy-splu``: scipy ``splu`` with its defaults (COLAMD, partial
  pivoting), factorised once and reused for the 10 steps (the baseline);
* ``direct``: tcallus's direct solver (SuperLU, nested-dissection order,
  unpivoted), factorised once per day;
* ``mg-gmres``: :class:`tcallus.poro.multigrid.MultigridGMRES` (GMRES with
  the block-triangular geometric-multigrid preconditioner, Taichi kernels,
  hierarchy set up once per day, warm start = extrapolation + projection on
  the earlier steps' solutions);
* ``auto``: :class:`tcallus.poro.multigrid.AutoSolver`, the proposed default
  (direct below the crossover, mg-gmres above).

Columns: setup s (solver setup: factorisation / hierarchy; assembly is
common to all and listed once), solve s (the 10 step solves), total s =
setup + solve, ratio = scipy-splu total / total (> 1: faster than splu),
iterations per step, peak RSS (growth of the resident set while the case
runs, sampled from /proc/self/statm in a thread every 5 ms and the kernel's
VmHWM; includes the case's own assembly), diff = max over the 10 states and
the u / p blocks of |x - x_direct|_inf / |x_direct|_inf.

The warm-start study reruns the day with mg-gmres and initial guesses
``zero``, ``previous`` (x_n), ``extrapolated`` (x_n + (x_n - x_{n-1})
dt_n / dt_{n-1}, what PoroelasticModel.run passes) and ``projected`` (the
extrapolation corrected by the minimal-residual combination of the day's
earlier solutions: the default).

``OPENBLAS_NUM_THREADS=1`` is set at the top (see
shared/notes/taichi-performance.md). The machine load (``uptime``) is
recorded: timings on a shared 2-core machine vary by +-20 % or more.

Usage::

    python bench/mg_study.py --levels 0 1 2 --json out/mg_study.json
    python bench/mg_study.py --levels 3 --skip scipy-splu     # L3: splu needs ~8 GB, ~5 min
"""
import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"  # before numpy / scipy are imported

import argparse  # noqa: E402
import gc  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

_ROOT = Path(__file__).resolve().parent.parent
if str(_ROOT) not in sys.path:
    sys.path.insert(0, str(_ROOT))

import numpy as np  # noqa: E402
import scipy  # noqa: E402

from bench.memory import PeakMemory  # noqa: E402
from bench.common import PEAK_FORCE_N, RAMP_STEPS, RAMP_TIME_S, setup, rel_diff, splu_day  # noqa: E402

CASES = ("scipy-splu", "direct", "mg-gmres", "auto")
WARM = ("zero", "previous", "extrapolated", "projected")


def _uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        with open("/proc/loadavg") as f:
            return "load " + f.read().strip()


# ---------------------------------------------------------------------- cases
def _history():
    from tcallus.poro.ramp import ramp_history

    return ramp_history(PEAK_FORCE_N, RAMP_TIME_S, RAMP_STEPS)


def run_splu(case) -> tuple[dict, list]:
    """scipy splu (COLAMD, partial pivoting) of tcallus's step matrix, factorised once."""
    from tcallus.poro.assembly import PoroSystem
    from tcallus.poro.dofs import traction_load_vector

    times, forces = _history()
    dt = float(times[0])
    with PeakMemory(trace=False, interval=0.005) as mem:
        t0 = time.perf_counter()
        system = PoroSystem(case.grid, case.bc)
        system.set_materials(case.materials)
        unit = traction_load_vector(case.grid, case.bc, system.dofs, 1.0)
        t1 = time.perf_counter()
        lu, _, states, t_fac, t_sol = splu_day(system, dt, unit, forces)
        lu_nnz = int(lu.L.nnz + lu.U.nnz)
        del lu
    return dict(assembly_s=t1 - t0, setup_s=t_fac, solve_s=t_sol, rss_mb=mem.rss_mb,
                its=[0] * len(forces), lu_nnz=lu_nnz), states


def make(name: str, **options):
    from tcallus.linsolve.auto import AutoSolver
    from tcallus.linsolve.multigrid.gmres import MultigridGMRES
    from tcallus.linsolve.registry import make_solver

    if name == "mg-gmres":
        return MultigridGMRES(**options)
    if name == "auto":
        return AutoSolver(**options)
    return make_solver(name, **options)


def run_model(case, name: str, **options) -> tuple[dict, list, object]:
    """One day with PoroelasticModel.run (its extrapolated guess as x0)."""
    from tcallus.poro.ramp import PoroelasticModel

    times, forces = _history()
    with PeakMemory(trace=False, interval=0.005) as mem:
        t0 = time.perf_counter()
        solver = make(name, **options)
        model = PoroelasticModel(case.grid, case.bc, case.materials, solver=solver)
        t1 = time.perf_counter()
        res = model.run(times, forces, record=lambda t, x: x.copy())
        t2 = time.perf_counter()
    st = solver.stats
    row = dict(assembly_s=t1 - t0, setup_s=st["setup_s"], solve_s=(t2 - t1) - st["setup_s"],
               rss_mb=mem.rss_mb, its=[int(i) for i in res.iterations])
    inner = getattr(solver, "inner", None) or solver
    row["chosen"] = inner.name
    if getattr(inner, "timings", None):
        row["mg"] = {k: v for k, v in inner.timings.items()}
    return row, res.records, model


def warm_start_study(case, model, ref) -> dict:
    """Iterations per step of mg-gmres for the four initial guesses (same matrices)."""
    from tcallus.linsolve.multigrid.gmres import MultigridGMRES

    times, forces = _history()
    system = model.system
    unit = model._unit_load
    out = {}
    for mode in WARM:
        solver = MultigridGMRES(warm_start="project" if mode == "projected" else "given")
        x = np.zeros(system.n)
        x_prev = None
        t_old = 0.0
        dt_prev = None
        its, r0 = [], []
        t0 = time.perf_counter()
        states = []
        for t, F in zip(times, forces):
            dt = t - t_old
            solver.prepare(system, dt)
            rhs = system.rhs(F * unit, x)
            if mode == "zero":
                guess = np.zeros(system.n)
            elif mode == "previous" or x_prev is None:
                guess = x
            else:
                guess = x + (x - x_prev) * (dt / dt_prev)
            x_new = solver.solve(rhs, guess)
            its.append(int(solver.last_iterations))
            r0.append(float(solver.last_initial_residual))
            states.append(x_new)
            x_prev, x, dt_prev, t_old = x, x_new, dt, t
        out[mode] = dict(its=its, total=int(sum(its)), initial_residual=r0,
                         solve_s=solver.stats["solve_s"], setup_s=solver.stats["setup_s"],
                         seconds=time.perf_counter() - t0,
                         diff=rel_diff(states, ref, system.dofs.n_u))
    return out



def warmup():
    """Compile (or load from the offline cache) the Taichi kernels outside the timings."""
    c = setup(0, h=2.0)
    for name in ("mg-gmres", "direct"):
        row, _, _ = run_model(c, name)
    return row


# --------------------------------------------------------------------- report
COLS = [("level", "L", "{:d}"), ("elements", "elements", "{:d}"), ("dofs", "dofs", "{:d}"),
        ("case", "solver", "{}"), ("chosen", "(uses)", "{}"), ("setup_s", "setup s", "{:.2f}"),
        ("solve_s", "solve s", "{:.2f}"), ("total_s", "total s", "{:.2f}"),
        ("ratio", "splu/this", "{:.2f}"), ("its_per_step", "its/step", "{:.1f}"),
        ("its_range", "its min-max", "{}"), ("rss_mb", "peak RSS MB", "{:.0f}"),
        ("diff", "diff direct", "{:.1e}")]


def _fmt(v, f):
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "-"
    try:
        return f.format(v)
    except (ValueError, TypeError):
        return str(v)


def print_table(rows, cols=COLS):
    head = [c[1] for c in cols]
    body = [[_fmt(r.get(k), f) for k, _, f in cols] for r in rows]
    w = [max(len(h), *(len(b[i]) for b in body)) if body else len(h) for i, h in enumerate(head)]
    print("  ".join(h.rjust(w[i]) for i, h in enumerate(head)))
    for b in body:
        print("  ".join(x.rjust(w[i]) for i, x in enumerate(b)))


def crossover(rows) -> str:
    """First level where mg-gmres's day is faster than the direct solver's."""
    by = {}
    for r in rows:
        by.setdefault(r["level"], {})[r["case"]] = r
    for lev in sorted(by):
        d, m = by[lev].get("direct"), by[lev].get("mg-gmres")
        if d and m and m.get("total_s") and d.get("total_s") and m["total_s"] < d["total_s"]:
            return f"mg-gmres faster than direct from level {lev} ({m['dofs']} unknowns)"
    return "mg-gmres not faster than direct at the levels run"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--levels", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--skip", nargs="*", default=[], choices=CASES,
                    help="cases not to run (e.g. scipy-splu at level 3)")
    ap.add_argument("--no-warm-study", action="store_true", help="skip the warm-start study")
    ap.add_argument("--arch", default="cpu")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)

    import taichi as ti

    import tcallus.runtime as rt

    rt.init(args.arch, threads=args.threads)
    meta = {"command": " ".join([sys.executable] + sys.argv), "python": platform.python_version(),
            "numpy": np.__version__, "scipy": scipy.__version__,
            "taichi": ".".join(map(str, ti.__version__)), "arch": args.arch,
            "threads": args.threads, "cpu_count": os.cpu_count(),
            "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS"),
            "load": f"{PEAK_FORCE_N:g} N ramp over {RAMP_TIME_S:g} s, {RAMP_STEPS} steps",
            "uptime_start": _uptime()}
    print(f"# bench/mg_study.py  taichi {meta['taichi']} arch={args.arch}  "
          f"OPENBLAS_NUM_THREADS={meta['OPENBLAS_NUM_THREADS']}  {meta['load']}")
    print(f"# {meta['uptime_start']}")
    t0 = time.perf_counter()
    warmup()
    print(f"# kernel warm-up (compile or offline-cache load) {time.perf_counter() - t0:.1f} s",
          flush=True)

    rows, warm, mg_info = [], {}, {}
    for level in args.levels:
        case = setup(level)
        print(f"\n## level {level}: {case.n_elements} elements   [{_uptime()}]", flush=True)
        ref = None
        per = {}
        model = None
        for name in ("direct", "scipy-splu", "mg-gmres", "auto"):
            if name in args.skip and name != "direct":
                continue
            gc.collect()
            if name == "scipy-splu":
                r, states = run_splu(case)
            else:
                r, states, m = run_model(case, name)
                if name == "mg-gmres":
                    model = m
                else:
                    del m
            if name == "direct":
                ref = states
            n_u = None
            r.update(level=level, elements=case.n_elements, case=name)
            r["total_s"] = r["setup_s"] + r["solve_s"]
            r["its_per_step"] = float(np.mean(r["its"]))
            r["its_range"] = f"{min(r['its'])}-{max(r['its'])}"
            if ref is not None:
                from tcallus.poro.dofs import DofMap

                n_u = DofMap.build(case.grid, case.bc).n_u
                r["diff"] = rel_diff(states, ref, n_u)
                r["dofs"] = int(ref[0].size)
            per[name] = r
            rows.append(r)
            if "mg" in r:
                mg_info[level] = r["mg"]
            print(f"  {name:11s} setup {r['setup_s']:7.2f} s  solve {r['solve_s']:7.2f} s  "
                  f"its {r['its']}  peak RSS +{r['rss_mb']:.0f} MB", flush=True)
            del states
        if "scipy-splu" in per:
            for r in per.values():
                r["ratio"] = per["scipy-splu"]["total_s"] / r["total_s"]
        if model is not None and not args.no_warm_study:
            warm[level] = warm_start_study(case, model, ref)
            for mode, w in warm[level].items():
                print(f"  warm start {mode:12s} its {w['its']} total {w['total']}  "
                      f"solve {w['solve_s']:.2f} s  diff {w['diff']:.1e}", flush=True)
        del model, ref, case
        gc.collect()

    print("\n## One day (10-step ramp): setup = solver setup (factorisation / multigrid "
          "hierarchy), solve = 10 step solves, total = setup + solve (assembly, common to all, "
          "excluded); splu/this = scipy-splu total / total; peak RSS = resident-set growth "
          "of the case (its own assembly included); diff direct = max |x - x_direct|_inf / "
          "|x_direct|_inf over states and u, p blocks. OPENBLAS_NUM_THREADS=1.")
    print_table(rows)
    print(f"\n## Crossover: {crossover(rows)}")
    if mg_info:
        print("\n## mg-gmres hierarchy (unknowns per level) and setup parts (s)")
        for lev, t in mg_info.items():
            print(f"  L{lev}: u {t['u_levels']}  p {t['p_levels']}  prolongation "
                  f"{t['prolongation_s']:.3f}  u Galerkin+smoother {t['u_hierarchy_s']:.3f}  "
                  f"p {t['p_hierarchy_s']:.3f}  upload {t['upload_s']:.3f}  "
                  f"store {t['store_mb']:.0f} MB  Krylov {t['krylov_mb']:.0f} MB")
    if warm:
        print("\n## Warm start: mg-gmres iterations per day by initial guess "
              "(saving vs zero)")
        for lev, ws in warm.items():
            z = ws["zero"]["total"]
            print(f"  L{lev}: " + ", ".join(
                f"{m} {w['total']} ({100 * (1 - w['total'] / z):.0f} %)" for m, w in ws.items()))
    meta["uptime_end"] = _uptime()
    print(f"\n# {meta['uptime_end']}")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        with open(args.json, "w") as f:
            json.dump({"meta": meta, "rows": rows, "warm_start": warm, "mg": mg_info}, f,
                      indent=1, default=float)
        print(f"wrote {args.json}")
    return rows, warm


if __name__ == "__main__":
    main()
