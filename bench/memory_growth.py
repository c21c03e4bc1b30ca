"""Resident memory of a healing run from day to day (no growth expected).

    python bench/memory_growth.py --level 2 --days 25

Prints the RSS (MB) after each day and the growth between day 5 and the last
day; with worker processes (``--threads N``: N Taichi threads and the direct solver's tree on N
processes from level 1) also their RSS and the proportional set size (PSS:
shared pages split between the processes) of all of them together, the
memory the run really takes. Asserts nothing (the default suite checks the same on a coarse grid:
tests/test_memory.py).
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

_ROOT = Path(__file__).resolve().parents[1]
if str(_ROOT) not in sys.path:
    sys.path.insert(0, str(_ROOT))
from bench.memory import proc_mb, rss_mb  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--level", type=int, default=2)
    ap.add_argument("--days", type=int, default=25)
    ap.add_argument("--origin", default="all")
    ap.add_argument("--threads", type=int, default=None, help="runtime threads (default: all cores)")
    a = ap.parse_args(argv)
    from tcallus import runtime
    from tcallus.config import Config
    from tcallus.healing.simulation import HealingSimulation

    runtime.init("cpu", threads=a.threads)
    if a.threads is not None:  # N threads: also N solver processes (the tree on N processes)
        runtime.set_overrides(processes=a.threads)
    sim = HealingSimulation(Config.default().replace(**{"model.level": a.level, "model.origin": a.origin}))
    st = sim.initial_state()
    rss, pss = {}, {}
    while st.day < a.days:
        r = sim.advance(st)
        rss[r.day] = rss_mb()
        workers = _worker_pids(sim)
        line = f"day {r.day:3d}  RSS {rss[r.day]:8.1f} MB"
        if workers:
            pss[r.day] = sum(proc_mb(p, "smaps_rollup", "Pss:") for p in [os.getpid()] + workers)
            wr = sum(proc_mb(p, "status", "VmRSS:") for p in workers)
            line += f"  workers RSS {wr:7.1f} MB  all PSS {pss[r.day]:8.1f} MB"
        print(line, flush=True)
    first = min(5, a.days)
    print(f"L{a.level} ({sim.grid.n_active} elements): RSS day {first} {rss[first]:.1f} MB, day {a.days} "
          f"{rss[a.days]:.1f} MB, growth {rss[a.days] - rss[first]:+.1f} MB")
    if pss:
        print(f"  with {len(_worker_pids(sim))} worker processes: PSS of all day {first} "
              f"{pss[first]:.1f} MB, day {a.days} {pss[a.days]:.1f} MB, growth "
              f"{pss[a.days] - pss[first]:+.1f} MB")
    return rss


def _worker_pids(sim) -> list[int]:
    """PIDs of the direct solver's worker processes (none: one process)."""
    solver = getattr(sim.poro.solver, "inner", None) or sim.poro.solver
    return solver.worker_pids() if hasattr(solver, "worker_pids") else []


if __name__ == "__main__":
    main()
