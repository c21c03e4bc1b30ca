"""Command-line interface: ``tcallus run | verify | reproduce | config | plot``.

Every subcommand that computes takes ``--arch`` and ``--threads`` (Taichi
backend); only this module calls :func:`tcallus.runtime.init`.
"""
from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

from . import __version__
from .cli_common import EXIT_FAILED, EXIT_INPUT, EXIT_INTERNAL  # noqa: F401 - the exit codes
from .cli_common import command_line, run_handler
from .cli_common import setup_logging as _setup_logging
from .errors import InputError

log = logging.getLogger("tcallus")


def _common(p: argparse.ArgumentParser, compute: bool = True) -> None:
    from .config import PRESETS

    p.add_argument("--preset", choices=sorted(PRESETS), default=None,
                   help="a named scenario of the paper, applied before --config and --set")
    p.add_argument("--config", type=Path, help="TOML file with config overrides")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override one config key (repeatable)")
    if compute:
        p.add_argument("--arch", default=None, help="Taichi backend: cpu, cuda, vulkan, metal, opengl, gpu")
        p.add_argument("--threads", type=int, default=None,
                       help="CPU threads of the Taichi kernels, processes of the direct "
                            "solver's elimination tree, and (1) no background writer (default: "
                            "all cores; the tree from 20,000 unknowns, i.e. level >= 1)")
        p.add_argument("-q", "--quiet", action="store_true", help="warnings and errors only")
        p.add_argument("-v", "--verbose", action="store_true", help="debug logging")


def _load(args, extra_sets=()):
    from .config import load_config

    return load_config(args.config, list(args.sets) + list(extra_sets),
                       preset=getattr(args, "preset", None))


def _init_runtime(args, config=None) -> None:
    from . import runtime

    arch = args.arch or (config.runtime.arch if config is not None else "cpu")
    if args.threads is not None and args.threads < 0:
        raise InputError(f"--threads {args.threads}: must be >= 0 (0 = all cores)")
    threads = args.threads if args.threads is not None else (
        config.runtime.threads if config is not None else 0)
    threads = threads or None  # 0 = all cores
    runtime.init(arch=arch, threads=threads)


def cmd_run(args) -> int:
    extra = []
    if args.origin:
        extra.append(f"model.origin={args.origin}")
    if args.days is not None:
        extra.append(f"model.max_days={args.days}")
    if args.resume:
        out = args.resume
        if not (out / "config.toml").exists():
            raise InputError(f"--resume {out}: no config.toml (not a tcallus run folder)")
        if args.config or args.preset:
            raise InputError("--resume takes the run's own config.toml; change single keys "
                             "with --set (and --allow-config-change), not --config/--preset")
        cfg = None
        if args.sets or extra:  # on top of the run's own configuration
            from .config import load_config

            cfg = load_config(out / "config.toml", list(args.sets) + extra)
    else:
        cfg = _load(args, extra)
        out = args.out or Path("runs") / f"{cfg.model.origin}-{time.strftime('%Y%m%d-%H%M%S')}"
    from .io.lock import folder_lock

    args._folder = out
    # the writer lock first: a second writer stops before it writes even a log line
    with folder_lock(out, command=_cmdline()):
        if args.resume:
            from .config import load_config

            cfg_for_runtime = cfg if cfg is not None else load_config(out / "config.toml")
        else:
            cfg_for_runtime = cfg
        _setup_logging(args, out)
        _init_runtime(args, cfg_for_runtime)
        from .io.run_folder import run_to_folder

        oc = run_to_folder(cfg, out, command_line=_cmdline(), quiet=args.quiet,
                           resume=bool(args.resume), allow_config_change=args.allow_config_change)
    s = oc.summary
    print(f"run folder: {out}")
    fmt = lambda x: "-" if x is None else (f"{x:.4f}" if isinstance(x, float) else str(x))  # noqa: E731
    print(f"days run {s['days_run']}, initial IFS {fmt(s['ifs_initial'])}, final IFS {fmt(s['ifs_final'])}, "
          f"IFS < 0.01 on day {fmt(s['day_ifs_below_0.01'])}, bridging day {fmt(s['bridging_day'])}")
    return 0


def cmd_verify(args) -> int:
    _setup_logging(args)
    from . import runtime

    from .verify.cases import CASES, parse_overrides, run_cases

    overrides = parse_overrides(args.sets)
    for c in args.case or ():
        if c not in CASES:
            raise InputError(f"--case {c!r}: unknown verification case; allowed: {', '.join(CASES)}")
    runtime.init(arch=args.arch or "cpu", threads=args.threads or None)
    rows = run_cases(args.case or None, overrides)
    if args.json:
        print(json.dumps([r.as_dict() for r in rows], indent=2))
    else:
        print(f"{'case':18s} {'quantity':48s} {'rel_error':>10s} {'tol':>8s}  result")
        for r in rows:
            print(f"{r.case:18s} {r.quantity:48s} {r.rel_error:10.3e} {r.tolerance:8.1e}  "
                  f"{'PASS' if r.passed else 'FAIL'}")
        print(f"{sum(r.passed for r in rows)} passed, {sum(not r.passed for r in rows)} failed")
    return 0 if all(r.passed for r in rows) else 1


def cmd_reproduce(args) -> int:
    extra = [f"model.max_days={args.days}"] if args.days is not None else []
    cfg = _load(args, extra)
    _setup_logging(args, args.out)
    _init_runtime(args, cfg)
    from .healing.reproduce import format_table, reproduce

    t0 = time.perf_counter()
    from .healing.reproduce import SCENARIOS

    res = reproduce(cfg, args.out, command_line=_cmdline(), quiet=args.quiet,
                    scenarios=args.scenarios or SCENARIOS, jobs=args.jobs)
    print(format_table(res))
    print(f"wall time {time.perf_counter() - t0:.1f} s; results in {args.out}")
    return 0


def cmd_config(args) -> int:
    from .config import config_to_commented_toml

    cfg = _load(args)
    print(config_to_commented_toml(cfg))
    return 0


def cmd_plot(args) -> int:
    _setup_logging(args)
    if not (Path(args.folder) / "history.csv").exists():
        raise InputError(f"{args.folder}: not a tcallus run folder (no history.csv)")
    from .plot.replot import replot

    paths = replot(args.folder)
    for p in paths:
        print(p)
    return 0


_cmdline = command_line


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="tcallus", description=__doc__.splitlines()[0])
    ap.add_argument("--version", action="version", version=f"tcallus {__version__}")
    sub = ap.add_subparsers(dest="cmd", required=True)

    p = sub.add_parser("run", help="run one healing simulation (default: the paper's model, all origins)")
    _common(p)
    p.add_argument("--origin", help="cell origin: soft_tissue, periosteum, marrow, all, instant")
    p.add_argument("--days", type=int, help="maximum number of days (model.max_days)")
    p.add_argument("--out", type=Path, help="run folder (default runs/ORIGIN-TIMESTAMP)")
    p.add_argument("--resume", type=Path, metavar="DIR",
                   help="continue the run in DIR from its last finished day")
    p.add_argument("--allow-config-change", action="store_true",
                   help="with --resume: accept --config/--set changes (recorded in the folder)")
    p.set_defaults(fn=cmd_run)

    p = sub.add_parser("verify", help="run the analytic verification cases of the poroelastic core")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="[CASE.]KEY=VALUE")
    p.add_argument("--case", action="append", help="only this case (repeatable)")
    p.add_argument("--json", action="store_true", help="print a JSON list of results")
    p.add_argument("--arch", default=None)
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("-q", "--quiet", action="store_true")
    p.add_argument("-v", "--verbose", action="store_true")
    p.set_defaults(fn=cmd_verify)

    p = sub.add_parser("reproduce", help="the paper's five cell-origin scenarios and figures")
    _common(p)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--days", type=int)
    p.add_argument("--scenarios", nargs="+", help="subset of soft_tissue periosteum marrow all instant")
    p.add_argument("--jobs", type=int, default=None,
                   help="scenarios run in parallel worker processes (default: CPU cores on cpu, 1 on GPUs)")
    p.set_defaults(fn=cmd_reproduce)

    p = sub.add_parser("config", help="print the full configuration with comments")
    _common(p, compute=False)
    p.add_argument("--show", action="store_true", help="print the resolved config (default)")
    p.set_defaults(fn=cmd_config)

    p = sub.add_parser("plot", help="regenerate the figures of a run folder from its saved fields")
    p.add_argument("folder", type=Path)
    p.add_argument("-q", "--quiet", action="store_true")
    p.add_argument("-v", "--verbose", action="store_true")
    p.set_defaults(fn=cmd_plot)

    from .sweep.cli import add_parser as add_sweep_parser

    add_sweep_parser(sub)
    return ap


def main(argv=None) -> int:
    """Entry point; returns the exit code (see :mod:`tcallus.cli_common`)."""
    ap = build_parser()
    args = ap.parse_args(argv)
    return run_handler(args)


if __name__ == "__main__":
    sys.exit(main())
