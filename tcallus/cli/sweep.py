"""``tcallus sweep SWEEP.toml --out DIR``: a parameter study on the study runner
(:mod:`tcallus.sweep`, :mod:`tcallus.studies.runner`): Dask when it imports, else a
local process pool.

Importing this module does not import Dask (``tcallus --help`` works without
the ``sweep`` extra).
"""
from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from .common import add_log_flags, command_line, setup_logging

log = logging.getLogger("tcallus")


def add_parsers(subparsers) -> argparse.ArgumentParser:
    """Register the ``sweep`` subcommand on ``subparsers`` (``ap.add_subparsers()``)."""
    p = subparsers.add_parser(
        "sweep", help="parameter study: many runs from a sweep file, on worker processes or Dask",
        description="Run every case of a sweep file (grid, list or Latin hypercube of config "
                    "keys) as its own run folder under --out, in worker processes: on Dask "
                    "when it is installed (pip install 'tcallus[sweep]'), else on a local "
                    "process pool. Re-running the same command skips finished cases, resumes "
                    "killed ones and retries failed ones.")
    p.add_argument("sweep_file", type=Path, metavar="SWEEP.toml", help="the sweep file")
    p.add_argument("--out", type=Path, required=True, metavar="DIR",
                   help="sweep folder: one run folder per case, results.csv, figures/")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override one config key of every case (not a varied key; repeatable)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="address of a running Dask scheduler (needs Dask; default: a local Dask "
                        "cluster, or a local process pool without Dask)")
    p.add_argument("--workers", type=int, metavar="N",
                   help="worker processes of the local cluster or pool (default: cores / --threads)")
    p.add_argument("--threads", type=int, default=1, metavar="T",
                   help="CPU share of each worker (default 1): its Taichi threads and its "
                        "direct solver's processes; with 1 it writes without a background "
                        "thread (tcallus.studies.case.ensure_runtime)")
    p.add_argument("--arch", default=None,
                   help="Taichi backend of the workers (default: each case's runtime.arch)")
    p.add_argument("--retries", type=int, default=2,
                   help="times a case is run again after its worker died (default 2)")
    p.add_argument("--rerun-changed", action="store_true",
                   help="replace case folders that hold a run of another configuration")
    p.add_argument("--dashboard", metavar="ADDRESS", default=None,
                   help="serve the Dask dashboard of the local cluster, e.g. :8787 (needs bokeh)")
    p.add_argument("--no-figures", action="store_true", help="skip the sweep figures")
    p.add_argument("--dry-run", action="store_true",
                   help="validate the sweep file, list the cases and their folder states; run nothing")
    add_log_flags(p)
    p.set_defaults(fn=cmd_sweep)
    return p


def _fmt(x) -> str:
    if x is None or x == "":
        return "-"
    if isinstance(x, float):
        return f"{x:.4f}"
    return str(x)


def format_table(spec, rows) -> str:
    """Plain-text table of the cases: varied values, IFS, healing and bridging days, status."""
    from ..sweep.spec import format_value

    heads = [*spec.keys, "IFS day0", "IFS<0.01", "bridged", "status", "s"]
    body = []
    for r in rows:
        body.append([*(format_value(r[k]) for k in spec.keys), _fmt(r["ifs_initial"]),
                     _fmt(r["day_ifs_below_0.01"]), _fmt(r["bridging_day"]), r["status"],
                     _fmt(r["seconds"]) if r["seconds"] is None else f"{r['seconds']:.1f}"])
    widths = [max(len(h), *(len(b[i]) for b in body)) if body else len(h)
              for i, h in enumerate(heads)]
    lines = ["  ".join(h.rjust(w) for h, w in zip(heads, widths))]
    lines += ["  ".join(c.rjust(w) for c, w in zip(b, widths)) for b in body]
    return "\n".join(lines)


def _quiet_dask(record: logging.LogRecord) -> bool:
    """Log filter: Dask's (and its web stack's) records below WARNING are dropped."""
    return record.levelno >= logging.WARNING or not record.name.startswith(
        ("distributed", "dask", "bokeh", "tornado"))


def cmd_sweep(args) -> int:
    """Handler of ``tcallus sweep``: 0 if every case finished, 1 if any failed, 2 on bad input."""
    from ..sweep.engine import SweepEngineError, plan, run_sweep
    from ..sweep.spec import load_sweep

    spec = load_sweep(args.sweep_file, overrides=args.sets)  # SweepError (a ValueError): exit 2
    if args.threads is not None and args.threads < 1:
        raise ValueError(f"--threads {args.threads}: must be >= 1")
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers {args.workers}: must be >= 1")
    if args.retries < 0:
        raise ValueError(f"--retries {args.retries}: must be >= 0")
    if args.dry_run:
        states = plan(spec, args.out)
        print(f"sweep {spec.name} ({spec.mode}): {len(spec.cases)} cases into {args.out}")
        for c in spec.cases:
            print(f"  {c.name:60s} {states[c.name]}")
        return 0
    setup_logging(args, args.out)
    if not args.verbose:  # Dask's own INFO lines (scheduler, nannies) only with -v
        for h in logging.getLogger().handlers:
            h.addFilter(_quiet_dask)
    try:
        res = run_sweep(spec, args.out, scheduler=args.scheduler, workers=args.workers,
                        threads=args.threads, arch=args.arch, retries=args.retries,
                        rerun_changed=args.rerun_changed, quiet=args.quiet,
                        figures=not args.no_figures, dashboard=args.dashboard,
                        command_line=command_line())
    except SweepEngineError as exc:
        print(f"tcallus: error: {exc}", file=sys.stderr)
        return 2
    print(format_table(spec, res.rows))
    c = res.counts
    print(f"{len(res.rows)} cases: {c.get('finished', 0)} finished ({c.get('skipped', 0)} earlier), "
          f"{c.get('failed', 0)} failed; wall time {res.wall_seconds:.1f} s"
          f"{f' on {res.workers} workers' if res.workers else ''}; results {res.folder / 'results.csv'}")
    for r in res.rows:
        if r["status"] != "finished":
            print(f"  {r['case']}: {r['status']}{': ' + r['error'] if r['error'] else ''}",
                  file=sys.stderr)
    return 0 if res.ok else 1

