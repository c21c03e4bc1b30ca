"""``tcallus plot DIR``: regenerate a run folder's figures from its saved files.

Reads ``history.csv``, ``config.toml`` and ``fields/day_*.npz`` only (no
recomputation, no Taichi): tissue maps of the map days (Fig. 6 style), their
animation over every saved day (``tissue_maps.gif``), IFS against day
(Fig. 9) and probe stimuli (Figs 7-8). Works from a lean folder (fields of
some days only, float32): the map days and the last day are always saved.
"""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from ..healing.materials import FRACTION_NAMES
from ..io.writers import read_history
from . import figures

log = logging.getLogger(__name__)


def load_day(folder: Path, day: int) -> dict:
    """Fields of one saved day as a dict of arrays (units: ``output.FIELD_UNITS``)."""
    f = Path(folder) / "fields" / f"day_{day:04d}.npz"
    if not f.exists():
        raise FileNotFoundError(f"{f}: no saved fields for day {day}")
    with np.load(f) as z:
        return {k: z[k] for k in z.files}


def section(day: dict) -> dict:
    """The fields of a saved day as the tissue maps draw them, on (r, z): a 2D day as
    saved; a 3D day (``x_nodes`` saved) on its y-z section, the voxel layer x = 0+ (r ->
    y; the whole y range of a half or full model, so a bending case shows both sides), so
    2D and 3D maps read alike."""
    if "x_nodes" not in day:
        return day
    i0 = int(np.searchsorted(day["x_nodes"], 0.0, side="right") - 1)
    out = {"r_nodes": day["y_nodes"], "z_nodes": day["z_nodes"]}
    for k, v in day.items():
        if k not in out and np.ndim(v) == 3:
            out[k] = v[i0]
        elif k not in out and k not in ("x_nodes", "y_nodes"):
            out[k] = v
    return out


def gap_section(day: dict, z: float) -> dict:
    """A 3D day's fields on the cross-section (x, y) through the voxel layer at height
    ``z`` (mm), as :func:`section` gives them (r -> x, z -> y)."""
    k = int(np.clip(np.searchsorted(day["z_nodes"], z, side="right") - 1, 0,
                    day["z_nodes"].size - 2))
    out = {"r_nodes": day["x_nodes"], "z_nodes": day["y_nodes"]}
    for key, v in day.items():
        if key not in out and np.ndim(v) == 3:
            out[key] = v[:, :, k]
        elif key not in out and key not in ("x_nodes", "y_nodes", "z_nodes"):
            out[key] = v
    return out


def choose_map_days(saved, wanted=None, max_maps: int | None = None) -> list[int]:
    """The days of a run's tissue maps, the one rule of ``tcallus plot``, ``compare`` and
    ``reproduce``: the ``wanted`` days (e.g. ``output.map_days``) among the ``saved``
    ones plus the last saved day, in order; ``wanted`` None: every saved day. More than
    ``max_maps`` (None: no limit): ``max_maps`` of them, evenly spread (first and last
    kept)."""
    saved = sorted(set(int(d) for d in saved))
    if not saved:
        return []
    days = saved if wanted is None else sorted((set(wanted) & set(saved)) | {saved[-1]})
    if max_maps is not None and len(days) > max_maps:
        idx = np.unique(np.linspace(0, len(days) - 1, max_maps).round().astype(int))
        days = [days[i] for i in idx]
    return days


def saved_days(folder: Path) -> list[int]:
    return sorted(int(p.stem[4:]) for p in (Path(folder) / "fields").glob("day_*.npz")
                  if p.stem[4:].isdigit())


def run_settings(folder: Path) -> dict:
    """``map_days``, ``origin`` and ``z_max`` (mm: 2.5 external callus half-lengths)
    from the folder's config.toml; read leniently (keys missing in a folder of
    another tcallus version are None), since plotting validates nothing."""
    from ..config import tomllib

    path = Path(folder) / "config.toml"
    cfg = tomllib.loads(path.read_text()) if path.exists() else {}
    half = cfg.get("geometry", {}).get("external_callus_half_length")
    return {"map_days": cfg.get("output", {}).get("map_days"),
            "origin": cfg.get("model", {}).get("origin"),
            "z_max": 2.5 * half if half else None,
            "gap": cfg.get("geometry", {}).get("gap")}


def fractions_of(z: dict) -> dict:
    return {t: z[f"fraction_{t}"] for t in FRACTION_NAMES}


def replot(folder: Path, map_days=None, max_maps: int = 8, title: str | None = None,
           z_max: float | None = None, animation: bool = True) -> list[Path]:
    """Write the figures of run folder ``folder``; returns their paths.

    ``map_days`` None: the run's ``output.map_days`` that are saved plus the
    last saved day, else (no config.toml) ``max_maps`` saved days evenly
    spread. ``animation``: also ``figures/tissue_maps.gif`` of every saved day.
    """
    folder = Path(folder)
    hist = folder / "history.csv"
    if not hist.exists():
        raise FileNotFoundError(f"{folder}: not a tcallus run folder (no history.csv)")
    rows = read_history(hist)
    if not rows:
        raise ValueError(f"{hist}: no finished day recorded")
    days = saved_days(folder)
    if not days:
        raise FileNotFoundError(f"{folder}/fields: no saved day_*.npz fields")
    settings = run_settings(folder)
    title = title or settings["origin"] or folder.name
    if map_days is None:  # the run's output.map_days, all of them; without: max_maps days
        wanted = settings["map_days"]
        map_days = choose_map_days(days, wanted, None if wanted is not None else max_maps)
    last = load_day(folder, days[-1])
    grid = section(last)
    three_d = "x_nodes" in last
    if z_max is None and settings["z_max"]:
        z_max = min(float(grid["z_nodes"][-1]), settings["z_max"])
    maps = [(d, fractions_of(section(load_day(folder, d)))) for d in map_days]
    fig_dir = folder / "figures"
    labels = ("y (mm)", "z (mm)") if three_d else ("r (mm)", "z (mm)")
    out = [figures.plot_tissue_maps(maps, grid["r_nodes"], grid["z_nodes"], grid["region"],
                                    fig_dir / "tissue_maps.png",
                                    title=f"Tissue maps: {title}", z_max=z_max, labels=labels)]
    if animation:
        out.append(figures.animate_tissue_maps(
            days, lambda d: fractions_of(section(load_day(folder, d))), grid["r_nodes"],
            grid["z_nodes"],
            grid["region"], fig_dir / "tissue_maps.gif", title=title, z_max=z_max))
    if three_d:  # 3D: the cross-section through the gap, the movements
        zq = 0.25 * float(settings["gap"] or 0.0)
        sec = gap_section(last, zq)
        gmaps = [(d, fractions_of(gap_section(load_day(folder, d), zq))) for d in map_days]
        out.append(figures.plot_tissue_maps(
            gmaps, sec["r_nodes"], sec["z_nodes"], sec["region"], fig_dir / "gap_section.png",
            title=f"Tissue maps, cross-section at z = {zq:g} mm: {title}",
            labels=("x (mm)", "y (mm)")))
        moved = figures.plot_movements(rows, fig_dir / "movements.png")
        if moved is not None:
            out.append(moved)
    out.append(figures.plot_ifs({title: ([r["day"] for r in rows], [r["ifs"] for r in rows])},
                                fig_dir / "ifs.png"))
    probes = sorted({k[len("probe_"):-len("_gamma")] for k in rows[0]
                     if k.startswith("probe_") and k.endswith("_gamma")})
    out.append(figures.plot_probe_stimuli(rows, fig_dir / "probe_stimuli.png", probes))
    return out
