"""``tcallus cells-study OUT``: what the cell models change, the paper's five origins run
with each ``cells.model`` (:mod:`tcallus.studies.cells_study`), then their table."""
from __future__ import annotations

from pathlib import Path

from .common import add_compute_flags, add_config_flags, init_runtime, load, setup_logging


def add_parsers(sub) -> None:
    """Register ``cells-study`` on ``sub`` (``ap.add_subparsers()``)."""
    from ..studies.cells_study import MODELS

    p = sub.add_parser("cells-study", help="the five origins with each cell model, and the "
                       "table of what changes (IFS, bridging, tissue classes)",
                       description=__doc__.splitlines()[0].split(": ", 1)[-1])
    p.add_argument("out", type=Path, help="study folder: OUT/<model>/<origin>, "
                   "OUT/cells_study.json")
    add_config_flags(p)
    add_compute_flags(p)
    p.add_argument("--jobs", type=int, default=1,
                   help="scenarios run in parallel worker processes (default 1)")
    p.add_argument("--models", nargs="+", default=list(MODELS), choices=MODELS,
                   help="the cell models (default: all)")
    p.add_argument("--table-only", action="store_true",
                   help="only the table, of the run folders already in OUT")
    p.set_defaults(fn=cmd_cells_study)


def cmd_cells_study(args) -> int:
    from ..studies.cells_study import format_markdown, run_study

    cfg = load(args)
    setup_logging(args)
    if not args.table_only:
        init_runtime(args, cfg)
    rows = run_study(cfg, args.out, models=args.models, jobs=args.jobs,
                     table_only=args.table_only)
    print(format_markdown(rows))
    return 0
