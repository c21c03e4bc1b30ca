"""Results of a sweep: ``results.csv`` (one row per case) and the study's figures.

Rows are read back from the case folders (``summary.json``, ``history.csv``,
``sweep_case.json``), so they are the same whether a case ran now or in an
earlier, interrupted session. Columns::

    case, <each varied key>, status, ifs_initial, day_ifs_below_0.01,
    bridging_day, days_run, ifs_final,
    callus_bone_dayD, callus_cartilage_dayD, callus_fibrous_dayD  (each day D of [results] days),
    seconds, attempts, folder, error

``status``: finished, failed, running (an unfinished folder: the client was
stopped) or pending (not started). Tissue fractions are volume fractions of
the whole callus region (``callus_*`` of history.csv; bone = immature +
mature); empty if the run did not reach day D, except that a run stopped at
equilibrium reports its last (settled) day. ``seconds``: wall time of the
case's attempts that ran to their end (a killed attempt is not counted);
``attempts``: how many times the case was started.

Figures (``figures/``): ``healing_time_<key>.png`` (day IFS < 0.01 against
each varied parameter, one line per combination of the other varied values
where there are few; open markers: not below 0.01 by the last day; red
crosses at 0: failed cases) and
``ifs_<key>.png`` (IFS against day of every case, coloured by that key's value).
"""
from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Iterable, Mapping, Sequence

from .spec import Case, format_value
from ..studies.case import folder_state, read_record, read_summary

__all__ = ["SUMMARY_COLUMNS", "TISSUES", "columns", "case_row", "cell_text", "write_results",
           "read_results", "plot_healing_time", "plot_ifs_curves", "write_figures"]

SUMMARY_COLUMNS = ("ifs_initial", "day_ifs_below_0.01", "bridging_day", "days_run", "ifs_final")
#: tissue columns: name -> history.csv columns summed
TISSUES = {"bone": ("callus_immature_bone", "callus_mature_bone"),
           "cartilage": ("callus_cartilage",), "fibrous": ("callus_fibrous",)}


def columns(keys: Sequence[str], days: Sequence[int]) -> list[str]:
    cols = ["case", *keys, "status", *SUMMARY_COLUMNS]
    for d in days:
        cols += [f"callus_{t}_day{d}" for t in TISSUES]
    return cols + ["seconds", "attempts", "folder", "error"]


def _history(folder: Path) -> list[dict]:
    from ..io.writers import read_history

    path = Path(folder) / "history.csv"
    try:
        return read_history(path) if path.exists() else []
    except (OSError, ValueError, KeyError):
        return []


def case_row(case: Case, folder: Path, days: Sequence[int], outcome: Mapping | None = None,
             history: list[dict] | None = None) -> dict:
    """The results.csv row of ``case`` from its folder (``outcome``: the task's
    return value or the client's record of a lost task, if any)."""
    folder = Path(folder)
    state = folder_state(folder, case.config_hash)
    summary = read_summary(folder) if state != "changed" else {}
    record = read_record(folder)
    attempts = record["attempts"]
    row = {"case": case.name, **case.values, "folder": folder.name}
    status = summary.get("status")
    error = summary.get("error")
    if status == "running" or status is None:
        last = attempts[-1] if attempts else {}
        if outcome is not None and outcome.get("status") == "failed":
            status, error = "failed", outcome.get("error")
        elif last.get("status") == "failed":
            status, error = "failed", last.get("error")
        else:
            status = "running" if status == "running" else "pending"
    if state == "changed":
        status, error = "failed", (outcome or {}).get("error") or "folder holds another configuration"
    row["status"] = status
    row["error"] = error or ""
    for k in SUMMARY_COLUMNS:
        row[k] = summary.get(k)
    rows = _history(folder) if history is None else history
    by_day = {int(r["day"]): r for r in rows}
    settled = (status == "finished" and rows
               and int(rows[-1]["day"]) < case.config.model.max_days)
    for d in days:
        r = by_day.get(d)
        if r is None and settled and d > int(rows[-1]["day"]):
            r = rows[-1]
        for t, cols in TISSUES.items():
            row[f"callus_{t}_day{d}"] = None if r is None else float(
                f"{sum(r.get(c, math.nan) for c in cols):.10g}")
    done = [a["seconds"] for a in attempts if a.get("seconds") is not None]
    row["seconds"] = round(sum(done), 3) if done else None
    row["attempts"] = len(attempts)
    return row


def cell_text(v) -> str:
    """A value as it is written into the CSV files (floats with full precision)."""
    if v is None:
        return ""
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(v)
    if isinstance(v, (bool, tuple, list)):
        return format_value(v)
    return str(v)


def write_results(path: Path, keys: Sequence[str], days: Sequence[int], rows: Iterable[dict]) -> Path:
    """Write ``results.csv`` atomically (also while the sweep runs)."""
    from ..io.writers import atomic_write_text

    cols = columns(keys, days)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({c: cell_text(r.get(c)) for c in cols})
    atomic_write_text(Path(path), buf.getvalue())
    return Path(path)


def read_results(path: Path) -> list[dict]:
    """``results.csv`` as a list of dicts of strings."""
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


# ---------------------------------------------------------------------------
# figures (matplotlib object API, Agg)
# ---------------------------------------------------------------------------
def _numeric(values) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def _positions(values):
    """x positions of the values: the numbers, or category indexes with labels."""
    if _numeric(values):
        return [float(v) for v in values], None
    cats = list(dict.fromkeys(format_value(v) for v in values))
    return [float(cats.index(format_value(v))) for v in values], cats


def _save(fig, path: Path) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    path.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(fig)
    fig.savefig(path)
    return path


def _file_key(key: str) -> str:
    return key.replace(".", "_")


def plot_healing_time(cases: Sequence[Case], rows: Sequence[dict], keys: Sequence[str],
                      out_dir: Path, title: str = "") -> list[Path]:
    """``healing_time_<key>.png``: day IFS < 0.01 against each varied key.

    A grid draws one line per combination of the other keys (when there are
    at most 8); otherwise points, coloured by the other key if there is one.
    """
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure

    paths = []
    by_case = {r["case"]: r for r in rows}
    for key in keys:
        others = [k for k in keys if k != key]
        groups: dict[tuple, list] = {}
        for c in cases:
            groups.setdefault(tuple(c.values[k] for k in others), []).append(c)
        as_lines = len(groups) <= 8 and all(len(g) > 1 for g in groups.values())
        xs_all, cats = _positions([c.values[key] for c in cases])
        xpos = {c.name: x for c, x in zip(cases, xs_all)}
        fig = Figure(figsize=(5.8, 4.0), dpi=110)
        ax = fig.subplots()
        sm = None
        if not as_lines and len(others) == 1 and _numeric([c.values[others[0]] for c in cases]):
            ov = [c.values[others[0]] for c in cases]
            sm = ScalarMappable(norm=Normalize(min(ov), max(ov)), cmap=colormaps["viridis"])
        for gi, (gvals, members) in enumerate(groups.items()):
            if as_lines:
                colour = f"C{gi % 10}"
            elif sm is not None:
                colour = sm.to_rgba(gvals[0])
            else:
                colour = "C0"
            label = (", ".join(f"{k}={format_value(v)}" for k, v in zip(others, gvals)) or None
                     if as_lines else None)
            rs = [(c, by_case.get(c.name, {})) for c in members]
            healed = sorted((xpos[c.name], r["day_ifs_below_0.01"]) for c, r in rs
                            if r.get("day_ifs_below_0.01") is not None)
            open_ = [(xpos[c.name], r["days_run"]) for c, r in rs
                     if r.get("status") == "finished" and r.get("day_ifs_below_0.01") is None]
            failed = [xpos[c.name] for c, r in rs if r.get("status") == "failed"]
            if failed:
                ax.plot(failed, [0] * len(failed), "x", color="C3", ms=8, mew=2)
            if healed:
                x, y = zip(*healed)
                ax.plot(x, y, "-o" if as_lines else "o", color=colour, label=label, ms=5)
            if open_:
                x, y = zip(*open_)
                ax.plot(x, y, "^", mfc="none", color=colour, ms=7)
        if any(r.get("status") == "finished" and r.get("day_ifs_below_0.01") is None
               for r in rows):
            ax.plot([], [], "^", mfc="none", color="0.3", label="IFS not < 0.01 by the last day")
        if any(r.get("status") == "failed" for r in rows):
            ax.plot([], [], "x", color="C3", ms=8, mew=2, label="failed (error in results.csv)")
        if cats is not None:
            ax.set_xticks(range(len(cats)), cats)
        if sm is not None:
            fig.colorbar(sm, ax=ax, label=others[0])
        ax.set_xlabel(key)
        ax.set_ylabel("healing time: day IFS < 0.01")
        ax.set_title(title or f"healing time against {key}", fontsize=10)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
        fig.tight_layout()
        paths.append(_save(fig, Path(out_dir) / f"healing_time_{_file_key(key)}.png"))
    return paths


def plot_ifs_curves(cases: Sequence[Case], histories: Mapping[str, list], keys: Sequence[str],
                    out_dir: Path, title: str = "") -> list[Path]:
    """``ifs_<key>.png``: IFS against day of every case, coloured by ``key``'s value."""
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import LogNorm, Normalize
    from matplotlib.figure import Figure

    paths = []
    for key in keys:
        vals = [c.values[key] for c in cases]
        fig = Figure(figsize=(6.2, 4.0), dpi=110)
        ax = fig.subplots()
        numeric = _numeric(vals) and len(set(vals)) > 1
        if numeric:
            lo, hi = min(vals), max(vals)
            norm = LogNorm(lo, hi) if lo > 0 and hi / lo > 20 else Normalize(lo, hi)
            cmap = colormaps["viridis"]
            colour = lambda v: cmap(norm(v))  # noqa: E731
        else:
            cats = list(dict.fromkeys(format_value(v) for v in vals))
            colour = lambda v: f"C{cats.index(format_value(v)) % 10}"  # noqa: E731
        labelled = set()
        for c in cases:
            h = histories.get(c.name) or []
            if not h:
                continue
            v = c.values[key]
            lab = None
            if not numeric and format_value(v) not in labelled:
                lab = format_value(v)
                labelled.add(lab)
            ax.plot([r["day"] for r in h], [max(r["ifs"], 1e-6) for r in h], color=colour(v),
                    lw=1.2, label=lab)
        ax.axhline(0.01, color="0.4", ls="--", lw=0.8)
        ax.set_yscale("log")
        ax.set_xlabel("day")
        ax.set_ylabel("interfragmentary strain")
        ax.set_title(title or f"IFS coloured by {key}", fontsize=10)
        ax.grid(alpha=0.3, which="both")
        if numeric:
            sm = ScalarMappable(norm=norm, cmap=cmap)
            fig.colorbar(sm, ax=ax, label=key)
        elif labelled:
            ax.legend(fontsize=7, title=key)
        fig.tight_layout()
        paths.append(_save(fig, Path(out_dir) / f"ifs_{_file_key(key)}.png"))
    return paths


def write_figures(cases: Sequence[Case], rows: Sequence[dict], keys: Sequence[str], out: Path,
                  histories: Mapping[str, list] | None = None, title: str = "") -> list[Path]:
    """Both figure families into ``out/figures``."""
    folder = Path(out)
    if histories is None:
        histories = {c.name: _history(folder / c.name) for c in cases}
    fig_dir = folder / "figures"
    return (plot_healing_time(cases, rows, keys, fig_dir, title)
            + plot_ifs_curves(cases, histories, keys, fig_dir, title))
