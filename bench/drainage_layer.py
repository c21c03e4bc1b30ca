"""Is the fluid velocity near the drained surfaces what makes the healing model
mesh-dependent? A refinement study of the stimulus by distance from them.

For each level, runs the healing model (``--origin``, default soft tissue)
to each day of ``--days`` (default 0 and 10) and bins the regulated (callus)
elements by the distance of their centre from the nearest drained node
(p = 0), and again from the nearest node of the cortex-callus interface
(where the stiffness contrast concentrates strain). Per level, day and
distance bin it prints and writes (JSON):
the volume share, the volume-weighted means of gamma/a and v/b (the two
terms of the stimulus S = gamma/a + v/b), the share of volume where the
fluid term dominates (v/b > gamma/a), and the share whose tissue class
differs from the next-finer level (each element's centre looked up in the
finer level's grid).

Beside it, the analytic drainage boundary-layer thickness of the day-0
tissue: within a ramp of T = 0.5 s, pressure diffuses from a drained surface
over delta = sqrt(c T), c = k H_A the consolidation coefficient (k the
permeability, H_A = E (1 - nu) / ((1 + nu)(1 - 2 nu)) the aggregate
modulus). An element much larger than delta smears the pressure drop over
its own size, so v ~ k dp/dx is underestimated near the surface until
h ~ delta. Asserts nothing.

    python bench/drainage_layer.py --levels 0 1 2 3 --days 0 10 --json out/drainage.json \
        --figure out/drainage.png
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

_ROOT = Path(__file__).resolve().parents[1]
if str(_ROOT) not in sys.path:
    sys.path.insert(0, str(_ROOT))

#: distance bins from the nearest drained node (mm)
EDGES_MM = (0.0, 0.1, 0.25, 0.5, 1.0, 2.0, 4.0, np.inf)


def boundary_layer_mm(E_mpa: float, nu: float, k_mm4: float, ramp_s: float) -> float:
    """sqrt(c T): c = k H_A (mm^2/s) with k in mm^4/(N s), E in MPa."""
    H_A = E_mpa * (1 - nu) / ((1 + nu) * (1 - 2 * nu))
    return float(np.sqrt(k_mm4 * H_A * ramp_s))


def run_level(level: int, origin: str, days: list[int], solver: str) -> dict:
    from scipy.spatial import cKDTree

    from tcallus.config import Config
    from tcallus.healing import geometry as geo
    from tcallus.healing.simulation import HealingSimulation

    cfg = Config.default().replace(**{"model.origin": origin, "model.level": level,
                                      "model.max_days": max(days), "solver.name": solver,
                                      "equilibrium.enabled": False})
    t0 = time.perf_counter()
    sim = HealingSimulation(cfg)
    grid, gm = sim.grid, sim.geometry
    R, Z = grid.node_coords()
    drained = gm.drained_nodes
    drained = drained.reshape(R.shape) if drained.dtype == bool else np.isin(
        np.arange(R.size), drained).reshape(R.shape)
    # the cortex-callus interface: nodes of both a cortex and a regulated element
    def touched(mask):
        n = np.zeros(R.shape, dtype=bool)
        n[:-1, :-1] |= mask
        n[1:, :-1] |= mask
        n[1:, 1:] |= mask
        n[:-1, 1:] |= mask
        return n

    interface = touched(gm.region == geo.CORTEX) & touched(sim.regulated)
    rc, zc = grid.element_centres()
    xy = np.stack([rc.ravel(), zc.ravel()], axis=1)
    dist = {name: cKDTree(np.stack([R[nodes], Z[nodes]], axis=1)).query(xy)[0].reshape(rc.shape)
            for name, nodes in (("drained", drained), ("cortex", interface))}
    st = sim.initial_state()
    snaps = {}
    while st.day < max(days):
        res = sim.advance(st)
        if res.day in days:
            f = res.fields
            snaps[res.day] = {"gamma": f["octahedral_shear_strain"].copy(),
                              "v": f["fluid_velocity_um_s"].copy(),
                              "code": f["tissue_code"].copy()}
    E, nu, k, _ = sim.table
    from tcallus.healing.tissues import TissueCode

    g = int(TissueCode.GRANULATION)
    return {"level": level, "elements": int(grid.n_active), "h_mm": float(gm.h),
            "seconds": time.perf_counter() - t0, "grid": grid, "region_mask": sim.regulated,
            "volumes": sim.volumes, "distance": dist, "snaps": snaps,
            "params": sim.rule.params,
            "delta_mm": boundary_layer_mm(float(E[g]), float(nu[g]), float(k[g]),
                                          float(cfg.loading.ramp_time)),
            "centres": (rc, zc), "element_index": gm.element_index}


def bin_stats(lv: dict, day: int, finer: dict | None, source: str) -> list[dict]:
    s = lv["snaps"][day]
    m = lv["region_mask"]
    V = lv["volumes"]
    a, b = lv["params"].a, lv["params"].b_um_per_s
    ga, vb = s["gamma"] / a, s["v"] / b
    differs = None
    if finer is not None:
        rc, zc = lv["centres"]
        fcode = finer["snaps"][day]["code"]
        differs = np.zeros(m.shape, dtype=bool)
        for i, j in zip(*np.nonzero(m)):
            fi, fj = finer["element_index"](float(rc[i, j]), float(zc[i, j]))
            differs[i, j] = fcode[fi, fj] != s["code"][i, j]
    rows = []
    total = V[m].sum()
    for lo, hi in zip(EDGES_MM[:-1], EDGES_MM[1:]):
        sel = m & (lv["distance"][source] >= lo) & (lv["distance"][source] < hi)
        if not sel.any():
            continue
        w = V[sel] / V[sel].sum()
        rows.append({
            "from": source, "level": lv["level"], "day": day, "bin_mm": [lo, hi],
            "elements": int(sel.sum()),
            "volume_share": float(V[sel].sum() / total),
            "gamma_over_a": float(np.sum(w * ga[sel])), "v_over_b": float(np.sum(w * vb[sel])),
            "v_max_um_s": float(s["v"][sel].max()),
            "fluid_dominated_share": float(np.sum(w * (vb[sel] > ga[sel]))),
            "class_differs_from_finer": None if differs is None else float(np.sum(w * differs[sel])),
        })
    return rows


def figure(levels: list[dict], rows: list[dict], path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    days = sorted({r["day"] for r in rows})
    sources = ("drained", "cortex")
    fig, axes = plt.subplots(len(sources), len(days), figsize=(5.5 * len(days), 4.2 * len(sources)),
                             squeeze=False)
    for (si, source), (di, day) in ((x, y) for x in enumerate(sources) for y in enumerate(days)):
        ax = axes[si, di]
        for lv in levels:
            rr = [r for r in rows if r["day"] == day and r["level"] == lv["level"]
                  and r["from"] == source]
            x = [np.sqrt(max(r["bin_mm"][0], 0.03) * min(r["bin_mm"][1], 8.0)) for r in rr]
            ln, = ax.plot(x, [r["v_over_b"] for r in rr], "o-",
                          label=f"L{lv['level']} v/b (h {lv['h_mm']:.3g} mm)")
            ax.plot(x, [r["gamma_over_a"] for r in rr], "s--", color=ln.get_color(),
                    label=f"L{lv['level']} gamma/a")
        if source == "drained":
            ax.axvline(levels[0]["delta_mm"], color="k", lw=0.8, ls=":")
            ax.text(levels[0]["delta_mm"], ax.get_ylim()[1], " sqrt(cT)", va="top", fontsize=8)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(f"distance of element centre from the nearest {source} node (mm)")
        ax.set_ylabel("stimulus term (-), volume-weighted mean per bin")
        ax.set_title(f"day {day}, by distance from the {source} nodes")
        ax.legend(fontsize=7)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--levels", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--days", type=int, nargs="+", default=[0, 10])
    ap.add_argument("--origin", default="soft_tissue")
    ap.add_argument("--solver", default="direct")
    ap.add_argument("--arch", default="cpu")
    ap.add_argument("--json")
    ap.add_argument("--figure")
    a = ap.parse_args(argv)
    from tcallus import runtime

    runtime.init(a.arch)
    levels = []
    for L in sorted(a.levels):
        lv = run_level(L, a.origin, sorted(a.days), a.solver)
        print(f"L{L}: {lv['elements']} elements, near-field h {lv['h_mm']:.4g} mm, "
              f"{lv['seconds']:.0f} s; day-0 tissue boundary layer sqrt(cT) = "
              f"{lv['delta_mm']:.3f} mm (h / delta = {lv['h_mm'] / lv['delta_mm']:.2f})", flush=True)
        levels.append(lv)
    rows = []
    for i, lv in enumerate(levels):
        finer = levels[i + 1] if i + 1 < len(levels) else None
        for source in ("drained", "cortex"):
            for day in sorted(a.days):
                rows.extend(bin_stats(lv, day, finer, source))
    rows.sort(key=lambda r: (r["from"], r["day"], r["level"]))
    head = ("| from | day | L | distance mm | elements | volume | gamma/a | v/b | v max um/s | "
            "fluid-dominated | class differs from L+1 |")
    print(head)
    print("|---" * (head.count("|") - 1) + "|")
    for r in rows:
        lo, hi = r["bin_mm"]
        d = r["class_differs_from_finer"]
        print(f"| {r['from']} | {r['day']} | {r['level']} | {lo:g}-{hi:g} | {r['elements']} | "
              f"{r['volume_share']:.3f} | {r['gamma_over_a']:.3f} | {r['v_over_b']:.3f} | "
              f"{r['v_max_um_s']:.3g} | {r['fluid_dominated_share']:.3f} | "
              f"{'-' if d is None else f'{d:.3f}'} |")
    if a.json:
        Path(a.json).parent.mkdir(parents=True, exist_ok=True)
        with open(a.json, "w") as f:
            json.dump({"levels": [{k: lv[k] for k in ("level", "elements", "h_mm", "seconds",
                                                       "delta_mm")} for lv in levels],
                       "bins": rows}, f, indent=2)
    if a.figure:
        figure(levels, rows, a.figure)
    return rows


if __name__ == "__main__":
    main()
