"""Study: the paper's 500 N with a bending moment added, on the 3D callus (half model;
small strain, the paper's rule and cells from all three origins; nothing tuned).

Per bending moment (``--moments``, N m about x; positive puts the +y side in tension):
days to IFS < 0.01, the bridging day and its routes, and on chosen days the bone
fraction (immature + mature) of the external callus on the tension side (y > 0) and on
the compression side (y < 0), the relative bending rotation and the two sides' axial
movements; the tissue maps of the y-z section on those days (``--figure``). Moment 0 is
the axial case on the same half model (both sides equal: a check). It asserts nothing.

Usage::

    python bench/bending_3d.py --h 2 --moments 0 2 5 --days 5 10 20 40 \\
        --figure docs/figures/bending_3d.png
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
    ap.add_argument("--h", type=float, default=2.0)
    ap.add_argument("--moments", type=float, nargs="+", default=[0.0, 2.0, 5.0])
    ap.add_argument("--days", type=int, nargs="+", default=[5, 10, 20, 40])
    ap.add_argument("--max-days", type=int, default=120)
    ap.add_argument("--figure", type=Path, default=None)
    args = ap.parse_args(argv)
    import numpy as np

    from tcallus import runtime
    from tcallus.config import Config
    from tcallus.healing import geometry as geo
    from tcallus.healing.simulation import HealingSimulation

    runtime.init("cpu")
    print(f"{'M N m':>6} {'day':>4} {'IFS':>7} {'bend deg':>8} {'IFM +y':>7} {'IFM -y':>7} "
          f"{'bone +y':>7} {'bone -y':>7}")
    maps, summary = {}, []
    for M in args.moments:
        t0 = time.perf_counter()
        cfg = Config.default().replace(**{
            "model.dimension": 3, "mechanics.kinematics": "small", "model.voxel_size": args.h,
            "loading.bending_moment": float(M) if M else 1e-300, "model.max_days": args.max_days})
        # 1e-300 N m: the half model with no moment worth the name (the axial check)
        sim = HealingSimulation(cfg)
        Y = sim.grid.element_centres()[1]
        ext = sim.region == geo.EXTERNAL_CALLUS
        vol = sim.grid.element_volumes()

        class Watch:
            def on_day(self, s, r):
                if r.day in args.days:
                    bone = r.fields["fraction_immature_bone"] + r.fields["fraction_mature_bone"]
                    side = {k: float(np.sum((bone * vol)[ext & m]) / np.sum(vol[ext & m]))
                            for k, m in (("+y", Y > 0), ("-y", Y < 0))}
                    print(f"{M:6.2f} {r.day:4d} {r.ifs:7.4f} {r.row['bending_angle_deg']:8.3f} "
                          f"{r.row['ifm_plus_y_mm']:7.3f} {r.row['ifm_minus_y_mm']:7.3f} "
                          f"{side['+y']:7.3f} {side['-y']:7.3f}", flush=True)
                    i0 = int(np.searchsorted(s.grid.axes[0], 0.0, side="right") - 1)
                    fr = {k[len("fraction_"):]: v[i0] for k, v in r.fields.items()
                          if k.startswith("fraction_")}
                    maps[(M, r.day)] = (s.grid.axes[1], s.grid.axes[2], s.region[i0], fr)

        state = sim.run([Watch()])
        below = next((d for d, v in enumerate(state.ifs_log) if v < 0.01), None)
        summary.append((M, below, state.bridged_day, state.day, time.perf_counter() - t0))
        sim.poro.solver.close()
    print(f"\n{'M N m':>6} {'IFS<0.01':>8} {'bridged':>8} {'days':>5} {'s':>6}")
    for M, below, bridged, days, secs in summary:
        print(f"{M:6.2f} {'never' if below is None else below:>8} "
              f"{'never' if bridged is None else bridged:>8} {days:5d} {secs:6.0f}")
    if args.figure:
        from tcallus.plot import figures

        days = [d for d in args.days if any((M, d) in maps for M in args.moments)]
        figures.plot_map_grid([[(f"M = {M:g} N m, day {d}", *maps[(M, d)]) if (M, d) in maps
                                else None for d in days] for M in args.moments],
                              args.figure, z_max=25)
        print(f"figure: {args.figure}")


if __name__ == "__main__":
    main()
