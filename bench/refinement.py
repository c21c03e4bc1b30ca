"""Refinement study of the whole healing model: is the answer converged, and how long does it take?

Runs the healing model (cells from all three origins, and from soft tissue) at
levels L0 (the paper's ~2,500 elements), L1 (x4), L2 (x16) and, where time
allows, L3 (x64). Prints and writes JSON: per level elements, dofs, seconds per
day (median), whole-run seconds, IFS at days 0, 5, 10, 20, the day IFS < 0.01,
callus tissue fractions at days 10 and 30, and the change of each from the
next-finer level. Figure: IFS curves per level and one tissue map per level.
Asserts nothing.

    python bench/refinement.py --levels 0 1 2 --days 40 --json out/refinement.json
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

import sys  # noqa: E402

_ROOT = Path(__file__).resolve().parents[1]
if str(_ROOT) not in sys.path:
    sys.path.insert(0, str(_ROOT))
from bench.memory import hwm_mb  # noqa: E402

IFS_DAYS = (0, 5, 10, 20)
FRACTION_DAYS = (10, 30)
FRACTIONS = ("fibrous", "cartilage", "immature_bone", "mature_bone")




def run_level(origin: str, level: int, days: int, solver: str, budget_s: float) -> dict:
    from tcallus.config import Config
    from tcallus.healing.simulation import HealingSimulation

    cfg = Config.default().replace(**{"model.origin": origin, "model.level": level,
                                      "model.max_days": days, "solver.name": solver,
                                      "equilibrium.enabled": False})
    t0 = time.perf_counter()
    sim = HealingSimulation(cfg)
    setup = time.perf_counter() - t0
    st = sim.initial_state()
    rows, secs, last = [], [], None
    t_run = time.perf_counter()
    while st.day < days:
        t = time.perf_counter()
        r = sim.advance(st)
        secs.append(time.perf_counter() - t)
        rows.append(r.row)
        last = r
        if time.perf_counter() - t_run > budget_s:
            break
    whole = time.perf_counter() - t0
    ifs = {d: rows[d]["ifs"] for d in IFS_DAYS if d < len(rows)}
    below = next((int(r["day"]) for r in rows if r["ifs"] < 0.01), None)
    fr = {d: {t: rows[d][f"callus_{t}"] for t in FRACTIONS} for d in FRACTION_DAYS if d < len(rows)}
    return {"origin": origin, "level": level, "elements": int(sim.grid.n_active),
            "dofs": int(sim.poro.system.n), "days_run": len(rows) - 1,
            "seconds_per_day_median": float(np.median(secs)), "setup_seconds": setup,
            "whole_run_seconds": whole, "ifs": ifs, "day_ifs_below_0.01": below,
            "callus_fractions": fr, "peak_rss_mb": hwm_mb(),
            "ifs_curve": [r["ifs"] for r in rows],
            "_map": (sim.grid.r_nodes, sim.grid.z_nodes, sim.region,
                     {k[len("fraction_"):]: v for k, v in last.fields.items() if k.startswith("fraction_")},
                     last.day)}


def add_changes(results: list[dict]) -> None:
    """Change of each quantity relative to the next-finer level of the same origin."""
    by = {(r["origin"], r["level"]): r for r in results}
    for r in results:
        f = by.get((r["origin"], r["level"] + 1))
        if f is None:
            continue
        ch = {"ifs": {d: abs(r["ifs"][d] - f["ifs"][d]) / abs(f["ifs"][d])
                      for d in r["ifs"] if d in f["ifs"]}}
        if r["day_ifs_below_0.01"] is not None and f["day_ifs_below_0.01"] is not None:
            ch["day_ifs_below_0.01"] = r["day_ifs_below_0.01"] - f["day_ifs_below_0.01"]
        ch["callus_fractions"] = {d: {t: r["callus_fractions"][d][t] - f["callus_fractions"][d][t]
                                      for t in FRACTIONS}
                                  for d in r["callus_fractions"] if d in f["callus_fractions"]}
        r["change_vs_finer"] = ch


def print_table(results: list[dict]) -> None:
    hdr = (f"{'origin':12s} {'L':>2s} {'elems':>7s} {'dofs':>7s} {'s/day':>7s} {'run s':>7s} "
           + " ".join(f"{'IFS d' + str(d):>8s}" for d in IFS_DAYS)
           + f" {'d<0.01':>6s} " + " ".join(f"{'bone d' + str(d):>8s}" for d in FRACTION_DAYS)
           + f" {'RSS MB':>7s}  change vs finer (IFS rel, d<0.01, bone d30)")
    print(hdr)
    for r in results:
        bone = {d: r["callus_fractions"][d]["immature_bone"] + r["callus_fractions"][d]["mature_bone"]
                for d in r["callus_fractions"]}
        ch = r.get("change_vs_finer")
        chs = ""
        if ch:
            ifsmax = max(ch["ifs"].values()) if ch["ifs"] else float("nan")
            b30 = ch["callus_fractions"].get(30)
            chs = (f"{ifsmax:.3f}, {ch.get('day_ifs_below_0.01', '-')}, "
                   + (f"{b30['immature_bone'] + b30['mature_bone']:+.3f}" if b30 else "-"))
        print(f"{r['origin']:12s} {r['level']:2d} {r['elements']:7d} {r['dofs']:7d} "
              f"{r['seconds_per_day_median']:7.3f} {r['whole_run_seconds']:7.1f} "
              + " ".join(f"{r['ifs'].get(d, float('nan')):8.4f}" for d in IFS_DAYS)
              + f" {str(r['day_ifs_below_0.01']):>6s} "
              + " ".join(f"{bone.get(d, float('nan')):8.3f}" for d in FRACTION_DAYS)
              + f" {r['peak_rss_mb']:7.0f}  {chs}")


def make_figure(results: list[dict], path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from tcallus.plot import figures

    origins = sorted({r["origin"] for r in results})
    levels = sorted({r["level"] for r in results})
    fig = Figure(figsize=(4 + 2.4 * len(levels), 3.6 * len(origins)), dpi=100)
    axes = fig.subplots(len(origins), 1 + len(levels), squeeze=False)
    for row, o in zip(axes, origins):
        for r in (r for r in results if r["origin"] == o):
            row[0].plot(range(len(r["ifs_curve"])), r["ifs_curve"], label=f"L{r['level']}")
            rn, zn, reg, fr, day = r["_map"]
            ax = row[1 + levels.index(r["level"])]
            figures.draw_tissue_map(ax, rn, zn, reg, fr, title=f"{o} L{r['level']} day {day}")
            ax.set_ylim(0, 40)
        row[0].set_title(f"IFS, {o}")
        row[0].set_xlabel("day")
        row[0].set_ylabel("IFS (-)")
        row[0].legend()
    fig.tight_layout()
    FigureCanvasAgg(fig)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--levels", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--origins", nargs="+", default=["all", "soft_tissue"])
    ap.add_argument("--days", type=int, default=40)
    ap.add_argument("--solver", default="direct")
    ap.add_argument("--budget", type=float, default=1800.0, help="seconds per (origin, level) run")
    ap.add_argument("--arch", default="cpu")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--figure", type=Path, default=Path("out/refinement.png"))
    a = ap.parse_args(argv)
    from tcallus import runtime

    runtime.init(a.arch, threads=a.threads)
    results = []
    for o in a.origins:
        for L in a.levels:
            r = run_level(o, L, a.days, a.solver, a.budget)
            results.append(r)
            print(f"# {o} L{L}: {r['elements']} elements, {r['seconds_per_day_median']:.3f} s/day", flush=True)
    add_changes(results)
    print_table(results)
    make_figure(results, a.figure)
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps([{k: v for k, v in r.items() if k != "_map"} for r in results],
                                     indent=2, default=str))
    return results


if __name__ == "__main__":
    main()
