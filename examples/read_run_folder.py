"""Read a run folder and plot one field (octahedral shear strain on a chosen day).

Run:  python examples/read_run_folder.py RUN_DIR [DAY] [FIELD]
``main()`` returns (the field array (nr, nz), the saved PNG path). Needs no
Taichi: everything comes from ``fields/day_NNNN.npz`` and ``history.csv``.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from tcallus.io.writers import read_history
from tcallus.plot.replot import load_day, saved_days


def main(run_dir, day: int | None = None, field: str = "octahedral_shear_strain"):
    run_dir = Path(run_dir)
    rows = read_history(run_dir / "history.csv")
    day = saved_days(run_dir)[-1] if day is None else int(day)
    z = load_day(run_dir, day)
    if field not in z:
        raise KeyError(f"no field {field!r}; saved: {', '.join(sorted(z))}")
    values = np.where(z["active"], z[field], np.nan)
    fig = Figure(figsize=(4, 5), dpi=110)
    ax = fig.subplots()
    m = ax.pcolormesh(z["r_nodes"], z["z_nodes"], values.T, shading="flat")
    fig.colorbar(m, ax=ax, label=field)
    ax.set_aspect("equal")
    ax.set_xlabel("r (mm)")
    ax.set_ylabel("z (mm)")
    ifs = next(r["ifs"] for r in rows if int(r["day"]) == day)
    ax.set_title(f"day {day}, IFS {ifs:.4f}")
    FigureCanvasAgg(fig)
    path = run_dir / "figures" / f"{field}_day{day:04d}.png"
    path.parent.mkdir(exist_ok=True)
    fig.savefig(path)
    return z[field], path


if __name__ == "__main__":
    arr, path = main(*sys.argv[1:4])
    print(f"{path}: min {np.nanmin(arr):.4g}, max {np.nanmax(arr):.4g}")
