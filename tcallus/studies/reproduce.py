"""``tcallus reproduce``: the paper's five cell-origin scenarios and its figures.

Runs soft_tissue, periosteum, marrow, all and instant (each into its own run
folder under DIR), then writes montages like the paper's figures
(``fig6_tissue_maps.png``, ``fig7_8_stimuli_all.png``, ``fig9_ifs.png``) and
``reproduce.json`` with each scenario's initial IFS, day IFS < 0.01 and
bridging day next to the paper's statements.

Each scenario is a case of the study runner (:mod:`tcallus.studies.runner`,
the one ``tcallus sweep`` uses): with ``jobs > 1`` they run in that many
worker processes of a local pool (spawned, one Taichi runtime each, one CPU
thread each), with ``scheduler`` on a Dask cluster, with ``jobs = 1`` one
after another in this process. A rerun skips the scenario folders that hold
a finished run of the same configuration and resumes killed ones. The
montages are built from the run folders on disk, so they are the same
whichever way the scenarios ran.
"""
from __future__ import annotations

import contextlib
import json
import logging
import os
import time
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ..healing.cells import ORIGINS as SCENARIOS  # the paper's five scenarios: one per origin
from ..healing.materials import FRACTION_NAMES
from ..io.writers import read_history
from ..plot import figures
from ..plot.replot import choose_map_days, saved_days

log = logging.getLogger(__name__)

PAPER = {
    "soft_tissue": "initial IFS 0.15; IFS < 0.01 within 7 iterations; bridging ~iteration 11",
    "periosteum": "> 50 % longer than soft tissue to IFS < 0.01",
    "marrow": "about 4x longer than soft tissue to IFS < 0.01",
    "all": "external and internal callus, two ossification fronts",
    "instant": "fastest; larger intramembranous region; fibrous tissue in the gap",
}


def default_jobs(n_scenarios: int) -> int:
    from .. import runtime

    if not runtime.on_cpu():
        return 1  # one accelerator: run scenarios one after another
    return max(1, min(n_scenarios, os.cpu_count() or 1))


def reproduce(config, out: Path, command_line: str = "", quiet: bool = False,
              scenarios=SCENARIOS, jobs: int | None = None, scheduler: str | None = None) -> dict:
    """Run ``scenarios`` into ``out/<scenario>`` on the study runner, then the table and figures.

    ``jobs``: worker processes of the local pool (default :func:`default_jobs`;
    1 runs the scenarios one after another in this process, with its Taichi
    runtime). ``scheduler``: the address of a Dask scheduler instead (needs
    Dask). A finished scenario folder of the same configuration is skipped, a
    killed one resumed, one of another configuration replaced.
    """
    from .runner import StudyCase, StudyProgress, run_cases

    out = Path(out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    scenarios = list(scenarios)
    jobs = default_jobs(len(scenarios)) if jobs is None else int(jobs)
    if jobs < 1:
        raise ValueError(f"jobs={jobs}: must be >= 1")
    t0 = time.perf_counter()
    cases = [StudyCase(n, config.replace(**{"model.origin": n}), out / n) for n in scenarios]
    results: dict[str, dict] = {}
    progress = StudyProgress(len(cases), quiet=quiet, label="reproduce")

    def on_result(name, res):
        results[name] = res
        progress.end(name, res["status"], res.get("seconds"), res.get("error") or "")
        log.info("scenario %s %s: IFS < 0.01 on day %s", name,
                 "skipped (finished earlier)" if res.get("action") == "skipped" else res["status"],
                 res.get("summary", {}).get("day_ifs_below_0.01"))

    in_process = jobs == 1 and not scheduler
    if not in_process:
        log.info("running %d scenarios in %s", len(scenarios),
                 f"worker processes of {scheduler}" if scheduler else f"{jobs} worker processes")
    own: list = []
    try:
        run_cases(cases, on_result, backend="dask" if scheduler else "local", scheduler=scheduler,
                  workers=jobs, threads=None if in_process else 1, arch=None if in_process else "cpu",
                  rerun_changed=True, command_line=command_line, progress=progress,
                  label="reproduce", case_command_line=False, in_process=in_process,
                  quiet=quiet, own=own)
    finally:
        progress.close()
        for obj in own:
            with contextlib.suppress(Exception):
                obj.close()
    bad = [f"{n}: {r['status']}{' (' + r['error'] + ')' if r.get('error') else ''}"
           for n, r in results.items() if r["status"] != "finished"]
    if bad:
        from ..healing.simulation import SimulationError

        raise SimulationError("reproduce: not every scenario finished: " + "; ".join(bad))
    summaries = {n: results[n]["summary"] for n in scenarios}
    wall = time.perf_counter() - t0
    table = []
    t_soft = summaries.get("soft_tissue", {}).get("day_ifs_below_0.01")
    for name in scenarios:
        s = summaries[name]
        d = s["day_ifs_below_0.01"]
        table.append({
            "scenario": name, "ifs_initial": s["ifs_initial"], "day_ifs_below_0.01": d,
            "bridging_day": s["bridging_day"], "days_run": s["days_run"],
            "ratio_to_soft_tissue": (d / t_soft) if (d and t_soft) else None,
            "paper": PAPER.get(name, ""), "wall_seconds": s.get("wall_seconds_this_session"),
        })
    write_montages(out, scenarios, config.output.map_days)
    result = {"scenarios": table, "jobs": jobs, "wall_seconds": wall}
    (out / "reproduce.json").write_text(json.dumps(result, indent=2) + "\n")
    return result


def format_table(result: dict) -> str:
    def f(x, fmt="{:.3f}"):
        return "-" if x is None else (fmt.format(x) if isinstance(x, float) else str(x))

    lines = [f"{'scenario':12s} {'IFS day0':>9s} {'IFS<0.01':>9s} {'bridged':>8s} {'x soft':>7s}  paper"]
    for r in result["scenarios"]:
        lines.append(f"{r['scenario']:12s} {f(r['ifs_initial']):>9s} {f(r['day_ifs_below_0.01']):>9s} "
                     f"{f(r['bridging_day']):>8s} {f(r['ratio_to_soft_tissue'], '{:.2f}'):>7s}  {r['paper']}")
    return "\n".join(lines)


def _maps(folder: Path, map_days) -> list[tuple[int, dict, dict]]:
    """(day, fractions, grid arrays) of the saved map days and the last day."""
    want = choose_map_days(saved_days(folder), map_days)
    out = []
    for d in want:
        with np.load(folder / "fields" / f"day_{d:04d}.npz") as z:
            out.append((d, {t: z[f"fraction_{t}"] for t in FRACTION_NAMES},
                        {k: z[k] for k in ("r_nodes", "z_nodes", "region")}))
    return out


def write_montages(out: Path, scenarios, map_days) -> None:
    out = Path(out)
    maps = {n: _maps(out / n, map_days) for n in scenarios}
    ncol = max((len(m) for m in maps.values()), default=0)
    if ncol:
        fig = Figure(figsize=(2.0 * ncol + 1.8, 3.3 * len(scenarios)), dpi=110)
        axes = fig.subplots(len(scenarios), ncol, squeeze=False)
        for row, name in zip(axes, scenarios):
            for ax, (day, fr, g) in zip(row, maps[name]):
                figures.draw_tissue_map(ax, g["r_nodes"], g["z_nodes"], g["region"], fr,
                                        title=f"{name}: day {day}")
                ax.set_ylim(0, min(g["z_nodes"][-1], 50.0))
            for ax in row[len(maps[name]):]:
                ax.set_visible(False)
        fig.legend(handles=figures.tissue_legend_handles(), loc="upper right", fontsize=8)
        fig.tight_layout(rect=(0, 0, 0.88, 1))
        FigureCanvasAgg(fig)
        fig.savefig(out / "fig6_tissue_maps.png")
    rows = {n: read_history(out / n / "history.csv") for n in scenarios}
    if "all" in rows:
        probes = sorted({k[len("probe_"):-len("_gamma")] for k in rows["all"][0]
                         if k.startswith("probe_") and k.endswith("_gamma")})
        figures.plot_probe_stimuli(rows["all"], out / "fig7_8_stimuli_all.png", probes)
    curves = {n: ([r["day"] for r in rows[n]], [r["ifs"] for r in rows[n]])
              for n in scenarios if n in ("soft_tissue", "periosteum", "marrow")}
    if curves:
        figures.plot_ifs(curves, out / "fig9_ifs.png", title="Interfragmentary strain (cf. Fig. 9)")
    figures.plot_ifs({n: ([r["day"] for r in rows[n]], [r["ifs"] for r in rows[n]]) for n in scenarios},
                     out / "ifs_all_scenarios.png")
