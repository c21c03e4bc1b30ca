"""What large strain changes in the paper's results: small vs large (both laws).

Reads the folders of ``tcallus reproduce`` runs made with ``--set
mechanics.kinematics=small`` and ``large`` (``--set mechanics.solid=svk`` /
``neo-hookean``) and writes, into ``--out``:

* ``large_strain_table.md``: per scenario the IFS on day 0, the day IFS < 0.01, the
  bridging day of each variant beside the paper's statement, and each reproduce's
  wall time;
* ``large_strain_ifs.png``: the IFS curves of every variant on one figure (one panel
  per scenario);
* ``large_strain_maps_<scenario>.png``: the tissue maps of days 2, 11 and 15 side by
  side (rows: variants).

It reads finished run folders only (nothing is computed) and asserts nothing.

Usage::

    python bench/large_strain_study.py --run small=/tmp/lsrepro/small \\
        --run large-svk=/tmp/lsrepro/svk --run large-nh=/tmp/lsrepro/nh --out docs/figures
"""
import argparse
import json
import sys
from pathlib import Path

_ROOT = Path(__file__).resolve().parent.parent
if str(_ROOT) not in sys.path:
    sys.path.insert(0, str(_ROOT))

import numpy as np  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from tcallus.healing.materials import FRACTION_NAMES  # noqa: E402
from tcallus.io.writers import read_history  # noqa: E402
from tcallus.plot import figures  # noqa: E402
from tcallus.studies.reproduce import PAPER  # noqa: E402

MAP_DAYS = (2, 11, 15)
PAPER_NUMBERS = {"soft_tissue": ("0.15", "7", "11")}


def _f(x, fmt="{:.3f}"):
    return "-" if x is None else (fmt.format(x) if isinstance(x, float) else str(x))


def table(runs: dict[str, Path]) -> str:
    res = {k: json.loads((p / "reproduce.json").read_text()) for k, p in runs.items()}
    names = [r["scenario"] for r in next(iter(res.values()))["scenarios"]]
    head = "| scenario | " + " | ".join(f"{k}: IFS day 0 / day IFS < 0.01 / bridging"
                                         for k in runs) + " | paper |"
    lines = [head, "|" + "---|" * (len(runs) + 2)]
    for n in names:
        cells = []
        for k in runs:
            row = {r["scenario"]: r for r in res[k]["scenarios"]}.get(n)
            if row is None:
                cells.append("not run")
                continue
            cells.append(f"{_f(row['ifs_initial'])} / {_f(row['day_ifs_below_0.01'])} / "
                         f"{_f(row['bridging_day'])}")
        pap = PAPER.get(n, "")
        if n in PAPER_NUMBERS:
            a, b, c = PAPER_NUMBERS[n]
            pap = f"{a} / {b} / {c} ({pap})"
        lines.append(f"| {n} | " + " | ".join(cells) + f" | {pap} |")
    lines.append("")
    lines.append("| variant | reproduce wall time (s) | jobs |")
    lines.append("|---|---|---|")
    for k in runs:
        lines.append(f"| {k} | {res[k]['wall_seconds']:.0f} | {res[k]['jobs']} |")
    return "\n".join(lines) + "\n"


def ifs_figure(runs: dict[str, Path], path: Path) -> None:
    names = [r["scenario"] for r in json.loads(
        (next(iter(runs.values())) / "reproduce.json").read_text())["scenarios"]]
    fig = Figure(figsize=(3.2 * len(names), 3.4), dpi=110)
    axes = fig.subplots(1, len(names), squeeze=False)[0]
    styles = ["-", "--", ":", "-."]
    for ax, n in zip(axes, names):
        for (k, p), ls in zip(runs.items(), styles):
            f = p / n / "history.csv"
            if f.exists():
                rows = read_history(f)
                ax.plot([r["day"] for r in rows], [r["ifs"] for r in rows], ls, label=k)
        ax.axhline(0.01, color="0.6", lw=0.8)
        ax.set_title(n, fontsize=9)
        ax.set_xlabel("day")
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("interfragmentary strain (-)")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    FigureCanvasAgg(fig)
    fig.savefig(path)


def maps_figure(runs: dict[str, Path], scenario: str, path: Path) -> None:
    fig = Figure(figsize=(2.1 * len(MAP_DAYS) + 1.8, 3.3 * len(runs)), dpi=100)
    axes = fig.subplots(len(runs), len(MAP_DAYS), squeeze=False)
    for row, (k, p) in zip(axes, runs.items()):
        for ax, d in zip(row, MAP_DAYS):
            f = p / scenario / "fields" / f"day_{d:04d}.npz"
            if not f.exists():
                ax.set_visible(False)
                continue
            with np.load(f) as z:
                fr = {t: z[f"fraction_{t}"] for t in FRACTION_NAMES}
                figures.draw_tissue_map(ax, z["r_nodes"], z["z_nodes"], z["region"], fr,
                                        title=f"{k}: day {d}")
                ax.set_ylim(0, min(z["z_nodes"][-1], 50.0))
    fig.legend(handles=figures.tissue_legend_handles(), loc="upper right", fontsize=7)
    fig.tight_layout(rect=(0, 0, 0.86, 1))
    FigureCanvasAgg(fig)
    fig.savefig(path)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", action="append", required=True, metavar="LABEL=DIR")
    ap.add_argument("--out", required=True)
    ap.add_argument("--maps", nargs="*", default=["soft_tissue", "all"],
                    help="scenarios whose tissue maps are drawn")
    args = ap.parse_args(argv)
    runs = {}
    for item in args.run:
        k, _, v = item.partition("=")
        runs[k] = Path(v)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    text = table(runs)
    (out / "large_strain_table.md").write_text(text)
    print(text)
    ifs_figure(runs, out / "large_strain_ifs.png")
    for n in args.maps:
        maps_figure(runs, n, out / f"large_strain_maps_{n}.png")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
