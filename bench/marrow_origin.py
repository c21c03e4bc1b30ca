"""Why the marrow origin does not heal: the medullary route under the model choices the
paper leaves open (docs/model.md, "The marrow origin").

Three cell cases, each under each option (120 days, level 0, equilibrium stop off):

* ``marrow``: the paper's marrow origin (cells spread from the marrow next to the
  internal callus, D = 2.37 mm^2/day);
* ``internal``: cells held at n_max in the internal callus and the gap from day 0,
  nothing spreads (``model.origin = "internal"``): the test any fix must pass;
* ``soft_tissue``: the paper's soft-tissue origin, the reference.

Options: ``default``; the drained faces (``drain_all``: every face of
``geometry.drained_faces``; ``drain_marrow``: the marrow-canal end only);
compressible constituents in small strain (``fluid_K2200``: storage 1/M = porosity / K_f
with water's K_f = 2200 MPa and incompressible grains, alpha = 1; ``fluid_K1``: K_f =
1 MPa, a fluid as compliant as the granulation tissue's solid, a bound, not a tissue).
There are no configuration keys for the Biot coefficient and the storage: this script
sets them by wrapping the simulation's element materials in its own process (a study
device, not a feature). ``--kinematics large`` adds ``mechanics.kinematics=large``.

``diagnose`` reads a run folder's fields of one day and prints the tissue classes and
the median S = gamma/a + v/b with its two parts in the endosteal layer of the internal
callus (r 7-9 mm) and at the fracture-plane level (z < 5 mm) of canal and gap.

    python bench/marrow_origin.py table OUT [--options default drain_all ...]
        [--cases marrow internal soft_tissue] [--kinematics large] [--jobs 2]
    python bench/marrow_origin.py diagnose RUN_FOLDER [--day 120]

Each run is written to OUT/<kinematics>/<option>/<case>; an existing finished run is
reused. The table (IFS day 0, day 120, day IFS < 0.01, bridging day, from
summary.json and history.csv) is printed and written to OUT/marrow_origin.json.
Asserts nothing.
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

CASES = ("marrow", "internal", "soft_tissue")
#: option name -> (--set overrides, fluid bulk modulus K_f in MPa or None)
OPTIONS = {
    "default": ((), None),
    "drain_all": (('geometry.drained_faces=["marrow_end","periosteal_surface",'
                   '"callus_surface","cortex_end"]',), None),
    "drain_marrow": (('geometry.drained_faces=["marrow_end"]',), None),
    "fluid_K2200": ((), 2200.0),
    "fluid_K1": ((), 1.0),
}
COMMON = ("output.vtk=false", "output.figures=false", "equilibrium.enabled=false")
IFS_DAYS = (30, 60, 120)
A_GAMMA, B_VELOCITY = 0.0375, 3.0  # regulation.prendergast a, b (um/s)
CLASSES = ("granulation", "fibrous", "cartilage", "immature_bone", "mature_bone", "resorbed")


def run_case(folder: Path, origin: str, sets, fluid_K: float | None, days: int = 120) -> Path:
    """One ``tcallus run`` into ``folder`` (skipped when it finished before)."""
    s = folder / "summary.json"
    if s.exists() and json.loads(s.read_text()).get("status") == "finished":
        return folder
    cmd = [sys.executable, __file__, "_run", str(folder), origin, str(days),
           "" if fluid_K is None else str(fluid_K), *sets]
    subprocess.run(cmd, check=True)
    return folder


def _run_in_process(folder: str, origin: str, days: str, fluid_K: str, *sets: str) -> int:
    """The CLI in this process; with ``fluid_K`` the element materials get alpha = 1 and
    storage = porosity / K_f (1/MPa)."""
    if fluid_K:
        import tcallus.healing.simulation as simulation
        from tcallus.poro.assembly import ElementMaterials

        K_f = float(fluid_K)

        def compressible(**kw):
            phi = np.asarray(kw["porosity"], dtype=float)
            return ElementMaterials(**kw, alpha=np.ones_like(phi), storage=phi / K_f)

        simulation.ElementMaterials = compressible
    from tcallus.cli import main

    argv = ["run", "--origin", origin, "--days", days, "--out", folder, "-q", "--threads", "1"]
    for s in (*COMMON, *sets):
        argv += ["--set", s]
    return main(argv)


def ifs_on(folder: Path, days=IFS_DAYS) -> dict[int, float]:
    with open(folder / "history.csv") as f:
        rows = {int(r["day"]): float(r["ifs"]) for r in csv.DictReader(f)}
    return {d: rows.get(d) for d in days}


def row(folder: Path, case: str, option: str, kinematics: str) -> dict:
    s = json.loads((folder / "summary.json").read_text())
    out = {"kinematics": kinematics, "option": option, "case": case,
           "ifs_day0": s["ifs_initial"], "day_ifs_below_0.01": s["day_ifs_below_0.01"],
           "bridging_day": s["bridging_day"], "bridging_path": s.get("bridging_path")}
    out.update({f"ifs_day{d}": v for d, v in ifs_on(folder).items()})
    return out


def table(out: Path, options, cases, kinematics: str, jobs: int, sets_extra=()) -> list[dict]:
    todo = []
    for opt in options:
        sets, fluid_K = OPTIONS[opt]
        sets = tuple(sets) + tuple(sets_extra)
        if kinematics == "large":
            if fluid_K is not None:
                continue  # the storage term is small strain's only
            sets += ("mechanics.kinematics=large",)
        for case in cases:
            todo.append((out / kinematics / opt / case, case, sets, fluid_K, opt))
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        list(pool.map(lambda t: run_case(t[0], t[1], t[2], t[3]), todo))
    rows = [row(t[0], t[1], t[4], kinematics) for t in todo]
    fmt = lambda v: "-" if v is None else (f"{v:.3f}" if isinstance(v, float) else str(v))
    print("| kinematics | option | case | IFS day 0 | IFS day 30 | IFS day 60 | IFS day 120 "
          "| day IFS < 0.01 | bridging day |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['kinematics']} | {r['option']} | {r['case']} | {fmt(r['ifs_day0'])} | "
              f"{fmt(r['ifs_day30'])} | {fmt(r['ifs_day60'])} | {fmt(r['ifs_day120'])} | "
              f"{fmt(r['day_ifs_below_0.01'])} | {fmt(r['bridging_day'])} |")
    path = out / "marrow_origin.json"
    old = json.loads(path.read_text()) if path.exists() else []
    keep = [o for o in old if (o["kinematics"], o["option"], o["case"])
            not in {(r["kinematics"], r["option"], r["case"]) for r in rows}]
    path.write_text(json.dumps(keep + rows, indent=1))
    return rows


def diagnose(folder: Path, day: int = 120) -> dict:
    """Tissue classes and median S (with its shear and velocity parts) per zone."""
    from tcallus.healing.geometry import GAP, INTERNAL_CALLUS, MARROW

    with np.load(Path(folder) / "fields" / f"day_{day:04d}.npz") as z:
        f = {k: np.asarray(z[k], dtype=float) for k in z.files if k != "units"}
        region = np.asarray(z["region"]).astype(int)
    r, zn = f["r_nodes"], f["z_nodes"]
    rc, zc = np.meshgrid(0.5 * (r[1:] + r[:-1]), 0.5 * (zn[1:] + zn[:-1]), indexing="ij")
    zones = {
        "internal callus, r 7-9 mm": (region == INTERNAL_CALLUS) & (rc >= 7.0) & (rc <= 9.0),
        "internal callus, r < 7 mm": (region == INTERNAL_CALLUS) & (rc < 7.0),
        "canal (internal callus), z < 5 mm": (region == INTERNAL_CALLUS) & (zc < 5.0),
        "gap, z < 5 mm": (region == GAP) & (zc < 5.0),
        "marrow": region == MARROW,
    }
    fr = np.stack([f[f"fraction_{k}"] for k in CLASSES])
    cls = np.argmax(fr, axis=0)
    gam = f["octahedral_shear_strain"] / A_GAMMA
    vel = f["fluid_velocity_um_s"] / B_VELOCITY
    out = {}
    for name, m in zones.items():
        n = int(m.sum())
        shares = {CLASSES[c]: round(float(np.mean(cls[m] == c)), 3) for c in range(len(CLASSES))
                  if np.any(cls[m] == c)}
        out[name] = {"elements": n, "classes": shares,
                     "median_S": float(np.median(f["stimulus"][m])),
                     "median_gamma_over_a": float(np.median(gam[m])),
                     "median_v_over_b": float(np.median(vel[m])),
                     "S_check": float(np.max(np.abs(gam[m] + vel[m] - f["stimulus"][m])))}
    return out


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "_run":
        return _run_in_process(*argv[1:])
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("table")
    t.add_argument("out", type=Path)
    t.add_argument("--options", nargs="+", default=list(OPTIONS), choices=list(OPTIONS))
    t.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    t.add_argument("--kinematics", default="small", choices=("small", "large"))
    t.add_argument("--jobs", type=int, default=2)
    t.add_argument("--set", action="append", default=[], help="extra override, every run")
    d = sub.add_parser("diagnose")
    d.add_argument("folder", type=Path)
    d.add_argument("--day", type=int, default=120)
    a = p.parse_args(argv)
    os.environ.setdefault("TCALLUS_TI_CACHE", str(Path(__file__).resolve().parents[1]
                                                  / ".taichi_cache"))
    if a.cmd == "table":
        table(a.out, a.options, a.cases, a.kinematics, a.jobs, a.set)
    else:
        print(json.dumps(diagnose(a.folder, a.day), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
