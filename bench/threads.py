"""Per-day time of the healing model on 1 vs 2 (or N) CPU threads, per level.

    python bench/threads.py --levels 1 2 --threads 1 2 --days 5 --repeat 3

Each (level, threads) runs in its own process (Taichi's thread pool and the
direct solver's tree threads are fixed at init); the thread counts alternate
(1, 2, 1, 2, ...) for ``--repeat`` rounds, so that the slow drifts of a shared
machine's speed hit both alike. Prints, per level and thread count, the median
over the rounds of each process's median seconds per day (warm-up day
excluded) and the speed-up against the first thread count (ratio of the
medians, and the median of each round's own ratio, which a drift between
rounds disturbs less). Asserts nothing.

The machine's own ceiling for that speed-up (``--ceiling``, on by default):
in each round, N one-thread processes run the same days *concurrently*
(N = the largest thread count); N x (solo s/day) / (concurrent s/day) is the
throughput N cores give N copies of this workload (no shared work, no
synchronisation): on a machine whose "cores" are hyperthreads, or share
memory bandwidth, it is well below N. It is a reference, not a strict bound:
N threads or processes on one problem share its data (one factor, not N)
and so move less memory than N copies of it.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys

import numpy as np

CHILD = r"""
import json, sys, time, numpy as np
from tcallus import runtime
level, threads, days, solver = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
runtime.init("cpu", threads=threads)
# N threads means N of everything: Taichi threads, the direct solver's processes, and
# (N = 1) no background writer, as --threads N did before the flags were split
runtime.set_overrides(processes=threads, background=threads > 1)
from tcallus.config import Config
from tcallus.healing.simulation import HealingSimulation
sim = HealingSimulation(Config.default().replace(**{"model.level": level, "solver.name": solver}))
st = sim.initial_state()
sim.advance(st)  # warm-up (compile)
secs = []
for _ in range(days):
    t = time.perf_counter(); sim.advance(st); secs.append(time.perf_counter() - t)
print(json.dumps({"level": level, "threads": threads, "elements": int(sim.grid.n_active),
                  "s_per_day": float(np.median(secs))}))
"""


def _child(level: int, threads: int, days: int, solver: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", CHILD, str(level), str(threads), str(days),
                             solver], stdout=subprocess.PIPE, text=True)


def _result(proc: subprocess.Popen) -> dict:
    out, _ = proc.communicate()
    if proc.returncode:
        raise RuntimeError(f"benchmark child failed with exit status {proc.returncode}")
    return json.loads(out.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--levels", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--days", type=int, default=5)
    ap.add_argument("--solver", default="direct")
    ap.add_argument("--repeat", type=int, default=3, help="alternating rounds (default 3)")
    ap.add_argument("--no-ceiling", dest="ceiling", action="store_false",
                    help="skip the concurrent one-thread processes (the machine's ceiling)")
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    rows = []
    n_conc = max(a.threads)
    for L in a.levels:
        runs: dict[int, list[float]] = {t: [] for t in a.threads}
        conc: list[float] = []
        elements = None
        for k in range(a.repeat):
            for t in a.threads:
                r = _result(_child(L, t, a.days, a.solver))
                elements = r["elements"]
                runs[t].append(r["s_per_day"])
                print(f"  L{L} round {k + 1} threads {t}: {r['s_per_day']:.3f} s/day", flush=True)
            if a.ceiling and n_conc > 1:
                procs = [_child(L, 1, a.days, a.solver) for _ in range(n_conc)]
                per = [_result(p)["s_per_day"] for p in procs]
                conc.append(float(np.median(per)))
                print(f"  L{L} round {k + 1} {n_conc} concurrent 1-thread processes: "
                      f"{', '.join(f'{v:.3f}' for v in per)} s/day", flush=True)
        solo1 = float(np.median(runs[1])) if 1 in runs else None
        ceiling = (n_conc * solo1 / float(np.median(conc))) if conc and solo1 else None
        base = float(np.median(runs[a.threads[0]]))
        for t in a.threads:
            med = float(np.median(runs[t]))
            paired = float(np.median(np.array(runs[a.threads[0]]) / np.array(runs[t])))
            r = {"level": L, "threads": t, "elements": elements, "s_per_day": med,
                 "rounds": runs[t], "speedup": base / med, "speedup_paired": paired}
            if ceiling is not None:
                r.update(ceiling=ceiling, concurrent_rounds=conc,
                         of_ceiling=(r["speedup"] - 1) / (ceiling - 1) if ceiling > 1 else None)
            rows.append(r)
            extra = "" if ceiling is None else (
                f"; machine ceiling for {n_conc} threads {ceiling:.2f}x")
            print(f"L{L} ({elements} elements) threads {t}: {med:.3f} s/day (median of "
                  f"{len(runs[t])}), speed-up {r['speedup']:.2f}x (median of the rounds' own "
                  f"ratios {paired:.2f}x){extra}", flush=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=2)
    return rows


if __name__ == "__main__":
    main()
