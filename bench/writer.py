"""Whole runs into a run folder with the day writer inline vs on its worker
thread (fields, VTK and checkpoint of day d written while day d + 1 computes).

    python bench/writer.py --level 0 --days 40 --repeat 3

Both arms run in this process with the same Taichi threads (all cores) and
the same solver settings; only the writer differs. Rounds alternate. Prints the
median wall time of ``run_to_folder`` (setup, days, outputs; figures off) and
the ratio. Asserts nothing.
"""
from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

_ROOT = Path(__file__).resolve().parents[1]
if str(_ROOT) not in sys.path:
    sys.path.insert(0, str(_ROOT))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--level", type=int, default=0)
    ap.add_argument("--days", type=int, default=40)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args(argv)
    from tcallus import runtime

    runtime.init("cpu")
    from tcallus.config import Config
    from tcallus.io import run_folder as runner

    cfg = Config.default().replace(**{"model.level": a.level, "model.max_days": a.days,
                                      "output.figures": False, "equilibrium.enabled": False})
    init = runner.DayWriter.__init__
    times: dict[str, list[float]] = {"inline": [], "background": []}
    try:
        for _ in range(a.repeat):
            for arm in ("inline", "background"):
                def forced(self, fields, folder, config_hash, background, _arm=arm):
                    init(self, fields, folder, config_hash, background=_arm == "background")

                runner.DayWriter.__init__ = forced
                tmp = Path(tempfile.mkdtemp(prefix="tcallus-writer-"))
                try:
                    t = time.perf_counter()
                    runner.run_to_folder(cfg, tmp / "run", quiet=True)
                    times[arm].append(time.perf_counter() - t)
                finally:
                    shutil.rmtree(tmp, ignore_errors=True)
                print(f"  {arm}: {times[arm][-1]:.2f} s", flush=True)
    finally:
        runner.DayWriter.__init__ = init
    med = {k: float(np.median(v)) for k, v in times.items()}
    print(f"L{a.level}, {a.days + 1} days: inline {med['inline']:.2f} s, background "
          f"{med['background']:.2f} s (medians of {a.repeat}), inline / background "
          f"{med['inline'] / med['background']:.2f}x")
    return med


if __name__ == "__main__":
    main()
