"""Benchmark: the matrix-free multigrid solver (``mf-mg``) on 3D healing days, against the
direct solver in the same process.

Two tables, per voxel size h (mm, ``--h``):

* **the on-the-fly operator** (:class:`~tcallus.poro.hex8_operator.HexStepOperator`) on
  the voxelised callus with random materials: ms per product of the whole step matrix
  and of its displacement block, with one thread (``serial``) and with the thread pool,
  and the elements per second;
* **healing days** (``--days`` N after day 0, small strain, the paper's defaults,
  ``model.dimension = 3``): per solver variant (``direct``, the baseline; ``mf-mg`` with
  the smoothed prolongations, the default; ``mf-mg-plain`` without them), the median
  seconds of days 1..N, GMRES iterations a day, the ratio to the direct day and the
  largest difference of the day's IFS from the direct solver's.

Day 0 (Taichi compilation, the direct solver's analysis) is not timed. It asserts
nothing.

Usage::

    python bench/mf_mg_3d.py --h 1.5 1 --days 2
    python bench/mf_mg_3d.py --h 1 --days 2 --variants direct mf-mg
"""
import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"  # before numpy / scipy are imported

import argparse  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

_ROOT = Path(__file__).resolve().parent.parent
if str(_ROOT) not in sys.path:
    sys.path.insert(0, str(_ROOT))

VARIANTS = {"direct": ("direct", {}), "mf-mg": ("mf-mg", {}),
            "mf-mg-plain": ("mf-mg", {"smooth_prolongation": False})}


def operator_rows(h: float, repeat: int = 20) -> list[dict]:
    """ms per on-the-fly product at spacing h, one thread and the thread pool."""
    import numpy as np

    from bench.common import random_voxel_model
    from tcallus.poro.hex8_operator import HexStepOperator

    m3, model = random_voxel_model(h)
    rng = np.random.default_rng(8)
    x = rng.standard_normal(model.n_u + model.n_p)
    n_el = int(m3.grid.active.sum())
    rows = []
    for serial in (True, False):
        op = HexStepOperator(model, serial=serial)
        op.load(model, 0.05)
        for block in ("full", "u"):
            op.matvec(x, block)  # compile
            t0 = time.perf_counter()
            for _ in range(repeat):
                op.matvec(x, block)
            s = (time.perf_counter() - t0) / repeat
            rows.append({"h": h, "unknowns": int(op.n), "elements": n_el, "serial": serial,
                         "block": block, "ms": 1e3 * s, "elements_per_s": n_el / s})
    return rows


def day_rows(h: float, days: int, names) -> list[dict]:
    from tcallus.config import Config
    from tcallus.healing.simulation import HealingSimulation

    rows, base = [], None
    for name in names:
        solver, opts = VARIANTS[name]
        cfg = Config.default().replace(**{"model.dimension": 3, "model.voxel_size": h,
                                          "mechanics.kinematics": "small",
                                          "solver.name": solver})
        sim = HealingSimulation(cfg)
        s = sim.poro.solver
        for k, v in opts.items():
            setattr(s, k, v)
        state = sim.initial_state()
        sim.advance(state)  # day 0: compile, analysis
        secs, its, ifs = [], [], []
        for _ in range(days):
            i0 = s.stats.get("iterations", 0)
            t0 = time.perf_counter()
            r = sim.advance(state)
            secs.append(time.perf_counter() - t0)
            its.append(s.stats.get("iterations", 0) - i0)
            ifs.append(float(r.ifs))
        s.close()
        row = {"h": h, "variant": name, "unknowns": int(sim.poro.n_unknowns), "day_s": statistics.median(secs),
               "iterations_per_day": statistics.mean(its), "ifs": ifs}
        if base is None:
            base = row
        row["ratio"] = row["day_s"] / base["day_s"]
        row["ifs_diff"] = max(abs(a - b) / abs(b) for a, b in zip(ifs, base["ifs"]))
        rows.append(row)
        print(f"{h:5.2f} {name:12s} {row['unknowns']:>9d} {row['day_s']:8.2f} "
              f"{row['ratio']:7.2f} {row['iterations_per_day']:8.0f} {row['ifs_diff']:9.1e}",
              flush=True)
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--h", type=float, nargs="+", default=[1.5, 1.0])
    ap.add_argument("--days", type=int, default=2, help="timed days after day 0")
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS),
                    help="the first is the baseline of the ratio")
    ap.add_argument("--no-operator", action="store_true", help="skip the operator table")
    args = ap.parse_args(argv)
    from tcallus import runtime

    runtime.init("cpu")
    if not args.no_operator:
        print(f"{'h mm':>5} {'unknowns':>9} {'elements':>9} {'threads':>8} {'block':>5} "
              f"{'ms':>8} {'elem/s':>10}")
        for h in args.h:
            for r in operator_rows(h):
                print(f"{h:5.2f} {r['unknowns']:9d} {r['elements']:9d} "
                      f"{'1' if r['serial'] else 'pool':>8} {r['block']:>5} {r['ms']:8.2f} "
                      f"{r['elements_per_s']:10.3g}", flush=True)
    if args.days > 0:
        print(f"{'h mm':>5} {'variant':12s} {'unknowns':>9} {'day s':>8} {'/first':>7} "
              f"{'its/day':>8} {'IFS diff':>9}")
        for h in args.h:
            day_rows(h, args.days, args.variants)


if __name__ == "__main__":
    main()
