"""Convergence of the day-0 fluid velocity under mesh refinement, and velocity recoveries.

For each level (``--levels``, default 0 1 2 3; level L halves the near-field spacing,
L0 h = 0.5 mm) it builds the default healing model
(:class:`~tcallus.healing.simulation.HealingSimulation`: granulation tissue
everywhere, the 500 N ramp over 0.5 s in 10 backward-Euler steps) and computes day 0
exactly as a run does (``initial_state()`` + ``advance``), keeping the last two ramp
states. Per level it prints the unknowns, the day's seconds, IFS and the
volume-weighted (ring volume) region means of the octahedral shear strain and of the
interstitial fluid velocity |q| / porosity (um/s) in the regions of the history's
columns (:data:`tcallus.healing.history_row.REPORT_REGIONS`: gap, internal callus,
external callus, whole callus), for the velocity as reported (``element``: the Darcy
flux q = -k grad p of the element's own pressure gradient at its centroid) and for the
recoveries:

* ``patch``: the pressure gradient averaged to the nodes over the elements of the same
  region that share the node (ring-volume weighted), then evaluated at the centroid
  (the mean of its four nodes' values);
* ``stab``: the stabilisation's flux included: the Aguilar et al. term L (p - p_old)
  of the discrete mass balance is the divergence of the extra flux
  -(beta / dt) grad(p - p_old) (beta_r = f hr^2 / H_A on d/dr, beta_z = f hz^2 / H_A on
  d/dz, of the last ramp step), added to the Darcy flux;
* ``patch+stab``: both.

In large strain (``--kinematics large``) the spatial flux is k F^-T Grad p (Grad p of
the element, or patch-recovered) over the current porosity; the stabilisation flux the
reference flux -(beta / dt) Grad(p - p_old) pushed forward (F W / J).

Then the Richardson extrapolation of each quantity from the three finest levels
(observed order p = log2((f_{L-2} - f_{L-1}) / (f_{L-1} - f_L)), extrapolated value
f_L + (f_L - f_{L-1}) / (2^p - 1)) and each level's error against it; where the
differences do not shrink monotonically (no asymptotic range) the finest level is the
reference instead. The recoveries' errors are against the reference of the reported
velocity (``element``), which all of them converge to. ``--stabilisation f`` runs with
another ``solver.stabilisation`` (default 0.25). Asserts nothing.

    python bench/velocity_convergence.py --levels 0 1 2 3 4 --json out/velocity.json
    python bench/velocity_convergence.py --from-json out/velocity.json   # the tables again
    python bench/velocity_convergence.py --levels 0 1 2 --kinematics large
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy / scipy are imported

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

_ROOT = Path(__file__).resolve().parents[1]
if str(_ROOT) not in sys.path:
    sys.path.insert(0, str(_ROOT))
from bench.memory import hwm_mb  # noqa: E402

RECOVERIES = ("element", "gauss", "patch", "stab", "patch+stab")
GAUSS = 1.0 / math.sqrt(3.0)


def element_gradients(grid, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(dp/dr, dp/dz) of each element at its centroid from the nodal ``p`` (flat)."""
    en = grid.element_nodes()
    hr = np.repeat(grid.hr, grid.nz)
    hz = np.tile(grid.hz, grid.nr)
    P = p[en]
    gr = 0.5 * (P[:, 1] + P[:, 2] - P[:, 0] - P[:, 3]) / hr
    gz = 0.5 * (P[:, 2] + P[:, 3] - P[:, 0] - P[:, 1]) / hz
    return gr, gz


def gauss_gradients(grid, p: np.ndarray):
    """(dp/dr, dp/dz, ring weight r) at the 2 x 2 Gauss points of each element, each
    (n_elements, 4)."""
    en = grid.element_nodes()
    hr = np.repeat(grid.hr, grid.nz)[:, None]
    hz = np.tile(grid.hz, grid.nr)[:, None]
    r0 = np.repeat(grid.r_nodes[:-1], grid.nz)[:, None]
    P0, P1, P2, P3 = (p[en[:, a]][:, None] for a in range(4))
    xi = GAUSS * np.array([-1.0, 1.0, 1.0, -1.0])[None, :]
    eta = GAUSS * np.array([-1.0, -1.0, 1.0, 1.0])[None, :]
    gr = 0.5 * ((P1 - P0) * (1 - eta) + (P2 - P3) * (1 + eta)) / hr
    gz = 0.5 * ((P3 - P0) * (1 - xi) + (P2 - P1) * (1 + xi)) / hz
    return gr, gz, r0 + 0.5 * (1.0 + xi) * hr


def patch_gradients(grid, region: np.ndarray, gr: np.ndarray, gz: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """The element gradients averaged to the nodes over the active elements of the same
    region (ring-volume weighted), evaluated at each centroid (its four nodes' mean)."""
    en = grid.element_nodes()
    act = grid.active.ravel()
    reg = region.ravel()
    V = grid.element_volumes().ravel() * act
    n_nodes = (grid.nr + 1) * (grid.nz + 1)
    codes = np.unique(reg[act])
    key = np.searchsorted(codes, np.where(act, reg, codes[0]))  # region index per element
    slot = (key[:, None] * n_nodes + en).ravel()  # (region, node) per element corner
    size = len(codes) * n_nodes
    w = np.bincount(slot, np.repeat(V, 4), size)
    out = []
    for g in (gr, gz):
        s = np.bincount(slot, np.repeat(V * g, 4), size)
        nodal = np.divide(s, w, out=np.zeros(size), where=w > 0)
        out.append(np.where(act, nodal[slot].reshape(-1, 4).mean(1), 0.0))
    return out[0], out[1]


def stab_coefficients(grid, materials, stab_factor: float) -> tuple[np.ndarray, np.ndarray]:
    """beta_r = f hr^2 / H_A, beta_z = f hz^2 / H_A per element (mm^4/N), as the element
    kernel's stabilisation (tcallus.poro.elements)."""
    lam, mu = materials.lame()
    Ha = lam + 2.0 * mu
    hr = np.repeat(grid.hr, grid.nz)
    hz = np.tile(grid.hz, grid.nr)
    return stab_factor * hr ** 2 / Ha, stab_factor * hz ** 2 / Ha


def region_means(volumes: np.ndarray, region: np.ndarray, field: np.ndarray) -> dict:
    from tcallus.healing.history_row import REPORT_REGIONS

    out = {}
    for name, codes in REPORT_REGIONS.items():
        m = np.isin(region, codes)
        out[name] = float(np.sum(field[m] * volumes[m]) / volumes[m].sum())
    return out


def velocities(sim, x: np.ndarray, x_old: np.ndarray, dt: float) -> dict[str, np.ndarray]:
    """Interstitial velocity (um/s, element grid shape) of each recovery of the peak-load
    state ``x`` (``x_old``: the ramp step before, ``dt`` s apart)."""
    grid, poro = sim.grid, sim.poro
    m = poro.system.materials
    act = grid.active.ravel()
    _, _, p = poro.system.dofs.scatter(x, grid)
    _, _, p0 = poro.system.dofs.scatter(x_old, grid)
    g = element_gradients(grid, p)
    gp = patch_gradients(grid, sim.region, *g)
    dg = element_gradients(grid, p - p0)
    br, bz = stab_coefficients(grid, m, poro.system.stab_factor)
    stab_w = (-br / dt * dg[0], -bz / dt * dg[1])  # reference (material) stabilisation flux
    large = sim.config.mechanics.kinematics == "large"
    if large:
        from tcallus.poro.large_strain.stimuli import centroid_kinematics

        F, _, _ = centroid_kinematics(poro.system, x)
        fa, fb, fc, fd, ft = F[:, 0, 0], F[:, 0, 1], F[:, 1, 0], F[:, 1, 1], F[:, 2, 2]
        j2 = fa * fd - fb * fc
        J = j2 * ft
        phi = 1.0 - (1.0 - m.porosity) / np.where(act, J, 1.0)

        def darcy(gR, gZ):  # -k F^-T Grad p
            return -m.perm * (fd * gR - fc * gZ) / j2, -m.perm * (fa * gZ - fb * gR) / j2
        stab = ((fa * stab_w[0] + fb * stab_w[1]) / J, (fc * stab_w[0] + fd * stab_w[1]) / J)
    else:
        phi = m.porosity

        def darcy(gR, gZ):
            return -m.perm * gR, -m.perm * gZ
        stab = stab_w
    fluxes = {"element": darcy(*g), "patch": darcy(*gp)}
    # gauss: the element mean of |q| over its Gauss points (ring weighted; F at the centroid)
    ggr, ggz, wr = gauss_gradients(grid, p)
    qg = [darcy(ggr[:, k], ggz[:, k]) for k in range(4)]
    mag = sum(np.hypot(*q) * wr[:, k] for k, q in enumerate(qg)) / wr.sum(1)
    fluxes["stab"] = (fluxes["element"][0] + stab[0], fluxes["element"][1] + stab[1])
    fluxes["patch+stab"] = (fluxes["patch"][0] + stab[0], fluxes["patch"][1] + stab[1])
    mags = {"element": np.hypot(*fluxes["element"]), "gauss": mag}
    mags.update({k: np.hypot(*fluxes[k]) for k in ("patch", "stab", "patch+stab")})
    out = {}
    for name, q in mags.items():
        v = np.zeros(grid.n_elements)
        v[act] = q[act] * 1e3 / phi[act]
        out[name] = v.reshape(sim.region.shape)
    return out


def run_level(level: int, kinematics: str, stabilisation: float | None = None) -> dict:
    from tcallus.config import Config
    from tcallus.healing.simulation import HealingSimulation

    changes = {"model.level": level, "mechanics.kinematics": kinematics}
    if stabilisation is not None:
        changes["solver.stabilisation"] = stabilisation
    cfg = Config.default().replace(**changes)
    t0 = time.perf_counter()
    sim = HealingSimulation(cfg)
    t_build = time.perf_counter() - t0
    kept: list[tuple[float, np.ndarray]] = []
    run = sim.poro.run

    def keep(t, x):  # the last two ramp states (t, x)
        kept.append((t, x.copy()))
        del kept[:-2]

    sim.poro.run = lambda times, forces, **kw: run(times, forces, record=keep, **kw)
    state = sim.initial_state()
    t1 = time.perf_counter()
    day = sim.advance(state)
    t_day = time.perf_counter() - t1
    (t_old, x_old), (t_new, x_new) = kept
    t2 = time.perf_counter()
    vel = velocities(sim, x_new, x_old, t_new - t_old)
    t_rec = time.perf_counter() - t2
    V, reg = sim.volumes, sim.region
    row = day.row
    from tcallus.healing.history_row import REPORT_REGIONS

    res = {"level": level, "kinematics": kinematics, "h_mm": sim.geometry.h,
           "elements": int(sim.grid.n_active), "unknowns": int(sim.poro.system.n),
           "build_s": t_build, "day_s": t_day, "recoveries_s": t_rec,
           "peak_rss_mb": hwm_mb(), "ifs": row["ifs"],
           "gamma": {r: row[f"{r}_gamma_mean"] for r in REPORT_REGIONS},
           "velocity": {k: region_means(V, reg, v) for k, v in vel.items()},
           "velocity_history": {r: row[f"{r}_velocity_mean_um_s"] for r in REPORT_REGIONS}}
    return res


def richardson(f: list[float]) -> tuple[float, float]:
    """(observed order, extrapolated value) from the three finest values ``f``
    (coarse to fine; nan where the differences do not shrink monotonically)."""
    a, b, c = f[-3:]
    d1, d2 = a - b, b - c
    if d2 == 0 or d1 / d2 <= 1.0:
        return float("nan"), float("nan")
    p = math.log2(d1 / d2)
    return p, c + (c - b) / (2 ** p - 1)


def print_tables(rows: list[dict]) -> dict:
    regions = list(rows[0]["gamma"])
    print(f"\nday 0, {rows[0]['kinematics']} strain: region means (ring-volume weighted); "
          "velocity: interstitial |q|/porosity um/s as reported (element)")
    hdr = (f"{'L':>2s} {'h mm':>7s} {'unknowns':>9s} {'day s':>7s} {'RSS MB':>7s} {'IFS':>8s} "
           + " ".join(f"{'v ' + r:>10s}" for r in regions)
           + " " + " ".join(f"{'g ' + r:>10s}" for r in regions))
    print(hdr)
    for r in rows:
        print(f"{r['level']:2d} {r['h_mm']:7.4f} {r['unknowns']:9d} {r['day_s']:7.2f} "
              f"{r['peak_rss_mb']:7.0f} {r['ifs']:8.5f} "
              + " ".join(f"{r['velocity']['element'][g]:10.4f}" for g in regions) + " "
              + " ".join(f"{r['gamma'][g]:10.5f}" for g in regions))
    extrap = {}
    if len(rows) < 3:
        return extrap
    series = {"ifs": [r["ifs"] for r in rows]}
    for g in regions:
        series[f"v {g}"] = [r["velocity"]["element"][g] for r in rows]
        series[f"g {g}"] = [r["gamma"][g] for r in rows]
    print(f"\nRichardson from L{rows[-3]['level']}-L{rows[-1]['level']}: observed order, "
          "extrapolated value (the finest level's where the differences do not shrink), "
          "each level's error (%) against it")
    print(f"{'quantity':>12s} {'order':>6s} {'value':>10s} {'ref':>6s} "
          + " ".join(f"{'L' + str(r['level']) + ' %':>8s}" for r in rows))
    for k, f in series.items():
        p, fx = richardson(f)
        ref = "extrap"
        if not math.isfinite(fx):  # no asymptotic range: the finest level is the reference
            fx, ref = f[-1], f"L{rows[-1]['level']}"
        extrap[k] = {"order": p, "value": fx, "reference": ref}
        errs = " ".join(f"{100 * (v - fx) / fx:8.2f}" for v in f)
        print(f"{k:>12s} {p:6.2f} {fx:10.5f} {ref:>6s} {errs}")
    print("\nvelocity recoveries: region means (um/s) and error (%) against the reference "
          "value of the element velocity above; cost of all recoveries per day (s)")
    print(f"{'recovery':>11s} {'L':>2s} {'cost s':>7s} "
          + " ".join(f"{'v ' + g:>10s} {'%':>6s}" for g in regions))
    for rec in RECOVERIES:
        for r in rows:
            cells = []
            for g in regions:
                v = r["velocity"][rec][g]
                fx = extrap[f"v {g}"]["value"]
                cells.append(f"{v:10.4f} {100 * (v - fx) / fx:6.1f}")
            print(f"{rec:>11s} {r['level']:2d} {r['recoveries_s']:7.3f} " + " ".join(cells))
    return extrap


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--levels", type=int, nargs="+", default=[0, 1, 2, 3])
    ap.add_argument("--kinematics", choices=("small", "large"), default="small")
    ap.add_argument("--stabilisation", type=float, default=None,
                    help="solver.stabilisation f (default: the config's, 0.25)")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--json", default=None, help="write the rows (and metadata) to this file")
    ap.add_argument("--from-json", default=None,
                    help="print the tables of an earlier run's JSON instead of running")
    args = ap.parse_args(argv)
    if args.from_json:
        with open(args.from_json) as f:
            rows = json.load(f)["rows"]
        print_tables(rows)
        return rows
    from tcallus import runtime

    runtime.init("cpu", threads=args.threads)
    rows, failed = [], None
    from tcallus.healing.simulation import SimulationError

    for level in args.levels:
        try:
            r = run_level(level, args.kinematics, args.stabilisation)
        except SimulationError as exc:  # e.g. an inverted element in large strain
            print(f"  level {level}: failed ({exc}); finer levels not run", flush=True)
            failed = {"level": level, "error": str(exc)}
            break
        rows.append(r)
        print(f"  level {level}: {r['unknowns']} unknowns, day {r['day_s']:.2f} s, "
              f"peak RSS {r['peak_rss_mb']:.0f} MB", flush=True)
    extrap = print_tables(rows)
    if args.json:
        meta = {"python": platform.python_version(), "machine": platform.machine(),
                "cpus": os.cpu_count(), "argv": sys.argv, "time": time.ctime()}
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        with open(args.json, "w") as f:
            json.dump({"meta": meta, "rows": rows, "richardson": extrap, "failed": failed}, f,
                      indent=1)
        print(f"\nwrote {args.json}")
    return rows


if __name__ == "__main__":
    main()
