"""``tcallus config`` (the documented configuration) and ``tcallus plot``
(a run folder's figures from its saved files): subcommands that compute nothing."""
from __future__ import annotations

from pathlib import Path

from ..errors import InputError
from .common import add_config_flags, add_log_flags, load, setup_logging


def add_parsers(sub) -> None:
    p = sub.add_parser("config", help="print the full configuration with comments")
    add_config_flags(p)
    p.add_argument("--show", action="store_true", help="print the resolved config (default)")
    p.set_defaults(fn=cmd_config)

    p = sub.add_parser("plot", help="regenerate the figures of a run folder from its saved fields")
    p.add_argument("folder", type=Path)
    add_log_flags(p)
    p.set_defaults(fn=cmd_plot)


def cmd_config(args) -> int:
    from ..config import config_to_commented_toml

    print(config_to_commented_toml(load(args)))
    return 0


def cmd_plot(args) -> int:
    setup_logging(args)
    if not (Path(args.folder) / "history.csv").exists():
        raise InputError(f"{args.folder}: not a tcallus run folder (no history.csv)")
    from ..plot.replot import replot

    for p in replot(args.folder):
        print(p)
    return 0
