"""The multifrontal factorisation and solves in one process vs on N processes
(tcallus.linsolve.direct.mf_team), on the same matrix, in the same process.

    python bench/team.py --levels 1 2 --procs 2 --repeat 5

Per level: the day-0-like step matrix of ``bench.common.setup``; per round,
one factorisation + 10 solves in this process, then the same on the team
(rounds alternate, so drifts of the machine's speed hit both alike). Prints
the medians, their ratio, and checks that the team's factor is bitwise the
one-process factor and its solutions agree. Asserts nothing.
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


def run_level(level: int, procs: int, repeat: int, solves: int = 10) -> dict:
    from bench.common import RAMP_STEPS, RAMP_TIME_S, setup
    from tcallus.poro.assembly import PoroSystem
    from tcallus.linsolve.direct.mf_team import SubtreeTeam
    from tcallus.linsolve.direct.multifrontal import MultifrontalFactor, Symbolic

    case = setup(level)
    system = PoroSystem(case.grid, case.bc)
    system.set_materials(case.materials)
    A = system.matrix(RAMP_TIME_S / RAMP_STEPS)
    sym = Symbolic(system.hints, system.dofs.n_u, A)
    b = np.random.default_rng(0).standard_normal(system.n)
    t0 = time.perf_counter()
    team = SubtreeTeam(sym, procs)
    start = time.perf_counter() - t0
    fac_s = {"one": [], "team": []}
    sol_s = {"one": [], "team": []}
    try:
        ref = MultifrontalFactor(sym, A)
        x_ref = ref.solve(b)
        ftm = MultifrontalFactor(sym, A, team=team)
        same = bool(np.array_equal(ftm.buf, ref.buf))
        err = float(np.abs(ftm.solve(b) - x_ref).max() / np.abs(x_ref).max())
        del ref, ftm
        for _ in range(repeat):
            for key in ("one", "team"):
                t = time.perf_counter()
                f = MultifrontalFactor(sym, A, team=team if key == "team" else None)
                fac_s[key].append(time.perf_counter() - t)
                t = time.perf_counter()
                for _ in range(solves):
                    f.solve(b)
                sol_s[key].append(time.perf_counter() - t)
                del f
    finally:
        team.close()
    med = {k: (float(np.median(fac_s[k])), float(np.median(sol_s[k]))) for k in fac_s}
    return {"level": level, "dofs": int(system.n), "fronts": len(sym.fronts), "procs": procs,
            "team_start_s": start, "factor_bitwise_equal": same, "solve_rel_diff": err,
            "factor_s": med["one"][0], "factor_team_s": med["team"][0],
            "solves_s": med["one"][1], "solves_team_s": med["team"][1],
            "factor_speedup": med["one"][0] / med["team"][0],
            "solves_speedup": med["one"][1] / med["team"][1],
            "day_speedup": sum(med["one"]) / sum(med["team"]),
            "rounds": {"factor": fac_s, "solves": sol_s}}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--levels", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--procs", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    from tcallus import runtime

    runtime.init("cpu", threads=1)  # the one-process baseline: no Taichi threads either
    rows = []
    print("| L | dofs | factor s, 1 process | on the team | x | 10 solves s | on the team | x | "
          "factor + solves x | team start s | factor bitwise equal | solve rel. diff |")
    print("|---" * 12 + "|")
    for L in a.levels:
        r = run_level(L, a.procs, a.repeat)
        rows.append(r)
        print(f"| {L} | {r['dofs']} | {r['factor_s']:.3f} | {r['factor_team_s']:.3f} | "
              f"{r['factor_speedup']:.2f} | {r['solves_s']:.3f} | {r['solves_team_s']:.3f} | "
              f"{r['solves_speedup']:.2f} | {r['day_speedup']:.2f} | {r['team_start_s']:.2f} | "
              f"{r['factor_bitwise_equal']} | {r['solve_rel_diff']:.1e} |", flush=True)
    if a.json:
        Path(a.json).parent.mkdir(parents=True, exist_ok=True)
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=2)
    return rows


if __name__ == "__main__":
    main()
