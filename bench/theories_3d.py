"""Study: axial load against torsion with the four built-in regulation theories on the 3D
callus with a 2.4 mm gap (after the design of Isaksson et al. 2006; the tibia geometry
of the paper, not their ovine one; nothing tuned).

The torque is matched, not tuned: the day-0 gap mean octahedral shear strain under the
torque equals the axial load's (small strain: the strain is linear in the load, so one
day 0 at 5 N m gives the scale). Per theory and load: days to IFS < 0.01 (torsion: the
interfragmentary shear strain, docs/model.md), the bridging day and the route, the final
callus bone fraction, and the final tissue maps on the y-z section (figure
``--figure``). Cells from all three origins (the default), 120 days or equilibrium. It
asserts nothing.

Usage::

    python bench/theories_3d.py --h 2 --figure docs/figures/theories_3d.png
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

THEORIES = ("prendergast", "claes-heigele", "carter", "deviatoric")


def _config(h: float, theory: str, load: dict, max_days: int):
    from tcallus.config import Config

    return Config.default().replace(**{
        "model.dimension": 3, "mechanics.kinematics": "small", "model.voxel_size": h,
        "geometry.gap": 2.4, "regulation.theory": theory, "model.max_days": max_days,
        **load})


def matched_torque(h: float) -> float:
    """The torque (N m) whose day-0 gap mean octahedral shear strain is the axial
    500 N's."""
    from tcallus.healing.simulation import HealingSimulation

    means = []
    for load in ({}, {"loading.peak_force": 0.0, "loading.torque": 5.0}):
        sim = HealingSimulation(_config(h, "prendergast", load, 1))
        means.append(sim.advance(sim.initial_state()).row["gap_gamma_mean"])
        sim.poro.solver.close()
    return 5.0 * means[0] / means[1]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--h", type=float, default=2.0)
    ap.add_argument("--max-days", type=int, default=120)
    ap.add_argument("--theories", nargs="+", default=list(THEORIES))
    ap.add_argument("--figure", type=Path, default=None)
    args = ap.parse_args(argv)
    import numpy as np

    from tcallus import runtime
    from tcallus.healing.measures import bridging_routes
    from tcallus.healing.simulation import HealingSimulation

    runtime.init("cpu")
    torque = matched_torque(args.h)
    print(f"matched torque: {torque:.3f} N m (the axial 500 N's day-0 gap strain)")
    loads = {"axial": {}, "torsion": {"loading.peak_force": 0.0, "loading.torque": torque}}
    print(f"{'theory':>14} {'load':>8} {'IFS0':>7} {'IFS<0.01':>8} {'bridged':>8} "
          f"{'routes':>22} {'bone end':>8} {'days':>5} {'s':>6}")
    maps = {}
    for theory in args.theories:
        for name, load in loads.items():
            t0 = time.perf_counter()
            sim = HealingSimulation(_config(args.h, theory, load, args.max_days))
            last = {}

            class Keep:
                def on_day(self, s, r):
                    last["r"] = r

            state = sim.run([Keep()])
            r = last["r"]
            below = next((d for d, v in enumerate(state.ifs_log) if v < 0.01), None)
            fr = {k[len("fraction_"):]: v for k, v in r.fields.items()
                  if k.startswith("fraction_")}
            routes = [k for k, ok in bridging_routes(fr, sim.regulated, sim.region).items()
                      if ok]
            bone = r.row["callus_immature_bone"] + r.row["callus_mature_bone"]
            print(f"{theory:>14} {name:>8} {state.ifs_log[0]:7.4f} "
                  f"{'never' if below is None else below:>8} "
                  f"{'never' if state.bridged_day is None else state.bridged_day:>8} "
                  f"{','.join(routes) or '-':>22} {bone:8.3f} {state.day:5d} "
                  f"{time.perf_counter() - t0:6.0f}", flush=True)
            i0 = int(np.searchsorted(sim.grid.axes[0], 0.0, side="right") - 1)
            maps[(theory, name)] = (state.day, sim.grid.axes[1], sim.grid.axes[2],
                                    sim.region[i0], {k: v[i0] for k, v in fr.items()})
            sim.poro.solver.close()
    if args.figure:
        from tcallus.plot import figures

        figures.plot_map_grid([[(f"{theory}, {name}, day {maps[(theory, name)][0]}",
                                 *maps[(theory, name)][1:]) for theory in args.theories]
                               for name in loads], args.figure, panel_size=(3.0, 3.7),
                              z_max=25)
        print(f"figure: {args.figure}")


if __name__ == "__main__":
    main()
