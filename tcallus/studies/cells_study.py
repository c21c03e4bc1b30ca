"""What the cell models change: the paper's five origins with diffusion, proliferation, lineages.

For each cell model, ``tcallus reproduce`` (the five origins, their figures)
runs into ``OUT/<model>``; then, per origin, the table gives the initial IFS,
the day IFS < 0.01, the bridging day, and the share of callus elements whose
tissue class (the largest tissue fraction of the element) matches the
diffusion-only run on days 5, 10 and 20 (the paper's expectation that
proliferation "would not change the patterns fundamentally"). Written to
``OUT/cells_study.json`` by :func:`run_study`; its command line is
``tcallus cells-study OUT [--set k=v ...]`` (:mod:`tcallus.cli.studies`).
"""
from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np

from ..healing.cells import ORIGINS
from ..healing.materials import FRACTION_NAMES

log = logging.getLogger(__name__)

MODELS = ("diffusion", "proliferation", "lineages")
COMPARE_DAYS = (5, 10, 20)


def tissue_class(folder: Path, day: int) -> tuple[np.ndarray, np.ndarray] | None:
    """(class index into FRACTION_NAMES per element, callus mask) of a saved day, or None."""
    path = Path(folder) / "fields" / f"day_{day:04d}.npz"
    if not path.exists():
        return None
    with np.load(path) as z:
        fr = np.stack([np.asarray(z[f"fraction_{k}"], dtype=float) for k in FRACTION_NAMES])
    callus = fr.sum(axis=0) > 0.5  # fractions are zero outside the callus
    return np.argmax(fr, axis=0), callus


def class_match(a: Path, b: Path, day: int) -> float | None:
    """Share of callus elements with the same tissue class in run folders a and b on ``day``."""
    ca, cb = tissue_class(a, day), tissue_class(b, day)
    if ca is None or cb is None:
        return None
    m = ca[1] & cb[1]
    return float(np.mean(ca[0][m] == cb[0][m]))


def table(out: Path, models=MODELS, origins=ORIGINS) -> list[dict]:
    rows = []
    for model in models:
        for origin in origins:
            folder = Path(out) / model / origin
            s = json.loads((folder / "summary.json").read_text())
            row = {"model": model, "origin": origin, "ifs_initial": s["ifs_initial"],
                   "day_ifs_below_0.01": s["day_ifs_below_0.01"],
                   "bridging_day": s["bridging_day"], "days_run": s["days_run"]}
            for d in COMPARE_DAYS:
                row[f"match_day_{d}"] = class_match(folder, Path(out) / "diffusion" / origin, d)
            rows.append(row)
    return rows


def format_markdown(rows: list[dict]) -> str:
    def f(x, fmt="{:.3f}"):
        return "-" if x is None else (fmt.format(x) if isinstance(x, float) else str(x))

    head = ("| model | origin | IFS day 0 | day IFS < 0.01 | bridging day | "
            + " | ".join(f"match day {d}" for d in COMPARE_DAYS) + " |")
    lines = [head, "|" + "---|" * (5 + len(COMPARE_DAYS))]
    for r in rows:
        lines.append(f"| {r['model']} | {r['origin']} | {f(r['ifs_initial'])} | "
                     f"{f(r['day_ifs_below_0.01'])} | {f(r['bridging_day'])} | "
                     + " | ".join(f(r[f'match_day_{d}'], '{:.2f}') for d in COMPARE_DAYS) + " |")
    return "\n".join(lines)


def run_study(config, out: Path, models=MODELS, jobs: int | None = 1,
              table_only: bool = False) -> list[dict]:
    """``tcallus reproduce`` of ``config`` for each cell model of ``models`` into
    ``out/<model>`` (skipped with ``table_only``: the folders are there), then the
    table (:func:`table`), also written to ``out/cells_study.json``. The Taichi runtime
    must be initialised (entry points do it)."""
    from .reproduce import reproduce

    out = Path(out)
    if not table_only:
        for model in models:
            reproduce(config.replace({"cells.model": model}), out / model, quiet=True,
                      jobs=jobs)
    rows = table(out, models=models)
    (out / "cells_study.json").write_text(json.dumps(rows, indent=2) + "\n")
    return rows
