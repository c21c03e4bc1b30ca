"""Benchmark: a large-strain healing day against a small-strain day, per mesh level.

For each level (``--levels``, default 0 1 2) it builds the paper's healing model
(:class:`~tcallus.healing.simulation.HealingSimulation`, defaults: all origins, 500 N
over 0.5 s in 10 backward-Euler steps) once per variant, computes day 0 (the Taichi
kernels compile and the direct solver's symbolic analysis is made there) and
``--warm-days`` (1: day 1 compiles the cell-diffusion kernels), then times ``--days``
further days (default 1). The baseline is the small-strain model
(``mechanics.kinematics = "small"``: one factorisation a day) measured in the same
process on the same level; the variants of a level are built and warmed up first, then
their timed days are taken in turn (day 1 of each, then day 2, ...), so that a change of
the machine's load falls on all of them alike. Variants (``--variants``): ``small``, ``large-full`` (SVK,
the symmetric part refactorised every Newton iteration), ``large-modified`` (SVK, the
default: one factorisation kept across the ramp steps of the day, replaced once a GMRES
solve needs more than 7 iterations; each step started from the extrapolation plus the
day before's extrapolation error), ``large-modified-step`` (the same with a fresh
factorisation at each ramp step, refactorised earlier by cost), ``large-modified-day``
(one factorisation a day, replaced once a single solve's extra GMRES iterations cost
more than a new one), ``large-nh`` (neo-Hookean, the default), ``large-double`` (the
default with the preconditioner's solves in double precision instead of single:
``mechanics.preconditioner_precision = "double"``), ``large-r7`` / ``-r9`` / ``-r12``
(the default refactorising once a GMRES solve needs more than 7 / 9 / 12 iterations), ``small-python-solves`` (the
small-strain model with the direct solver's solves in Python + BLAS instead of the compiled
float64 substitution, the default before issue 22), ``large-modified-v0``
(the default before the day-to-day predictor, the finishing Krylov tolerance and the
day-long factor: a factorisation per ramp step).

Per variant and level: Newton iterations per ramp step, factorisations, GMRES
iterations and solves a day, the seconds of a day split into element assembly
(residual + tangent kernels and their scatter into CSR), factorisations, solves
(inside GMRES or alone), the GMRES arithmetic around them, and the rest of the day
(stimuli, regulation, cell diffusion, output rows); the ratio of the day to the
small-strain day of the same level.

``OPENBLAS_NUM_THREADS=1`` as bench/solver.py. It asserts nothing.

Usage::

    python bench/large_strain.py                          # levels 0 1 2
    python bench/large_strain.py --levels 0 --days 3 --json out/bench_large_strain.json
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
if str(_ROOT) not in sys.path:
    sys.path.insert(0, str(_ROOT))

import numpy as np  # noqa: E402

VARIANTS = {
    "small": {"mechanics.kinematics": "small"},
    "large-full": {"mechanics.kinematics": "large", "mechanics.newton": "full"},
    "large-modified": {"mechanics.kinematics": "large", "mechanics.newton": "modified"},
    "large-modified-step": {"mechanics.kinematics": "large", "mechanics.newton": "modified",
                            "form": {"per_step": True, "refactor_iterations": None}},
    "large-modified-day": {"mechanics.kinematics": "large", "mechanics.newton": "modified",
                           "form": {"refactor_iterations": None}},
    "large-nh": {"mechanics.kinematics": "large", "mechanics.solid": "neo-hookean"},
    # the default with another refactorisation threshold (GMRES iterations of a solve)
    **{f"large-r{n}": {"mechanics.kinematics": "large", "form": {"refactor_iterations": n}}
       for n in (7, 9, 12)},
    # the default with the factor's solves in double (the Python multifrontal solve)
    "large-double": {"mechanics.kinematics": "large",
                     "mechanics.preconditioner_precision": "double"},
    # the default before the day-to-day predictor and the finishing Krylov tolerance
    "large-modified-v0": {"mechanics.kinematics": "large", "mechanics.newton": "modified",
                          "form": {"predict_from_memory": False, "newton_rtol": None,
                                   "per_step": True, "refactor_iterations": None}},
}


# the large-strain variants above are St Venant-Kirchhoff unless they name the law (the
# default law is neo-Hookean since issue 22; these rows measured SVK before)
for _v in VARIANTS.values():
    if _v.get("mechanics.kinematics") == "large":
        _v.setdefault("mechanics.solid", "svk")
# the small-strain model with the direct solver's solves in Python + BLAS (before the
# compiled float64 substitution)
VARIANTS["small-python-solves"] = {"mechanics.kinematics": "small",
                                   "direct": {"compiled_solves": False}}


def _snap(sim) -> dict:
    s = sim.poro.solver
    st = dict(getattr(s, "stats", {}))
    fo = sim.poro.formulation
    fs = dict(getattr(fo, "stats", {}))
    return {**{f"solver_{k}": v for k, v in st.items()}, **{f"form_{k}": v for k, v in fs.items()}}


class _Case:
    """One variant's simulation on one level, advanced day by day."""

    def __init__(self, level: int, name: str, warm_days: int):
        from tcallus.config import Config
        from tcallus.healing.simulation import HealingSimulation

        opts = dict(VARIANTS[name])
        form = opts.pop("form", {})
        direct = opts.pop("direct", {})
        cfg = Config.default().replace({"model.level": level, **opts})
        self.level, self.name = level, name
        t0 = time.perf_counter()
        self.sim = sim = HealingSimulation(cfg)
        for k, v in form.items():
            setattr(sim.poro.formulation, k, v)
        self.state = sim.initial_state()
        self.r0 = sim.advance(self.state)  # day 0: compile, symbolic analysis
        solver = getattr(sim.poro.solver, "inner", sim.poro.solver)  # auto: chosen on day 0
        for k, v in direct.items():
            setattr(solver, k, v)
        self.day0_s = time.perf_counter() - t0
        for _ in range(warm_days):  # day 1 compiles the cell-diffusion kernels
            sim.advance(self.state)
        self.start = _snap(sim)
        self.newton: list[int] = []
        self.seconds: list[float] = []
        orig = sim._mechanics

        def mech(*args):  # (day, mats, state)
            res = orig(*args)
            self.newton.extend(res.newton_iterations)
            return res

        sim._mechanics = mech

    def day(self) -> None:
        t0 = time.perf_counter()
        self.last = self.sim.advance(self.state)
        self.seconds.append(time.perf_counter() - t0)

    def row(self) -> dict:
        days = len(self.seconds)
        b = _snap(self.sim)
        a = self.start
        d = {k: (b[k] - a.get(k, 0)) / days for k in b if isinstance(b[k], (int, float))}
        day_s = float(np.mean(self.seconds))
        assembly = d.get("form_residual_s", 0.0) + d.get("form_tangent_s", 0.0)
        fact = d.get("solver_setup_s", 0.0)
        solves = d.get("solver_solve_s", 0.0)
        krylov = d.get("form_krylov_s", 0.0)
        return {
            "level": self.level, "variant": self.name, "unknowns": int(self.sim.poro.system.n),
            "day0_s": self.day0_s, "ifs_day0": float(self.r0.ifs), "ifs_last": float(self.last.ifs),
            "day_s": day_s, "day_s_min": float(np.min(self.seconds)),
            "newton_per_step": float(np.mean(self.newton)) if self.newton else 1.0,
            "factorisations": d.get("solver_setups", 0.0), "solves": d.get("solver_solves", 0.0),
            "gmres_iterations": d.get("form_krylov_iterations", 0.0),
            "assembly_s": assembly, "factorisation_s": fact, "solve_s": solves,
            "gmres_overhead_s": max(krylov - solves, 0.0) if krylov else 0.0,
            "rest_s": day_s - assembly - fact - max(krylov, solves),
        }


def run_level(level: int, names, days: int, warm_days: int = 1) -> list[dict]:
    """All ``names`` on one level: each built and warmed up, then their timed days
    taken in turn (day 1 of every variant, then day 2, ...), so that a change of the
    machine's load in the meantime falls on all of them alike."""
    cases = [_Case(level, name, warm_days) for name in names]
    for _ in range(days):
        for c in cases:
            c.day()
    rows = [c.row() for c in cases]
    for c in cases:
        c.sim.poro.solver.close()
    return rows


def run_variant(level: int, name: str, days: int, warm_days: int = 1) -> dict:
    """One variant alone (:func:`run_level` with one name)."""
    return run_level(level, [name], days, warm_days)[0]


def print_table(rows):
    hdr = (f"{'L':>2} {'variant':15s} {'unknowns':>8} {'day s':>7} {'x small':>7} "
           f"{'newton/step':>11} {'factor':>6} {'solves':>6} {'gmres':>6} {'asm s':>6} "
           f"{'fact s':>6} {'solve s':>7} {'gmres s':>7} {'rest s':>6} {'IFS d0':>7}")
    print(hdr)
    print("-" * len(hdr))
    base = {r["level"]: r["day_s"] for r in rows if r["variant"] == "small"}
    for r in rows:
        ratio = r["day_s"] / base[r["level"]] if r["level"] in base else float("nan")
        r["ratio_to_small"] = ratio
        print(f"{r['level']:>2} {r['variant']:15s} {r['unknowns']:>8d} {r['day_s']:7.3f} "
              f"{ratio:7.2f} {r['newton_per_step']:11.2f} {r['factorisations']:6.1f} "
              f"{r['solves']:6.0f} {r['gmres_iterations']:6.0f} {r['assembly_s']:6.3f} "
              f"{r['factorisation_s']:6.3f} {r['solve_s']:7.3f} {r['gmres_overhead_s']:7.3f} "
              f"{r['rest_s']:6.3f} {r['ifs_day0']:7.4f}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--levels", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument("--days", type=int, default=1, help="timed days after the warm-up")
    ap.add_argument("--warm-days", type=int, default=1,
                    help="untimed days after day 0 (day 1 compiles the diffusion kernels)")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--json", default=None, help="write the rows (and metadata) to this file")
    args = ap.parse_args(argv)
    from tcallus import runtime

    runtime.init("cpu", threads=args.threads)
    rows = []
    for level in args.levels:
        for r in run_level(level, args.variants, args.days, args.warm_days):
            rows.append(r)
            print(f"  level {level} {r['variant']}: {r['day_s']:.3f} s a day", flush=True)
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
