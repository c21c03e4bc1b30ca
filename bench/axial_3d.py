"""Study: day 0 of the paper's callus in 3D (voxelised quarter) against the axisymmetric
model, small strain, at several spacings (tcallus.verify.axial3d.day0_ifs).

Per spacing h (mm): the 2D IFS, the 3D IFS, their ratio, the 3D voxels and unknowns and
the seconds of the pair. It asserts nothing.

Usage::

    python bench/axial_3d.py --h 2 1.5 1 0.75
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
    args = ap.parse_args(argv)
    from tcallus import runtime
    from tcallus.verify.axial3d import day0_ifs

    runtime.init("cpu")
    print(f"{'h mm':>5} {'IFS 2D':>8} {'IFS 3D':>8} {'3D/2D':>6} {'voxels':>7} {'unknowns':>9} {'s':>6}")
    rows = []
    for h in args.h:
        t0 = time.perf_counter()
        r = day0_ifs(h)
        r["seconds"] = time.perf_counter() - t0
        rows.append(r)
        print(f"{h:5.2f} {r['ifs_2d']:8.4f} {r['ifs_3d']:8.4f} {r['ratio']:6.3f} "
              f"{r['elements_3d']:7d} {r['unknowns_3d']:9d} {r['seconds']:6.1f}", flush=True)
    return rows


if __name__ == "__main__":
    main()
