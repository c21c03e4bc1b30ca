"""The paper's five cell-origin scenarios (Lacroix & Prendergast 2002, Figs 6-9).

Run:  python examples/paper_scenarios.py [OUT_DIR]
``main()`` returns the reproduce table (a dict); ``tcallus reproduce`` is the
same job from the command line.
"""
from __future__ import annotations

import sys
from pathlib import Path

from tcallus import runtime
from tcallus.config import Config
from tcallus.studies.reproduce import SCENARIOS, format_table, reproduce


def main(out="runs/paper", overrides: dict | None = None, scenarios=SCENARIOS) -> dict:
    runtime.init("cpu")
    cfg = Config.default().replace(**(overrides or {}))
    return reproduce(cfg, Path(out), command_line="examples/paper_scenarios.py", quiet=True,
                     scenarios=scenarios)


if __name__ == "__main__":
    print(format_table(main(*sys.argv[1:2])))
