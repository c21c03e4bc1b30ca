"""Study: the 3D healing loop (model.dimension = 3) against the 2D axisymmetric one at the
same spacing, small strain, the paper's Table 1 and rule.

``--days N`` (the day rows): per spacing h (mm), the 2D model (model.element_size = h)
and the 3D voxel model (model.voxel_size = h), each through
:class:`~tcallus.healing.simulation.HealingSimulation` in this process: unknowns, the
median seconds of days 1..N (and of their mechanics part), the ratio 3D / 2D, and the
peak numpy memory of a 3D day (tracemalloc: the assembled blocks, the factor, the
element matrices; Taichi's own buffers are not counted) per unknown.

``--origins`` (the healing rows): days to IFS < 0.01 and the bridging day of the five
origins in 2D and in 3D at each spacing, up to ``--max-days``, with the wall time of
each run. It asserts nothing.

Usage::

    python bench/healing_3d.py --h 2 1 --days 5
    python bench/healing_3d.py --h 2 --origins --max-days 120
    python bench/healing_3d.py --h 0.75 --origins --only instant --max-days 10 --threads 1
"""
import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"  # before numpy / scipy are imported

import argparse  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import tracemalloc  # noqa: E402
from pathlib import Path  # noqa: E402

_ROOT = Path(__file__).resolve().parent.parent
if str(_ROOT) not in sys.path:
    sys.path.insert(0, str(_ROOT))

ORIGINS = ("soft_tissue", "periosteum", "marrow", "all", "instant")


def _config(dim: int, h: float, **keys):
    from tcallus.config import Config

    base = {"mechanics.kinematics": "small", "model.dimension": dim}
    base["model.voxel_size" if dim == 3 else "model.element_size"] = float(h)
    return Config.default().replace(**base, **keys)


def day_rows(hs, n_days: int) -> None:
    from tcallus.healing.simulation import HealingSimulation

    print(f"{'h mm':>5} {'model':>6} {'unknowns':>9} {'day s':>7} {'mech s':>7} {'3D/2D':>6} "
          f"{'B/unknown':>10} {'IFS d0':>7} {'IFS dN':>7}")
    for h in hs:
        base = None
        for dim in (2, 3):
            sim = HealingSimulation(_config(dim, h))
            state = sim.initial_state()
            sim.advance(state)  # day 0: compiles, sets up
            secs, mech = [], []
            tracemalloc.start()
            for _ in range(n_days):
                r = sim.advance(state)
                secs.append(r.row["seconds"])
                mech.append(r.row["seconds_fe"])
            peak = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
            n = sim.poro.n_unknowns
            med = statistics.median(secs)
            base = med if base is None else base
            print(f"{h:5.2f} {f'{dim}D':>6} {n:9d} {med:7.3f} {statistics.median(mech):7.3f} "
                  f"{med / base:6.2f} {peak / n:10.0f} {state.ifs_log[0]:7.4f} "
                  f"{state.ifs_log[-1]:7.4f}", flush=True)
            sim.poro.solver.close()


def origin_rows(hs, max_days: int, origins=ORIGINS) -> None:
    from tcallus.healing.simulation import HealingSimulation

    print(f"{'h mm':>5} {'origin':>12} {'2D IFS<0.01':>11} {'3D IFS<0.01':>11} "
          f"{'2D bridged':>10} {'3D bridged':>10} {'2D s':>6} {'3D s':>6} {'IFS0 2D':>8} "
          f"{'IFS0 3D':>8}")
    for h in hs:
        for origin in origins:
            out = {}
            for dim in (2, 3):
                t0 = time.perf_counter()
                sim = HealingSimulation(_config(dim, h, **{"model.origin": origin,
                                                           "model.max_days": max_days}))
                state = sim.run()
                below = next((d for d, v in enumerate(state.ifs_log) if v < 0.01), None)
                out[dim] = (below, state.bridged_day, time.perf_counter() - t0, state.ifs_log[0])
                sim.poro.solver.close()

            def show(v):
                return "never" if v is None else str(v)

            print(f"{h:5.2f} {origin:>12} {show(out[2][0]):>11} {show(out[3][0]):>11} "
                  f"{show(out[2][1]):>10} {show(out[3][1]):>10} {out[2][2]:6.0f} {out[3][2]:6.0f} "
                  f"{out[2][3]:8.4f} {out[3][3]:8.4f}", flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--h", type=float, nargs="+", default=[2.0, 1.0])
    ap.add_argument("--days", type=int, default=0, help="day rows over this many days")
    ap.add_argument("--origins", action="store_true", help="the five origins' healing rows")
    ap.add_argument("--max-days", type=int, default=120)
    ap.add_argument("--only", nargs="+", choices=ORIGINS, default=list(ORIGINS),
                    help="the origins of the healing rows (default: all five)")
    ap.add_argument("--threads", type=int, default=None,
                    help="CPU threads of the Taichi kernels (default: all cores)")
    args = ap.parse_args(argv)
    from tcallus import runtime

    runtime.init("cpu", threads=args.threads)
    if args.days:
        day_rows(args.h, args.days)
    if args.origins:
        origin_rows(args.h, args.max_days, args.only)


if __name__ == "__main__":
    main()
