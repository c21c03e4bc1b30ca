"""``tcallus run`` (one healing run into a run folder) and ``tcallus reproduce``
(the paper's five cell-origin scenarios, their table and figures)."""
from __future__ import annotations

import sys
import time
from pathlib import Path

from ..errors import InputError
from .common import add_compute_flags, add_config_flags, command_line, init_runtime, load, setup_logging


def add_parsers(sub) -> None:
    """Register ``run`` and ``reproduce`` on ``sub`` (``ap.add_subparsers()``)."""
    p = sub.add_parser("run", help="run one healing simulation (default: the paper's model, all origins)")
    add_config_flags(p)
    add_compute_flags(p)
    p.add_argument("--origin", help="cell origin: soft_tissue, periosteum, marrow, all, instant, "
                   "internal (cells at n_max in the internal callus and gap, not spreading)")
    p.add_argument("--days", type=int, help="maximum number of days (model.max_days)")
    p.add_argument("--out", type=Path, help="run folder (default runs/ORIGIN-TIMESTAMP)")
    p.add_argument("--full-output", action="store_true",
                   help="save the fields of every day at full precision (float64 npz and vtu "
                        "each day; output.full=true) instead of the lean default (some days, "
                        "float32)")
    p.add_argument("--resume", type=Path, metavar="DIR",
                   help="continue the run in DIR from its last finished day")
    p.add_argument("--allow-config-change", action="store_true",
                   help="with --resume: accept --config/--set changes (recorded in the folder)")
    p.set_defaults(fn=cmd_run)

    p = sub.add_parser("reproduce", help="the paper's five cell-origin scenarios and figures")
    add_config_flags(p)
    add_compute_flags(p)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--days", type=int)
    p.add_argument("--scenarios", nargs="+", help="subset of soft_tissue periosteum marrow all instant")
    p.add_argument("--jobs", type=int, default=None,
                   help="scenarios run in parallel worker processes (default: CPU cores on cpu, 1 on "
                        "GPUs: one after another in this process)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run the scenarios on the Dask cluster of this scheduler (needs Dask)")
    p.set_defaults(fn=cmd_reproduce)


def cmd_run(args) -> int:
    t0 = time.perf_counter()
    extra = []
    if args.origin:
        extra.append(f"model.origin={args.origin}")
    if args.days is not None:
        extra.append(f"model.max_days={args.days}")
    if args.full_output:
        extra.append("output.full=true")
    if args.resume:
        out = args.resume
        if not (out / "config.toml").exists():
            raise InputError(f"--resume {out}: no config.toml (not a tcallus run folder)")
        if args.config or args.preset:
            raise InputError("--resume takes the run's own config.toml; change single keys "
                             "with --set (and --allow-config-change), not --config/--preset")
        cfg = None
        if args.sets or extra:  # on top of the run's own configuration
            from ..config import load_run_config

            cfg = load_run_config(out / "config.toml", list(args.sets) + extra)
    else:
        cfg = load(args, extra)
        out = args.out or Path("runs") / f"{cfg.model.origin}-{time.strftime('%Y%m%d-%H%M%S')}"
    from ..io.lock import folder_lock

    args._folder = out
    # the writer lock first: a second writer stops before it writes even a log line
    with folder_lock(out, command=command_line()):
        setup_logging(args, out)
        if args.resume:
            from ..config import load_run_config

            cfg_for_runtime = cfg if cfg is not None else load_run_config(out / "config.toml")
        else:
            cfg_for_runtime = cfg
        init_runtime(args, cfg_for_runtime)
        from ..io.run_folder import run_to_folder

        oc = run_to_folder(cfg, out, command_line=command_line(), quiet=args.quiet,
                           resume=bool(args.resume), allow_config_change=args.allow_config_change)
    print("\n".join(summary_lines(oc.summary, out, time.perf_counter() - t0)))
    return 0


def summary_lines(summary: dict, folder: Path, seconds: float) -> list[str]:
    """The end of ``tcallus run`` on stdout: one short line per fact of ``summary``
    (summary.json: the IFS, the healing days), the run folder and the wall time."""
    days = summary["days_run"]
    below, bridged = summary["day_ifs_below_0.01"], summary["bridging_day"]
    if below is None and bridged is None:
        healed = f"healed: not within {days} days (IFS never < 0.01, not bridged)"
    else:
        healed = "healed: " + ", ".join(
            [f"IFS < 0.01 on day {below}" if below is not None else "IFS never < 0.01",
             f"bridged on day {bridged}" if bridged is not None else "not bridged"])
    lines = []
    if summary["ifs_initial"] is not None:
        lines.append(f"IFS {summary['ifs_initial']:.4f} on day 0, "
                     f"{summary['ifs_final']:.4f} on day {days}")
    return [*lines, healed, f"run folder: {folder}", f"wall time {seconds:.0f} s"]


def cmd_reproduce(args) -> int:
    extra = [f"model.max_days={args.days}"] if args.days is not None else []
    cfg = load(args, extra)
    setup_logging(args, args.out)
    init_runtime(args, cfg)
    from ..studies.reproduce import SCENARIOS, format_table, reproduce
    from ..studies.runner import RunnerError

    t0 = time.perf_counter()
    try:
        res = reproduce(cfg, args.out, command_line=command_line(), quiet=args.quiet,
                        scenarios=args.scenarios or SCENARIOS, jobs=args.jobs,
                        scheduler=args.scheduler)
    except RunnerError as exc:  # --scheduler without Dask, or no connection
        print(f"tcallus: error: {exc}", file=sys.stderr)
        return 2
    print(format_table(res))
    print(f"wall time {time.perf_counter() - t0:.1f} s; results in {args.out}")
    return 0
